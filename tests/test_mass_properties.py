"""Mass properties against textbook solids, an independent tetrahedral integration, and frame changes."""

import numpy as np
import pytest
import trimesh

from torquelimits.mass_properties import (
    MeshError, cap_parts, combine, linear_transform, mesh_mass_properties, principal_moments,
    rotate_inertia, shift_inertia)

RHO = 985.0


def tetra_integration(vertices, faces, density):
    """Independent reference: sum of signed tetrahedra (origin, a, b, c), exact for polyhedra."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    com = (vol[:, None] * (a + b + c) / 4.0).sum(0) / vol.sum()
    # Second moment of a tetra with a vertex at the origin: V/20 (sum x xᵀ + (sum x)(sum x)ᵀ).
    s = a + b + c
    second = (vol[:, None, None] / 20.0 * (np.einsum("ni,nj->nij", a, a) + np.einsum("ni,nj->nij", b, b)
              + np.einsum("ni,nj->nij", c, c) + np.einsum("ni,nj->nij", s, s))).sum(0) * density
    mass = density * vol.sum()
    second_com = second - mass * np.outer(com, com)
    return mass, com, np.trace(second_com) * np.eye(3) - second_com


def test_box_textbook():
    ext = np.array([0.3, 0.2, 0.5])
    box = trimesh.creation.box(extents=ext)
    box.apply_translation([1.0, -2.0, 0.5])
    p = mesh_mass_properties(box.vertices, box.faces, RHO)
    m = RHO * ext.prod()
    np.testing.assert_allclose(p.mass, m, rtol=1e-12)
    np.testing.assert_allclose(p.com, [1.0, -2.0, 0.5], atol=1e-12)
    expected = m / 12 * np.diag([ext[1]**2 + ext[2]**2, ext[0]**2 + ext[2]**2, ext[0]**2 + ext[1]**2])
    np.testing.assert_allclose(p.inertia, expected, rtol=1e-9, atol=1e-12 * m)


def test_sphere_and_cylinder_textbook():
    # A faceted sphere/cylinder is not the smooth solid: the tolerance is the discretisation
    # error of these resolutions (measured ~1e-4 for the sphere, 1e-5 for 512 sides), and the
    # polyhedron itself is matched by an independent integration to 1e-9.
    r, h = 0.1, 0.4
    sphere = trimesh.creation.icosphere(subdivisions=6, radius=r)
    p = mesh_mass_properties(sphere.vertices, sphere.faces, RHO)
    m = RHO * 4 / 3 * np.pi * r**3
    np.testing.assert_allclose(p.mass, m, rtol=5e-4)
    np.testing.assert_allclose(np.diag(p.inertia), 0.4 * m * r**2, rtol=1e-3)
    np.testing.assert_allclose(p.com, 0, atol=1e-9)
    cyl = trimesh.creation.cylinder(radius=r, height=h, sections=512)
    q = mesh_mass_properties(cyl.vertices, cyl.faces, RHO)
    mc = RHO * np.pi * r**2 * h
    np.testing.assert_allclose(q.mass, mc, rtol=1e-4)
    np.testing.assert_allclose(np.diag(q.inertia), [mc * (3 * r**2 + h**2) / 12] * 2 + [mc * r**2 / 2], rtol=1e-4)
    for mesh, props in ((sphere, p), (cyl, q)):
        ref_m, ref_c, ref_i = tetra_integration(mesh.vertices, mesh.faces, RHO)
        np.testing.assert_allclose(props.mass, ref_m, rtol=1e-9)
        np.testing.assert_allclose(props.com, ref_c, atol=1e-9)
        np.testing.assert_allclose(props.inertia, ref_i, rtol=1e-7, atol=1e-12)


def test_inertia_spd_triangle_inequality():
    mesh = trimesh.creation.capsule(radius=0.05, height=0.3)
    mesh.apply_transform(trimesh.transformations.random_rotation_matrix(np.random.default_rng(0).random(3)))
    p = mesh_mass_properties(mesh.vertices, mesh.faces, RHO)
    np.testing.assert_allclose(p.inertia, p.inertia.T)
    i1, i2, i3 = principal_moments(p.inertia)
    assert i1 > 0 and i1 + i2 >= i3


def test_parallel_axis_and_rotation_agree_with_recomputation():
    box = trimesh.creation.box(extents=[0.2, 0.3, 0.4])
    box.apply_translation([0.05, 0.1, -0.2])
    p = mesh_mass_properties(box.vertices, box.faces, RHO)
    rot = trimesh.transformations.rotation_matrix(0.7, [1, 2, 3])[:3, :3]
    origin = np.array([0.3, -0.1, 0.2])
    moved = linear_transform(p, rot, origin)
    direct = mesh_mass_properties((box.vertices - origin) @ rot.T, box.faces, RHO)
    np.testing.assert_allclose(moved.com, direct.com, atol=1e-12)
    np.testing.assert_allclose(moved.inertia, direct.inertia, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(rotate_inertia(p.inertia, rot), direct.inertia, rtol=1e-9, atol=1e-14)
    # Inertia about the origin point: parallel axis vs the tetra reference about that point.
    about = shift_inertia(p.inertia, p.mass, origin - p.com)
    ref_m, ref_c, ref_i = tetra_integration(box.vertices - origin, box.faces, RHO)
    np.testing.assert_allclose(about, shift_inertia(ref_i, ref_m, -ref_c), rtol=1e-9)


def test_stretch_matches_stretched_mesh():
    box = trimesh.creation.box(extents=[0.1, 0.1, 0.4])
    p = mesh_mass_properties(box.vertices, box.faces, RHO)
    a = np.diag([0.8, 1.1, 1.5])
    moved = linear_transform(p, a, np.zeros(3))
    direct = mesh_mass_properties(box.vertices @ a.T, box.faces, RHO)
    np.testing.assert_allclose(moved.mass, direct.mass, rtol=1e-12)
    np.testing.assert_allclose(moved.inertia, direct.inertia, rtol=1e-9, atol=1e-14)


def test_capped_halves_add_up_and_match_half_solids():
    box = trimesh.creation.box(extents=[0.2, 0.2, 0.4])
    box = box.subdivide().subdivide()
    centres = box.triangles_center
    part = (centres[:, 2] > 1e-9).astype(int)
    vertices, part_faces = cap_parts(box.vertices, box.faces, part, 2)
    halves = [mesh_mass_properties(vertices, f, RHO, f"half {k}") for k, f in enumerate(part_faces)]
    whole = mesh_mass_properties(box.vertices, box.faces, RHO)
    total = combine(halves)
    np.testing.assert_allclose(total.mass, whole.mass, rtol=1e-12)
    np.testing.assert_allclose(total.inertia, whole.inertia, rtol=1e-9, atol=1e-14)
    # A planar cut is capped exactly: each half is the 0.2 x 0.2 x 0.2 box.
    np.testing.assert_allclose(halves[1].mass, RHO * 0.008, rtol=1e-12)
    np.testing.assert_allclose(halves[1].com, [0, 0, 0.1], atol=1e-12)
    np.testing.assert_allclose(np.diag(halves[1].inertia), RHO * 0.008 * 0.08 / 12, rtol=1e-9)


def test_open_mesh_is_rejected_with_its_name():
    box = trimesh.creation.box()
    with pytest.raises(MeshError, match="left thigh.*not closed"):
        mesh_mass_properties(box.vertices, box.faces[:-1], RHO, name="left thigh")
    with pytest.raises(MeshError, match="inside-out"):
        mesh_mass_properties(box.vertices, box.faces[:, ::-1], RHO, name="flipped")
