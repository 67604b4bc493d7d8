"""Smooth curve primitives of the demo motions: quintic ramps and Hermite curves, sagittal vectors."""

from __future__ import annotations

import numpy as np

from torquelimits.demo.skeleton import FORWARD, UP


def smootherstep(u: np.ndarray) -> np.ndarray:
    """Quintic 0→1 ramp with zero velocity and acceleration at both ends; u clipped to [0, 1]."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (u * (6.0 * u - 15.0) + 10.0)


def ramp(t: np.ndarray, t0: float, t1: float, a: float, b: float) -> np.ndarray:
    """a before t0, b after t1, a smootherstep in between."""
    return a + (b - a) * smootherstep((t - t0) / (t1 - t0))


def sagittal(vector: np.ndarray) -> np.ndarray:
    """(…, 3) internal vector -> (…, 2) sagittal components (forward, up)."""
    return np.stack([vector @ FORWARD, vector @ UP], axis=-1)


def rotate_sagittal(vector: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotate (2,) or (T, 2) sagittal vectors by a forward swing ``angle`` (T,) rad (toes up > 0)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([vector[..., 0] * c - vector[..., 1] * s, vector[..., 0] * s + vector[..., 1] * c], axis=-1)


def hermite5(u: np.ndarray, start: tuple, end: tuple, duration: float) -> np.ndarray:
    """Quintic Hermite curve through end states (position, velocity, acceleration), each (2,) or (T, 2).

    ``u`` (T,) in [0, 1] is time over ``duration`` (s); returns (T, 2).
    """
    u = np.clip(u, 0.0, 1.0)[:, None]
    u2, u3, u4, u5 = u ** 2, u ** 3, u ** 4, u ** 5
    (p0, v0, a0), (p1, v1, a1) = start, end
    return ((1 - 10 * u3 + 15 * u4 - 6 * u5) * p0 + (u - 6 * u3 + 8 * u4 - 3 * u5) * duration * v0
            + (0.5 * u2 - 1.5 * u3 + 1.5 * u4 - 0.5 * u5) * duration ** 2 * a0
            + (0.5 * u3 - u4 + 0.5 * u5) * duration ** 2 * a1
            + (-4 * u3 + 7 * u4 - 3 * u5) * duration * v1 + (10 * u3 - 15 * u4 + 6 * u5) * p1)

