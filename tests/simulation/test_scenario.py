"""Scenarios: the paper's step-test generator, the exogenous signals on the grid, the plant checks."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from autoctl.errors import SpecError
from autoctl.plant.normalized import NormalizedPlant
from autoctl.simulation import Scenario, ScenarioEvent, step_test_scenario
from autoctl.simulation.scenario import exogenous_signals

DT = 0.25


def event(time_s, signal, channel, value_n):
    return ScenarioEvent(time_s=time_s, signal=signal, channel=channel, value_n=value_n)


@pytest.mark.parametrize(("which", "n_segments", "channels"), [
    ("gas_preheater", 16, ["P", "T", "m_in", "T_in"]),
    ("quadruple_tank", 8, ["y1", "y2"]),
])
def test_step_test_scenario_follows_the_paper(which, n_segments, channels, gas_plant, tank_plant):
    plant = gas_plant if which == "gas_preheater" else tank_plant
    sc = step_test_scenario(plant, 100.0)
    assert len(sc.segments) == len(sc.events) == n_segments
    assert sc.t_block_s == 100.0 and sc.duration_s == 100.0 * n_segments
    nominal = {c.name: c.nominal_n for c in plant.channels}
    for i, (ev, seg) in enumerate(zip(sc.events, sc.segments)):
        channel = channels[i // 4]
        offset = (0.1, 0.0, -0.1, 0.0)[i % 4]
        signal = "setpoint" if channel in [c.name for c in plant.cvs] else "disturbance"
        assert (ev.signal, ev.channel, seg.channel) == (signal, channel, channel)
        assert ev.value_n == pytest.approx(nominal[channel] + offset, abs=1e-15)
        assert seg.offset_n == offset
        assert ev.time_s == seg.start_s == 100.0 * i and seg.end_s == seg.start_s + 100.0
        assert (ev.time_s / DT).is_integer()
    assert [s.label for s in sc.segments[:4]] == [f"{channels[0]} +0.1", f"{channels[0]} nominal",
                                                  f"{channels[0]} -0.1", f"{channels[0]} nominal"]
    sc.check_against(plant, DT)


def test_step_test_scenario_rounds_the_block_up_to_the_grid(gas_plant):
    sc = step_test_scenario(gas_plant, 10.1)
    assert sc.t_block_s == 10.25
    assert all((e.time_s / DT).is_integer() for e in sc.events)
    assert step_test_scenario(gas_plant, 10.0).t_block_s == 10.0  # already on the grid: unchanged


def test_step_test_scenario_options(gas_plant):
    def stepped(**options):
        return [e.channel for e in step_test_scenario(gas_plant, 5.0, **options).events[::4]]

    assert stepped(include_disturbances=False) == ["P", "T"]
    assert stepped(include_setpoints=False) == ["m_in", "T_in"]
    sc = step_test_scenario(gas_plant, 5.0, step_n=0.05, settling_times_s={"P": 2.5, "T": 5.0})
    assert {round(e.value_n - 0.5, 12) for e in sc.events} == {0.05, 0.0, -0.05}
    assert sc.settling_times_s == {"P": 2.5, "T": 5.0}


def test_step_test_scenario_needs_a_channel(gas_plant):
    with pytest.raises(SpecError) as info:
        step_test_scenario(gas_plant, 5.0, include_setpoints=False, include_disturbances=False)
    assert info.value.field == "scenario"


def test_exogenous_signals_hold_each_event_from_its_instant(gas_plant):
    sc = Scenario(duration_s=5.0, events=[event(1.0, "setpoint", "P", 0.6), event(2.5, "disturbance", "T_in", 0.3),
                                          event(3.0, "setpoint", "P", 0.45), event(4.0, "mv", "Q", 0.8)])
    sig = exogenous_signals(sc, NormalizedPlant(gas_plant), DT)
    t = sig["t"]
    np.testing.assert_array_equal(t, np.arange(20) * DT)
    np.testing.assert_array_equal(sig["r_n"][:, 0], np.select([t < 1.0, t < 3.0], [0.5, 0.6], 0.45))
    np.testing.assert_array_equal(sig["r_n"][:, 1], 0.5)
    np.testing.assert_array_equal(sig["d_n"][:, 1], np.where(t < 2.5, 0.5, 0.3))
    np.testing.assert_array_equal(sig["d_n"][:, 0], 0.5)
    q_nom = gas_plant.mvs[1].nominal_n
    np.testing.assert_array_equal(sig["u_manual_n"][:, 1], np.where(t < 4.0, q_nom, 0.8))


def test_events_are_ordered_by_time_whatever_the_list_order(gas_plant):
    events = [event(3.0, "setpoint", "P", 0.45), event(1.0, "setpoint", "P", 0.6)]
    sig = exogenous_signals(Scenario(duration_s=5.0, events=events), NormalizedPlant(gas_plant), DT)
    assert sig["r_n"][8, 0] == 0.6 and sig["r_n"][12, 0] == 0.45


@pytest.mark.parametrize(("bad_event", "field", "words"), [
    (event(0.0, "setpoint", "pressure", 0.6), "events[1].channel", "'pressure' is not a setpoint channel"),
    (event(0.0, "setpoint", "m_in", 0.6), "events[1].channel", "'m_in' is not a setpoint channel"),  # wrong role
    (event(0.0, "disturbance", "P", 0.6), "events[1].channel", "'P' is not a disturbance channel"),
    (event(0.0, "mv", "T", 0.6), "events[1].channel", "'T' is not a mv channel"),
    (event(0.0, "disturbance", "m_in", 1.2), "events[1].value_n", "outside the range of m_in"),
    (event(0.0, "setpoint", "T", -0.1), "events[1].value_n", "outside the range of T"),
    (event(0.0, "mv", "Q", 1.01), "events[1].value_n", "outside the range of Q"),
    (event(0.3, "setpoint", "P", 0.6), "events[1].time_s", "not on the 0.25 s control grid"),
])
def test_check_against_rejects_with_a_spec_error_naming_the_field(bad_event, field, words, gas_plant):
    sc = Scenario(duration_s=10.0, events=[event(0.0, "setpoint", "P", 0.6), bad_event])
    with pytest.raises(SpecError) as info:
        sc.check_against(gas_plant, DT)
    assert info.value.field == field
    assert words in str(info.value)


def test_check_against_accepts_the_ends_of_a_range(gas_plant):
    Scenario(duration_s=10.0, events=[event(0.0, "mv", "Q", 1.0), event(0.0, "disturbance", "m_in", 0.0),
                                      event(0.0, "setpoint", "T", 1.0)]).check_against(gas_plant, DT)


@pytest.mark.parametrize("kwargs", [
    {"duration_s": 0.0},
    {"duration_s": 10.0, "events": [{"time_s": 10.0, "signal": "setpoint", "channel": "P", "value_n": 0.6}]},
    {"duration_s": 10.0, "events": [{"time_s": -1.0, "signal": "setpoint", "channel": "P", "value_n": 0.6}]},
    {"duration_s": 10.0, "events": [{"time_s": 1.0, "signal": "output", "channel": "P", "value_n": 0.6}]},
    {"duration_s": 10.0, "events": [{"time_s": 1.0, "signal": "setpoint", "channel": "P", "value_n": float("inf")}]},
    {"duration_s": 10.0, "unknown": 1},
])
def test_malformed_scenarios_are_rejected_when_built(kwargs):
    with pytest.raises(ValidationError):
        Scenario(**kwargs)


def test_scenario_round_trips_through_json(gas_plant):
    sc = step_test_scenario(gas_plant, 12.0, settling_times_s={"P": 3.0})
    assert Scenario.model_validate_json(sc.model_dump_json()) == sc
    assert sc.n_steps(DT) == 16 * 48


def test_a_duration_off_the_control_grid_is_refused(gas_plant):
    with pytest.raises(SpecError) as info:
        Scenario(duration_s=10.1).check_against(gas_plant, 0.25)
    assert info.value.field == "duration_s"
    Scenario(duration_s=10.25).check_against(gas_plant, 0.25)
