"""Settling against the set-point: offsets are reported, not counted as settled; end-of-segment offsets."""

import numpy as np
import pytest

from autoctl.analysis.settling import measure_settling_time, setpoint_offsets, setpoint_settling_time, settling_time
from autoctl.errors import ScenarioError
from autoctl.simulation.scenario import Scenario, ScenarioSegment


def _lag(final, tau=1.0):
    def probe(horizon):
        t = np.arange(0.0, horizon + 1e-9, 0.05)
        return t, final * (1 - np.exp(-t / tau))
    return probe


def test_a_response_levelling_off_short_of_the_setpoint_is_an_offset_not_settled():
    t, y = _lag(0.085)(40.0)  # levels off at 0.085 against a set-point of 0.1: 15 % of the step
    assert settling_time(t, y, 0.1).settled_s is not None  # the paper's final-level rule calls it settled
    assert setpoint_settling_time(t, y, 0.1, 0.1).settled_s is None
    with pytest.raises(ScenarioError, match=r"levels off at 0\.085 against the set-point 0\.1 .*offset of 15\.0 % of "
                                            r"the step.*after 100 min"):
        measure_settling_time(_lag(0.085), 0.1, rule="setpoint", initial_horizon_s=10.0, max_horizon_s=100.0,
                              time_unit="min")


def test_a_response_reaching_the_setpoint_settles_when_it_enters_the_band():
    ev = measure_settling_time(_lag(0.1), 0.1, rule="setpoint", initial_horizon_s=5.0, max_horizon_s=100.0)
    # |y - r| = 0.1 exp(-t) <= 2 % of 0.1 from t = ln 50 = 3.91 on.
    assert ev.rule == "setpoint" and ev.settled_s == pytest.approx(np.log(50.0), abs=0.05)
    assert ev.target == pytest.approx(0.1)


def test_setpoint_rule_names_the_setting_to_raise_when_still_moving():
    with pytest.raises(ScenarioError, match=r"Raise the window \(--max-horizon\)"):
        measure_settling_time(_lag(0.1, tau=30.0), 0.1, rule="setpoint", initial_horizon_s=5.0, max_horizon_s=20.0,
                              raise_hint="--max-horizon")


class _Result:
    cv_names = ("a", "b")

    def __init__(self):
        self.t = np.arange(0.0, 4.0, 0.5)
        self.r_n = np.zeros((8, 2))
        self.r_n[:4, 0] = 0.1
        self.y_n = np.zeros((8, 2))
        self.y_n[:4, 0] = 0.099  # 1 % short at the end of the +step segment
        self.y_n[4:, 1] = 0.003  # b sits 3 % off in the second segment


def test_end_of_segment_offsets_are_max_over_cvs_and_segments():
    sc = Scenario(duration_s=4.0, segments=[ScenarioSegment(label="a +", start_s=0, end_s=2, channel="a", offset_n=0.1),
                                            ScenarioSegment(label="a 0", start_s=2, end_s=4, channel="a")])
    out = setpoint_offsets(_Result(), sc)
    assert out["max"] == pytest.approx(0.03)
    first = [r for r in out["per_segment"] if r["label"] == "a +" and r["cv"] == "a"][0]
    assert first["offset"] == pytest.approx(0.01)
