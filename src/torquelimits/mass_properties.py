"""Mass properties of closed triangle meshes, capping of cut mesh parts, and frame changes.

All quantities are SI: positions in m, volume in m³, density in kg/m³, mass in kg, inertia in
kg·m². The integrals come from trimesh (``trimesh.triangles.mass_properties``, the divergence
theorem on a triangle soup, exact for a closed polyhedron), so a part does not have to be a
manifold ``Trimesh``: it only has to be a closed oriented surface (see :func:`check_closed`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh


class MeshError(ValueError):
    """A mesh or mesh part that cannot give mass properties; the message names it."""


@dataclass(frozen=True)
class MassProperties:
    """Rigid-body properties of one solid.

    Attributes
    ----------
    volume : float, m³
    mass : float, kg
    com : (3,) float, m, centre of mass in the frame the mesh was given in
    inertia : (3, 3) float, kg·m², about the centre of mass, axes of that frame
    """

    volume: float
    mass: float
    com: np.ndarray
    inertia: np.ndarray


def check_closed(faces: np.ndarray, name: str) -> None:
    """Raise :class:`MeshError` unless ``faces`` form a closed, consistently oriented surface.

    The test is the one the divergence theorem needs: every directed edge (a, b) of a face is
    matched by exactly as many reversed edges (b, a) of other faces. This also accepts surfaces
    that touch themselves at a vertex (which ``Trimesh.is_watertight`` rejects) because the
    volume integrals stay exact there.

    Parameters
    ----------
    faces : (F, 3) int, vertex indices, counter-clockwise seen from outside
    name : str, what the surface is (file or segment), for the message
    """
    faces = np.asarray(faces, dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise MeshError(f"{name}: no triangles (faces shape {faces.shape})")
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    n = int(faces.max()) + 1
    forward = np.sort(edges[:, 0] * n + edges[:, 1])
    backward = np.sort(edges[:, 1] * n + edges[:, 0])
    if not np.array_equal(forward, backward):
        n_open = int(np.sum(forward != backward))
        raise MeshError(f"{name}: surface is not closed ({n_open} unmatched edges); "
                        "the mesh is not watertight or its faces are inconsistently oriented")


def mesh_mass_properties(vertices: np.ndarray, faces: np.ndarray, density: float,
                         name: str = "mesh") -> MassProperties:
    """Mass, centre of mass and inertia of the solid bounded by a closed triangle surface.

    Parameters
    ----------
    vertices : (V, 3) float, m
    faces : (F, 3) int, outward (counter-clockwise) winding
    density : float, kg/m³, uniform
    name : str, named in error messages

    Returns
    -------
    MassProperties in the frame of ``vertices``; inertia about the centre of mass.

    Raises
    ------
    MeshError
        If the surface is not closed, or encloses a non-positive volume (inside-out winding).
    """
    if not np.isfinite(density) or density <= 0:
        raise MeshError(f"{name}: density must be positive, got {density}")
    vertices = np.asarray(vertices, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or not np.all(np.isfinite(vertices)):
        raise MeshError(f"{name}: vertices must be a finite (V, 3) array, got {vertices.shape}")
    check_closed(faces, name)
    props = trimesh.triangles.mass_properties(vertices[faces], density=density)
    if not props.volume > 0:
        raise MeshError(f"{name}: encloses volume {props.volume:.3g} m³ (inside-out winding?)")
    inertia = np.asarray(props.inertia, dtype=float)
    return MassProperties(volume=float(props.volume), mass=float(props.mass),
                          com=np.asarray(props.center_mass, dtype=float),
                          inertia=0.5 * (inertia + inertia.T))


def cap_parts(vertices: np.ndarray, faces: np.ndarray, face_part: np.ndarray, n_parts: int
              ) -> tuple[np.ndarray, list[np.ndarray]]:
    """Close every part of a segmented closed surface by capping its cut boundaries.

    Every connected cut between two parts A and B is closed by a fan of triangles to the mean
    of its vertices; A and B build the same fan with opposite winding, so the caps cancel
    exactly when the parts are added up. A cut that ends where three or more parts meet leaves
    open spokes on each part; those form a small polygon through the cut centres that is closed
    by a second fan per part. Only these small polygons differ between neighbours, so the part
    volumes sum to the mesh volume up to a small residual (see
    :func:`torquelimits.body.segment_mass_properties`, which reports and removes it). What
    capping costs in accuracy: the true cut surface is replaced by cones over the cut, which
    moves mass between neighbours near strongly non-planar cuts.

    Parameters
    ----------
    vertices : (V, 3) float, m
    faces : (F, 3) int, a closed surface
    face_part : (F,) int in [0, n_parts), the part each face belongs to
    n_parts : int

    Returns
    -------
    vertices : (V + C, 3) float, m, input vertices followed by one centre per cap
    part_faces : list of n_parts arrays (F_k, 3) int into the returned vertices; empty (0, 3)
        for parts that own no face
    """
    vertices = np.asarray(vertices, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    face_part = np.asarray(face_part, dtype=np.int64)
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    edge_part = np.tile(face_part, 3)
    # Match each directed edge with its reverse to find the part on the other side.
    n_vertices = len(vertices)
    key = edges[:, 0] * n_vertices + edges[:, 1]
    reverse_key = edges[:, 1] * n_vertices + edges[:, 0]
    order = np.argsort(key)
    pos = np.clip(np.searchsorted(key[order], reverse_key), 0, len(key) - 1)
    if not np.all(key[order][pos] == reverse_key):
        raise MeshError("cannot cap parts: the input surface is not closed")
    other_part = edge_part[order][pos]
    cut = other_part != edge_part
    cut_edges, cut_own, cut_other = edges[cut], edge_part[cut], other_part[cut]

    points = [vertices]
    n_points = n_vertices

    def add_point(p: np.ndarray) -> int:
        nonlocal n_points
        points.append(p[None])
        n_points += 1
        return n_points - 1

    # One centre per connected cut between two parts, the same point seen from either side.
    pair_centre = np.empty(len(cut_edges), dtype=np.int64)
    low, high = np.minimum(cut_own, cut_other), np.maximum(cut_own, cut_other)
    for a, b in np.unique(np.stack([low, high], 1), axis=0).reshape(-1, 2):
        on_pair = np.flatnonzero((low == a) & (high == b))
        labels = _edge_components(cut_edges[on_pair])
        for label in np.unique(labels):
            members = on_pair[labels == label]
            pair_centre[members] = add_point(vertices[np.unique(cut_edges[members])].mean(axis=0))

    part_faces = []
    for part in range(n_parts):
        mine = cut_own == part
        own, centre = cut_edges[mine], pair_centre[mine]
        # Fan triangle (b, a, c) closes directed edge (a, b) with the opposite winding.
        fans = np.column_stack([own[:, 1], own[:, 0], centre]).reshape(-1, 3)
        pieces = [faces[face_part == part], fans]
        # A cut that ends where three parts meet leaves open spokes; close them per part.
        open_edges = _unmatched_edges(np.concatenate(pieces))
        if len(open_edges):
            all_points = np.vstack(points)
            labels = _edge_components(open_edges)
            for label in np.unique(labels):
                loop = open_edges[labels == label]
                c = add_point(all_points[np.unique(loop)].mean(axis=0))
                pieces.append(np.column_stack([loop[:, 1], loop[:, 0], np.full(len(loop), c)]))
        part_faces.append(np.concatenate(pieces).reshape(-1, 3))
    return np.vstack(points), part_faces


def _unmatched_edges(faces: np.ndarray) -> np.ndarray:
    """Directed edges of ``faces`` (with multiplicity) not cancelled by a reversed edge."""
    if len(faces) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    net = dict(zip(map(tuple, unique), counts))
    rows = []
    for (a, b), n in net.items():
        excess = n - net.get((b, a), 0)
        rows.extend([(a, b)] * max(int(excess), 0))
    return np.array(rows, dtype=np.int64).reshape(-1, 2)


def _edge_components(edges: np.ndarray) -> np.ndarray:
    """Connected-component label of each edge of an (E, 2) edge list (shared vertices join)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nodes, inverse = np.unique(edges, return_inverse=True)
    inverse = inverse.reshape(edges.shape)
    graph = coo_matrix((np.ones(len(edges)), (inverse[:, 0], inverse[:, 1])),
                       shape=(len(nodes), len(nodes)))
    _, labels = connected_components(graph, directed=False)
    return labels[inverse[:, 0]]


def shift_inertia(inertia_com: np.ndarray, mass: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Parallel-axis theorem: inertia about a point displaced by ``offset`` from the COM.

    Parameters
    ----------
    inertia_com : (..., 3, 3) float, kg·m², about the centre of mass
    mass : (...) float, kg
    offset : (..., 3) float, m, the new reference point minus the centre of mass

    Returns
    -------
    (..., 3, 3) float, kg·m², about the new point, same axes
    """
    d = np.asarray(offset, dtype=float)
    m = np.asarray(mass, dtype=float)[..., None, None]
    outer = d[..., :, None] * d[..., None, :]
    dot = np.einsum("...i,...i->...", d, d)[..., None, None]
    return np.asarray(inertia_com) + m * (dot * np.eye(3) - outer)


def rotate_inertia(inertia: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Express an inertia tensor in rotated axes: ``R I Rᵀ``.

    Parameters
    ----------
    inertia : (..., 3, 3) float, kg·m², in frame A
    rotation : (..., 3, 3) float, maps frame-A coordinates to frame-B coordinates

    Returns
    -------
    (..., 3, 3) float, kg·m², in frame B
    """
    r = np.asarray(rotation, dtype=float)
    return r @ np.asarray(inertia, dtype=float) @ np.swapaxes(r, -1, -2)


def combine(parts: list[MassProperties]) -> MassProperties:
    """Mass properties of rigidly joined solids (sum of masses, parallel axis to the joint COM).

    An empty list, or parts of zero total mass, give a zero-mass body with its COM at the origin.
    """
    if not parts:
        return MassProperties(0.0, 0.0, np.zeros(3), np.zeros((3, 3)))
    masses = np.array([p.mass for p in parts])
    total = masses.sum()
    if total <= 0:
        return MassProperties(float(sum(p.volume for p in parts)), 0.0, np.zeros(3), np.zeros((3, 3)))
    coms = np.array([p.com for p in parts])
    com = masses @ coms / total
    inertia = shift_inertia(np.array([p.inertia for p in parts]), masses, com - coms).sum(axis=0)
    return MassProperties(float(sum(p.volume for p in parts)), float(total), com, inertia)


def linear_transform(props: MassProperties, matrix: np.ndarray, origin: np.ndarray
                     ) -> MassProperties:
    """Mass properties of a solid mapped by ``x -> matrix @ (x - origin)`` (same density).

    Exact for any invertible linear map: the mass scales by ``|det A|`` and the second moment
    about the COM, ``S = ∫ρ r rᵀ dV = tr(I)/2·1 - I``, maps to ``|det A| A S Aᵀ``.

    Parameters
    ----------
    props : MassProperties in frame A
    matrix : (3, 3) float, the linear map A (a rotation, a stretch, or their product)
    origin : (3,) float, m, point of frame A that becomes the new origin

    Returns
    -------
    MassProperties in the new frame
    """
    a = np.asarray(matrix, dtype=float)
    det = abs(float(np.linalg.det(a)))
    second = 0.5 * np.trace(props.inertia) * np.eye(3) - props.inertia
    second = det * a @ second @ a.T
    inertia = np.trace(second) * np.eye(3) - second
    return MassProperties(props.volume * det, props.mass * det,
                          a @ (np.asarray(props.com) - np.asarray(origin)), 0.5 * (inertia + inertia.T))


def principal_moments(inertia: np.ndarray) -> np.ndarray:
    """Principal moments (ascending) of (..., 3, 3) symmetric inertia tensors, kg·m²."""
    return np.linalg.eigvalsh(np.asarray(inertia, dtype=float))
