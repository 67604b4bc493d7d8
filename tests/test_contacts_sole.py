"""Sole offsets (torquelimits.dynamics.contacts.sole_offsets): contact heights per sole point.

A synthetic foot with a true sole (heel, ball, toe) that rolls through heel strike, foot flat
and push-off, and a mesh sole that sits 3 cm below the true floor at the heel and 1.5 cm above
it at the ball and toe (the mesh-to-subject error of a real run: the ground lands at the mesh
heel, the ball sits higher). The truth is where each true sole point is planted.
"""

from __future__ import annotations

import numpy as np
import pytest

from torquelimits.dynamics.contact_events import hysteresis
from torquelimits.dynamics.contacts import MIN_PLANTED_FRAMES, detect_contacts, estimate_ground, sole_offsets

RATE = 120.0
#: True sole points in the foot frame (x forward, z up), m: heel, ball, toe.
SOLE = np.array([[0.0, 0.0, 0.0], [0.15, 0.0, 0.0], [0.20, 0.0, 0.0]])
#: Mesh sole minus true sole, along the foot's z, m: heel 3 cm below, ball and toe 1.5 cm above.
MESH_ERROR = np.array([-0.03, 0.015, 0.015])


def _pose(heel: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """World positions (T, 3, 3) of the true sole points of a foot whose heel is at ``heel``
    (T, 3), pitched ``pitch`` (T,) rad about the world y axis (toe up positive, walking +x)."""
    c, s = np.cos(pitch), np.sin(pitch)
    forward = np.column_stack([c, 0 * c, s])
    return heel[:, None, :] + SOLE[None, :, 0, None] * forward[:, None, :]


def _smooth(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return 3 * u**2 - 2 * u**3


def _stride_walk(strides: int = 4, hover: float = 0.0, swing_clearance: float = 0.01, seed: int = 7):
    """One foot over ``strides`` strides of 1 s at 1.2 m/s, 1 mm mocap noise.

    Heel strike (0-0.1 s: rolling down about the heel from 15° toe up), foot flat (0.1-0.4 s),
    push-off (0.4-0.6 s: rolling about the toe tip to 30° heel up), swing (0.6-1 s: lift-off,
    then flat and ``swing_clearance`` m over the floor at up to 4.4 m/s, then landing heel
    first). Then ``hover`` s hold the foot still and flat 5 cm over the floor (a subject on one
    leg). Returns the mesh points (T, 3, 3), their velocity, the true planted
    flags (T, 3) (true point on the floor and still) and the swing and hover frames (T,).
    """
    t = np.arange(int(strides * RATE)) / RATE
    phase, x0 = t % 1.0, 1.2 * np.floor(t)
    pitch = np.deg2rad(np.interp(phase, [0.0, 0.1, 0.4, 0.6, 0.7, 0.9, 1.0], [15, 0, 0, -30, 0, 0, 15]))
    heel = np.zeros((len(t), 3))
    heel[:, 0] = x0
    push = (phase >= 0.4) & (phase < 0.6)  # the toe tip stays put, the heel rises
    heel[push, 0] = x0[push] + SOLE[2, 0] * (1 - np.cos(pitch[push]))
    heel[push, 2] = -SOLE[2, 0] * np.sin(pitch[push])
    swing = phase >= 0.6
    u = (phase[swing] - 0.6) / 0.4
    start = SOLE[2, 0] * (1 - np.cos(np.deg2rad(30)))
    heel[swing, 0] = x0[swing] + start + (1.2 - start) * _smooth(u)
    heel[swing, 2] = (np.maximum(-SOLE[2, 0] * np.sin(pitch[swing]), 0.0)
                      + swing_clearance * _smooth(u / 0.25) * (1 - _smooth((u - 0.75) / 0.25)))
    true = _pose(heel, pitch)
    if hover:
        rest = _pose(np.tile([1.2 * strides, 0.0, 0.05], (int(hover * RATE), 1)), np.zeros(int(hover * RATE)))
        true = np.concatenate([true, rest])
        swing = np.concatenate([swing, np.ones(len(rest), bool)])
    velocity = np.gradient(true, 1 / RATE, axis=0)
    planted = (true[..., 2] <= 0.002) & (np.linalg.norm(velocity, axis=-1) <= 0.05)
    # The mesh points: the true points moved along the foot's own normal (it pitches with it).
    forward = true[:, 2] - true[:, 0]
    normal = np.column_stack([-forward[:, 2], 0 * forward[:, 0], forward[:, 0]]) / SOLE[2, 0]
    mesh = true + MESH_ERROR[None, :, None] * normal[:, None, :]
    mesh += np.random.default_rng(seed).normal(0.0, 0.001, mesh.shape)
    return mesh, np.gradient(mesh, 1 / RATE, axis=0), planted, swing


def _flags(points, velocity, ground, offsets):
    """The stage's contact flags at the default thresholds: strict seeds, hysteresis with the
    release test; points with a planted height within 3.5 cm of it, others 4 cm of the plane."""
    return hysteresis(detect_contacts(points, velocity, ground, 0.04, 0.5, None, offsets, 0.035),
                      detect_contacts(points, velocity, ground, 0.04, 0.6, 1.2, offsets, 0.035))


def test_sole_offsets_recover_the_planted_phases_of_a_mesh_sole_off_the_floor() -> None:
    points, velocity, planted, swing = _stride_walk()
    ground = estimate_ground(points, velocity)
    # The ground lands at the mesh heel (3 cm below the true floor), as on the real run.
    assert abs(ground.height - (-0.03)) < 0.004
    offsets = sole_offsets(points, velocity, ground, np.zeros(3, np.int64))
    # Each point's planted height above that ground: heel 0, ball and toe 4.5 cm (the error).
    np.testing.assert_allclose(offsets, MESH_ERROR - MESH_ERROR[0], atol=0.003)
    plane, point = _flags(points, velocity, ground, None), _flags(points, velocity, ground, offsets)
    recall = lambda flags: (flags & planted).sum(axis=0) / planted.sum(axis=0)  # noqa: E731
    # Against the plane, the ball and toe (4.5 cm up) are missed for most of their stance, so at
    # push-off, when only the toe is down, the foot has no contact at all.
    assert recall(plane)[1:].max() < 0.5
    push_off = planted[:, 2] & ~planted[:, :2].any(axis=1)
    assert push_off.sum() > 40 and (~plane[push_off].any(axis=1)).mean() > 0.5
    # Against their own planted heights, every planted frame of every point is found ...
    np.testing.assert_array_equal(recall(point), [1.0, 1.0, 1.0])
    assert point[push_off, 2].all()
    # ... and the glide of the swing, 1 cm over the floor at up to 4.4 m/s, stays free of contact.
    assert not point[swing & (np.abs((np.arange(len(swing)) / RATE) % 1.0 - 0.825) <= 0.125)].any()


def test_a_low_swing_and_a_held_foot_are_left_alone() -> None:
    """A swing foot skimming 5 mm over the floor and a foot held still 5 cm up get no contact.

    Offsets taken from every slow frame (the held foot: three seconds of them, more than the
    stances) would give the points the hover height as their 'planted' height; the flat-foot
    frames exclude it.
    """
    points, velocity, planted, swing = _stride_walk(hover=3.0, swing_clearance=0.005)
    ground = estimate_ground(points, velocity)
    offsets = sole_offsets(points, velocity, ground, np.zeros(3, np.int64))
    np.testing.assert_allclose(offsets, MESH_ERROR - MESH_ERROR[0], atol=0.003)
    point = _flags(points, velocity, ground, offsets)
    hover = np.arange(len(swing)) >= len(swing) - int(3.0 * RATE)
    assert not point[hover].any()
    # The glide 5 mm over the floor at up to 4.4 m/s never (lift-off and the landing aside).
    late_swing = swing & ~hover & (np.abs((np.arange(len(swing)) / RATE) % 1.0 - 0.825) <= 0.125)
    assert not point[late_swing].any()
    # Nothing is contact that is not within 4 cm of the true floor.
    true_height = points[..., 2] - MESH_ERROR[None, :] * 1.0
    assert not (point & (true_height > 0.06)).any()
    # The naive alternative, the median height of every slow frame, is fooled by the hover.
    still = np.linalg.norm(velocity, axis=-1) <= 0.5
    naive = np.array([np.median(ground.height_above(points)[still[:, p], p]) for p in range(3)])
    assert _flags(points, velocity, ground, naive)[hover].any()


def test_sole_offsets_ignore_a_foot_on_its_toes_hands_and_short_clips() -> None:
    # A foot standing still on its toes (heel 8 cm up) for the whole clip: not a flat foot.
    n = 60
    pitch = np.full(n, -np.arcsin(0.08 / SOLE[2, 0]))
    points = _pose(np.tile([0.0, 0.0, 0.08], (n, 1)), pitch)
    velocity = np.zeros_like(points)
    offsets = sole_offsets(points, velocity, 0.0, np.zeros(3, np.int64), max_offset=0.05)
    # The heel (8 cm) is beyond max_offset: none (the plane test); the ball, 2 cm up, within it.
    np.testing.assert_allclose(offsets, [np.nan, 0.02, 0.0], atol=1e-12)
    assert not detect_contacts(points, velocity, 0.0, offsets=offsets)[:, 0].any()
    # A group of -1 (hands) gets no offset; fewer flat frames than MIN_PLANTED_FRAMES neither.
    flat = np.zeros((n, 2, 3))
    flat[..., 2] = 0.02
    assert np.isnan(sole_offsets(flat, np.zeros_like(flat), 0.0, np.array([-1, -1]))).all()
    short = flat[: MIN_PLANTED_FRAMES - 1]
    assert np.isnan(sole_offsets(short, np.zeros_like(short), 0.0, np.array([0, 0]))).all()
    np.testing.assert_allclose(sole_offsets(flat, np.zeros_like(flat), 0.0, np.array([0, 0])), [0.02, 0.02])


def test_one_running_stance_is_enough_for_planted_heights() -> None:
    # A running foot is flat and still on 6-9 frames of its stance at 120 Hz (CMU 09_03); a
    # one-stride clip must still get its points' planted heights.
    flat = np.zeros((6, 2, 3))
    flat[..., 2] = 0.02
    np.testing.assert_allclose(sole_offsets(flat, np.zeros_like(flat), 0.0, np.array([0, 0])), [0.02, 0.02])


def test_zero_offsets_are_the_plane_test_and_bad_input_is_named() -> None:
    points, velocity, _, _ = _stride_walk(strides=2)
    ground = estimate_ground(points, velocity)
    plane = detect_contacts(points, velocity, ground)
    np.testing.assert_array_equal(detect_contacts(points, velocity, ground, offsets=np.zeros(3)), plane)
    # No planted height (NaN) is the plane test, whatever offset_height_tol says.
    np.testing.assert_array_equal(
        detect_contacts(points, velocity, ground, offsets=np.full(3, np.nan), offset_height_tol=0.001), plane)
    # offset_height_tol applies to the points with one: 1 mm over its planted height loses most.
    tight = detect_contacts(points, velocity, ground, offsets=np.zeros(3), offset_height_tol=0.001)
    assert tight.sum() < plane.sum() / 2
    with pytest.raises(ValueError, match="groups"):
        sole_offsets(points, velocity, ground, np.zeros(2, np.int64))
    with pytest.raises(ValueError, match="offsets"):
        detect_contacts(points, velocity, ground, offsets=np.zeros(2))
    with pytest.raises(ValueError, match="percentile"):
        sole_offsets(points, velocity, ground, np.zeros(3, np.int64), percentile=101.0)
    # Deterministic: the same input gives the same offsets, bit for bit.
    a = sole_offsets(points, velocity, ground, np.zeros(3, np.int64))
    np.testing.assert_array_equal(a, sole_offsets(points.copy(), velocity.copy(), ground, np.zeros(3, np.int64)))
