"""Frequency-domain goals: verdicts from the robustness analysis, which agrees with python-control."""

from __future__ import annotations

import math
import sys

import control
import numpy as np
import pytest

from autoctl.controller.spec import ControllerSpec
from autoctl.goals import DesignGoals, FrequencyFigures, LoopFigures
from autoctl.goals.frequency_domain import default_analyzer, measure_frequency_domain
from autoctl.plant.adapter import load_plant
from support.plants import REPO

sys.path.insert(0, str(REPO / "bench"))
import goal_suite  # noqa: E402  (writes a transfer function as a source model)

GOALS = DesignGoals.model_validate({"all_cvs": {"phase_margin_min_deg": 45, "gain_margin_min_db": 6},
                                    "sensitivity_peak_max": 1.6, "closed_loop_pole_real_max": -0.05})


class _Plant:
    time_unit = "min"

    class _CV:
        def __init__(self, name):
            self.name = name

    cvs = (_CV("y"),)


class _Loop:
    cv = "y"


def _figures(pm, gm_db, ms, pole):
    return FrequencyFigures({"y": LoopFigures(pm, gm_db, ms)}, pole)


def test_verdicts_from_figures_with_units_and_margins():
    verdicts = {v.label: v for v in measure_frequency_domain(GOALS, _figures(50.0, 4.0, 1.5, -0.1), _Plant, [_Loop])}
    assert verdicts["y.phase_margin_min_deg"].met and verdicts["y.phase_margin_min_deg"].margin == pytest.approx(5.0)
    gm = verdicts["y.gain_margin_min_db"]
    assert gm.met is False and gm.margin == pytest.approx(-2.0) and gm.unit == "dB"
    assert verdicts["sensitivity_peak_max"].met and verdicts["closed_loop_pole_real_max"].met
    assert verdicts["closed_loop_pole_real_max"].unit == "1/min"


def test_unstable_loop_misses_every_margin_goal_and_no_analyzer_is_not_measured():
    unstable = measure_frequency_domain(GOALS, _figures(60.0, 10.0, 1.2, 0.3), _Plant, [_Loop])
    assert all(v.met is False for v in unstable)
    assert "unstable" in unstable[0].note
    missing = measure_frequency_domain(GOALS, None, _Plant, [_Loop])
    assert all(v.met is None and "not measured" in v.note for v in missing)


def test_no_crossover_counts_as_met():
    (pm,) = measure_frequency_domain(DesignGoals(all_cvs={"phase_margin_min_deg": 45}),
                                     _figures(math.inf, math.inf, 1.0, -1.0), _Plant, [_Loop])
    assert pm.met and pm.note == "no crossover"


def test_default_analyzer_margins_agree_with_python_control_stability_margins(tmp_path):
    s = control.tf("s")
    G = 2 / ((5 * s + 1) * (s + 1))
    task = goal_suite.Task("margins", "second_order_stable", G, 2.0, 5.0, {"cvs": {"y": {}}})
    plant = load_plant(goal_suite.write_model(task, tmp_path))
    spec = ControllerSpec.model_validate({"loops": [{"cv": "y", "mv": "u", "sign": 1}], "parameters": [
        {"name": "Kp", "loop": 0, "kind": "kp", "initial": 0.05, "lower": 0.0, "upper": 10.0},
        {"name": "Ki", "loop": 0, "kind": "ki", "initial": 0.02, "lower": 0.0, "upper": 10.0}]})
    dt = 0.002
    analyze = default_analyzer(plant, spec, dt)
    for theta in ([0.05, 0.02], [0.2, 0.05]):
        figures = analyze(np.array(theta))
        kp, ki = goal_suite.physical_pi(plant, spec, np.array(theta))
        L = (kp + ki / s) * G
        gm, pm, _, _, wgc, _ = control.stability_margins(L, returnall=False)
        loop = figures.loops["y"]
        # The sampled loop lags the continuous one by about w_c dt / 2 rad.
        assert loop.phase_margin_deg == pytest.approx(pm, abs=math.degrees(wgc * dt) + 0.2)
        assert figures.stable and figures.closed_loop_pole_real_max == pytest.approx(
            max(control.poles(control.feedback(L, 1)).real), rel=0.02)
        sm = control.stability_margins(L)[2]
        assert loop.sensitivity_peak == pytest.approx(1 / sm, rel=0.02)
    # A PI's margins are read on the sampled loop only, and its verdicts say so.
    assert figures.judged_on == f"linearization, sampled loop (zero-order hold, {dt:g} s)"
    (verdict,) = measure_frequency_domain(DesignGoals(all_cvs={"phase_margin_min_deg": 30}), figures, plant, spec.loops)
    assert verdict.judged_on == figures.judged_on
