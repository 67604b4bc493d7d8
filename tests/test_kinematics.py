"""Filtering and SO(3) differentiation, checked against analytic rotations and SciPy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from torquelimits.core.config import config_section
from torquelimits.dynamics.kinematics import (
    ClipTooShortError,
    KinematicsError,
    filter_rotations,
    joint_kinematics,
    lowpass,
    minimum_frames,
)
from torquelimits.core.rotations import (
    quaternion_exp,
    quaternion_log,
    quaternion_multiply,
    quaternion_to_matrix,
    sign_continuous_cf,
)

RATE = 120.0
SHARED = Path(__file__).resolve().parents[2] / "shared"

CUTOFF_HZ = config_section("dynamics")["cutoff_hz"]


def _axis_angle_quaternions(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(T, J, 4) quaternions of rotations by angles (T, J) about unit axes (J, 3), via SciPy."""
    rotvec = angles[..., None] * axes[None]
    return Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_quat().reshape(angles.shape + (4,))


def _random_axes(rng: np.random.Generator, n: int) -> np.ndarray:
    axes = rng.normal(size=(n, 3))
    return axes / np.linalg.norm(axes, axis=1, keepdims=True)


# --------------------------------------------------------------------------- quaternion algebra


def test_quaternion_algebra_matches_scipy() -> None:
    rng = np.random.default_rng(1)
    a = Rotation.random(500, random_state=2)
    b = Rotation.random(500, random_state=3)
    np.testing.assert_allclose(
        Rotation.from_quat(quaternion_multiply(a.as_quat(), b.as_quat())).as_matrix(), (a * b).as_matrix(), atol=1e-14
    )
    np.testing.assert_allclose(quaternion_to_matrix(a.as_quat()), a.as_matrix(), atol=1e-14)
    # Log map over the whole range: tiny, ordinary and near-pi angles, both quaternion signs.
    tiny = 10.0 ** rng.uniform(-12, -3, 100)
    near_pi = np.pi - 10.0 ** rng.uniform(-9, -3, 100)
    angles = np.concatenate([tiny, rng.uniform(0, np.pi, 300), near_pi])
    rotvec = _random_axes(rng, angles.size) * angles[:, None]
    q = Rotation.from_rotvec(rotvec).as_quat()
    q[::2] *= -1.0
    np.testing.assert_allclose(quaternion_log(q), rotvec, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(Rotation.from_quat(quaternion_exp(rotvec)).as_rotvec(), rotvec, rtol=1e-9, atol=1e-15)
    # Small angles only (< 0.1 rad) take the series path of the exponential: same quaternions.
    small = rotvec[angles < 0.05]
    np.testing.assert_allclose(quaternion_exp(small), Rotation.from_rotvec(small).as_quat(), rtol=0, atol=1e-16)


def test_sign_continuity_removes_flips_and_keeps_rotations() -> None:
    q = _axis_angle_quaternions(np.array([[0.0, 0.0, 1.0]]), np.linspace(0, 6 * np.pi, 400)[:, None])
    flipped = q * np.where(np.random.default_rng(0).random((400, 1, 1)) < 0.5, -1.0, 1.0)
    fixed = sign_continuous_cf(flipped.transpose(2, 1, 0)).transpose(2, 1, 0)  # (T, 1, 4) <-> (4, 1, T)
    assert np.all(np.sum(fixed[1:] * fixed[:-1], axis=-1) > 0.0)
    np.testing.assert_allclose(np.abs(np.sum(fixed * q, axis=-1)), 1.0, atol=1e-12)


# --------------------------------------------------------------------------- derivatives


def test_constant_angular_velocity_is_exact_unfiltered() -> None:
    """Rotation at constant rate about a fixed axis: every stencil, ends included, is exact."""
    rng = np.random.default_rng(4)
    n_frames, n_joints = 50, 5
    axes = _random_axes(rng, n_joints)
    rates = rng.uniform(-12.0, 12.0, n_joints)  # rad/s, up to about 1 rad per 10 frames
    t = np.arange(n_frames) / RATE
    q = _axis_angle_quaternions(axes, t[:, None] * rates[None] + rng.uniform(-3, 3, n_joints))
    kin = joint_kinematics(np.zeros((n_frames, 3)), q, RATE, cutoff_hz=None)
    expected = np.broadcast_to(axes * rates[:, None], (n_frames, n_joints, 3))
    np.testing.assert_allclose(kin.angular_velocity, expected, atol=1e-10)
    np.testing.assert_allclose(kin.angular_acceleration, 0.0, atol=1e-7)


def test_constant_angular_velocity_survives_filter() -> None:
    """Same-gain zero-phase filtering of the components then renormalising leaves it unchanged."""
    rng = np.random.default_rng(5)
    n_frames, n_joints = 360, 4
    axes = _random_axes(rng, n_joints)
    rates = np.array([2.0, -5.0, 8.0, 12.0])  # rad/s: quaternion components at 0.16-0.95 Hz
    t = np.arange(n_frames) / RATE
    q = _axis_angle_quaternions(axes, t[:, None] * rates[None])
    kin = joint_kinematics(np.zeros((n_frames, 3)), q, RATE, cutoff_hz=6.0)
    expected = np.broadcast_to(axes * rates[:, None], (n_frames, n_joints, 3))
    interior = slice(60, -60)
    np.testing.assert_allclose(kin.angular_velocity[interior], expected[interior], atol=1e-4 * 12.0)
    # End frames: odd padding is not an exact continuation, but nothing blows up (5 % of rate).
    err = np.linalg.norm(kin.angular_velocity - expected, axis=-1) / np.abs(rates)
    assert err.max() < 0.05
    assert np.abs(kin.angular_acceleration).max() < 0.05 * 12.0**2


def test_sinusoidal_rotation_matches_analytic_derivatives() -> None:
    """theta(t) = A sin(2 pi f t) about a fixed axis: omega = a theta', alpha = a theta''."""
    rng = np.random.default_rng(6)
    n_frames, n_joints = 600, 3
    axes = _random_axes(rng, n_joints)
    amplitude = np.array([0.5, 1.0, 1.5])  # rad
    frequency = np.array([0.5, 1.0, 1.5])  # Hz, gait-like
    t = np.arange(n_frames) / RATE
    phase = 2 * np.pi * frequency[None] * t[:, None]
    q = _axis_angle_quaternions(axes, amplitude * np.sin(phase))
    omega = (amplitude * 2 * np.pi * frequency * np.cos(phase))[..., None] * axes
    alpha = (-amplitude * (2 * np.pi * frequency) ** 2 * np.sin(phase))[..., None] * axes

    raw = joint_kinematics(np.zeros((n_frames, 3)), q, RATE, cutoff_hz=None)
    # Truncation error of the central stencils: h^2/6 max|theta'''| and h^2/12 max|theta''''|,
    # per joint (10 % margin for the higher-order terms).
    h = 1.0 / RATE
    w = 2 * np.pi * frequency
    err_w = np.linalg.norm(raw.angular_velocity - omega, axis=-1)
    err_a = np.linalg.norm(raw.angular_acceleration - alpha, axis=-1)
    assert np.all(err_w[1:-1] <= 1.1 * h**2 / 6 * amplitude * w**3)
    assert np.all(err_a[1:-1] <= 1.1 * h**2 / 12 * amplitude * w**4)
    # One-sided end stencils: velocity h^2/3 f''', acceleration first order, h f'''.
    assert np.all(err_w[[0, -1]] <= 1.1 * h**2 / 3 * amplitude * w**3)
    assert np.all(err_a[[0, -1]] <= 1.1 * h * amplitude * w**3)

    filtered = joint_kinematics(np.zeros((n_frames, 3)), q, RATE, cutoff_hz=CUTOFF_HZ)
    # Motions of 0.5-1.5 Hz under a 6 Hz 4th-order zero-lag low-pass: the fundamental loses
    # < 0.2 %; the harmonics that the quaternion embedding adds to the largest, fastest swing are
    # attenuated. Budget in the interior, per joint (measured 0.01 %, 0.13 %, 1.08 % of peak).
    interior = slice(120, -120)
    peak_w = np.linalg.norm(omega, axis=-1).max(axis=0)
    peak_a = np.linalg.norm(alpha, axis=-1).max(axis=0)
    err_w = np.linalg.norm(filtered.angular_velocity - omega, axis=-1)
    err_a = np.linalg.norm(filtered.angular_acceleration - alpha, axis=-1)
    assert np.all(err_w[interior] <= np.array([4e-3, 4e-3, 1.5e-2]) * peak_w)
    assert np.all(err_a[interior] <= np.array([4e-3, 4e-3, 1.5e-2]) * peak_a)
    # Ends: the odd extension is not the true continuation, but nothing blows up.
    assert np.all(err_a <= 0.2 * peak_a)
    assert np.all(err_w <= 0.1 * peak_w)


def test_derivatives_agree_with_scipy_relative_rotation() -> None:
    """Independent formula: omega_t ~ log(R_{t-1}^T R_{t+1}) / 2h with SciPy (also second order)."""
    n_frames = 200
    # A smooth random rotation path: integrate a smooth angular velocity with SciPy.
    t = np.arange(n_frames) / RATE
    w = np.stack([3 * np.sin(2 * np.pi * 0.7 * t), 2 * np.cos(2 * np.pi * 1.1 * t + 1), 1.5 + t], axis=1)
    steps = Rotation.from_rotvec(w[:-1] / RATE)
    rots = [Rotation.from_quat(Rotation.random(random_state=8).as_quat())]
    for step in steps:
        rots.append(rots[-1] * step)
    q = np.stack([r.as_quat() for r in rots])[:, None]
    kin = joint_kinematics(np.zeros((n_frames, 3)), q, RATE, cutoff_hz=None)
    rot = Rotation.from_quat(q[:, 0])
    reference = (rot[:-2].inv() * rot[2:]).as_rotvec() / (2.0 / RATE)
    np.testing.assert_allclose(kin.angular_velocity[1:-1, 0], reference, atol=1e-3 * np.abs(reference).max())


def test_root_position_derivatives_and_filter_gain() -> None:
    n_frames = 1200
    t = np.arange(n_frames) / RATE
    # Quadratic motion is differentiated exactly, ends included.
    quadratic = np.stack([1.3 * t, -0.5 * t**2, 0.9 + 0 * t], axis=1)
    identity = np.tile([0.0, 0.0, 0.0, 1.0], (n_frames, 2, 1))
    kin = joint_kinematics(quadratic, identity, RATE, cutoff_hz=None)
    np.testing.assert_allclose(kin.root_velocity, np.stack([1.3 + 0 * t, -t, 0 * t], 1), atol=1e-10)
    np.testing.assert_allclose(kin.root_acceleration, [[0.0, -1.0, 0.0]] * n_frames, atol=1e-8)
    # The zero-phase filter is -3 dB (amplitude 1/sqrt 2) at the cutoff, with no phase lag.
    for cutoff in (6.0, 10.0):
        wave = np.sin(2 * np.pi * cutoff * t)
        out = lowpass(wave, RATE, cutoff)
        gain = np.dot(out[200:-200], wave[200:-200]) / np.dot(wave[200:-200], wave[200:-200])
        quadrature = np.dot(out[200:-200], np.cos(2 * np.pi * cutoff * t[200:-200]))
        assert gain == pytest.approx(1 / np.sqrt(2), abs=2e-3)
        assert abs(quadrature) / np.dot(wave[200:-200], wave[200:-200]) < 1e-3


def _butterworth_zero_phase_gain(frequency: float, cutoff: float, rate: float = RATE, order: int = 2) -> float:
    """Documented amplitude response of :func:`lowpass`: |H|^2 of one pass, pre-warped, -3 dB at cutoff."""
    warped = np.tan(np.pi * frequency / rate)
    design = np.tan(np.pi * cutoff / rate) / (np.sqrt(2.0) - 1.0) ** (1.0 / (2 * order))
    return 1.0 / (1.0 + (warped / design) ** (2 * order))


@pytest.mark.parametrize("frequency", [2.0, 3.5, 6.0, 10.0, 20.0])
def test_rotations_and_positions_have_the_documented_frequency_response(frequency: float) -> None:
    """Measured gain of a small oscillation, rotation and position alike, is the Butterworth's.

    The rotation oscillates by 0.02 rad about X on top of a slow 1 rad swing about Z (so the
    orientation is not near identity); its gain is read in the frame of the swing. At the
    cutoff both must be 1/sqrt(2), in the stop band both the documented value (the earlier
    chart correction gave rotations 2H - H^2: 0.91 at 6 Hz, twice the gain at 20 Hz).
    """
    n_frames = 1200
    t = np.arange(n_frames) / RATE
    wave = np.sin(2 * np.pi * frequency * t)
    base = Rotation.from_rotvec(np.sin(2 * np.pi * 0.4 * t)[:, None] * [0.0, 0.0, 1.0])
    q = (base * Rotation.from_rotvec(0.02 * wave[:, None] * [1.0, 0.0, 0.0])).as_quat()[:, None]
    position = np.stack([0.05 * wave, 0 * t, 0.9 + 0 * t], axis=1)
    kin = joint_kinematics(position, q, RATE, cutoff_hz=6.0)
    angle = (base.inv() * Rotation.from_quat(kin.rotations[:, 0])).as_rotvec()[:, 0] / 0.02
    interior = slice(200, -200)
    w = wave[interior]
    rotation_gain = np.dot(angle[interior], w) / np.dot(w, w)
    position_gain = np.dot(kin.root_position[interior, 0] / 0.05, w) / np.dot(w, w)
    expected = _butterworth_zero_phase_gain(frequency, 6.0)
    if frequency == 6.0:
        assert expected == pytest.approx(1 / np.sqrt(2), rel=1e-9)
    assert position_gain == pytest.approx(expected, abs=2e-3)
    assert rotation_gain == pytest.approx(expected, abs=3e-3)
    assert rotation_gain == pytest.approx(position_gain, abs=3e-3)


def test_filter_rotations_is_unit_and_smooths_noise() -> None:
    rng = np.random.default_rng(9)
    n_frames = 480
    angle = np.sin(2 * np.pi * 0.8 * np.arange(n_frames) / RATE)[:, None]
    clean = _axis_angle_quaternions(np.array([[0.0, 1.0, 0.0]]), angle)
    noise = Rotation.from_rotvec(rng.normal(scale=0.01, size=(n_frames, 3))).as_quat()[:, None]
    noisy = quaternion_multiply(clean, noise)
    smooth = filter_rotations(noisy, RATE, 6.0)
    np.testing.assert_allclose(np.linalg.norm(smooth, axis=-1), 1.0, atol=1e-12)
    err_noisy = np.linalg.norm(quaternion_log(quaternion_multiply(noisy * [-1, -1, -1, 1], clean)), axis=-1)
    err_smooth = np.linalg.norm(quaternion_log(quaternion_multiply(smooth * [-1, -1, -1, 1], clean)), axis=-1)
    assert err_smooth[20:-20].mean() < 0.35 * err_noisy.mean()


# --------------------------------------------------------------------------- bad input


def test_bad_input_raises_clear_errors() -> None:
    identity = np.tile([0.0, 0.0, 0.0, 1.0], (40, 3, 1))
    root = np.zeros((40, 3))
    need = minimum_frames(RATE, CUTOFF_HZ)
    assert need == 21  # one 6 Hz period of padding at 120 Hz, plus one frame
    with pytest.raises(ClipTooShortError, match="needs at least 21"):
        joint_kinematics(root[:20], identity[:20], RATE)
    assert joint_kinematics(root[:21], identity[:21], RATE).n_frames == 21
    with pytest.raises(ClipTooShortError, match="at least 3"):
        joint_kinematics(root[:2], identity[:2], RATE, cutoff_hz=None)
    bad = identity.copy()
    bad[17, 2, 1] = np.nan
    with pytest.raises(KinematicsError, match="frame 17, joint 2"):
        joint_kinematics(root, bad, RATE)
    bad_root = root.copy()
    bad_root[5, 0] = np.inf
    with pytest.raises(KinematicsError, match="root position is not finite at frame 5"):
        joint_kinematics(bad_root, identity, RATE)
    with pytest.raises(KinematicsError, match="norm"):
        joint_kinematics(root, identity * 1.1, RATE)
    with pytest.raises(KinematicsError, match="shape"):
        joint_kinematics(root, identity[:30], RATE)
    with pytest.raises(KinematicsError, match="Nyquist"):
        joint_kinematics(root, identity, RATE, cutoff_hz=70.0)


# --------------------------------------------------------------------------- real data


def test_cmu_walk_kinematics_are_plausible() -> None:
    """02_01 (walking): finite everywhere, walking speed, no end-frame blow-up."""
    path = SHARED / "mocap" / "cmu" / "02_01.bvh"
    if not path.is_file():
        pytest.skip(f"shared CMU clip not found at {path}")
    from torquelimits.ingest.bvh import read_bvh

    motion = read_bvh(path, length_unit=0.056444, up_axis="y")
    kin = joint_kinematics(motion.root_position, motion.rotations, motion.frame_rate)
    for name in ("root_velocity", "root_acceleration", "angular_velocity", "angular_acceleration"):
        assert np.isfinite(getattr(kin, name)).all(), name
    # Normal adult walking is about 1.0-1.6 m/s (Bohannon 1997 comfortable gait speed).
    horizontal_speed = np.linalg.norm(kin.root_velocity[:, :2], axis=1)
    assert 0.7 < np.median(horizontal_speed) < 2.0
    # End frames stay within the range of the interior (one-sided stencils do not blow up).
    alpha = np.linalg.norm(kin.angular_acceleration, axis=-1)
    interior_max = alpha[10:-10].max(axis=0)
    assert np.all(alpha[[0, -1]] <= 2.0 * interior_max + 1.0)
    # Filtered rotations still describe the recorded pose: within a few degrees on average.
    diff = quaternion_log(quaternion_multiply(motion.rotations * [-1, -1, -1, 1], kin.rotations))
    assert np.degrees(np.linalg.norm(diff, axis=-1)).mean() < 2.0
