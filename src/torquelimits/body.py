"""Per-segment rigid-body model of a skeleton, from a closed skinned body mesh.

Pipeline: segment the mesh faces by dominant skinning weight, cap each part into a closed
volume (:func:`torquelimits.mass_properties.cap_parts`), integrate mass properties at a uniform
density, map the mesh segments onto the skeleton's bones through an explicit map, and carry each
segment into its skeleton segment frame (rotation plus a volume-preserving stretch along the
bone, see :func:`build_body_model`). Units SI; frames as in ``docs/conventions.md``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from torquelimits.mass_properties import (
    MassProperties,
    cap_parts,
    check_closed,
    combine,
    linear_transform,
    mesh_mass_properties,
)
from torquelimits.motion import Skeleton, forward_kinematics

#: Default tissue density, kg/m³ (the paper's value, config key ``density``).
DEFAULT_DENSITY = 985.0


class BodyModelError(ValueError):
    """A body model that cannot be built; the message names the file, segment or bone."""


@dataclass(frozen=True)
class BodyMesh:
    """A closed, skinned body mesh at rest, in the world frame (Z up, metres).

    Attributes
    ----------
    vertices : (V, 3) float, m
    faces : (F, 3) int, closed surface, outward winding
    weights : (V, B) float, skinning weight of each vertex on each mesh segment (rows sum to 1)
    segment_names : tuple of B str
    joints : (B, 3) float, m, position of each mesh segment's joint (bone head)
    source : str, where the mesh came from (file or generator), for messages
    """

    vertices: np.ndarray
    faces: np.ndarray
    weights: np.ndarray
    segment_names: tuple[str, ...]
    joints: np.ndarray
    source: str = "<mesh>"

    def __post_init__(self) -> None:
        n_v, n_b = len(self.vertices), len(self.segment_names)
        if np.shape(self.vertices) != (n_v, 3) or np.shape(self.weights) != (n_v, n_b):
            raise BodyModelError(f"{self.source}: vertices {np.shape(self.vertices)} and weights "
                                 f"{np.shape(self.weights)} do not match {n_b} segments")
        if np.shape(self.joints) != (n_b, 3):
            raise BodyModelError(f"{self.source}: joints shape {np.shape(self.joints)} != ({n_b}, 3)")

    @property
    def height(self) -> float:
        """Vertical extent of the mesh, m (stature at rest)."""
        z = np.asarray(self.vertices)[np.unique(self.faces), 2]
        return float(z.max() - z.min())


@dataclass(frozen=True)
class BodyModel:
    """Rigid-body model of one subject on its skeleton (order of the skeleton's joints).

    Attributes
    ----------
    names : tuple of J str, segment (= joint) names
    parents : (J,) int, parent index, -1 for the root
    mass : (J,) float, kg; 0 for segments that carry no mesh
    com : (J, 3) float, m, centre of mass in segment frame j
    inertia : (J, 3, 3) float, kg·m², about the centre of mass, axes of segment frame j
    contact_points : dict str -> (P, 3) float, m, in the named segment's frame
    total_mass : float, kg, mesh volume times density
    height : float, m, stature of the body mesh
    subject : str
    volume : (J,) float, m³
    length_ratio : (J,) float, skeleton bone length / mesh bone length, NaN where unscaled
    density : float, kg/m³
    """

    names: tuple[str, ...]
    parents: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    contact_points: dict[str, np.ndarray]
    total_mass: float
    height: float
    subject: str = ""
    volume: np.ndarray = field(default_factory=lambda: np.zeros(0))
    length_ratio: np.ndarray = field(default_factory=lambda: np.zeros(0))
    density: float = DEFAULT_DENSITY

    @property
    def bmi(self) -> float:
        """Body-mass index, kg/m²."""
        return self.total_mass / self.height**2


#: Mesh segments of the Anny ``cmu_mb`` rig onto the CMU BVH skeleton: identity, except the
#: index-finger bone that the two name differently.
CMU_ANNY_SEGMENT_MAP: dict[str, tuple[str, ...]] = {
    name: (name,) for name in (
        "Hips", "LHipJoint", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "RHipJoint",
        "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase", "LowerBack", "Spine", "Spine1",
        "Neck", "Neck1", "Head", "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LThumb",
        "LeftFingerBase", "RightShoulder", "RightArm", "RightForeArm", "RightHand", "RThumb",
        "RightFingerBase")
} | {"LeftHandIndex1": ("LeftHandFinger1",), "RightHandIndex1": ("RightHandFinger1",)}

#: Contact-point kinds per CMU segment (see :func:`contact_points_of_part`).
CMU_CONTACT_SEGMENTS: dict[str, str] = {
    "LeftFoot": "heel_ball", "RightFoot": "heel_ball", "LeftToeBase": "toe",
    "RightToeBase": "toe", "LeftHand": "palm", "RightHand": "palm",
    "LeftHandIndex1": "tip", "RightHandIndex1": "tip", "LThumb": "tip", "RThumb": "tip",
}


def segment_faces(faces: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Segment of each face: the one with the largest skinning weight summed over its vertices.

    Parameters
    ----------
    faces : (F, 3) int
    weights : (V, B) float

    Returns
    -------
    (F,) int in [0, B); ties go to the lower index (deterministic)
    """
    return np.asarray(weights)[np.asarray(faces)].sum(axis=1).argmax(axis=1)


def segment_mass_properties(mesh: BodyMesh, density: float = DEFAULT_DENSITY
                            ) -> tuple[list[MassProperties], np.ndarray, np.ndarray, list[np.ndarray], float]:
    """Mass properties of every mesh segment, in the mesh frame.

    Returns
    -------
    props : list of B MassProperties (zero for segments that own no face)
    face_segment : (F,) int
    capped_vertices : (V + C, 3) float, m
    part_faces : list of B (F_k, 3) int arrays into ``capped_vertices``
    cap_factor : float, mesh volume / sum of capped part volumes (1 up to the junction-cap
        residual, typically within 1e-3); the part masses are multiplied by it

    Raises
    ------
    BodyModelError
        If the whole mesh or a capped part is not a closed surface (names the file / segment).
    """
    try:
        check_closed(mesh.faces, mesh.source)
    except ValueError as error:
        raise BodyModelError(str(error)) from None
    face_segment = segment_faces(mesh.faces, mesh.weights)
    vertices, part_faces = cap_parts(mesh.vertices, mesh.faces, face_segment, len(mesh.segment_names))
    props = []
    for b, name in enumerate(mesh.segment_names):
        if len(part_faces[b]) == 0:
            props.append(MassProperties(0.0, 0.0, np.zeros(3), np.zeros((3, 3))))
            continue
        try:
            props.append(mesh_mass_properties(vertices, part_faces[b], density,
                                              name=f"{mesh.source}: segment {name}"))
        except ValueError as error:
            raise BodyModelError(str(error)) from None
    # Caps at junctions of three or more parts do not cancel exactly (see cap_parts): remove
    # that residual by one common factor so the parts add up to the mesh volume.
    whole = mesh_mass_properties(mesh.vertices, mesh.faces, density, name=mesh.source)
    factor = whole.volume / sum(p.volume for p in props)
    props = [MassProperties(p.volume * factor, p.mass * factor, p.com, p.inertia * factor) for p in props]
    return props, face_segment, vertices, part_faces, factor


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation matrix taking direction ``a`` to direction ``b`` (both (3,))."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(a @ b)
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        # Antiparallel: turn half a revolution about any axis perpendicular to a.
        perp = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        perp /= np.linalg.norm(perp)
        return 2 * np.outer(perp, perp) - np.eye(3)
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * kx @ kx


def _rest_positions(skeleton: Skeleton) -> np.ndarray:
    """(J, 3) m joint positions of the rest pose (root at the origin)."""
    identity = np.tile([0.0, 0.0, 0.0, 1.0], (1, skeleton.n_joints, 1))
    return forward_kinematics(skeleton, np.zeros((1, 3)), identity)[0][0]


def _check_map(mesh: BodyMesh, skeleton: Skeleton, segment_map: Mapping[str, Sequence[str]]) -> None:
    for name in skeleton.names:
        if name not in segment_map:
            raise BodyModelError(f"skeleton bone {name!r} is not in the segment map for {mesh.source}; "
                                 "add it (with an empty tuple if it carries no mesh)")
    owner: dict[str, str] = {}
    for bone, sources in segment_map.items():
        for source in sources:
            if source not in mesh.segment_names:
                raise BodyModelError(f"segment map sends unknown mesh segment {source!r} to bone {bone!r} "
                                     f"({mesh.source})")
            if source in owner and bone in skeleton.names and owner[source] in skeleton.names:
                raise BodyModelError(f"mesh segment {source!r} mapped to both {owner[source]!r} and {bone!r}")
            if bone in skeleton.names:
                owner[source] = bone
    for source in mesh.segment_names:
        if source not in owner:
            raise BodyModelError(f"mesh segment {source!r} of {mesh.source} is mapped to no skeleton bone; "
                                 "merge it into a neighbour explicitly in the segment map")


def _global_alignment(mesh_joints: np.ndarray, rest: np.ndarray, left: int, right: int) -> np.ndarray:
    """Rotation about Z turning the mesh's right-to-left hip direction onto the skeleton's."""
    mesh_lateral = mesh_joints[left] - mesh_joints[right]
    skel_lateral = rest[left] - rest[right]
    angle = np.arctan2(skel_lateral[1], skel_lateral[0]) - np.arctan2(mesh_lateral[1], mesh_lateral[0])
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def build_body_model(
    mesh: BodyMesh,
    skeleton: Skeleton,
    segment_map: Mapping[str, Sequence[str]],
    density: float = DEFAULT_DENSITY,
    subject: str = "",
    contact_segments: Mapping[str, str] | None = None,
    lateral_pair: tuple[str, str] | None = ("LeftUpLeg", "RightUpLeg"),
    min_bone_length: float = 0.01,
    max_stretch: float = 1.5,
) -> tuple[BodyModel, pd.DataFrame]:
    """Rigid-body model of ``skeleton`` from a closed skinned ``mesh``.

    Each skeleton bone j receives the merged mass properties of the mesh segments
    ``segment_map[j]`` (an empty tuple: mass 0, e.g. a zero-length bone). Mesh segments that the
    skeleton lacks are merged into a neighbour by listing them under it; every skeleton bone and
    every mesh segment must appear, so nothing is dropped silently and the model's total mass is
    the mesh volume times ``density``.

    Frame change, per bone: (1) a rotation about Z aligns the mesh's facing with the skeleton's
    (from the ``lateral_pair`` hip joints); (2) the smallest rotation turns the mesh bone (joint j
    to the joint of its longest skeleton child) onto the skeleton bone, which carries e.g. an
    A-pose mesh onto a T-pose rest skeleton; (3) a stretch by s = skeleton/mesh bone length along
    the bone, with 1/sqrt(s) across it. Decision: the stretch preserves volume, so the segment
    keeps the mass the mesh gives it (the subject's mass is a property of the phenotype, not of
    marker placement) while its COM and inertia follow the skeleton's bone length. Bones whose
    mesh or skeleton length is below ``min_bone_length`` (zero-length CMU bones, leaves whose
    End Site is not the mesh's bone tail) are only rotated; their ratio is NaN in the report.

    Parameters
    ----------
    mesh : BodyMesh, Z up, metres
    skeleton : Skeleton the motion is played on
    segment_map : skeleton bone name -> tuple of mesh segment names
    density : float, kg/m³
    subject : str
    contact_segments : skeleton bone -> contact kind (``heel_ball``, ``toe``, ``palm``, ``tip``);
        default :data:`CMU_CONTACT_SEGMENTS`, bones absent from the skeleton are ignored
    lateral_pair : (left, right) skeleton bones whose joints fix the left-right direction;
        None: the mesh already faces like the skeleton (no rotation (1)), forward taken as -Y
    min_bone_length : float, m
    max_stretch : float, the applied stretch is clipped to [1/max_stretch, max_stretch]; the
        report keeps the unclipped ratio

    Returns
    -------
    model : BodyModel
    report : DataFrame, one row per bone: segment, mesh_length (m), skeleton_length (m),
        length_ratio (unclipped), alignment_deg (angle of rotation (2)), mass (kg);
        ``report.attrs["cap_factor"]`` from :func:`segment_mass_properties`

    Raises
    ------
    BodyModelError
        For a non-closed mesh or part, a bone or mesh segment missing from the map.
    """
    _check_map(mesh, skeleton, segment_map)
    props, face_segment, _, _, cap_factor = segment_mass_properties(mesh, density)
    mesh_index = {name: b for b, name in enumerate(mesh.segment_names)}
    rest = _rest_positions(skeleton)
    n = skeleton.n_joints

    # Mesh joint of each skeleton bone: the head of its first mapped mesh segment.
    mesh_joint = np.full((n, 3), np.nan)
    for j, name in enumerate(skeleton.names):
        if segment_map[name]:
            mesh_joint[j] = mesh.joints[mesh_index[segment_map[name][0]]]
    if lateral_pair is None:
        left = right = -1
        global_rotation = np.eye(3)
    else:
        try:
            left, right = skeleton.index(lateral_pair[0]), skeleton.index(lateral_pair[1])
        except KeyError as error:
            raise BodyModelError(f"skeleton lacks hip bone for facing alignment: {error}") from None
        global_rotation = _global_alignment(mesh_joint, rest, left, right)

    mass = np.zeros(n)
    volume = np.zeros(n)
    com = np.zeros((n, 3))
    inertia = np.zeros((n, 3, 3))
    ratio = np.full(n, np.nan)
    rows = []
    transforms: dict[int, np.ndarray] = {}
    for j, name in enumerate(skeleton.names):
        children = [c for c in skeleton.children(j) if not np.isnan(mesh_joint[c, 0])]
        matrix = global_rotation
        mesh_length = skeleton_length = np.nan
        angle = 0.0
        if children and not np.isnan(mesh_joint[j, 0]):
            c = max(children, key=lambda k: np.linalg.norm(skeleton.offsets[k]))
            v_mesh = global_rotation @ (mesh_joint[c] - mesh_joint[j])
            v_skel = skeleton.offsets[c]
            mesh_length, skeleton_length = float(np.linalg.norm(v_mesh)), float(np.linalg.norm(v_skel))
            if min(mesh_length, skeleton_length) >= min_bone_length:
                align = _rotation_between(v_mesh, v_skel)
                angle = float(np.degrees(np.arccos(np.clip((np.trace(align) - 1) / 2, -1, 1))))
                # A ratio beyond max_stretch means the rigs disagree on where the joint is
                # (e.g. CMU's 4 cm finger bone), not that the limb is that long: clip it.
                s = float(np.clip(skeleton_length / mesh_length, 1 / max_stretch, max_stretch))
                u = v_skel / skeleton_length
                stretch = s * np.outer(u, u) + (np.eye(3) - np.outer(u, u)) / np.sqrt(s)
                matrix = stretch @ align @ global_rotation
                ratio[j] = skeleton_length / mesh_length
        transforms[j] = matrix
        merged = combine([props[mesh_index[src]] for src in segment_map[name]])
        if merged.mass > 0:
            moved = linear_transform(merged, matrix, mesh_joint[j])
            mass[j], volume[j], com[j], inertia[j] = moved.mass, moved.volume, moved.com, moved.inertia
        rows.append(dict(segment=name, mesh_length=mesh_length, skeleton_length=skeleton_length,
                         length_ratio=ratio[j], alignment_deg=angle, mass=mass[j]))

    contacts: dict[str, np.ndarray] = {}
    kinds = CMU_CONTACT_SEGMENTS if contact_segments is None else contact_segments
    forward = np.array([0.0, -1.0, 0.0]) if left < 0 else _skeleton_forward(rest, left, right)
    for name, kind in kinds.items():
        if name not in skeleton.names:
            continue
        j = skeleton.index(name)
        sources = [mesh_index[s] for s in segment_map[name]]
        vertex_ids = np.unique(np.concatenate([mesh.faces[face_segment == b] for b in sources]
                                              + [np.zeros((0, 3), int)]))
        if len(vertex_ids) == 0:
            continue
        local = (mesh.vertices[vertex_ids] - mesh_joint[j]) @ transforms[j].T
        side = 1.0 if name.startswith(("Left", "L")) else -1.0
        contacts[name] = contact_points_of_part(local, rest[j], kind, forward, side)

    model = BodyModel(
        names=tuple(skeleton.names), parents=skeleton.parents.copy(), mass=mass, com=com,
        inertia=inertia, contact_points=contacts, total_mass=float(mass.sum()), height=mesh.height,
        subject=subject, volume=volume, length_ratio=ratio, density=float(density))
    report = pd.DataFrame(rows)
    report.attrs["cap_factor"] = cap_factor
    return model, report


def _skeleton_forward(rest: np.ndarray, left: int, right: int) -> np.ndarray:
    """Horizontal forward unit vector of the rest skeleton, (3,).

    With Z up and ``l`` the right-to-left hip direction, a person faces ``l × z``.
    """
    lateral = rest[left] - rest[right]
    lateral[2] = 0.0
    lateral /= np.linalg.norm(lateral)
    return np.cross(lateral, [0.0, 0.0, 1.0])


def contact_points_of_part(points: np.ndarray, joint_position: np.ndarray, kind: str,
                           forward: np.ndarray, side: float, sole_band: float = 0.015) -> np.ndarray:
    """A few surface points of one segment where it meets the ground or a support.

    Chosen among the segment's mesh vertices (so they lie on the skin), in the rest pose:
    ``heel_ball`` (foot): heel = most backward vertex of the sole band, medial and lateral ball =
    most medial and most lateral sole vertices of the front quarter; ``toe``: toe tip = most
    forward sole vertex; ``palm``: the lowest vertex (palm down in a T-pose rest, an assumption
    that holds for CMU); ``tip``: the vertex farthest from the joint. The sole band is the
    vertices within ``sole_band`` (m) of the segment's lowest point.

    Parameters
    ----------
    points : (N, 3) float, m, segment vertices in the segment frame
    joint_position : (3,) float, m, the segment origin in the rest world frame (only its height
        is used, to find the ground-facing side)
    kind : str
    forward : (3,) float, unit horizontal forward direction of the rest skeleton
    side : +1 for a left segment, -1 for a right one (medial is toward the midline)
    sole_band : float, m

    Returns
    -------
    (P, 3) float, m, 1 <= P <= 4
    """
    world = points + joint_position
    lateral_dir = np.cross(forward, [0.0, 0.0, 1.0])  # points to the subject's right
    lateral_dir = -side * lateral_dir  # now points away from the midline
    sole = points[world[:, 2] <= world[:, 2].min() + sole_band]
    if kind == "heel_ball":
        f = sole @ forward
        heel = sole[np.argmin(f)]
        front = sole[f >= f.min() + 0.75 * (f.max() - f.min())]
        lat = front @ lateral_dir
        return np.stack([heel, front[np.argmin(lat)], front[np.argmax(lat)]])
    if kind == "toe":
        return sole[[np.argmax(sole @ forward)]]
    if kind == "palm":
        return points[[np.argmin(world[:, 2])]]
    if kind == "tip":
        return points[[np.argmax(np.linalg.norm(points, axis=1))]]
    raise BodyModelError(f"unknown contact kind {kind!r}")


_INERTIA_COLUMNS = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")
_INERTIA_INDEX = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def body_table(models: Sequence[BodyModel]) -> pd.DataFrame:
    """One row per (subject, segment): the table of issue 3 (see :func:`write_body_table`)."""
    rows = []
    for model in models:
        for j, name in enumerate(model.names):
            row = dict(subject=model.subject, segment=name,
                       parent="" if model.parents[j] < 0 else model.names[model.parents[j]],
                       mass=model.mass[j], com_x=model.com[j, 0], com_y=model.com[j, 1],
                       com_z=model.com[j, 2])
            for col, (a, b) in zip(_INERTIA_COLUMNS, _INERTIA_INDEX):
                row[col] = model.inertia[j, a, b]
            points = model.contact_points.get(name, np.zeros((0, 3)))
            row.update(volume=model.volume[j], total_mass=model.total_mass, height=model.height,
                       density=model.density, length_ratio=model.length_ratio[j],
                       contact_points=np.asarray(points, float).ravel().tolist())
            rows.append(row)
    return pd.DataFrame(rows)


def write_body_table(models: Sequence[BodyModel], path: str | Path) -> None:
    """Write body models to Parquet, one row per (subject, segment).

    Columns: subject, segment, parent ("" for the root), mass kg, com_x/y/z m (segment frame),
    ixx, iyy, izz, ixy, ixz, iyz kg·m² (about the COM, segment axes), volume m³, total_mass kg,
    height m, density kg/m³, length_ratio, contact_points (flattened (P, 3) m, segment frame).
    """
    subjects = [m.subject for m in models]
    if len(set(subjects)) != len(subjects):
        raise BodyModelError(f"{path}: duplicate subjects {subjects}")
    body_table(models).to_parquet(path, index=False)


def read_body_table(path: str | Path) -> dict[str, BodyModel]:
    """Body models keyed by subject from a table written by :func:`write_body_table`."""
    try:
        table = pd.read_parquet(path)
    except Exception as error:  # pyarrow raises several types for a corrupt file
        raise BodyModelError(f"{path}: cannot read body table ({error})") from None
    models = {}
    for subject, rows in table.groupby("subject", sort=False):
        names = tuple(rows["segment"])
        index = {name: j for j, name in enumerate(names)}
        parents = np.array([index[p] if p else -1 for p in rows["parent"]], dtype=np.int64)
        inertia = np.zeros((len(rows), 3, 3))
        for col, (a, b) in zip(_INERTIA_COLUMNS, _INERTIA_INDEX):
            inertia[:, a, b] = inertia[:, b, a] = rows[col].to_numpy()
        contacts = {name: np.asarray(p, float).reshape(-1, 3)
                    for name, p in zip(names, rows["contact_points"]) if len(p)}
        models[str(subject)] = BodyModel(
            names=names, parents=parents, mass=rows["mass"].to_numpy(),
            com=rows[["com_x", "com_y", "com_z"]].to_numpy(), inertia=inertia,
            contact_points=contacts, total_mass=float(rows["total_mass"].iloc[0]),
            height=float(rows["height"].iloc[0]), subject=str(subject),
            volume=rows["volume"].to_numpy(), length_ratio=rows["length_ratio"].to_numpy(),
            density=float(rows["density"].iloc[0]))
    return models
