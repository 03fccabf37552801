"""Structure prediction on the linear channel: its step figures agree with python-control, PI is found
where a PI can meet the targets, PID where only a PID can, and a lightly damped pair is detected."""

from __future__ import annotations

import numpy as np
import pytest

from autoctl.analysis import loop_targets as lt
from autoctl.analysis.linear import linearize
from autoctl.plant import load_plant
from tests.support.plants import write_state_space

control = pytest.importorskip("control")


def channel(tmp_path, A, B, C, name):
    return linearize(load_plant(write_state_space(tmp_path, A, B, C, u_half_range=5.0, name=name)))


def test_sampled_step_figures_match_python_control(tmp_path):
    lin = channel(tmp_path, [[-1.0, 0.0], [1.0, -0.2]], [[1.0], [0.0]], [[0.0, 1.0]], "second_order")
    dt, kp, ki = 0.05, 0.6, 0.15
    cand = lt.measure_candidate(lin, 0, 0, dt, lt.Candidate("pi", 1, kp, ki), lt.LoopTargets(settling_time_max=50.0),
                                horizon=60.0)
    P = control.c2d(control.ss(lin.A, lin.B, lin.C, np.zeros((1, 1))), dt, method="zoh")
    K = control.ss([[1.0]], [[dt]], [[ki]], [[kp]], dt)  # I[k+1] = I[k] + dt e[k]
    T = control.feedback(P * K, 1)
    info = control.step_info(T, timepts=np.arange(0, 60.0 + dt / 2, dt), SettlingTimeThreshold=0.02)
    # step_info settles against the final value, autoctl against the set-point: equal here (integral action).
    assert cand.figures["settling_time"] == pytest.approx(info["SettlingTime"], abs=dt)
    assert cand.figures["overshoot_percent"] == pytest.approx(info["Overshoot"], abs=1e-6)
    assert cand.figures["rise_time"] == pytest.approx(info["RiseTime"], abs=dt)


def test_a_pi_is_found_where_a_pi_can_meet_the_targets(tmp_path):
    lin = channel(tmp_path, [[-1.0]], [[1.0]], [[1.0]], "first_order")
    targets = lt.LoopTargets(settling_time_max=2.0, phase_margin_min_deg=60.0)
    pi, _ = lt.first_meeting(lin, 0, 0, 0.02, lt.pi_candidates(lin, 0, 0, 0.02, targets), targets)
    assert pi is not None and pi.figures["settling_time"] <= 2.0 and pi.figures["phase_margin_deg"] >= 60.0


def test_only_a_pid_meets_a_tight_settling_goal_on_a_second_order_lag(tmp_path):
    # 5 / ((s + 1)(s + 0.2)): a PI that settles within 3 s has too little phase; PID cancels the lags.
    lin = channel(tmp_path, [[-1.0, 0.0], [1.0, -0.2]], [[1.0], [0.0]], [[0.0, 1.0]], "second_order")
    targets = lt.LoopTargets(settling_time_max=3.0, phase_margin_min_deg=45.0)
    pi, tried = lt.first_meeting(lin, 0, 0, 0.05, lt.pi_candidates(lin, 0, 0, 0.05, targets), targets)
    assert pi is None and tried and all(c.missed for c in tried)
    pid, _ = lt.first_meeting(lin, 0, 0, 0.05, lt.pid_candidates(lin, 0, 0, 0.05, targets), targets)
    assert pid is not None and pid.kd > 0 and pid.figures["settling_time"] <= 3.0
    assert pid.figures["phase_margin_deg"] >= 45.0


def test_lightly_damped_pair_is_detected(tmp_path):
    light = channel(tmp_path, [[0.0, 1.0], [-1.0, -0.2]], [[0.0], [1.0]], [[1.0, 0.0]], "light")
    damped = channel(tmp_path, [[0.0, 1.0], [-1.0, -1.4]], [[0.0], [1.0]], [[1.0, 0.0]], "damped")
    zeta, wn = lt.lightly_damped_pair(light, 0, 0)
    assert zeta == pytest.approx(0.1) and wn == pytest.approx(1.0)
    assert lt.lightly_damped_pair(damped, 0, 0) is None


def test_where_no_rule_meets_the_targets_a_local_search_from_the_nearest_does(tmp_path):
    # 1.6 / (0.907 s^3 + 3.845 s^2 + 3.505 s - 1): an unstable pole and two lags (a goal-suite task).
    A = [[-4.23898102, -3.86455497, 1.10249155], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    lin = channel(tmp_path, A, [[1.0], [0.0], [0.0]], [[0.0, 0.0, 1.76372072]], "unstable_lags")
    targets, dt = lt.LoopTargets(settling_time_max=225.0, phase_margin_min_deg=49.4), 0.25
    rules, tried = lt.first_meeting(lin, 0, 0, dt, lt.pid_candidates(lin, 0, 0, dt, targets), targets)
    assert rules is None and all(lt.target_violation(c, targets) > 0 for c in tried)
    found, evaluations = lt.refined_meeting(lin, 0, 0, dt, tried, targets)
    assert found is not None and found.meets and 0 < evaluations <= lt.REFINE_EVALUATIONS
    assert found.figures["phase_margin_deg"] >= 49.4 and found.figures["settling_time"] <= 225.0
    assert lt.target_violation(found, targets) == 0.0 and "refined on the linearization" in found.origin
    # Targets no gain can meet (settle in a tenth of the unstable pole's time) leave it None, within the budget.
    hopeless = lt.LoopTargets(settling_time_max=0.05, phase_margin_min_deg=80.0)
    _, tried = lt.first_meeting(lin, 0, 0, dt, lt.pid_candidates(lin, 0, 0, dt, hopeless), hopeless)
    found, evaluations = lt.refined_meeting(lin, 0, 0, dt, tried, hopeless, max_evaluations=20)
    assert found is None and evaluations <= 21
