"""Departure-then-settle detection on synthetic responses with known settling instants."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autoctl.analysis.settling import measure_settling_time, settling_time
from autoctl.errors import ScenarioError

DT = 0.25
STEP = 0.1
BAND = 0.02 * STEP


def grid(horizon_s: float) -> np.ndarray:
    return np.arange(0.0, horizon_s + DT / 2, DT)


def first_order(tau_s: float, y0: float = 0.5):
    return lambda t: y0 + STEP * (1 - np.exp(-t / tau_s))


def underdamped(zeta: float = 0.2, wn: float = 0.5, y0: float = 0.5):
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    return lambda t: y0 + STEP * (1 - np.exp(-zeta * wn * t) * np.sin(wd * t + phi) / math.sqrt(1 - zeta**2))


def brute_force_settling(t, y, final) -> float:
    """Latest sample outside the band, plus one."""
    outside = [k for k in range(len(t)) if abs(y[k] - final) > BAND]
    return t[outside[-1] + 1]


def probe_of(response):
    calls = []

    def probe(horizon_s):
        calls.append(horizon_s)
        t = grid(horizon_s)
        return t, response(t)

    probe.calls = calls
    return probe


# ---------------------------------------------------------------------- settling_time
def test_first_order_response():
    tau = 10.0
    t = grid(400.0)
    event = settling_time(t, first_order(tau)(t), STEP)

    assert event.band == pytest.approx(BAND)
    # Departs once it has moved 2 % of the step: t = -tau ln(0.98); settles within 2 %: t = tau ln 50.
    assert event.departed_s == pytest.approx(-tau * math.log(0.98), abs=DT)
    assert event.settled_s == pytest.approx(tau * math.log(50), abs=DT)
    assert event.final_level == pytest.approx(0.6)
    assert event.horizon_s == 400.0


def test_response_with_overshoot_settles_after_its_last_excursion():
    t = grid(200.0)
    y = underdamped()(t)
    assert y.max() > 0.5 + 1.5 * STEP  # a real overshoot
    event = settling_time(t, y, STEP)

    assert event.settled_s == brute_force_settling(t, y, y[-1])
    # Roughly the envelope's 2 % time, -ln(0.02 sqrt(1 - zeta^2)) / (zeta wn), not the first crossing.
    assert event.settled_s == pytest.approx(-math.log(0.02 * math.sqrt(1 - 0.04)) / 0.1, rel=0.15)
    first_entry = t[np.argmax(np.abs(y - y[-1]) <= BAND)]
    assert event.settled_s > first_entry + 10


def test_a_response_that_never_departs():
    t = grid(100.0)
    event = settling_time(t, np.full_like(t, 0.5) + 0.5 * BAND * np.sin(t), STEP)
    assert event.departed_s is None and event.settled_s is None


def test_a_non_finite_response_never_settles():
    t = grid(10.0)
    y = first_order(1.0)(t)
    y[-5:] = np.inf
    event = settling_time(t, y, STEP)
    assert event.settled_s is None and math.isnan(event.final_level)


def test_a_negative_step_is_measured_by_its_size():
    tau = 4.0
    t = grid(200.0)
    y = 0.5 - STEP * (1 - np.exp(-t / tau))
    event = settling_time(t, y, -STEP)
    assert event.settled_s == pytest.approx(tau * math.log(50), abs=DT)


# ---------------------------------------------------------------------- measure_settling_time
def test_measurement_grows_the_window_until_the_event_is_confirmed():
    tau = 100.0  # settles at tau ln 50 ~ 391 s: confirmed only once it lies in the first half
    probe = probe_of(first_order(tau))
    event = measure_settling_time(probe, STEP, initial_horizon_s=50.0, max_horizon_s=2000.0)

    assert probe.calls == [50.0, 100.0, 200.0, 400.0, 800.0]
    assert event.horizon_s == 800.0
    assert event.settled_s <= 400.0
    assert event.settled_s == pytest.approx(tau * math.log(0.1 / (BAND + 0.1 * math.exp(-800 / tau))), abs=DT)


def test_a_fast_response_is_confirmed_on_the_first_window():
    probe = probe_of(first_order(2.0))
    event = measure_settling_time(probe, STEP, initial_horizon_s=50.0)
    assert probe.calls == [50.0]
    assert event.settled_s == pytest.approx(2.0 * math.log(50), abs=DT)


def test_a_cv_that_never_departs_is_a_scenario_error():
    probe = probe_of(lambda t: np.full_like(t, 0.5))
    with pytest.raises(ScenarioError, match=r"T does not respond to a \+0\.1 set-point step within 400 s"):
        measure_settling_time(probe, STEP, channel="T", max_horizon_s=400.0)
    # A slow CV may only leave the band on a longer window: the probe doubles before giving up.
    assert probe.calls == [50.0, 100.0, 200.0, 400.0]


def test_a_cv_that_never_settles_is_a_scenario_error():
    probe = probe_of(lambda t: 0.5 + STEP * np.sin(0.3 * t))  # sustained oscillation
    with pytest.raises(ScenarioError, match=r"P never settles within the maximum horizon of 1000 s .*still moving"):
        measure_settling_time(probe, STEP, channel="P", max_horizon_s=1000.0)
    assert probe.calls == [50.0, 100.0, 200.0, 400.0, 800.0, 1000.0]  # doubling, capped at the maximum


def test_a_slow_but_settling_cv_beyond_the_maximum_is_a_scenario_error():
    probe = probe_of(first_order(400.0))  # would settle at ~1565 s
    with pytest.raises(ScenarioError, match="never settles within the maximum horizon of 1000 s"):
        measure_settling_time(probe, STEP, max_horizon_s=1000.0)


def test_a_diverging_cv_is_a_scenario_error():
    probe = probe_of(lambda t: np.where(t < 40.0, 0.5 + STEP * np.expm1(t / 5.0), np.nan))  # blows up at 40 s
    with pytest.raises(ScenarioError, match="diverges"):
        measure_settling_time(probe, STEP, max_horizon_s=200.0)
