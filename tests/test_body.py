"""Body model: segmentation, mapping onto a skeleton, stretch, Parquet round trip, Anny plausibility."""

import numpy as np
import pytest
import trimesh

from torquelimits.body import (
    CMU_ANNY_SEGMENT_MAP, BodyMesh, BodyModelError, build_body_model, read_body_table,
    segment_faces, write_body_table)
from torquelimits.motion import Skeleton

RHO = 985.0


def bar_mesh():
    """A 0.1 x 0.1 x 0.8 m bar hanging from the origin, skinned to two bones split at z = -0.4."""
    bar = trimesh.creation.box(extents=[0.1, 0.1, 0.8])
    bar.apply_translation([0, 0, -0.4])
    for _ in range(3):
        bar = bar.subdivide()
    z = bar.vertices[:, 2]
    lower = (z < -0.4 - 1e-9).astype(float)
    # Vertices on the cut plane belong to both; the face vote then follows the other vertices.
    weights = np.column_stack([1 - lower, lower])
    weights[np.abs(z + 0.4) < 1e-9] = 0.5
    return BodyMesh(bar.vertices, bar.faces, weights, ("Top", "Bottom"),
                    np.array([[0, 0, 0], [0, 0, -0.4]], float), source="bar")


def bar_skeleton(top_length=0.4):
    return Skeleton(names=("Top", "Bottom"), parents=np.array([-1, 0]),
                    offsets=np.array([[0, 0, 0], [0, 0, -top_length]], float),
                    end_offsets=np.array([[0, 0, 0], [0, 0, -0.4]], float))


def test_segment_faces_dominant_weight():
    faces = np.array([[0, 1, 2], [1, 2, 3]])
    weights = np.array([[1, 0], [0.6, 0.4], [0.2, 0.8], [0, 1]])
    np.testing.assert_array_equal(segment_faces(faces, weights), [0, 1])


def test_bar_matching_skeleton_gives_textbook_halves():
    model, report = build_body_model(bar_mesh(), bar_skeleton(), {"Top": ("Top",), "Bottom": ("Bottom",)},
                                     density=RHO, lateral_pair=None, contact_segments={})
    half = RHO * 0.1 * 0.1 * 0.4
    np.testing.assert_allclose(model.mass, [half, half], rtol=1e-10)
    np.testing.assert_allclose(model.total_mass, RHO * 0.008, rtol=1e-12)
    np.testing.assert_allclose(model.com, [[0, 0, -0.2], [0, 0, -0.2]], atol=1e-12)
    expected = half / 12 * np.diag([0.01 + 0.16, 0.01 + 0.16, 0.02])
    np.testing.assert_allclose(model.inertia[0], expected, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(report.attrs["cap_factor"], 1.0, rtol=1e-12)
    np.testing.assert_allclose(report["length_ratio"].iloc[0], 1.0)


def test_longer_bone_stretches_volume_preserving():
    model, report = build_body_model(bar_mesh(), bar_skeleton(0.5), {"Top": ("Top",), "Bottom": ("Bottom",)},
                                     density=RHO, lateral_pair=None, contact_segments={})
    half = RHO * 0.1 * 0.1 * 0.4
    np.testing.assert_allclose(model.mass, [half, half], rtol=1e-10)
    np.testing.assert_allclose(report["length_ratio"].iloc[0], 1.25)
    # The top half is now 0.5 m long with cross-section 0.1/sqrt(1.25): textbook box again.
    w2 = 0.01 / 1.25
    np.testing.assert_allclose(model.com[0], [0, 0, -0.25], atol=1e-12)
    np.testing.assert_allclose(np.diag(model.inertia[0]), half / 12 * np.array([w2 + 0.25, w2 + 0.25, 2 * w2]),
                               rtol=1e-9)


def test_merging_and_map_errors():
    mesh = bar_mesh()
    skeleton = bar_skeleton()
    merged, _ = build_body_model(mesh, skeleton, {"Top": ("Top", "Bottom"), "Bottom": ()},
                                 density=RHO, lateral_pair=None, contact_segments={})
    np.testing.assert_allclose(merged.mass, [RHO * 0.008, 0.0], rtol=1e-12)
    np.testing.assert_allclose(merged.com[0], [0, 0, -0.4], atol=1e-12)
    with pytest.raises(BodyModelError, match="'Bottom' is not in the segment map"):
        build_body_model(mesh, skeleton, {"Top": ("Top", "Bottom")}, lateral_pair=None)
    with pytest.raises(BodyModelError, match="mesh segment 'Bottom' of bar is mapped to no skeleton bone"):
        build_body_model(mesh, skeleton, {"Top": ("Top",), "Bottom": ()}, lateral_pair=None)
    with pytest.raises(BodyModelError, match="unknown mesh segment 'Shin'"):
        build_body_model(mesh, skeleton, {"Top": ("Top", "Bottom"), "Bottom": ("Shin",)}, lateral_pair=None)


def test_open_mesh_names_the_mesh():
    mesh = bar_mesh()
    broken = BodyMesh(mesh.vertices, mesh.faces[:-3], mesh.weights, mesh.segment_names, mesh.joints,
                      source="broken.npz")
    with pytest.raises(BodyModelError, match="broken.npz.*not closed"):
        build_body_model(broken, bar_skeleton(), {"Top": ("Top",), "Bottom": ("Bottom",)}, lateral_pair=None)


def test_parquet_round_trip(tmp_path):
    model, _ = build_body_model(bar_mesh(), bar_skeleton(), {"Top": ("Top",), "Bottom": ("Bottom",)},
                                density=RHO, subject="s1", lateral_pair=None,
                                contact_segments={"Bottom": "toe"})
    path = tmp_path / "bodies.parquet"
    write_body_table([model], path)
    back = read_body_table(path)["s1"]
    assert back.names == model.names
    np.testing.assert_array_equal(back.parents, model.parents)
    for field in ("mass", "com", "inertia", "volume"):
        np.testing.assert_allclose(getattr(back, field), getattr(model, field))
    np.testing.assert_allclose(back.contact_points["Bottom"], model.contact_points["Bottom"])
    assert back.contact_points["Bottom"].shape == (1, 3)
    (tmp_path / "bad.parquet").write_bytes(b"not parquet")
    with pytest.raises(BodyModelError, match="bad.parquet"):
        read_body_table(tmp_path / "bad.parquet")


@pytest.fixture(scope="module")
def anny_adult(tmp_path_factory, cmu_walk):
    pytest.importorskip("anny")
    from torquelimits.anny_body import anny_body_mesh, fit_anny_phenotype
    from torquelimits.bvh import read_bvh

    skeleton = read_bvh(cmu_walk, length_unit=0.056444, up_axis="y").skeleton
    cache = tmp_path_factory.mktemp("anny_bodies")
    phenotype = fit_anny_phenotype(height=1.75, gender=0.0)
    mesh = anny_body_mesh(phenotype, cache)
    return mesh, skeleton, build_body_model(mesh, skeleton, CMU_ANNY_SEGMENT_MAP, density=RHO, subject="02")


def test_anny_adult_plausible(anny_adult):
    mesh, skeleton, (model, report) = anny_adult
    assert abs(mesh.height - 1.75) < 0.005
    # Total mass = mesh volume x density, exactly (merging drops nothing).
    volume = trimesh.triangles.mass_properties(mesh.vertices[mesh.faces]).volume
    np.testing.assert_allclose(model.total_mass, RHO * volume, rtol=1e-9)
    # An average-build adult male of 1.75 m: BMI in the normal-to-overweight band.
    assert 18.5 < model.bmi < 30
    frac = dict(zip(model.names, model.mass / model.total_mass))
    # de Leva 1996 (male): thigh 14.16 %, shank 4.33 %, foot 1.37 %. Tolerance: segment
    # boundaries by skinning weight are not de Leva's bony landmarks, and the junction caps
    # shift mass between neighbours, so allow ±3, ±1.5 and ±0.6 points.
    assert abs(frac["LeftUpLeg"] - 0.1416) < 0.03
    assert abs(frac["LeftLeg"] - 0.0433) < 0.015
    assert abs(frac["LeftFoot"] + frac["LeftToeBase"] - 0.0137) < 0.006
    for j in range(len(model.names)):
        if model.mass[j] > 0:
            i1, i2, i3 = np.linalg.eigvalsh(model.inertia[j])
            assert i1 > 0 and i1 + i2 >= i3 * (1 - 1e-9), model.names[j]
    # Contact points: heel behind the ball on the sole, the sole near the ground.
    heel, medial, lateral = model.contact_points["LeftFoot"]
    assert set(model.contact_points) >= {"LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase",
                                        "LeftHand", "RightHand"}
    assert np.linalg.norm(medial - heel) > 0.05
    assert report["length_ratio"].notna().sum() > 15


def test_skeleton_bone_unknown_to_map(anny_adult):
    mesh, skeleton, _ = anny_adult
    bad_map = {k: v for k, v in CMU_ANNY_SEGMENT_MAP.items() if k != "LeftHandIndex1"}
    with pytest.raises(BodyModelError, match="'LeftHandIndex1' is not in the segment map"):
        build_body_model(mesh, skeleton, bad_map)
