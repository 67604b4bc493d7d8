"""Ballistic flights: the centre of mass of a clip with flights, refitted with the flights at g.

Analytic case: a centre of mass hopping with a known ground force in support (a box, which
steps at the events as a landing impact does, or a half sine, which rises from zero as running
does) and exact ballistic flights (``c'' = -g``), at 30, 60 and 120 Hz. The documented 6 Hz
filter alone smears the support into the flights and rings; after
:func:`ballistic_smoothing` every flight frame falls at g to rounding, the support keeps the
data's impulse, and its peak stays near the true one.
"""

from __future__ import annotations

import numpy as np
import pytest

from torquelimits.dynamics.flight import (PENALTY_ORDER, accepted_flights, ballistic_smoothing, flight_runs,
                                         smoothing_weight)
from torquelimits.dynamics.kinematics import lowpass, position_derivatives
from torquelimits.dynamics.shard import DynamicsSettings

G = 9.81
RATES = (30.0, 60.0, 120.0)


def hops(rate: float, n_hops: int = 5, support: float = 0.25, flight: float = 0.3, force: str = "box"):
    """Time, centre of mass (T, 3) of periodic hops, and the flight mask, sampled at ``rate`` Hz.

    Support turns the landing speed -v0 into the take-off speed v0; flight: ``c'' = -g``.
    ``force="box"``: a constant ground force (about 2.2 body weights for the defaults), which
    steps at touch-down and take-off; ``"half_sine"``: ``A sin(pi t / support)``, rising from
    zero, as in running. Both in closed form.
    """
    v0 = G * flight / 2.0  # take-off speed of a flight lasting `flight` s
    period = support + flight
    t = np.arange(int(round((n_hops * period + support) * rate))) / rate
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


def _support_figures(rate: float, force: str, cutoff: float = 6.0):
    """(flight error max |a_z + g|, support peak ratio, support rms error, the low-pass's rms error),
    the smoother at ``cutoff`` Hz against the 6 Hz low-pass."""
    support, flight = (0.2, 0.18) if force == "half_sine" else (0.25, 0.3)
    t, com, in_flight = hops(rate, support=support, flight=flight, force=force)
    flights = accepted_flights(com[:, 2], in_flight, rate, G, 3, 0.3)
    assert flights == flight_runs(in_flight, 3)  # every true flight is accepted
    smooth = ballistic_smoothing(com, flights, rate, cutoff, G)
    _, after = position_derivatives(smooth, rate)
    _, truth = position_derivatives(com, rate)
    _, filtered = position_derivatives(lowpass(com, rate, 6.0), rate)
    inner = (t > 0.25) & (t < t[-1] - 0.25)  # away from the clip's ends
    stance = ~in_flight & inner
    rms = lambda a: float(np.sqrt(np.mean((a[stance, 2] - truth[stance, 2]) ** 2)))  # noqa: E731
    peak = (after[stance, 2].max() + G) / (truth[stance, 2].max() + G)
    return float(np.abs(after[in_flight & inner, 2] + G).max()), float(peak), rms(after), rms(filtered)


@pytest.mark.parametrize("rate", RATES)
def test_running_like_support_keeps_its_peak_at_every_rate(rate):
    """Half-sine support (0.2 s) and 0.18 s flights: every flight frame at g and the support peak
    within 3 % of the truth (measured 0.983, 0.998, 1.000 at 30, 60, 120 Hz); the support's rms
    error is below the low-pass's at 60 and 120 Hz and within 15 % of it at 30 Hz, where a
    stance is 6 frames."""
    flight_error, peak, rms, rms_filtered = _support_figures(rate, "half_sine")
    assert flight_error < 1e-6
    assert abs(peak - 1.0) < 0.03, peak
    assert rms < (rms_filtered if rate >= 60.0 else 1.15 * rms_filtered)


@pytest.mark.parametrize("rate", RATES)
def test_a_force_step_overshoots_by_less_than_half(rate):
    """The box push (a force step at both events, the worst case for any smoother): the flights
    are exact; the support's peak rings 26-47 % above the true one (at the default 4 Hz
    1.26-1.29, at 6 Hz 1.31-1.47; the correction faded into support before gave 1.31 at 120
    Hz), a known limit (docs/decisions.md, "Flights and touch-down")."""
    for cutoff in (6.0, DynamicsSettings.from_config({}).flight_cutoff_hz):
        flight_error, peak, _, _ = _support_figures(rate, "box", cutoff)
        assert flight_error < 1e-6
        assert 1.0 < peak < 1.5, (cutoff, peak)


@pytest.mark.parametrize("rate", RATES)
def test_the_default_flight_cutoff_keeps_a_running_stance(rate):
    """At the default ``dynamics.flight_cutoff_hz`` (4 Hz) a 0.2 s half-sine stance peaks at
    0.94-0.96 of the truth (6 Hz: 0.98-1.00), the price of rejecting the body model's
    centre-of-mass noise on real runs (docs/decisions.md, "Flights and touch-down")."""
    cutoff = DynamicsSettings.from_config({}).flight_cutoff_hz
    flight_error, peak, _, _ = _support_figures(rate, "half_sine", cutoff)
    assert flight_error < 1e-6
    assert 0.93 < peak < 1.0, peak


def test_the_smoother_has_the_filter_response():
    """Without flights the smoother is a zero-phase low-pass with gain 1/sqrt(2) at the cutoff
    and ``1 / (1 + lam (2 sin(pi f / fs))^6)`` elsewhere; a parabola passes unchanged."""
    rate, cutoff = 120.0, 6.0
    t = np.arange(2400) / rate
    inner = slice(600, 1800)
    lam = smoothing_weight(rate, cutoff, PENALTY_ORDER)
    for frequency in (1.0, cutoff, 12.0, 20.0):
        x = np.sin(2 * np.pi * frequency * t)
        y = ballistic_smoothing(np.column_stack([x, x, x]), [], rate, cutoff, G)[:, 0]
        gain = 1.0 / (1.0 + lam * (2 * np.sin(np.pi * frequency / rate)) ** (2 * PENALTY_ORDER))
        assert np.sqrt(np.mean(y[inner] ** 2) / np.mean(x[inner] ** 2)) == pytest.approx(gain, abs=2e-3)
        assert np.corrcoef(x[inner], y[inner])[0, 1] > 0.999  # no phase lag
    assert gain < 0.01
    assert 1.0 / (1.0 + lam * (2 * np.sin(np.pi * cutoff / rate)) ** 6) == pytest.approx(2 ** -0.5)
    parabola = np.column_stack([t, t ** 2, 1.0 - 0.5 * G * t ** 2])
    np.testing.assert_allclose(ballistic_smoothing(parabola, [], rate, cutoff, G), parabola, atol=1e-7)


def test_a_flight_at_the_clip_end_stays_bounded():
    """A clip that ends a few frames into a flight or after a touch-down: the last frames stay
    within 2.5 g of the truth (the low-pass alone: up to 1.4 g; the correction faded into the
    last support frames before had put 95 m/s^2 into a real run's)."""
    rate = 120.0
    _, com, in_flight = hops(rate)
    a, b = flight_runs(in_flight, 3)[-1]
    for stop in (a + 2, a + 6, b + 2, b + 6):
        part, mask = com[:stop], in_flight[:stop]
        flights = accepted_flights(part[:, 2], mask, rate, G, 3, 0.3) if stop > a + 3 else [(a, stop)]
        _, after = position_derivatives(ballistic_smoothing(part, flights, rate, 6.0, G), rate)
        _, truth = position_derivatives(part, rate)
        assert np.abs(after[-3:, 2] - truth[-3:, 2]).max() < 2.5 * G


def test_supported_runs_without_contact_are_not_flights():
    rate = 120.0
    t = np.arange(240) / rate
    com = np.column_stack([1.2 * t, 0 * t, 1.0 + 0.02 * np.sin(2 * np.pi * t)])  # a walk: about 1 g support
    gap = (t > 0.8) & (t < 0.95)
    assert accepted_flights(com[:, 2], gap, rate, G, 5, 0.3) == []
    # Too short a run is not a flight either, whatever it looks like.
    _, hop, in_flight = hops(rate)
    short = in_flight & (np.cumsum(np.diff(np.concatenate([[0], in_flight.astype(int)])) == 1) == 1)
    short &= np.cumsum(short) <= 3
    assert accepted_flights(hop[:, 2], short, rate, G, 5, 0.3) == []


@pytest.mark.slow
def test_cmu_hops_flight_frames_are_feasible(shared_dir):
    from torquelimits.body.subjects import SubjectInfo, build_subject_model
    from torquelimits.dynamics.shard import clip_dynamics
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
