"""Tests for torquelimits.dynamics.contacts: ground height, contact flags, pyramids, contact Jacobian."""

from __future__ import annotations

import numpy as np
import pytest

from torquelimits.dynamics.contacts import (
    contact_jacobian,
    GroundPlane,
    detect_contacts,
    estimate_ground,
    pyramid_basis,
)


def _walking_points(rng: np.random.Generator, ground: float, slope=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Heel/toe points of two feet over 4 gait cycles at 120 Hz walking along +Y at 1.2 m/s.

    Each foot is on the ground 60 % of its cycle (stance, planted where it landed) and lifted
    up to 0.15 m in swing; the feet are half a cycle apart, so one is always down. Returns
    positions (T, 4, 3) and velocities by finite differences, with 3 mm mocap noise.
    """
    t = np.arange(480) / 120.0
    phase = (t / 1.0)[:, None] + np.array([0.0, 0.0, 0.5, 0.5])[None, :]
    swing = (phase % 1.0) > 0.6
    lift = np.where(swing, 0.15 * np.sin(np.pi * ((phase % 1.0) - 0.6) / 0.4), 0.0)
    step = np.floor(phase)  # planted at the position of its cycle's landing
    y = 1.2 * np.where(swing, t[:, None], step) + np.array([0.0, 0.15, 0.0, 0.15])
    x = np.broadcast_to(np.array([-0.1, -0.1, 0.1, 0.1]), y.shape)
    z = ground + slope[0] * x + slope[1] * y + lift
    points = np.stack([x, y, z], axis=-1) + rng.normal(0.0, 0.003, (*y.shape, 3))
    return points, np.gradient(points, 1 / 120.0, axis=0)


def test_ground_recovers_offset_level_floor_despite_flight_and_glitches() -> None:
    rng = np.random.default_rng(3)
    points, velocity = _walking_points(rng, ground=0.372)
    # A flight phase (jump): all points 0.3 m up for 15 % of the frames.
    points[100:172, :, 2] += 0.3
    # Marker glitches: 1 % of frames with a point 0.5 m below the floor.
    glitch = rng.choice(points.shape[0], size=5, replace=False)
    points[glitch, 0, 2] -= 0.5
    ground = estimate_ground(points, velocity)
    # Bias of a low percentile of Gaussian noise (sigma 3 mm) is ~ -1.6 sigma = 5 mm.
    assert abs(ground.height_above(np.array([0.0, 2.0, 0.372]))) < 0.008
    assert np.hypot(*ground.slope) < 0.005
    # The minimum would have been fooled by the glitches.
    assert points[..., 2].min() < 0.372 - 0.4


def test_ground_recovers_a_tilted_floor_along_the_walk() -> None:
    """A 1.5 cm/m tilt along the walk (as in CMU 02_01) is found; across it stays level."""
    points, velocity = _walking_points(np.random.default_rng(4), ground=0.0, slope=(0.0, 0.015))
    ground = estimate_ground(points, velocity)
    np.testing.assert_allclose(ground.slope, [0.0, 0.015], atol=1.5e-3)
    planted = np.abs(velocity[..., 1]) < 0.3
    # Planted points sit on the plane to within the noise (4 sigma = 1.2 cm) plus the low
    # percentile's bias (5 mm); a level ground would leave them up to 7 cm off.
    assert np.abs(ground.height_above(points)[planted]).max() < 0.02
    assert np.abs(GroundPlane.level(ground.height).height_above(points)[planted]).max() > 0.05


def test_ground_of_a_subject_standing_in_place_is_level() -> None:
    rng = np.random.default_rng(5)
    points = np.zeros((200, 4, 3))
    points[..., :2] = [[-0.1, 0.0], [-0.1, 0.2], [0.1, 0.0], [0.1, 0.2]]
    points[..., 2] = 0.05 + 0.01 * points[..., 1]  # heel-to-toe difference, not a floor tilt
    points += rng.normal(0.0, 0.002, points.shape)
    ground = estimate_ground(points, np.zeros_like(points))
    np.testing.assert_array_equal(ground.slope, [0.0, 0.0])
    assert abs(ground.height - 0.05) < 0.006


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros((0, 3, 3)), "shape"),
        (np.zeros((5, 3)), "shape"),
        (np.array([[[0.0, 0.0, np.nan]], [[0.0, 0.0, 0.0]]]), "non-finite"),
    ],
)
def test_ground_rejects_bad_input(bad: np.ndarray, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        estimate_ground(bad, np.zeros_like(bad))


def test_ground_rejects_bad_percentile() -> None:
    with pytest.raises(ValueError, match="percentile"):
        estimate_ground(np.zeros((3, 2, 3)), np.zeros((3, 2, 3)), percentile=150.0)


def test_detect_contacts_requires_low_and_slow() -> None:
    ground = 0.1
    points = np.array(
        [
            [[0.0, 0.0, 0.10], [0.0, 0.0, 0.13], [0.0, 0.0, 0.20], [0.0, 0.0, 0.05]],
        ]
    )
    velocity = np.array(
        [[[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 0.0]]]
    )
    flags = detect_contacts(points, velocity, ground, height_tol=0.04, speed_tol=0.5)
    # On the ground and still; 3 cm up moving 0.3 m/s; 10 cm up (too high);
    # below the ground but sliding at 1.41 m/s (too fast).
    np.testing.assert_array_equal(flags, [[True, True, False, False]])
    # A tilted ground measures height along Z from the plane under each point.
    tilted = GroundPlane(0.1, np.array([0.5, 0.0]), np.zeros(2))
    shifted = points + np.array([0.2, 0.0, 0.1])  # 0.2 m along x: the plane is 0.1 m higher there
    np.testing.assert_array_equal(detect_contacts(shifted, velocity, tilted, 0.04, 0.5), flags)


def test_detect_contacts_thresholds_are_inclusive_and_speed_is_3d() -> None:
    points = np.zeros((1, 2, 3))
    points[0, 0, 2] = 0.04
    velocity = np.zeros((1, 2, 3))
    velocity[0, 1] = [0.3, 0.0, 0.4]  # |v| = 0.5 exactly
    np.testing.assert_array_equal(
        detect_contacts(points, velocity, 0.0, height_tol=0.04, speed_tol=0.5), [[True, True]]
    )
    velocity[0, 1] = [0.3, 0.0, 0.41]
    assert not detect_contacts(points, velocity, 0.0, height_tol=0.04, speed_tol=0.5)[0, 1]


def test_detect_contacts_rejects_bad_input() -> None:
    points = np.zeros((2, 3, 3))
    with pytest.raises(ValueError, match="shape"):
        detect_contacts(points, np.zeros((2, 3, 2)), 0.0)
    bad = points.copy()
    bad[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="frame 1"):
        detect_contacts(bad, points, 0.0)
    with pytest.raises(ValueError, match=">= 0"):
        detect_contacts(points, points, 0.0, height_tol=-0.01)


def test_pyramid_basis_four_sides_is_the_issue_basis() -> None:
    basis = pyramid_basis(mu=0.8, sides=4)
    n, t1, t2 = np.eye(3)[2], np.eye(3)[0], np.eye(3)[1]
    np.testing.assert_array_equal(basis.directions, np.stack([n, t1, t2, -t1, -t2], axis=1))
    np.testing.assert_array_equal(basis.friction_row, [0.8, -1.0, -1.0, -1.0, -1.0])


@pytest.mark.parametrize("sides", [3, 4, 6, 8])
def test_pyramid_cone_is_inscribed_in_coulomb_cone(sides: int) -> None:
    mu = 0.7
    basis = pyramid_basis(mu=mu, sides=sides)
    rng = np.random.default_rng(sides)
    # Random feasible coefficients: lam >= 0 and sum(lam_t) <= mu lam_n.
    lam = rng.uniform(0.0, 1.0, (1000, 1 + sides))
    lam[:, 0] = lam[:, 1:].sum(axis=1) / mu * rng.uniform(1.0, 3.0, 1000)
    forces = lam @ basis.directions.T
    tangential = np.linalg.norm(forces[:, :2], axis=1)
    assert np.all(tangential <= mu * forces[:, 2] + 1e-12)
    # The pyramid edges touch the Coulomb cone: lam = e_n + mu e_i gives |f_t| = mu f_n.
    for i in range(sides):
        edge = np.zeros(1 + sides)
        edge[0], edge[1 + i] = 1.0, mu
        assert basis.friction_row @ edge == pytest.approx(0.0, abs=1e-15)
        force = basis.directions @ edge
        assert np.hypot(force[0], force[1]) == pytest.approx(mu * force[2], rel=1e-12)
    np.testing.assert_allclose(basis.directions[:2, 1:].sum(axis=1), 0.0, atol=1e-12)


@pytest.mark.parametrize("mu, sides", [(-0.1, 4), (np.nan, 4), (1.0, 2), (1.0, 4.5)])
def test_pyramid_basis_rejects_bad_parameters(mu: float, sides: float) -> None:
    with pytest.raises(ValueError):
        pyramid_basis(mu, sides)  # type: ignore[arg-type]


def test_contact_jacobian_matches_explicit_wrench_sum() -> None:
    rng = np.random.default_rng(11)
    n_frames, n_contacts = 7, 3
    basis = pyramid_basis(1.0, 4)
    points = rng.normal(size=(n_frames, n_contacts, 3))
    root = rng.normal(size=(n_frames, 3))
    lam = rng.uniform(0.0, 10.0, (n_frames, n_contacts, 5))
    jacobian = contact_jacobian(points, root, basis)
    assert jacobian.shape == (n_frames, 6, 5 * n_contacts)
    wrench = np.einsum("tij,tj->ti", jacobian, lam.reshape(n_frames, -1))
    # Independent: per frame and contact, force f = B lam, moment written out by components.
    for t in range(n_frames):
        expected = np.zeros(6)
        for c in range(n_contacts):
            fx, fy, fz = basis.directions @ lam[t, c]
            rx, ry, rz = points[t, c] - root[t]
            expected += [fx, fy, fz, ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx]
        np.testing.assert_allclose(wrench[t], expected, rtol=1e-12, atol=1e-12)


def test_contact_jacobian_rejects_mismatched_shapes() -> None:
    basis = pyramid_basis()
    with pytest.raises(ValueError, match="root_position"):
        contact_jacobian(np.zeros((4, 2, 3)), np.zeros((3, 3)), basis)
    with pytest.raises(ValueError, match="contact_points"):
        contact_jacobian(np.zeros((4, 2)), np.zeros((4, 3)), basis)


def test_hysteresis_keeps_held_runs_that_contain_a_seed() -> None:
    from torquelimits.dynamics.contact_events import hysteresis

    seeds = np.array([[0, 0, 0, 1, 0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0, 0, 0, 0, 0]], bool).T
    held = np.array([[0, 1, 1, 1, 1, 0, 1, 1, 0, 0], [1, 1, 1, 1, 0, 0, 0, 0, 0, 0]], bool).T
    got = hysteresis(seeds, held)
    # Point 0: the run 1-4 holds a seed (kept both ways in time), the run 6-7 does not;
    # point 1 was never strictly in contact, however long it skims the floor.
    np.testing.assert_array_equal(got[:, 0], [0, 1, 1, 1, 1, 0, 0, 0, 0, 0])
    assert not got[:, 1].any()
    # Equal thresholds: no hysteresis, the strict flags come back.
    np.testing.assert_array_equal(hysteresis(seeds, seeds), seeds)


def test_release_test_bounds_horizontal_and_vertical_speed_separately() -> None:
    points = np.zeros((1, 3, 3))
    velocity = np.zeros((1, 3, 3))
    velocity[0, 0] = [0.36, 0.48, 1.2]  # horizontal 0.6, vertical 1.2: both at their bound
    velocity[0, 1] = [0.0, 0.61, 0.0]  # horizontal just above
    velocity[0, 2] = [0.0, 0.0, -1.21]  # vertical just above (descending)
    got = detect_contacts(points, velocity, 0.0, height_tol=0.04, speed_tol=0.6, vertical_speed_tol=1.2)
    np.testing.assert_array_equal(got, [[True, False, False]])
    # Without vertical_speed_tol the same speed_tol bounds the 3-D speed (point 0: |v| = 1.34).
    assert not detect_contacts(points, velocity, 0.0, height_tol=0.04, speed_tol=0.6)[0, 0]


def test_hysteresis_keeps_a_running_stance_whole() -> None:
    """A stance foot at running speed: descending at touch-down, rising at push-off.

    Only mid-stance is strictly low and slow; the release test (low, horizontally slow,
    vertically below 1.2 m/s) keeps touch-down and push-off, and not the swing that follows.
    """
    from torquelimits.dynamics.contact_events import hysteresis

    rate = 120.0
    t = np.arange(60) / rate
    vz = np.interp(t, [0.0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5], [-1.0, -0.8, 0.0, 0.0, 0.9, 2.5, 2.5])
    vx = np.interp(t, [0.0, 0.05, 0.15, 0.2, 0.25, 0.5], [0.5, 0.2, 0.1, 0.4, 3.0, 5.0])
    z = 0.01 + np.cumsum(vz) / rate - np.cumsum(vz)[12] / rate  # at ground level mid-stance
    points = np.column_stack([np.cumsum(vx) / rate, 0 * t, z])[:, None, :]
    velocity = np.column_stack([vx, 0 * t, vz])[:, None, :]
    strict = detect_contacts(points, velocity, 0.0, 0.04, 0.5)
    held = hysteresis(strict, detect_contacts(points, velocity, 0.0, 0.04, 0.6, 1.2))
    stance = (np.abs(points[:, 0, 2]) <= 0.04) & (np.hypot(vx, vz) < 1.3) & (vx <= 0.6)
    assert held.sum() > strict.sum() + 5
    np.testing.assert_array_equal(held[:, 0], stance & held[:, 0])  # nothing outside the stance
    assert not held[t > 0.3].any()


def test_release_into_flights_extends_contacts_only_where_no_point_is_in_contact() -> None:
    from torquelimits.dynamics.contact_events import hysteresis, release_into_flights

    # Point 0: a foot landing (loose from frame 1, held from 3, seeded at 4) while point 1, the
    # other foot, pushes off until frame 1; then point 0 lifts off at 7 (loose to frame 8).
    seeds = np.array([[0, 0, 0, 0, 1, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0, 0, 0, 0, 0]], bool).T
    held = np.array([[0, 0, 0, 1, 1, 1, 1, 0, 0, 0], [1, 1, 0, 0, 0, 0, 0, 0, 0, 0]], bool).T
    loose = np.array([[0, 1, 1, 1, 1, 1, 1, 1, 1, 0], [1, 1, 1, 0, 0, 0, 0, 0, 0, 0]], bool).T
    before = hysteresis(seeds, held)
    got = release_into_flights(seeds, held, loose)
    # Frame 2 had no contact: point 0 (and point 1, loose there too) now hold it; frame 1 had
    # point 1 in contact, so point 0 does not reach back into it; 7 and 8 were a flight.
    np.testing.assert_array_equal(got[:, 0], [0, 0, 1, 1, 1, 1, 1, 1, 1, 0])
    np.testing.assert_array_equal(got[:, 1], [1, 1, 1, 0, 0, 0, 0, 0, 0, 0])
    assert (got >= before).all()
    # A frame with a contact anywhere is left as hysteresis made it (a walk's double support).
    walk_held = held.copy()
    walk_held[:, 1] = True
    np.testing.assert_array_equal(release_into_flights(seeds, walk_held, loose), hysteresis(seeds, walk_held))
    with pytest.raises(ValueError, match="loose"):
        release_into_flights(seeds, held, loose[:5])


def test_touch_downs_reach_back_over_the_landing_frames_that_lead_into_a_contact() -> None:
    from torquelimits.dynamics.contact_events import touch_downs

    active = np.array([[0, 0, 0, 0, 1, 1, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0, 0, 0, 1, 1]], bool).T
    landing = np.array([[1, 0, 1, 1, 0, 0, 1, 1, 0, 0], [0, 1, 1, 1, 0, 0, 1, 0, 0, 0]], bool).T
    got = touch_downs(active, landing)
    # Point 0: frames 2-3 lead into its contact (frame 0 is cut off by frame 1; 6-7 come after it);
    # point 1: frames 1-3 end before a gap, so only its own contact stays.
    np.testing.assert_array_equal(got[:, 0], [0, 0, 1, 1, 1, 1, 0, 0, 0, 0])
    np.testing.assert_array_equal(got[:, 1], active[:, 1])
    with pytest.raises(ValueError, match="landing"):
        touch_downs(active, landing[:5])


def _landing_foot(rate: float, touch_down: float = 0.2):
    """A heel braking into the ground, then planted (T, 1, 3): the true touch-down at ``touch_down`` s.

    Before touch-down the heel comes down at 0.6 m/s and brakes from 5 m/s at 60 m/s^2 (a
    running heel at 60 Hz loses 1-1.5 m/s a frame), reaching the ground at 1.3 m/s (the plates
    load while the heel still slides); it then stops within 30 ms and stays; the swing before
    is high.
    """
    t = np.arange(int(round(0.5 * rate))) / rate
    before = t < touch_down
    vx = np.where(before, np.minimum(5.0, 1.3 + 60.0 * (touch_down - t)), np.maximum(0.0, 1.3 - 45.0 * (t - touch_down)))
    vz = np.where(before, -0.6, 0.0)
    x = np.concatenate([[0.0], np.cumsum((vx[1:] + vx[:-1]) / 2) / rate])
    z = np.where(before, 0.6 * (touch_down - t), 0.0) + 0.005
    return t, np.column_stack([x, 0 * t, z])[:, None, :], np.column_stack([vx, 0 * t, vz])[:, None, :]


@pytest.mark.parametrize("rate", [30.0, 60.0, 120.0])
def test_a_braking_landing_starts_within_a_frame_of_touch_down(rate: float) -> None:
    """With the defaults the contact starts at the true touch-down or up to 17 ms before it (one
    frame at 30 and 60 Hz, two at 120 Hz: the heel is below the landing speed, 2.3 m/s, there);
    without the landing test (landing_speed_tol None) it starts 1-2 frames late."""
    from torquelimits.dynamics.contact_events import contact_flags

    t, points, velocity = _landing_foot(rate)
    truth = int(np.ceil(0.2 * rate - 1e-9))
    start = lambda flags: int(np.flatnonzero(flags[:, 0])[0])  # noqa: E731
    found = start(contact_flags(points, velocity, 0.0))
    assert truth - max(1, round(0.017 * rate)) <= found <= truth  # never late, at most 17 ms early
    assert start(contact_flags(points, velocity, 0.0, landing_speed_tol=None)) > truth
    # A swing foot skimming the floor just as fast but not braking into it is not landing.
    skim = velocity.copy()
    skim[:, 0, 0] = 2.0
    skim[:, 0, 2] = 0.0
    low = points.copy()
    low[:, 0, 2] = 0.01
    assert not contact_flags(low, skim, 0.0).any()
