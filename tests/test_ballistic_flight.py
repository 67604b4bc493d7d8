"""Ballistic flight phases (issue 10, running): the low-pass smears take-off and landing into flight.

Analytic case: a centre of mass hopping with half-sine ground forces in support and exact
ballistic flights (``c'' = -g``), plus an internal motion (the centre of mass relative to the
root swinging). The documented 6 Hz filter alone makes the flying body accelerate at g plus a
tenth of g or more (the ringing of the force step); after :func:`ballistic_flights` the
interior of every flight falls at g to rounding, the support frames are untouched, and a run
without contact whose unfiltered data are supported (a missed contact in a walk) is left alone.
On CMU 01_01 (hops) the share of ``infeasible`` frames drops from 12 % to about 3 %.
"""

from __future__ import annotations

import numpy as np
import pytest

from torquelimits.dynamics.flight import ballistic_flights, flight_runs
from torquelimits.dynamics.kinematics import lowpass, position_derivatives

G = 9.81
RATE = 120.0


def hops(n_hops: int = 4, support: float = 0.25, flight: float = 0.3, force: str = "box"):
    """Centre of mass (T, 3) of periodic hops, and the flight mask.

    Support turns the landing speed -v0 into the take-off speed v0; flight: ``c'' = -g``.
    ``force="box"``: a constant ground force (about 2.2 body weights for the defaults), which
    steps at touch-down and take-off, as landing impacts do; ``"half_sine"``: ``A sin(pi t /
    support)``, rising from zero, as in running. Both in closed form.
    """
    v0 = G * flight / 2.0  # take-off speed of a flight lasting `flight` s
    period = support + flight
    t = np.arange(int(round((n_hops * period + support) * RATE))) / RATE
    phase = np.mod(t, period)
    in_flight = phase >= support
    s = phase - support
    if force == "box":
        push = 2.0 * v0 / support + G  # ground force / mass in support
        stance = -v0 * phase + 0.5 * (push - G) * phase ** 2
    else:  # the impulse A * 2 support / pi equals 2 v0 + g support
        amplitude = np.pi * (2.0 * v0 + G * support) / (2.0 * support)
        w = np.pi / support
        stance = -v0 * phase + amplitude / w * phase - amplitude / w ** 2 * np.sin(w * phase) - 0.5 * G * phase ** 2
    z = np.where(in_flight, v0 * s - 0.5 * G * s ** 2, stance)
    return t, np.column_stack([1.5 * t, np.zeros_like(t), 1.0 + z]), in_flight


def _filtered_hops():
    t, com, in_flight = hops()
    offset = np.column_stack([0.03 * np.sin(2 * np.pi * 2.0 * t), 0.01 * np.cos(2 * np.pi * 1.5 * t),
                              0.02 * np.sin(2 * np.pi * 2.5 * t)])  # centre of mass minus root
    raw_root = com - offset
    root = lowpass(raw_root, RATE, 6.0)
    _, before = position_derivatives(root + offset, RATE)
    return com, offset, raw_root, root, before, in_flight


def _beyond(mask, frames):
    """Frames farther than ``frames`` from any True of ``mask``."""
    return np.convolve(mask.astype(float), np.ones(2 * frames + 1), mode="same") == 0


def test_flight_interiors_become_ballistic_and_support_is_untouched():
    com, offset, raw_root, root, before, in_flight = _filtered_hops()
    blend, taper = 10, 20  # half a period (the default before real runs) and one period of the 6 Hz cutoff at 120 Hz
    interior = np.zeros_like(in_flight)
    for a, b in flight_runs(in_flight, 3):
        interior[a + blend + 1:b - blend - 1] = True  # beyond the blend and its stencil
    assert np.abs(before[interior, 2] + G).max() > 0.05 * G  # the filter's ringing (the test can fail)
    corrected, flights = ballistic_flights(root, raw_root, offset, in_flight, RATE, G, min_frames=5,
                                           taper_frames=blend, gravity_rtol=0.3, support_taper_frames=taper)
    assert len(flights) == len(flight_runs(in_flight, 5)) >= 3
    _, after = position_derivatives(corrected + offset, RATE)
    np.testing.assert_allclose(after[interior], np.tile([0.0, 0.0, -G], (interior.sum(), 1)), atol=1e-6)
    far = _beyond(in_flight, taper)
    np.testing.assert_array_equal(corrected[far], root[far])
    # The blend frames keep part of the smear but never more than the filter gave.
    assert np.abs(after[in_flight, 2] + G).max() <= np.abs(before[in_flight, 2] + G).max() + 1e-9
    assert after[~in_flight, 2].min() > -G  # support still pushes


def test_fully_ballistic_flights_move_the_smear_into_support():
    com, offset, raw_root, root, before, in_flight = _filtered_hops()
    _, truth = position_derivatives(com, RATE)
    corrected, _ = ballistic_flights(root, raw_root, offset, in_flight, RATE, G, 5, taper_frames=0,
                                     gravity_rtol=0.3, support_taper_frames=20)
    _, after = position_derivatives(corrected + offset, RATE)
    assert np.abs(after[in_flight, 2] + G).max() < 0.01 * G < 0.5 * G < np.abs(before[in_flight, 2] + G).max()
    # ... at a price in support: the push (truly 1.2 g above gravity) overshoots (docs/decisions.md).
    assert after[~in_flight, 2].max() > 1.4 * truth[~in_flight, 2].max()


def test_running_support_keeps_its_force_at_the_default_settings():
    """Running-like hops: a half-sine ground force (a smooth rise, as in running; the box above is
    the worst case, a force step) and 0.18 s flights. With the schema's defaults (fully
    ballistic flights) every flight frame falls at g, the support peak stays within 3 % of the
    true one and the support is closer to the truth than the low-pass alone; the former
    half-period blend leaves the flight edges off g (docs/decisions.md, "Running")."""
    from torquelimits.dynamics.shard import DynamicsSettings

    settings = DynamicsSettings.from_config({})
    t, com, in_flight = hops(n_hops=5, support=0.2, flight=0.18, force="half_sine")
    offset = np.column_stack([0.03 * np.sin(2 * np.pi * 2.6 * t), 0 * t, 0.02 * np.sin(2 * np.pi * 2.6 * t)])
    root = lowpass(com - offset, RATE, settings.cutoff_hz)
    inner = np.zeros_like(in_flight)
    inner[30:-30] = True  # away from the clip's ends, where the low-pass has no data
    _, truth = position_derivatives(com, RATE)
    _, before = position_derivatives(root + offset, RATE)

    def corrected(blend_periods):
        frames = int(round(blend_periods * RATE / settings.cutoff_hz))
        taper = int(round(settings.flight_taper_periods * RATE / settings.cutoff_hz))
        fixed, _ = ballistic_flights(root, com - offset, offset, in_flight, RATE, G, 5, frames,
                                     settings.flight_gravity_rtol, taper)
        return position_derivatives(fixed + offset, RATE)[1]

    after = corrected(settings.flight_blend_periods)
    support_frames = ~in_flight & inner
    stencil = in_flight & np.roll(in_flight, 1) & np.roll(in_flight, -1)  # the differences stay in flight
    np.testing.assert_allclose(after[stencil & inner, 2], -G, atol=1e-6)
    assert abs((after[support_frames, 2].max() + G) / (truth[support_frames, 2].max() + G) - 1.0) < 0.03
    error = lambda a: np.sqrt(np.mean((a[support_frames, 2] - truth[support_frames, 2]) ** 2))  # noqa: E731
    assert error(after) < error(before)
    off_g = lambda a: np.mean(np.abs(a[stencil & inner, 2] + G) > 0.1 * G)  # noqa: E731
    assert off_g(before) > 0.05 and off_g(corrected(0.5)) > 0.05 and off_g(after) == 0.0


def test_a_flight_ending_at_the_clip_end_leaves_its_last_support_frames_alone():
    """The fade of a flight's correction is cut short by the clip's end, never squeezed into
    the support frames left there (it had put 0.76 g into the last three frames)."""
    _, com, in_flight = hops()
    a, b = flight_runs(in_flight, 3)[-1]
    com, in_flight = com[:b + 3], in_flight[:b + 3]
    root = lowpass(com, RATE, 6.0)
    corrected, flights = ballistic_flights(root, com, np.zeros_like(com), in_flight, RATE, G, 5, taper_frames=0,
                                           gravity_rtol=0.3, support_taper_frames=20)
    assert flights[-1] == (a, b)
    _, before = position_derivatives(root, RATE)
    _, after = position_derivatives(corrected, RATE)
    assert np.abs(after[b:, 2] - before[b:, 2]).max() < 0.1 * G


def test_supported_runs_without_contact_are_not_flights():
    t = np.arange(240) / RATE
    com = np.column_stack([1.2 * t, 0 * t, 1.0 + 0.02 * np.sin(2 * np.pi * t)])  # a walk: about 1 g support
    gap = (t > 0.8) & (t < 0.95)
    root = lowpass(com, RATE, 6.0)
    corrected, flights = ballistic_flights(root, com, np.zeros_like(com), gap, RATE, G, min_frames=5,
                                           taper_frames=6, gravity_rtol=0.3, support_taper_frames=12)
    assert flights == [] and np.array_equal(corrected, root)
    # Too short a run is not touched either, whatever it looks like.
    _, hop, in_flight = hops()
    short = in_flight & (np.cumsum(np.diff(np.concatenate([[0], in_flight.astype(int)])) == 1) == 1)
    short &= np.cumsum(short) <= 3
    assert ballistic_flights(hop, hop, np.zeros_like(hop), short, RATE, G, 5, 6, 0.3, 12)[1] == []


@pytest.mark.slow
def test_cmu_hops_flight_frames_are_feasible(shared_dir):
    from torquelimits.body.subjects import SubjectInfo, build_subject_model
    from torquelimits.dynamics.shard import DynamicsSettings, clip_dynamics
    from torquelimits.ingest.corpus import read_clip
    from tests.conftest import CMU_CORPUS

    path = shared_dir / "mocap" / "cmu" / "01_01.bvh"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    body, _ = build_subject_model("01", str(path), CMU_CORPUS, {"density": 985.0}, info=SubjectInfo())
    motion = read_clip(str(path), CMU_CORPUS, clip_id="01_01", subject="01")
    weight = body.total_mass * G
    figures = {}
    for ballistic in (False, True):
        result = clip_dynamics(motion, body, DynamicsSettings.from_config({"dynamics": {"ballistic_flight": ballistic}},
                                                                          threads=2))
        flight = ~result.active.any(axis=1)
        force = np.linalg.norm(result.root_wrench[flight, :3], axis=1) / weight
        figures[ballistic] = (np.mean(result.status == "infeasible"), np.median(force))
    assert figures[False][0] > 0.1 and figures[False][1] > 0.1, figures  # the smeared flights
    assert figures[True][0] < 0.05 and figures[True][1] < 1e-3, figures
