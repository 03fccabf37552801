"""Constrained LogEI: J among feasible points, least violation when nothing is feasible."""

from __future__ import annotations

import sys

import control
import numpy as np
import pytest

from autoctl.controller.spec import ControllerSpec
from autoctl.errors import UserInputError
from autoctl.goals import DesignGoals
from autoctl.goals.design_stage import tune_to_goals
from autoctl.goals.evaluation import GoalEvaluator
from autoctl.goals.frequency_domain import default_analyzer
from autoctl.plant.adapter import load_plant
from autoctl.simulation.engine import ClosedLoopEngine, EngineSettings
from autoctl.simulation.scenario import step_test_scenario
from autoctl.tuning import ParameterBox, TuningConfig, local_box, tune
from autoctl.tuning.constrained import choose_best, squash, tune_constrained
from support.plants import REPO

sys.path.insert(0, str(REPO / "bench"))
import goal_suite  # noqa: E402  (the bench's task writer)

BOX = ParameterBox(("a", "b"), (0.0, 0.0), (1.0, 1.0), (0.2, 0.2), (False, False))
SMALL = TuningConfig(n_mesh=4, n_bo_evaluations=10)


def _J(th):
    return (th[:, 0] - 0.8) ** 2 + (th[:, 1] - 0.5) ** 2 + 1e-3


def test_the_unconstrained_optimum_is_excluded_by_the_constraint():
    def objective(th):
        return _J(th), ((th[:, 0] - 0.5) / 0.5)[:, None]  # a <= 0.5

    result = tune_constrained(objective, BOX, SMALL, labels=["a_max"])
    free = tune(_J, BOX, SMALL)
    assert free.best_theta[0] > 0.5  # J alone goes past the bound
    assert result.feasible and result.best_theta[0] <= 0.5 and result.violations == {}
    assert result.best_J == min(r.J for r, s in zip(result.tuning.records, result.slacks) if s[0] <= 0)


def test_an_infeasible_set_reports_the_least_violating_point_and_by_how_much():
    def objective(th):
        return _J(th), np.column_stack([th[:, 0] + 1.0, (0.5 - th[:, 1]) / 0.5])  # a <= -1 never holds

    result = tune_constrained(objective, BOX, SMALL, labels=["impossible", "b_min"])
    assert not result.feasible and result.n_feasible == 0
    total = np.maximum(result.slacks, 0).sum(axis=1)
    assert total[result.best_index] == total.min()
    assert "impossible" in result.violations and result.violations["impossible"] >= 1.0


def test_same_seed_same_sequence_and_resume_replays_it():
    def objective(th):
        return _J(th), ((th[:, 0] - 0.5) / 0.5)[:, None]

    a = tune_constrained(objective, BOX, SMALL, labels=["a_max"])
    history = [{"theta": r.theta, "J": r.J, "constraints": list(s)}
               for r, s in zip(a.tuning.records[:9], a.slacks[:9])]
    b = tune_constrained(objective, BOX, SMALL, labels=["a_max"], history=history)
    assert [r.theta for r in a.tuning.records] == [r.theta for r in b.tuning.records]
    with pytest.raises(UserInputError, match="constraints"):
        tune_constrained(objective, BOX, SMALL, labels=["a_max"], history=[{"theta": (0.2, 0.2), "J": 1.0}])


def test_helpers():
    assert choose_best(np.array([1.0, 0.5, 2.0]), np.array([[0.1], [0.3], [-1.0]])) == (2, True)
    assert choose_best(np.array([1.0, 0.5]), np.array([[0.3], [0.3]])) == (1, False)
    assert squash(np.array([-3.0, 0.0, 1e9]))[1] == 0.0 and squash(np.array([1e9]))[0] == pytest.approx(np.log1p(1e3))


def test_a_batch_of_candidates_per_round_keeps_the_budget_the_constraint_and_the_sequence():
    """Constrained qLogEI (q = 3): the same number of evaluations, feasible best, repeatable."""
    def objective(th):
        return _J(th), ((th[:, 0] - 0.5) / 0.5)[:, None]  # a <= 0.5

    config = TuningConfig(n_mesh=4, n_bo_evaluations=9, q=3, mc_samples=64)
    a = tune_constrained(objective, BOX, config, labels=["a_max"])
    b = tune_constrained(objective, BOX, config, labels=["a_max"])
    assert len(a.tuning.records) == config.total_evaluations(2) and a.feasible and a.best_theta[0] <= 0.5
    assert [r.theta for r in a.tuning.records] == [r.theta for r in b.tuning.records]


def test_goal_tuning_meets_a_phase_margin_the_J_optimum_violates(tmp_path):
    """G = 2 / ((4 s + 1)(s + 1)): J alone tunes an aggressive loop (PM ~ 30 deg); PM >= 60 is asked."""
    s = control.tf("s")
    task = goal_suite.Task("pm_case", "second_order_stable", 2 / ((4 * s + 1) * (s + 1)), 2.0, 4.0,
                           {"cvs": {"y": {"phase_margin_min_deg": 60}}})
    plant = load_plant(goal_suite.write_model(task, tmp_path))
    dt = 0.05
    spec = ControllerSpec.model_validate({"loops": [{"cv": "y", "mv": "u", "sign": 1}], "parameters": [
        {"name": "Kp", "loop": 0, "kind": "kp", "initial": 0.05, "lower": 1e-4, "upper": 50.0},
        {"name": "Ki", "loop": 0, "kind": "ki", "initial": 5e-4, "lower": 1e-7, "upper": 1.0}]})
    engine = ClosedLoopEngine(plant, spec, step_test_scenario(plant, 20.0, include_disturbances=False, dt_control_s=dt),
                              EngineSettings(dt_control_s=dt))
    evaluator = GoalEvaluator(DesignGoals.model_validate(task.goals), engine,
                              default_analyzer(plant, spec, dt))
    box = local_box(spec.theta_initial, ["kp", "ki"], spec.theta_lower, spec.theta_upper, spec.parameter_names,
                    kp_factors=(0.1, 10.0), ki_factors=(0.01, 100.0))
    config = TuningConfig(n_mesh=4, n_bo_evaluations=8)
    free = tune(lambda th: np.array([e.objective for e in engine.evaluate_batch(th)]), box, config)
    (pm_free,) = evaluator.verdicts(free.best_theta)
    assert pm_free.met is False and pm_free.measured < 50
    constrained = tune_to_goals(evaluator, box, config)
    (pm,) = evaluator.verdicts(constrained.best_theta)
    assert constrained.feasible and pm.met and pm.measured >= 60
    assert constrained.best_J > free.best_J  # the price of the margin, paid in J
    # Independent check: python-control on the physical PI and the transfer function.
    kp, ki = goal_suite.physical_pi(plant, spec, constrained.best_theta)
    margins = control.stability_margins((kp + ki / s) * task.plant)
    assert margins[1] >= 58
