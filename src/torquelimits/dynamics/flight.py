"""Flight phases with a ballistic centre of mass (issue 10: running and jumping).

The zero-phase low-pass of :mod:`~torquelimits.dynamics.kinematics` smears the ground-force
steps at take-off and touch-down into the flight; :func:`ballistic_flights` gives the centre of
mass its known acceleration ``-g`` there (reasons and measurements in ``docs/decisions.md``,
"Physics fidelity").
"""

from __future__ import annotations

import numpy as np

__all__ = ["flight_runs", "ballistic_flights"]


def flight_runs(flight: np.ndarray, min_frames: int) -> list[tuple[int, int]]:
    """Maximal runs ``[a, b)`` of True in a (T,) mask that are at least ``min_frames`` long."""
    flight = np.asarray(flight, dtype=bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], flight.astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2]) if b - a >= min_frames]


def ballistic_flights(
    root_position: np.ndarray,
    raw_root_position: np.ndarray,
    com_offset: np.ndarray,
    flight: np.ndarray,
    frame_rate: float,
    gravity: float,
    min_frames: int,
    taper_frames: int,
    gravity_rtol: float,
    support_taper_frames: int,
) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """Root translation whose centre of mass falls at ``g`` in the flight phases.

    A zero-phase low-pass cannot follow the step of the ground force at take-off and
    touch-down: it spreads the push-off and landing impulses over about half a cutoff period
    on both sides and rings (about 7 % of the step for the 6 Hz filter), so the filtered centre
    of mass of a flying body accelerates at ``g`` plus 0.1-0.3 g (CMU 01_01), which the stage
    calls ``infeasible``. In flight the acceleration of the centre of mass is known exactly,
    ``(0, 0, -g)``: on the flight frames the correction replaces the filtered acceleration of
    the centre of mass by ``-g``, blended in over ``taper_frames`` frames at each end (weight
    ``smootherstep``, 0 next to support, where the filter's smear is), and leaves the joint
    rotations and the centre of mass relative to the root (the internal motion) as the
    documented filter made them. Enforcing gravity on the centre of mass in flight is how
    physics-based clean-up of captured motion treats flight (Liu & Popović 2002, "Synthesis
    of complex dynamic character motion from simple animations", ACM TOG 21:408; Shin,
    Kovar & Gleicher 2003, "Physical touch-up of human motions", Pacific Graphics).

    The shift ``E`` of the root is the double sum of the change of the second difference over
    the flight plus the linear function that keeps it smallest (least squares); what is left
    at each end (position and velocity) fades out into the neighbouring support frames over
    ``support_taper_frames`` frames (first-order Taylor polynomial times ``1 - smootherstep``:
    C1 at the event, where the ground force may jump, C2 beyond), stopping at the next flight.

    A run of frames without contact is treated as a flight only if the unfiltered data agree:
    it is at least ``min_frames`` long and the vertical acceleration of a free quadratic fit
    to its unfiltered centre of mass lies within ``gravity_rtol * g`` of ``-g`` (a missed
    contact in a walk, supported at about one body weight, fits about 0).

    Parameters
    ----------
    root_position : (T, 3) float, m, the filtered root position (world, Z up)
    raw_root_position : (T, 3) float, m, the unfiltered root position
    com_offset : (T, 3) float, m, whole-body centre of mass minus the root, from the
        filtered rotations (world axes)
    flight : (T,) bool, frames without any ground contact
    frame_rate : float, Hz
    gravity : float, m/s^2, acting along -Z
    min_frames : int, shortest run corrected (at least 3)
    taper_frames : int, frames at each end of a flight over which the ballistic
        acceleration is blended in (0: every flight frame is ballistic)
    gravity_rtol : float, tolerated relative deviation of the free fit from ``g``
    support_taper_frames : int, support frames over which the correction fades out

    Returns
    -------
    root_position : (T, 3) float, m, corrected (a new array; the input where no flight is)
    flights : list of the corrected runs ``(start, stop)``, frame indices
    """
    root = np.asarray(root_position, dtype=float)
    com = root + com_offset
    raw_com = np.asarray(raw_root_position, dtype=float) + com_offset
    n = len(root)
    dt = 1.0 / frame_rate
    t = np.arange(n) * dt
    accel = np.array([0.0, 0.0, -gravity])
    correction = np.zeros((n, 3))
    accepted = []
    runs = flight_runs(flight, max(int(min_frames), 3))
    for a, b in runs:
        tt = t[a:b] - t[a:b].mean()
        free = np.polyfit(tt, raw_com[a:b, 2], 2)[0] * 2.0
        if abs(free + gravity) > gravity_rtol * gravity:
            continue
        accepted.append((a, b))
    # Second differences of the filtered centre of mass: the stencil of position_derivatives.
    second = np.zeros((n, 3))
    second[1:-1] = (com[2:] - 2.0 * com[1:-1] + com[:-2]) / dt**2
    for k, (a, b) in enumerate(accepted):
        m = b - a
        # Blend weight of the ballistic acceleration: 0 at the frames next to support, 1 from
        # taper_frames inside the flight, C2 (1 - smootherstep mirrored).
        u = np.clip(np.minimum(np.arange(m) + 1, m - np.arange(m)) / (int(taper_frames) + 1.0), 0.0, 1.0)
        blend = u ** 3 * (u * (6.0 * u - 15.0) + 10.0)
        delta = blend[:, None] * (accel - second[a:b]) * dt**2  # wanted change of the second difference
        # E with E[k+1] - 2 E[k] + E[k-1] = delta[k]: a double cumulative sum, plus the free
        # linear part alpha + beta k, chosen by least squares to keep E (the shift) small.
        e = np.zeros((m, 3))
        e[1:] = np.cumsum(np.cumsum(delta[:-1], axis=0), axis=0)
        design = np.column_stack([np.ones(m), np.arange(m)])
        coef, *_ = np.linalg.lstsq(design, e, rcond=None)
        e -= design @ coef
        correction[a:b] = e
        # Fade what is left at each end into the neighbouring support frames, C1 at the event
        # (the acceleration may jump there, as the ground force does), C2 beyond.
        previous = accepted[k - 1][1] - 1 if k > 0 else -1
        following = accepted[k + 1][0] if k + 1 < len(accepted) else n
        ends = ((a, -1, previous, e[0], (e[1] - e[0] - delta[0]) / dt),
                (b - 1, 1, following, e[-1], (e[-1] - e[-2] + delta[-1]) / dt))
        for edge, step, limit, e0, e1 in ends:
            # The fade stops at the next flight; the clip's own end only cuts it short (a fade
            # squeezed into the last support frames would put its whole change into them).
            span = int(support_taper_frames) if limit in (-1, n) else min(int(support_taper_frames), abs(limit - edge))
            if span < 1:
                continue
            frames = edge + step * np.arange(1, span + 1)
            frames = frames[(frames >= 0) & (frames < n)]
            h = ((frames - edge) * dt)[:, None]
            v = np.abs(frames - edge) / span
            window = 1.0 - v ** 3 * (v * (6.0 * v - 15.0) + 10.0)
            correction[frames] += (e0 + e1 * h) * window[:, None]
    return root + correction, accepted
