"""Tests of the built-in demo corpus: determinism, readability and physical plausibility.

Every check reads the clips back through the real BVH reader, as the pipeline does, and
measures the motion independently of the generator's own bookkeeping (contact points are
joint positions and End Sites of the read-back skeleton).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from torquelimits.ingest.bvh import read_bvh
from torquelimits.demo.corpus import (CMU_LENGTH_UNIT, DemoCorpusError, Subject, make_clip,
                                      write_demo_corpus)
from torquelimits.core.motion import forward_kinematics, rest_height, segment_tips

RATE = 120.0
DURATION = 4.0


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    paths = write_demo_corpus(out, seed=7, frame_rate=RATE, duration_s=DURATION)
    return out, paths


def _read(path):
    return read_bvh(path, length_unit=CMU_LENGTH_UNIT, up_axis="y", drop_first_frame="auto")


def _world(motion):
    pos, ori = forward_kinematics(motion.skeleton, motion.root_position, motion.rotations)
    return pos, segment_tips(motion.skeleton, pos, ori)


def _clip(corpus, subject, clip):
    out, _ = corpus
    return _read(out / f"{subject}_{clip}.bvh")


def test_deterministic_bytes(corpus, tmp_path):
    out, paths = corpus
    again = write_demo_corpus(tmp_path, seed=7, frame_rate=RATE, duration_s=DURATION, clips=("walk", "jump"))
    for path in again:
        assert path.read_bytes() == (out / path.name).read_bytes()
    other = write_demo_corpus(tmp_path / "other", seed=8, frame_rate=RATE, duration_s=DURATION, clips=("walk",))
    assert other[0].read_bytes() != (out / other[0].name).read_bytes()


def test_files_and_subject_table(corpus):
    out, paths = corpus
    table = pd.read_csv(out / "subjects.csv")
    assert list(table.columns) == ["subject", "height_m", "mass_kg", "gender"]
    assert len(table) == 2 and table["height_m"].nunique() == 2
    names = {p.name for p in paths}
    for subject in table["subject"]:
        for clip in ("walk", "run", "jump", "squat", "crouch"):
            assert f"{subject}_{clip}.bvh" in names


def test_reads_like_cmu_with_reference_frame_dropped(corpus):
    out, paths = corpus
    table = pd.read_csv(out / "subjects.csv").set_index("subject")
    for path in paths:
        motion = _read(path)
        assert motion.meta["dropped_reference_frame"], path.name
        assert motion.n_frames == int(DURATION * RATE)
        assert motion.frame_rate == RATE
        assert motion.skeleton.n_joints == 31 and motion.skeleton.names[0] == "Hips"
        height = rest_height(motion.skeleton)
        assert 1.0 <= height <= 2.3
        assert height == pytest.approx(table.loc[motion.subject, "height_m"], rel=0.03)
    # CMU header conventions: ZYX channels, 120 Hz frame time.
    text = paths[0].read_text()
    assert "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation" in text
    assert "Frame Time: 0.0083333333" in text


def _foot_points(motion):
    """(T, P, 3) world positions of each foot's toe joint and toe tip, per side."""
    pos, tips = _world(motion)
    sk = motion.skeleton
    return {side: np.stack([pos[:, sk.index(f"{side}ToeBase")], tips[:, sk.index(f"{side}ToeBase")]], axis=1)
            for side in ("Left", "Right")}


@pytest.mark.parametrize("clip", ["walk", "run", "jump", "squat", "crouch"])
def test_no_foot_slide_on_the_ground(corpus, clip):
    # A toe point that touches the ground (within 1 cm of the sole level) must not slide:
    # within each run of ground-contact frames its horizontal excursion stays below 1 cm.
    for subject in ("demo1", "demo2"):
        motion = _clip(corpus, subject, clip)
        toe_joint_height = motion.skeleton.offsets[motion.skeleton.index("LeftToeBase")]
        for side, points in _foot_points(motion).items():
            for p in range(points.shape[1]):
                track = points[:, p]
                level = 0.0 if p == 1 else 0.012 * rest_height(motion.skeleton)
                down = track[:, 2] < level + 0.01
                edges = np.flatnonzero(np.diff(np.r_[0, down.astype(int), 0]))
                for a, b in zip(edges[::2], edges[1::2]):
                    xy = track[a:b, :2]
                    excursion = np.linalg.norm(xy - xy[0], axis=1).max()
                    assert excursion < 0.01, f"{subject}_{clip} {side} point {p} frames {a}-{b}: {excursion:.3f} m"
        del toe_joint_height


def test_feet_do_not_go_through_the_ground(corpus):
    for subject in ("demo1", "demo2"):
        for clip in ("walk", "run", "jump", "squat", "crouch"):
            points = _foot_points(_clip(corpus, subject, clip))
            lowest = min(points[s][..., 2].min() for s in points)
            assert lowest > -0.01, f"{subject}_{clip}: a toe goes {-lowest:.3f} m below the ground"


def test_no_body_part_goes_through_the_ground(corpus):
    # Every joint and End Site (hands and head included) stays above the ground, within 1 cm
    # (the touchdown of a falling foot is resolved to the frame, not below it).
    for subject in ("demo1", "demo2"):
        for clip in ("walk", "run", "jump", "squat", "crouch"):
            motion = _clip(corpus, subject, clip)
            pos, tips = _world(motion)
            # End Sites exist only for leaf joints (NaN elsewhere): those columns are skipped.
            heights = np.concatenate([pos[..., 2], np.where(np.isnan(tips[..., 2]), np.inf, tips[..., 2])], axis=1)
            lowest = heights.min(axis=0)
            worst = int(np.argmin(lowest))
            name = motion.skeleton.names[worst % motion.skeleton.n_joints]
            assert lowest[worst] > -0.01, f"{subject}_{clip}: {name} goes {-lowest[worst]:.3f} m below the ground"


def _angular_accelerations(motion):
    """(T-2, J) norm of each joint's angular acceleration relative to its parent, rad/s²,
    from finite differences of the written local rotations."""
    n, j = motion.rotations.shape[:2]
    q = motion.rotations
    prev, nxt = Rotation.from_quat(q[:-1].reshape(-1, 4)), Rotation.from_quat(q[1:].reshape(-1, 4))
    omega = (prev.inv() * nxt).as_rotvec().reshape(n - 1, j, 3) * RATE  # local-frame rate, rad/s
    return np.linalg.norm(np.diff(omega, axis=0), axis=2) * RATE


# The dynamics stage differentiates joint angles twice, so they must be smooth. Slow clips:
# joint angular accelerations in normal walking stay within about ±200 rad/s² (swing-phase knee
# and ankle, Winter 2009 normative data), the squat and crouch far below that; a velocity jump of
# 0.1 rad/s in one frame alone would show as 0.1 * 120 = 12 rad/s². Running and jumping are C1:
# impact-free running joint accelerations reach a few hundred rad/s² (foot at touchdown); 600
# rad/s² is 5 rad/s per frame at 120 Hz, far below what a velocity discontinuity at touchdown or
# toe-off (tens of rad/s) would give.
@pytest.mark.parametrize("clip,limit", [("walk", 200.0), ("squat", 200.0), ("crouch", 200.0),
                                        ("run", 600.0), ("jump", 600.0)])
def test_joint_motion_is_smooth(corpus, clip, limit):
    for subject in ("demo1", "demo2"):
        motion = _clip(corpus, subject, clip)
        acc = _angular_accelerations(motion)
        worst = np.unravel_index(np.argmax(acc), acc.shape)
        assert acc.max() < limit, (f"{subject}_{clip}: {motion.skeleton.names[worst[1]]} at frame "
                                   f"{worst[0] + 1}: {acc.max():.0f} rad/s²")


def _flight_frames(motion, clearance=0.02):
    points = _foot_points(motion)
    pos, tips = _world(motion)
    sk = motion.skeleton
    heels = [pos[:, sk.index(f"{s}Foot"), 2] - 0.039 * rest_height(sk) for s in ("Left", "Right")]
    lowest = np.minimum.reduce([points[s][..., 2].min(axis=1) for s in points] + heels)
    return lowest > clearance


@pytest.mark.parametrize("clip", ["run", "jump"])
def test_flight_phases_are_ballistic(corpus, clip):
    for subject in ("demo1", "demo2"):
        motion = _clip(corpus, subject, clip)
        flight = _flight_frames(motion)
        assert flight.sum() >= 5, f"{subject}_{clip}: no flight phase"
        z = motion.root_position[:, 2]
        acc = (z[2:] - 2 * z[1:-1] + z[:-2]) * RATE ** 2
        inner = flight[1:-1] & flight[:-2] & flight[2:]
        assert inner.sum() >= 3
        np.testing.assert_allclose(acc[inner], -9.81, atol=0.05)


def test_walk_has_no_flight_and_human_speed(corpus):
    for subject in ("demo1", "demo2"):
        walk = _clip(corpus, subject, "walk")
        run = _clip(corpus, subject, "run")
        assert not _flight_frames(walk, clearance=0.005).any()
        speed = lambda m: np.linalg.norm(m.root_position[-1, :2] - m.root_position[0, :2]) / (m.n_frames / RATE)  # noqa: E731
        assert 1.0 <= speed(walk) <= 1.6
        assert speed(run) > 1.5 * speed(walk)


def test_hand_reaches_the_ground_in_crouch_only(corpus):
    for subject in ("demo1", "demo2"):
        motion = _clip(corpus, subject, "crouch")
        pos, tips = _world(motion)
        hand = [motion.skeleton.index(n) for n in ("LeftHand", "LeftHandIndex1", "LThumb")]
        lowest = np.nanmin(np.concatenate([pos[:, hand, 2], tips[:, hand, 2]], axis=1), axis=1)
        assert np.abs(lowest.min()) < 0.05
        walk_pos, _ = _world(_clip(corpus, subject, "walk"))
        assert walk_pos[:, hand, 2].min() > 0.3


def test_bad_settings_raise():
    subject = Subject("x", 1.7, 70.0, "female")
    with pytest.raises(DemoCorpusError, match="duration"):
        make_clip(subject, "walk", duration_s=1.0)
    with pytest.raises(DemoCorpusError, match="unknown demo clip"):
        make_clip(subject, "cartwheel")
    with pytest.raises(DemoCorpusError, match="height"):
        make_clip(Subject("x", 3.0, 70.0, "male"), "walk")
