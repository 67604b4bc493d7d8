"""Mass properties against textbook solids, an independent tetrahedral integration, frame changes,
and the voxel partition of a solid's interior against analytic parts and exact whole meshes."""

import numpy as np
import pytest
import trimesh

from torquelimits.body.mass_properties import (
    MeshError, PlaneCut, interior_voxels, linear_transform, mesh_mass_properties, principal_moments,
    rotate_inertia, shift_inertia, voxel_mass_properties)
from synthetic import grid_box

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
    """Textbook mass, centre of mass and inertia to 1e-6 relative.

    A faceted solid is not the smooth one, so: the cylinder is also checked exactly as what it
    is, a regular N-gon prism (volume N/2 r² sin(2π/N) h, I_zz = m r² (2 + cos 2π/N)/6 and
    I_xx = m (r² (2 + cos 2π/N)/12 + h²/12), from summing the fan triangles' polar moments),
    and with 4096 sides it is within 1e-6 of the smooth cylinder; the icosphere's error falls
    as the square of the edge length (measured 5.4e-4 then 1.4e-4 in mass for 5 and 6
    subdivisions), so Richardson extrapolation of the two resolutions gives the smooth sphere
    to about 1e-7. Both polyhedra are also matched by an independent tetrahedron integration.
    """
    r, h = 0.1, 0.4
    m = RHO * 4 / 3 * np.pi * r**3
    props = {}
    for level in (5, 6):
        sphere = trimesh.creation.icosphere(subdivisions=level, radius=r)
        props[level] = mesh_mass_properties(sphere.vertices, sphere.faces, RHO)
        np.testing.assert_allclose(props[level].com, 0, atol=1e-12)
    extrapolated_mass = (4 * props[6].mass - props[5].mass) / 3
    extrapolated_inertia = (4 * props[6].inertia - props[5].inertia) / 3
    np.testing.assert_allclose(extrapolated_mass, m, rtol=1e-6)
    np.testing.assert_allclose(extrapolated_inertia, 0.4 * m * r**2 * np.eye(3), rtol=1e-6, atol=1e-6 * 0.4 * m * r**2)

    sides = 4096
    cyl = trimesh.creation.cylinder(radius=r, height=h, sections=sides)
    q = mesh_mass_properties(cyl.vertices, cyl.faces, RHO)
    angle = 2 * np.pi / sides
    prism_mass = RHO * sides / 2 * r**2 * np.sin(angle) * h
    prism_inertia = prism_mass * np.diag([(r**2 * (2 + np.cos(angle)) + h**2) / 12] * 2 + [r**2 * (2 + np.cos(angle)) / 6])
    np.testing.assert_allclose(q.mass, prism_mass, rtol=1e-12)
    np.testing.assert_allclose(q.inertia, prism_inertia, rtol=1e-12, atol=1e-15)
    mc = RHO * np.pi * r**2 * h
    np.testing.assert_allclose(q.mass, mc, rtol=1e-6)
    np.testing.assert_allclose(np.diag(q.inertia), [mc * (3 * r**2 + h**2) / 12] * 2 + [mc * r**2 / 2], rtol=1e-6)
    np.testing.assert_allclose(q.com, 0, atol=1e-12)

    sphere = trimesh.creation.icosphere(subdivisions=5, radius=r)
    for mesh, p in ((sphere, props[5]), (cyl, q)):
        ref_m, ref_c, ref_i = tetra_integration(mesh.vertices, mesh.faces, RHO)
        np.testing.assert_allclose(p.mass, ref_m, rtol=1e-9)
        np.testing.assert_allclose(p.com, ref_c, atol=1e-9)
        np.testing.assert_allclose(p.inertia, ref_i, rtol=1e-7, atol=1e-12)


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


def test_interior_voxels_fill_a_grid_aligned_box_exactly():
    box = trimesh.creation.box(extents=[0.2, 0.3, 0.4]).subdivide()
    box.apply_translation([0.1, 0.15, 0.2])  # faces on the voxel boundaries min + k * pitch
    centres = interior_voxels(box.vertices, box.faces, 0.01)
    assert len(centres) == 20 * 30 * 40
    np.testing.assert_allclose(centres.mean(0), [0.1, 0.15, 0.2], atol=1e-12)


def test_box_split_in_two_is_exact():
    # No vertex row on the cut z = 0 and rows symmetric about it: every interior point with
    # z > 0 has its nearest surface vertex at z > 0, so the nearest-vertex split is the plane.
    box = grid_box([0.2, 0.2, 0.4], [4, 4, 5])
    labels = (box.vertices[:, 2] > 0).astype(int)
    parts, factor, n = voxel_mass_properties(box.vertices, box.faces, labels, 2, RHO, pitch=0.01)
    assert n == 20 * 20 * 40
    np.testing.assert_allclose(factor, 1.0, rtol=1e-12)
    half = RHO * 0.2 * 0.2 * 0.2
    for part, z in zip(parts, (-0.1, 0.1)):
        np.testing.assert_allclose(part.mass, half, rtol=1e-12)
        np.testing.assert_allclose(part.com, [0, 0, z], atol=1e-12)
        # Cubes with their own inertia tile the half box: the textbook tensor, exactly.
        np.testing.assert_allclose(part.inertia, half / 12 * np.diag([0.08, 0.08, 0.08]), rtol=1e-9, atol=1e-15)


def test_plane_cut_moves_the_voxels_beyond_its_planes():
    # The same box, one label everywhere; a cut at z = 0.1 (and x > 0) moves an exact slab.
    box = grid_box([0.2, 0.2, 0.4], [4, 4, 5])
    labels = np.zeros(len(box.vertices), int)
    cut = PlaneCut((0,), 1, np.array([[0.0, 0.0, 0.1], [0.0, 0.0, 0.0]]), np.array([[0, 0, 1.0], [1.0, 0, 0]]))
    parts, _, _ = voxel_mass_properties(box.vertices, box.faces, labels, 2, RHO, pitch=0.01, cuts=(cut,))
    slab = RHO * 0.1 * 0.2 * 0.1
    np.testing.assert_allclose(parts[1].mass, slab, rtol=1e-12)
    np.testing.assert_allclose(parts[1].com, [0.05, 0, 0.15], atol=1e-12)
    np.testing.assert_allclose(parts[0].mass + parts[1].mass, RHO * 0.2 * 0.2 * 0.4, rtol=1e-12)


def test_sphere_in_three_wedges():
    # A UV sphere whose meridians lie midway between the wedge planes (0°, 120°, 240°): the
    # vertex set is mirror-symmetric about each plane, so the nearest-vertex labelling is the
    # wedge except next to the poles. The tolerances are the voxel discretisation (25 voxels
    # per radius) and the sphere's faceting.
    r = 0.1
    sphere = trimesh.creation.uv_sphere(radius=r, count=[24, 24])  # meridians every 7.5°
    sphere.apply_transform(trimesh.transformations.rotation_matrix(np.radians(3.75), [0, 0, 1]))
    azimuth = np.mod(np.arctan2(sphere.vertices[:, 1], sphere.vertices[:, 0]), 2 * np.pi)
    labels = np.minimum((azimuth // (2 * np.pi / 3)).astype(int), 2)
    parts, factor, _ = voxel_mass_properties(sphere.vertices, sphere.faces, labels, 3, RHO, pitch=0.004)
    whole = mesh_mass_properties(sphere.vertices, sphere.faces, RHO)
    assert abs(factor - 1) < 0.01
    np.testing.assert_allclose(sum(p.mass for p in parts), whole.mass, rtol=1e-12)
    # Centroid of a spherical wedge of dihedral angle 2a: 3 pi r / 16 * sin(a) / a from the axis.
    a = np.pi / 3
    distance = 3 * np.pi * r / 16 * np.sin(a) / a
    for k, part in enumerate(parts):
        np.testing.assert_allclose(part.mass, whole.mass / 3, rtol=3e-3)
        mid = (2 * k + 1) * np.pi / 3
        np.testing.assert_allclose(part.com, distance * np.array([np.cos(mid), np.sin(mid), 0]), atol=0.01 * r)
    # The wedges add up to the sphere's inertia (the parallel-axis sum of exact parts).
    total = sum(shift_inertia(p.inertia, p.mass, whole.com - p.com) for p in parts)
    np.testing.assert_allclose(total, whole.inertia, rtol=5e-3, atol=5e-3 * whole.inertia.max())


def test_voxels_match_exact_whole_mesh():
    capsule = trimesh.creation.capsule(radius=0.05, height=0.3)
    capsule.apply_transform(trimesh.transformations.random_rotation_matrix(np.random.default_rng(3).random(3)))
    capsule.apply_translation([0.3, -0.2, 1.0])
    exact = mesh_mass_properties(capsule.vertices, capsule.faces, RHO)
    parts, factor, _ = voxel_mass_properties(capsule.vertices, capsule.faces, np.zeros(len(capsule.vertices), int),
                                             1, RHO, pitch=0.004)
    # Discretisation at 12 voxels per radius: volume ~1 %, COM well under a voxel, inertia ~1 %.
    assert abs(factor - 1) < 0.02
    np.testing.assert_allclose(parts[0].mass, exact.mass, rtol=1e-12)
    np.testing.assert_allclose(parts[0].com, exact.com, atol=1e-3)
    np.testing.assert_allclose(parts[0].inertia, exact.inertia, rtol=0.02, atol=0.01 * np.abs(exact.inertia).max())


def test_open_mesh_is_rejected_with_its_name():
    box = trimesh.creation.box()
    with pytest.raises(MeshError, match="left thigh.*not closed"):
        mesh_mass_properties(box.vertices, box.faces[:-1], RHO, name="left thigh")
    with pytest.raises(MeshError, match="inside-out"):
        mesh_mass_properties(box.vertices, box.faces[:, ::-1], RHO, name="flipped")
    with pytest.raises(MeshError, match="left thigh.*not closed"):
        voxel_mass_properties(box.vertices, box.faces[:-1], np.zeros(len(box.vertices), int), 1, RHO,
                              pitch=0.1, name="left thigh")
