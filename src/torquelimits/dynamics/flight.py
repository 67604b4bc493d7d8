"""Flight phases with a ballistic centre of mass (running and jumping).

The zero-phase low-pass of :mod:`~torquelimits.dynamics.kinematics` smears the ground-force
steps at take-off and touch-down into the flight. A clip with flights instead gets its centre
of mass from :func:`ballistic_smoothing`: a low-pass (config ``dynamics.flight_cutoff_hz``) posed
as a penalised least squares fit to the unfiltered centre of mass, with the flight frames'
acceleration fixed at ``(0, 0, -g)``. The stance then carries the impulse the data show, shaped by the data rather
than by a correction faded into it (reasons and measurements in ``docs/decisions.md``,
"Flights and touch-down").
"""

from __future__ import annotations

import numpy as np
from scipy import linalg

__all__ = ["PENALTY_ORDER", "flight_runs", "accepted_flights", "smoothing_weight", "ballistic_smoothing"]

#: Order of the difference penalised by :func:`ballistic_smoothing`: 3, the jerk, so that a
#: parabola (a flight, any constant acceleration) passes unchanged, as in the quintic smoothing
#: splines of biomechanics (Woltring 1986, Adv. Eng. Softw. 8:104). Order 2 (the response of the
#: two-pass Butterworth) pulls accelerations towards 0 and undershoots a running stance's peak
#: (docs/decisions.md, "Flights and touch-down").
PENALTY_ORDER = 3


def flight_runs(flight: np.ndarray, min_frames: int) -> list[tuple[int, int]]:
    """Maximal runs ``[a, b)`` of True in a (T,) mask that are at least ``min_frames`` long."""
    flight = np.asarray(flight, dtype=bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], flight.astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2]) if b - a >= min_frames]


def accepted_flights(raw_com_height: np.ndarray, flight: np.ndarray, frame_rate: float, gravity: float,
                     min_frames: int, gravity_rtol: float) -> list[tuple[int, int]]:
    """The runs without contact that the unfiltered data agree are flights.

    A run ``[a, b)`` of ``flight`` counts if it is at least ``max(min_frames, 3)`` long and the
    vertical acceleration of a free quadratic fit to the unfiltered centre of mass over it lies
    within ``gravity_rtol * gravity`` of ``-gravity`` (a missed contact in a walk, supported at
    about one body weight, fits about 0).

    Parameters
    ----------
    raw_com_height : (T,) float, m, unfiltered centre-of-mass height
    flight : (T,) bool, frames without any ground contact
    frame_rate : float, Hz
    gravity : float, m/s^2
    min_frames : int
    gravity_rtol : float

    Returns
    -------
    list of ``(start, stop)`` frame indices
    """
    accepted = []
    t = np.arange(len(raw_com_height)) / frame_rate
    for a, b in flight_runs(flight, max(int(min_frames), 3)):
        tt = t[a:b] - t[a:b].mean()
        if abs(2.0 * np.polyfit(tt, raw_com_height[a:b], 2)[0] + gravity) <= gravity_rtol * gravity:
            accepted.append((a, b))
    return accepted


def smoothing_weight(frame_rate: float, cutoff_hz: float, order: int) -> float:
    """Weight ``lam`` of the Whittaker-Henderson smoother whose gain is 1/sqrt(2) at ``cutoff_hz``.

    The smoother ``min ||x - y||^2 + lam ||D^order x||^2`` (``D``: first difference) has, away
    from the ends, the zero-phase gain ``1 / (1 + lam (2 sin(pi f / fs))^(2 order))``: for
    ``order`` n the response of an n-th order Butterworth run forwards and backwards (the
    documented filter), with sines in place of the bilinear transform's tangents.
    """
    return float((np.sqrt(2.0) - 1.0) / (2.0 * np.sin(np.pi * cutoff_hz / frame_rate)) ** (2 * int(order)))


def ballistic_smoothing(raw_com: np.ndarray, flights: list[tuple[int, int]], frame_rate: float,
                        cutoff_hz: float, gravity: float, order: int = PENALTY_ORDER) -> np.ndarray:
    """Low-passed centre of mass that falls at exactly ``g`` on the flight frames.

    Solves, per axis, the equality-constrained least-squares problem

        min_x ||x - y||^2 + lam ||D^order x||^2   s.t.   x[t-1] - 2 x[t] + x[t+1] = a dt^2,  t in flights,

    with ``y`` the unfiltered centre of mass, ``lam`` from :func:`smoothing_weight` (gain 1/sqrt(2)
    at ``cutoff_hz``) and ``a = (0, 0, -gravity)``: the three-point stencil of
    :func:`~torquelimits.dynamics.kinematics.position_derivatives` then gives ``-g`` on every
    flight frame (the clip's first and last frames take their neighbour's stencil and are left
    free). Support frames get a low-pass of the data, so the stance
    carries the impulse of the data and no more; at an event the acceleration changes over
    about a cutoff period (a force step rings: ``tests/test_ballistic_flight.py``). The KKT
    system is solved as one banded matrix (the multiplier of frame t ordered next to x[t]).

    Parameters
    ----------
    raw_com : (T, 3) float, m, unfiltered centre of mass (world, Z up)
    flights : list of ``(start, stop)`` runs (:func:`accepted_flights`)
    frame_rate, cutoff_hz : float, Hz
    gravity : float, m/s^2, along -Z
    order : int, the penalised difference (:data:`PENALTY_ORDER`)

    Returns
    -------
    (T, 3) float, m
    """
    y = np.asarray(raw_com, dtype=float)
    n = len(y)
    order = int(order)
    constrained = np.zeros(n, dtype=bool)
    for a, b in flights:
        constrained[a:b] = True
    constrained[[0, -1]] = False
    # Unknowns in the order x0, x1, (mu1), x2, (mu2), ...: a multiplier right after its frame.
    slot = np.cumsum(1 + constrained) - 1 - constrained  # index of x[t]
    size = n + int(constrained.sum())
    lam = smoothing_weight(frame_rate, cutoff_hz, order)
    rows, cols, vals = [np.arange(n)], [np.arange(n)], [np.ones(n)]
    stencil = _difference_stencil(order)
    # lam D^T D: for every penalty row r (frames r..r+order) the outer product of the stencil.
    starts = np.arange(n - order)
    for i in range(order + 1):
        for j in range(order + 1):
            rows.append(starts + i)
            cols.append(starts + j)
            vals.append(np.full(len(starts), lam * stencil[i] * stencil[j]))
    rows, cols, vals = (np.concatenate(v) for v in (rows, cols, vals))
    i, j = slot[rows], slot[cols]
    t = np.flatnonzero(constrained)
    mu = slot[t] + 1
    for k, w in ((-1, 1.0), (0, -2.0), (1, 1.0)):  # the constraint rows and their transposes
        i = np.concatenate([i, mu, slot[t + k]])
        j = np.concatenate([j, slot[t + k], mu])
        vals = np.concatenate([vals, np.full(len(t), w), np.full(len(t), w)])
    bandwidth = int(np.max(np.abs(i - j)))
    band = np.zeros((2 * bandwidth + 1, size))
    np.add.at(band, (bandwidth + i - j, j), vals)
    rhs = np.zeros((size, 3))
    rhs[slot] = y
    rhs[mu] = np.array([0.0, 0.0, -gravity]) / frame_rate**2
    return linalg.solve_banded((bandwidth, bandwidth), band, rhs)[slot]


def _difference_stencil(order: int) -> np.ndarray:
    """Coefficients of the ``order``-th forward difference, e.g. (1, -2, 1) for 2."""
    stencil = np.array([1.0])
    for _ in range(int(order)):
        stencil = np.convolve(stencil, [-1.0, 1.0])
    return stencil
