"""The filter and the differentiation at the frame rates corpora come in (24 to 480 Hz).

Analytic motion, a sinusoidal root height and a sinusoidal rotation about a fixed axis, sampled
at 24, 30 (LAFAN1, Bandai-Namco), 120 (CMU) and 480 Hz, through the dynamics stage's
:func:`torquelimits.dynamics.kinematics.joint_kinematics` at the default 6 Hz cutoff.

The prediction is independent of the implementation's filter coefficients: a sinusoid of
frequency f leaves a linear, zero-phase filter scaled by its gain, here the two-pass
Butterworth magnitude |H|² = 1 / (1 + (tan(πf/fs) / tan(πf_d/fs))^(2n)) with the design
cutoff f_d that puts the overall -3 dB point at 6 Hz (n = 2), and the three-point stencils
scale the derivatives of a sampled sinusoid exactly by sin(x)/x (velocity) and
(2 - 2 cos x)/x² (acceleration), x = 2πf/fs. Tolerances, as a share of the derivative's
amplitude, away from the clip's ends (0.5 s): the root, a linear path, 1e-4 (measured
< 2e-5 at 24 Hz); the rotation, whose quaternion components are filtered and renormalised
(not linear in the angle), 2e-2 for a 0.5 rad swing (measured up to 1.5e-2 at 5 Hz).
The gait fundamental (1.2 Hz) comes out within 2 % (velocity) and 1 % (acceleration) of
the true derivatives at every rate; what 30 fps loses above that is in the README.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from torquelimits.dynamics.kinematics import joint_kinematics

CUTOFF, ORDER = 6.0, 2
HEIGHT_AMPLITUDE, ANGLE_AMPLITUDE = 0.05, 0.5  # m, rad


def predicted_factors(frequency: float, rate: float) -> tuple[float, float]:
    """(velocity, acceleration) factors of the filtered, differenced sinusoid over the true derivative."""
    design = np.tan(np.pi * CUTOFF / rate) / (np.sqrt(2.0) - 1.0) ** (1.0 / (2 * ORDER))
    gain = 1.0 / (1.0 + (np.tan(np.pi * frequency / rate) / design) ** (2 * ORDER))
    x = 2 * np.pi * frequency / rate
    return gain * np.sin(x) / x, gain * (2.0 - 2.0 * np.cos(x)) / x**2


def analytic_clip(frequency: float, rate: float, seconds: float = 4.0):
    t = np.arange(int(seconds * rate)) / rate
    w = 2 * np.pi * frequency
    root = np.column_stack([0 * t, 0 * t, 1.0 + HEIGHT_AMPLITUDE * np.sin(w * t)])
    angle = ANGLE_AMPLITUDE * np.sin(w * t)
    rotations = Rotation.from_rotvec(np.column_stack([angle, 0 * t, 0 * t])).as_quat()[:, None, :]
    return t, w, root, rotations


@pytest.mark.parametrize("rate", [24.0, 30.0, 120.0, 480.0])
@pytest.mark.parametrize("frequency", [1.2, 3.0, 5.0])
def test_derivatives_match_the_filter_and_stencil_prediction(rate, frequency):
    t, w, root, rotations = analytic_clip(frequency, rate)
    kin = joint_kinematics(root, rotations, rate, CUTOFF, ORDER)
    inner = slice(int(0.5 * rate), len(t) - int(0.5 * rate))
    velocity_factor, acceleration_factor = predicted_factors(frequency, rate)
    cos, sin = np.cos(w * t[inner]), np.sin(w * t[inner])
    for amplitude, velocity, acceleration, tol in (
            (HEIGHT_AMPLITUDE, kin.root_velocity[inner, 2], kin.root_acceleration[inner, 2], 1e-4),
            (ANGLE_AMPLITUDE, kin.angular_velocity[inner, 0, 0], kin.angular_acceleration[inner, 0, 0], 2e-2)):
        assert np.abs(velocity - velocity_factor * amplitude * w * cos).max() <= tol * amplitude * w
        assert np.abs(acceleration + acceleration_factor * amplitude * w**2 * sin).max() <= tol * amplitude * w**2


@pytest.mark.parametrize("rate", [24.0, 30.0, 120.0, 480.0])
def test_gait_fundamental_is_right_at_every_rate(rate):
    t, w, root, rotations = analytic_clip(1.2, rate)
    kin = joint_kinematics(root, rotations, rate, CUTOFF, ORDER)
    inner = slice(int(0.5 * rate), len(t) - int(0.5 * rate))
    true_velocity = HEIGHT_AMPLITUDE * w * np.cos(w * t[inner])
    true_acceleration = -HEIGHT_AMPLITUDE * w**2 * np.sin(w * t[inner])
    assert np.abs(kin.root_velocity[inner, 2] - true_velocity).max() < 0.02 * HEIGHT_AMPLITUDE * w
    assert np.abs(kin.root_acceleration[inner, 2] - true_acceleration).max() < 0.01 * HEIGHT_AMPLITUDE * w**2
