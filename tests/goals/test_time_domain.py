"""Time-domain goal figures on the engine agree with python-control on a linear loop.

The plant is the 1x1 lag of tests/support (G = 2 / (5 s + 1)); the PI is set in normalized units
and converted to physical ones for python-control (Kp_phys = Kp_n * g_y / g_u). Ours are measured
against the set-point, python-control's ``step_info`` against the final value: with integral action
the two coincide, and the engine's zero-order hold at dt = 0.02 s shifts times by about dt.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from autoctl.controller.spec import ControllerSpec
from autoctl.goals import DesignGoals
from autoctl.goals.time_domain import measure_time_domain, step_figures
from autoctl.plant.adapter import load_plant
from autoctl.simulation.engine import ClosedLoopEngine, EngineSettings
from autoctl.simulation.scenario import step_test_scenario
from support.plants import FIRST_ORDER_GAIN, FIRST_ORDER_TAU_S, write_first_order

DT = 0.02


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    return load_plant(write_first_order(tmp_path_factory.mktemp("lag")))


def _engine(plant, kp_n, ki_n, block=40.0, disturbances=False):
    spec = ControllerSpec.model_validate({
        "loops": [{"cv": "y", "mv": "u", "sign": 1}],
        "parameters": [{"name": "kp", "loop": 0, "kind": "kp", "initial": kp_n, "lower": 0.0, "upper": 100.0},
                       {"name": "ki", "loop": 0, "kind": "ki", "initial": ki_n, "lower": 0.0, "upper": 100.0}],
        "anti_windup": {"kind": "clamping"},
    })
    scenario = step_test_scenario(plant, block, include_disturbances=disturbances, dt_control_s=DT)
    return ClosedLoopEngine(plant, spec, scenario, EngineSettings(dt_control_s=DT))


def _physical(plant, value_n):
    return value_n * plant.cvs[0].normalization.gain / plant.mvs[0].normalization.gain


def _python_control_loop(plant, kp_n, ki_n):
    s = control.tf("s")
    G = FIRST_ORDER_GAIN / (FIRST_ORDER_TAU_S * s + 1)
    return control.feedback((_physical(plant, kp_n) + _physical(plant, ki_n) / s) * G, 1)


def _python_control_sampled_loop(plant, kp_n, ki_n):
    """The engine's loop exactly: zero-order-hold plant, ``u_k = Kp e_k + Ki dt sum_{j<k} e_j``."""
    G = control.c2d(control.tf([FIRST_ORDER_GAIN], [FIRST_ORDER_TAU_S, 1]), DT, "zoh")
    z = control.tf([1, 0], [1], DT)
    C = _physical(plant, kp_n) + _physical(plant, ki_n) * DT / (z - 1)
    return control.feedback(C * G, 1)


@pytest.mark.parametrize(("kp_n", "ki_n"), [(0.8, 1.2), (0.4, 0.2), (2.0, 0.4)])
def test_settling_rise_and_overshoot_match_step_info(plant, kp_n, ki_n):
    engine = _engine(plant, kp_n, ki_n)
    sim = engine.simulate()
    k0 = int(round(engine.scenario.segments[0].end_s / DT))  # the return step of segment 2 (not from t = 0)
    k1 = int(round(engine.scenario.segments[1].end_s / DT))
    ours = step_figures(sim.t[k0:k1], sim.y[k0:k1, 0], float(sim.r[k0 - 1, 0]), float(sim.r[k0, 0]), 2.0)
    sampled = control.step_info(_python_control_sampled_loop(plant, kp_n, ki_n), timepts=np.arange(0, 40, DT),
                                SettlingTimeThreshold=0.02)
    assert ours.settling_time == pytest.approx(sampled["SettlingTime"], abs=1.01 * DT)
    assert ours.rise_time == pytest.approx(sampled["RiseTime"], abs=1.01 * DT)
    assert ours.overshoot_percent == pytest.approx(sampled["Overshoot"], abs=1e-3)  # RK4 vs exact hold
    # The continuous loop differs by the sampling (hold and the integrator's one-interval lag).
    info = control.step_info(_python_control_loop(plant, kp_n, ki_n), timepts=np.arange(0, 40, DT / 10),
                             SettlingTimeThreshold=0.02)
    assert ours.settling_time == pytest.approx(info["SettlingTime"], abs=3 * DT + 0.03 * info["SettlingTime"])
    assert ours.rise_time == pytest.approx(info["RiseTime"], abs=3 * DT + 0.02 * info["RiseTime"])
    assert ours.overshoot_percent == pytest.approx(info["Overshoot"], abs=1.5)


def test_steady_state_error_matches_dcgain_without_integral_action(plant):
    kp_n = 0.8
    engine = _engine(plant, kp_n, 0.0)
    goals = DesignGoals(cvs={"y": {"steady_state_error_max_percent": 1.0}})
    (verdict,) = measure_time_domain(goals, engine.simulate(), engine.scenario, plant)
    s = control.tf("s")
    p_only = control.feedback(_physical(plant, kp_n) * FIRST_ORDER_GAIN / (FIRST_ORDER_TAU_S * s + 1), 1)
    expected = abs(1.0 - float(control.dcgain(p_only))) * 100
    assert verdict.measured == pytest.approx(expected, rel=1e-3)
    assert verdict.met is False and verdict.margin == pytest.approx(1.0 - expected, rel=1e-3)


def test_every_goal_kind_yields_a_verdict_with_its_unit(plant):
    engine = _engine(plant, 0.8, 1.2, disturbances=True)
    goals = DesignGoals.model_validate({
        "cvs": {"y": {"settling_time_max": 10, "settling_time_min": 0.5, "rise_time_max": 5,
                      "overshoot_max_percent": 30, "steady_state_error_max_percent": 1, "end_offset_max": 0.05,
                      "disturbances": {"w": {"peak_max": 1.0, "recovery_time_max": 30, "recovery_band": 0.02}}}},
        "mvs": {"u": {"rate_max": 1e3, "total_variation_max": 100}},
    })
    sim = engine.simulate()
    verdicts = {v.label: v for v in measure_time_domain(goals, sim, engine.scenario, plant)}
    assert set(verdicts) == {"y.settling_time_max", "y.settling_time_min", "y.rise_time_max",
                             "y.overshoot_max_percent", "y.steady_state_error_max_percent", "y.end_offset_max",
                             "y.disturbances.w.peak_max", "y.disturbances.w.recovery_time_max", "u.rate_max",
                             "u.total_variation_max"}
    assert all(v.met for v in verdicts.values()), [v.describe() for v in verdicts.values() if not v.met]
    assert verdicts["y.settling_time_max"].unit == "s" and verdicts["u.rate_max"].unit == "m/s"
    # Each verdict names the loop it was judged on: the simulation, i.e. the sampled loop at DT.
    assert {v.judged_on for v in verdicts.values()} == {f"sampled loop: the model simulated, the controller every {DT:g} s"}
    assert "[sampled loop" in verdicts["y.settling_time_max"].describe()
    du = np.abs(np.diff(sim.u[:, 0]))
    assert verdicts["u.rate_max"].measured == pytest.approx(du.max() / DT)
    assert verdicts["y.disturbances.w.peak_max"].measured > 0


def test_a_response_that_has_not_settled_is_missed_with_a_graded_slack(plant):
    slow = _engine(plant, 0.05, 0.002, block=10.0)  # far too slow to settle in a 10 s segment
    slower = _engine(plant, 0.02, 0.001, block=10.0)
    goals = DesignGoals(cvs={"y": {"settling_time_max": 8.0}})
    (a,) = measure_time_domain(goals, slow.simulate(), slow.scenario, plant)
    (b,) = measure_time_domain(goals, slower.simulate(), slower.scenario, plant)
    assert a.met is False and a.measured is None and "not settled" in a.note
    assert 0 < a.slack < b.slack  # further from settling, larger violation


def test_a_failed_run_misses_every_goal(plant):
    from dataclasses import replace

    engine = _engine(plant, 0.8, 1.2)
    sim = replace(engine.simulate(), failed=True, failure_reason="state x fell below 0")
    goals = DesignGoals(cvs={"y": {"settling_time_max": 8.0, "overshoot_max_percent": 5}}, mvs={"u": {"rate_max": 1}})
    verdicts = measure_time_domain(goals, sim, engine.scenario, plant)
    assert len(verdicts) == 3 and all(v.met is False and "run failed" in v.note for v in verdicts)
    assert all(v.judged_on.startswith("sampled loop") for v in verdicts)
    assert all(math.isclose(v.slack, 1000.0) for v in verdicts)
