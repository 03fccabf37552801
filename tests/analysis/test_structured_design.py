"""Structured initial design on the whole sampled linear model: exact cost, Ms from the closed loop,
the 4x4 column stabilized from a start that is not, cost decreasing, determinism, the bound on the search."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from autoctl import load_plant
from autoctl.analysis.linear import linearize
from autoctl.analysis.loop_stability import loop_census, loop_stability, sampled_loop, setpoint_step_error
from autoctl.analysis.robustness import PILoop, analyze_robustness
from autoctl.analysis.structured_design import (MAX_EVALUATIONS, MAX_EVALUATIONS_PER_GAIN, MS_MAX,
                                                UNDERSERVED_SLOW_FACTOR, loop_sensitivity_peaks, rules_underserve,
                                                setpoint_cost, structured_design)
from autoctl.controller.laws import PILaw, decentralized_feedback
from tests.support.plants import write_state_space

ROOT = Path(__file__).resolve().parents[2]
LEVELS = ROOT / "examples" / "plantwide" / "distillation_levels_model.py"
LV = ROOT / "examples" / "plantwide" / "distillation_lv_model.py"
DT = 0.1  # the columns' control interval from the plan (min)


def _pi_loop(lin, loops, dt):
    K = decentralized_feedback([(PILaw(lp["sign"]), {"kp": lp["kp"], "ki": lp["ki"]}, i, j)
                                for lp, (i, j) in zip(loops, [(lp["i"], lp["j"]) for lp in loops])],
                               lin.C.shape[0], lin.B.shape[1], dt)
    return sampled_loop(lin, K, dt)


@pytest.fixture(scope="module")
def wood_berry_like(tmp_path_factory):
    # Two interacting lags, one loop per CV: small enough to simulate for the checks.
    A = np.array([[-1.0, 0.0], [0.0, -0.5]])
    B = np.array([[1.0, 0.4], [0.6, 0.5]])
    path = write_state_space(tmp_path_factory.mktemp("p"), A, B, np.eye(2), name="two_lags")
    return linearize(load_plant(path))


def test_the_cost_is_the_integrated_squared_error_of_unit_set_point_steps(wood_berry_like):
    lin = wood_berry_like
    loops = [{"i": 0, "j": 0, "sign": 1, "kp": 0.8, "ki": 0.6}, {"i": 1, "j": 1, "sign": 1, "kp": 0.5, "ki": 0.4}]
    loop = _pi_loop(lin, loops, 0.05)
    J = setpoint_cost(loop, 0.05)
    # The same sum read off the simulated responses (every CV's error, each set-point stepped in turn).
    ise = sum(float(np.sum(setpoint_step_error(loop, cv, 20000) ** 2)) * 0.05 for cv in (0, 1))
    assert J == pytest.approx(ise, rel=1e-6)
    e = setpoint_step_error(loop, 0, 3)
    assert e[0, 0] == pytest.approx(1.0) and e[0, 1] == pytest.approx(0.0)  # the step, before the loop moves


def test_loop_peaks_from_the_closed_loop_match_the_robustness_analysis(wood_berry_like):
    lin = wood_berry_like
    loops = [{"i": 0, "j": 0, "sign": 1, "kp": 2.0, "ki": 3.0}, {"i": 1, "j": 1, "sign": 1, "kp": 1.5, "ki": 2.0}]
    loop = _pi_loop(lin, loops, 0.05)
    omega = np.logspace(-3, np.log10(np.pi / 0.05 * 0.999), 3000)
    peaks = loop_sensitivity_peaks(loop, [0, 1], omega, 0.05)
    ref = analyze_robustness(lin, [PILoop(cv_index=lp["i"], mv_index=lp["j"], sign=1, kp=lp["kp"], ki=lp["ki"])
                                   for lp in loops], sample_time_s=0.05, mimo=False)
    assert peaks == pytest.approx([m.sensitivity_peak for m in ref.loops], rel=2e-3)
    assert max(peaks) > 1.05  # a loop with something to measure


def test_an_order_of_magnitude_slower_than_the_integral_times_is_underserved():
    loops = [{"kp": 1.0, "ki": 0.1}, {"kp": 1.0, "ki": 0.05}]  # integral times 10 and 20
    slow = -1.0 / (UNDERSERVED_SLOW_FACTOR * 20.0)
    assert rules_underserve([[slow * 0.9, 0.0], [-1.0, 0.0]], loops)  # slower than 200
    assert not rules_underserve([[slow * 1.1, 0.0], [-1.0, 0.0]], loops)
    assert rules_underserve([[0.01, 0.0]], loops)  # not stable


@pytest.fixture(scope="module")
def levels():
    from autoctl.analysis.pi_rules import auto_pi_gains

    plant = load_plant(LEVELS)
    lin = linearize(plant)
    cvs, mvs = [c.name for c in plant.cvs], [m.name for m in plant.mvs]
    pairs = [{"cv": "xD", "mv": "L"}, {"cv": "xB", "mv": "V"}, {"cv": "MD", "mv": "D"}, {"cv": "MB", "mv": "B"}]
    return plant, lin, cvs, mvs, auto_pi_gains(lin, pairs, dt=DT, cv_names=cvs, mv_names=mvs, slow_time=194.0)


def test_the_4x4_column_is_stabilized_from_a_start_that_is_not(levels):
    plant, lin, cvs, mvs, rules = levels
    # The rules' structure (pairs, signs), but integral times of 0.05 min on the compositions and ten
    # times the level gains: unstable with all loops closed.
    bad = [dict(lp) for lp in rules["loops"]]
    for lp in bad[:2]:
        lp["ki"] *= 3000.0
    for lp in bad[2:]:
        lp["kp"] *= 10.0

    def stability(loops):
        return loop_stability(lin, [(lp["cv"], lp["mv"], lp["sign"]) for lp in loops], [lp["kp"] for lp in loops],
                              [lp["ki"] for lp in loops], DT, cv_names=cvs, mv_names=mvs)

    assert not stability(bad).stable
    out = structured_design(lin, bad, dt=DT, cv_names=cvs, mv_names=mvs, slow_time=194.0, max_evaluations=400)
    assert out.cost_start == np.inf and np.isfinite(out.cost)
    assert stability(out.loops).stable and out.feasible and max(out.ms) <= MS_MAX
    assert [lp["sign"] for lp in out.loops] == [lp["sign"] for lp in rules["loops"]]  # the structure is kept
    assert out.evaluations <= 400


@pytest.fixture(scope="module")
def lv_rules():
    from autoctl.analysis.pi_rules import auto_pi_gains

    plant = load_plant(LV)
    lin = linearize(plant)
    cvs, mvs = [c.name for c in plant.cvs], [m.name for m in plant.mvs]
    rules = auto_pi_gains(lin, [{"cv": "xD", "mv": "L"}, {"cv": "xB", "mv": "V"}], dt=DT, cv_names=cvs, mv_names=mvs,
                          slow_time=194.0)
    return plant, lin, cvs, mvs, rules


def test_the_lv_columns_cost_falls_from_the_rules_design_and_the_search_is_deterministic(lv_rules):
    plant, lin, cvs, mvs, rules = lv_rules
    assert rules_underserve(rules["closed_loop"]["eigenvalues_s"], rules["loops"])  # the rules' 2,200 min mode
    room = [min(m.nominal_n - m.bounds_n[0], m.bounds_n[1] - m.nominal_n) for m in plant.mvs]
    kw = dict(dt=DT, cv_names=cvs, mv_names=mvs, slow_time=194.0, mv_room=room, step_n=0.1, max_evaluations=120)
    first, second = structured_design(lin, rules["loops"], **kw), structured_design(lin, rules["loops"], **kw)
    assert first.loops == second.loops and first.cost == second.cost and first.history == second.history
    assert first.feasible and first.cost < first.cost_start / 50
    # Nelder-Mead keeps its best point: the best merit found never rises along the search.
    best = np.minimum.accumulate(first.history)
    assert best[-1] < best[0]
    # No MV move of a 0.1 step beyond its room: the proportional kick is the first of them.
    assert all(lp["kp"] * 0.1 <= r * (1 + 1e-9) for lp, r in zip(first.loops, room))
    assert first.slowest_time < 50.0  # against the rules' 2,200 min


def test_the_search_budget_is_bounded_per_gain(lv_rules):
    plant, lin, cvs, mvs, rules = lv_rules
    out = structured_design(lin, rules["loops"], dt=DT, cv_names=cvs, mv_names=mvs, slow_time=194.0,
                            max_evaluations=30)
    assert out.evaluations <= 30 and out.max_evaluations == 30
    assert min(MAX_EVALUATIONS, MAX_EVALUATIONS_PER_GAIN * 4) == 240  # the default for two PI loops


def test_the_columns_rules_design_is_replaced_and_kept_as_the_explanation(lv_rules):
    from autoctl.analysis.structured_design import improve_rules_design

    plant, lin, cvs, mvs, rules = lv_rules
    room = [min(m.nominal_n - m.bounds_n[0], m.bounds_n[1] - m.nominal_n) for m in plant.mvs]
    out = improve_rules_design(lin, [{"cv": "xD", "mv": "L"}, {"cv": "xB", "mv": "V"}], rules, dt=DT, cv_names=cvs,
                               mv_names=mvs, slow_time=194.0, mv_room=room)
    assert out["method"] == "structured" and out["structured"]["adopted"]
    assert out["rules"]["loops"] == rules["loops"] and out["rules"]["closed_loop_slowest_time"] > 2000.0
    assert out["closed_loop"]["stable"] and all(lp["ms"] <= 2.0 and lp["pm_deg"] >= 30.0 for lp in out["loops"])
    assert [lp["model"] for lp in out["loops"]] == [lp["model"] for lp in rules["loops"]]  # the fits stay
