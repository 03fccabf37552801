"""Structure choice: PI by default, PID for a channel with two unstable poles, which then meets its
goals under the constrained tuner (small budget); a first-order plant keeps its PI spec untouched."""

from __future__ import annotations

import numpy as np
import pytest

from autoctl.analysis.linear import linearize
from autoctl.analysis.robustness import analyze_robustness, pi_loops_from_spec
from autoctl.controller import ControllerSpec
from autoctl.controller.structure import channel_unstable_poles, placement_gains
from autoctl.errors import DesignError
from autoctl.goals import design_stage
from autoctl.goals.loading import resolve_goals
from autoctl.plant import load_plant
from autoctl.simulation import ClosedLoopEngine, step_test_scenario
from autoctl.simulation.engine import EngineSettings
from autoctl.tuning.schedule import TuningConfig
from tests.support.plants import write_first_order, write_state_space

DT = 0.01
#: 1 / ((s - 1)(s - 2)) = 1 / (s^2 - 3 s + 2): two real unstable poles.
UNSTABLE_A = [[0.0, 1.0], [-2.0, 3.0]]


def pi_spec(cv: str, mv: str, sign: int = 1) -> ControllerSpec:
    return ControllerSpec(
        loops=[{"cv": cv, "mv": mv, "sign": sign}],
        parameters=[{"name": f"Kp_{cv}", "loop": 0, "kind": "kp", "initial": 1.0, "lower": 0.01, "upper": 100.0},
                    {"name": f"Ki_{cv}", "loop": 0, "kind": "ki", "initial": 0.1, "lower": 0.001, "upper": 10.0}],
    )


def test_first_order_plant_keeps_pi(tmp_path):
    plant = load_plant(write_first_order(tmp_path))
    spec = pi_spec("y", "u")
    goals = resolve_goals({"cvs": {"y": {"settling_time_max": 20.0}}}, plant)
    converted, record = design_stage.controller_structure(goals, spec, plant, 0.25)
    assert converted is spec
    assert record[0]["structure"] == "pi" and "no unstable pole" in record[0]["reason"]


def test_unstable_poles_counted_on_the_channel_only():
    # Mode 2 is unstable but not driven by u0: the channel sees one unstable pole, not two.
    A = np.diag([1.0, 2.0])
    assert channel_unstable_poles(A, [[1.0], [0.0]], [[1.0, 1.0]], 0, 0).size == 1
    assert channel_unstable_poles(A, [[1.0], [1.0]], [[1.0, 1.0]], 0, 0).size == 2
    assert channel_unstable_poles(A, [[1.0], [1.0]], [[1.0, 0.0]], 0, 0).size == 1


def test_placement_gains_give_the_triple_pole():
    b1, b0, a1, a0, w = 0.3, 2.0, -3.0, 2.0, 4.0
    kp, ki, kd = placement_gains(b1, b0, a1, a0, w)
    # (s^2 + a1 s + a0) s + (b1 s + b0)(kd s^2 + kp s + ki)
    char = np.polyadd(np.polymul([1, a1, a0], [1, 0]), np.polymul([b1, b0], [kd, kp, ki]))
    np.testing.assert_allclose(np.sort_complex(np.roots(char)), [-w] * 3, atol=1e-4)


def test_unstable_second_order_plant_gets_pid_and_meets_its_goals(tmp_path):
    plant = load_plant(write_state_space(tmp_path, UNSTABLE_A, [[0.0], [1.0]], [[1.0, 0.0]], u_half_range=5.0,
                                         name="unstable_pair"))
    goals = resolve_goals({"cvs": {"y0": {"settling_time_max": 5.0, "phase_margin_min_deg": 30.0,
                                          "steady_state_error_max_percent": 2.0}}}, plant)
    lin = linearize(plant)
    spec = pi_spec("y0", "u0", sign=1)
    # PI cannot stabilize it: the baseline's sampled loop is unstable.
    assert not analyze_robustness(lin, pi_loops_from_spec(spec, plant), sample_time_s=DT).stable

    converted, record = design_stage.controller_structure(goals, spec, plant, DT, linear=lin)
    assert record[0]["structure"] == "pid" and "2 unstable poles" in record[0]["reason"]
    assert [p.kind for p in converted.parameters] == ["kp", "ki", "kd"]
    assert converted.loops[0].derivative_filter_s > 0
    initial = analyze_robustness(lin, pi_loops_from_spec(converted, plant), sample_time_s=DT)
    assert initial.stable, initial.verdict

    scenario = step_test_scenario(plant, 12.0, step_n=0.05, include_disturbances=False, dt_control_s=DT)
    engine = ClosedLoopEngine(plant, converted, scenario, EngineSettings(dt_control_s=DT, rk4_substeps=2, jit=False))
    run = design_stage.GoalRun.start(goals, engine)
    from autoctl.orchestration.design_plan import tuning_box

    box = tuning_box(converted, kp_factors=design_stage.GOAL_KP_FACTORS, ki_factors=design_stage.GOAL_KI_FACTORS)
    assert box.log_scale[converted.parameter_index(0, "kd")]
    config = TuningConfig(n_mesh=2, n_bo_evaluations=3, seed=0)
    run.tune(box, config)
    replay = engine.simulate(run.constrained.best_theta)
    verdicts = run.verdicts(run.constrained.best_theta, replay)
    assert run.constrained.feasible and all(v.met for v in verdicts), [v.describe() for v in verdicts]


def test_pid_needed_but_no_placement_stabilizes_is_refused_with_the_reason(tmp_path):
    # Third order (unstable pair at 1, 2 and a lag at 5): the placement on its dominant second-order
    # part is tried, no speed of it stabilizes the whole sampled loop, and the refusal says what to set.
    A = [[1.0, 0.0, 0.0], [1.0, 2.0, 0.0], [0.0, 1.0, -5.0]]
    plant = load_plant(write_state_space(tmp_path, A, [[1.0], [0.0], [0.0]], [[0.0, 0.0, 1.0]], name="third"))
    goals = resolve_goals({"cvs": {"y0": {"settling_time_max": 5.0}}}, plant)
    with pytest.raises(DesignError, match="no placement speed gives a stable sampled loop.*whole third-order channel"
                                          ".*too slow.*give the PID gains"):
        design_stage.controller_structure(goals, pi_spec("y0", "u0"), plant, DT)


def _third_order(unstable, stable):
    from scipy.signal import tf2ss

    A, B, C, _ = tf2ss([1.0], np.real(np.poly([*unstable, -stable])))  # controllable canonical form
    return _siso(A, B, C)


def test_an_unstable_pair_with_a_fast_lag_gets_a_pid_placed_on_the_whole_channel():
    import control

    from autoctl.analysis.robustness import pid_loop_score
    from autoctl.controller.structure import loop_structure, pid_loop_gains

    # 1 / ((s - 1.3)(s - 2.8)(s + 100)): the lag is faster than both unstable poles together (a2 > 0).
    lin, dt = _third_order((1.3, 2.8), 100.0), 0.002
    choice = loop_structure("y", "u", lin, 0, 0)
    g = pid_loop_gains(choice, lin, ["y"], ["u"], dt, score=pid_loop_score(lin, 0, 0, dt))
    s = control.tf("s")
    C = g["sign"] * (g["kp"] + g["ki"] / s + g["kd"] * s / (g["derivative_filter_s"] * s + 1))
    L = C * control.tf([1.0], np.real(np.poly([1.3, 2.8, -100.0])))
    assert np.all(control.poles(control.feedback(L, 1)).real < 0)  # the continuous loop, python-control
    assert control.stability_margins(L)[1] > 35 and g["phase_margin_deg"] > 35


def test_an_unstable_pair_with_a_slow_lag_is_refused_in_control_terms():
    from autoctl.controller.structure import loop_structure, pid_loop_gains

    # 1 / ((s - 1)(s - 2)(s + 2)): the poles sum to +1; no PID stabilizes it, and the refusal says why.
    lin = _third_order((1.0, 2.0), 2.0)
    with pytest.raises(DesignError, match="poles sum to \\+1.*no PID, filtered or not.*make the stable lag faster"):
        pid_loop_gains(loop_structure("y", "u", lin, 0, 0), lin, ["y"], ["u"], 0.01)


def test_design_picks_pid_for_an_unstable_pair_and_records_why(tmp_path):
    import autoctl

    # 1 / ((s - 0.2)(s - 0.5)): the auto rules refuse PI, the controller spec gets PID, goals are met.
    model = write_state_space(tmp_path, [[0.0, 1.0], [-0.1, 0.7]], [[0.0], [1.0]], [[1.0, 0.0]], u_half_range=5.0,
                              name="unstable_pair")
    goals = {"cvs": {"y0": {"settling_time_max": 60.0, "phase_margin_min_deg": 30.0,
                            "steady_state_error_max_percent": 2.0}}}
    result = autoctl.design(model, out_dir=tmp_path / "run", goals=goals, budget=11, n_mesh=2)
    spec = result.controller_spec
    assert spec.pid_loops == [0] and [p.kind for p in spec.parameters] == ["kp", "ki", "kd"]
    generate = next(s for s in result.evidence.stages if s.name == "generate")
    (choice,) = generate.summary["controller_structure"]
    assert choice["structure"] == "pid" and "2 unstable poles" in choice["reason"]
    # The sampled interval was refined for the unstable pair (1/0.5 time units x 0.02).
    assert result.evidence.configuration["engine"]["dt_control_s"] <= 0.04
    assert result.evidence.goals["all_met"], result.evidence.goals["unmet"]


def test_pid_where_no_pi_meets_the_goals_and_pi_where_one_does(tmp_path):
    # 5 / ((s + 1)(s + 0.2)): settling within 3 s at PM >= 45 deg takes PID; within 30 s a PI does.
    plant = load_plant(write_state_space(tmp_path, [[-1.0, 0.0], [1.0, -0.2]], [[1.0], [0.0]], [[0.0, 1.0]],
                                         u_half_range=5.0, name="lag2"))
    tight = resolve_goals({"cvs": {"y0": {"settling_time_max": 3.0, "phase_margin_min_deg": 45.0}}}, plant)
    converted, record = design_stage.controller_structure(tight, pi_spec("y0", "u0"), plant, 0.05)
    assert record[0]["structure"] == "pid" and "no PI of" in record[0]["reason"] and "a PID does" in record[0]["reason"]
    assert converted.pid_loops == [0] and converted.loops[0].setpoint_weight_c == 1.0
    loose = resolve_goals({"cvs": {"y0": {"settling_time_max": 30.0, "phase_margin_min_deg": 45.0}}}, plant)
    kept, record = design_stage.controller_structure(loose, pi_spec("y0", "u0"), plant, 0.25)
    assert kept.pid_loops == [] and "a PI from the rules meets" in record[0]["reason"]


def test_a_lightly_damped_pair_gets_pid(tmp_path):
    plant = load_plant(write_state_space(tmp_path, [[0.0, 1.0], [-1.0, -0.2]], [[0.0], [1.0]], [[1.0, 0.0]],
                                         u_half_range=5.0, name="light"))
    goals = resolve_goals({"cvs": {"y0": {"settling_time_max": 15.0, "phase_margin_min_deg": 45.0}}}, plant)
    converted, record = design_stage.controller_structure(goals, pi_spec("y0", "u0"), plant, 0.25)
    assert record[0]["structure"] == "pid" and "lightly damped pole pair (damping 0.1" in record[0]["reason"]
    lin = linearize(plant)
    assert analyze_robustness(lin, pi_loops_from_spec(converted, plant), sample_time_s=0.25).stable


def test_design_mixes_a_pid_loop_and_a_pi_loop(tmp_path):
    import autoctl

    # y0 <- u0: the unstable pair 1 / ((s - 1)(s - 2)); y1 <- u1: a first-order lag that also sees x0.
    model = write_state_space(tmp_path, [[0, 1, 0], [-2, 3, 0], [0.2, 0, -1]], [[0, 0], [1, 0], [0, 1]],
                              [[1, 0, 0], [0, 0, 1]], u_half_range=5.0, name="mixed_pair")
    goals = {"all_cvs": {"phase_margin_min_deg": 30, "steady_state_error_max_percent": 2},
             "cvs": {"y0": {"settling_time_max": 5.0}, "y1": {"settling_time_max": 3.0}}}
    result = autoctl.design(model, out_dir=tmp_path / "run", goals=goals, budget=14, n_mesh=2)
    assert result.controller_spec.pid_loops == [0]
    generate = next(s for s in result.evidence.stages if s.name == "generate")
    assert [c["structure"] for c in generate.summary["controller_structure"]] == ["pid", "pi"]
    assert "pid_placement+rules" in result.controller_spec.rationale
    assert result.evidence.goals["all_met"], result.evidence.goals["unmet"]
    # The report says which loop is PID, with its law's settings, and why each loop got its structure.
    from autoctl.report.writer import write_report

    text = write_report(tmp_path / "run", formats=("md",)).markdown.read_text()
    assert "| 1 | y0 | u0 | +1 | PID (Tf" in text and "| 2 | y1 | u1 | +1 | PI |" in text
    assert "**Why each structure:**" in text and "2 unstable poles" in text


def _siso(A, B, C):
    from autoctl.analysis.linear import LinearModel

    A, B, C = (np.asarray(m, float) for m in (A, B, C))
    return LinearModel(A=A, B=B, Bd=np.zeros((A.shape[0], 0)), C=C, D=np.zeros((1, 1)), Dd=np.zeros((1, 0)))


@pytest.mark.parametrize("A, expected, origin", [
    ([[0.0, -0.5], [0.0, 0.0]], "pid", 2),     # double integrator (Jordan block): h'' = -0.5 w
    ([[0.0, 1.0], [0.0, 0.4]], "pid", 1),      # integrator and an unstable pole
    ([[0.0, 1.0], [0.0, -0.4]], "pi", 0),      # integrator and a lag: PI copes
])
def test_poles_at_the_origin_count_towards_pid(A, expected, origin):
    from autoctl.controller.structure import loop_structure

    choice = loop_structure("y", "u", _siso(A, [[0.0], [1.0]], [[1.0, 0.0]]), 0, 0)
    assert choice.structure == expected
    if expected == "pid":
        assert choice.origin_poles == origin and "at the origin" in choice.reason
        assert choice.as_dict()["origin_poles"] == origin
    else:
        assert "origin_poles" not in choice.as_dict()  # records of PI loops as before


def test_two_separate_integrators_one_reached_do_not_count_twice():
    from autoctl.controller.structure import loop_structure

    # Two integrating states, only the first moved by u and seen by y: one pole at the origin.
    choice = loop_structure("y", "u", _siso([[0.0, 0.0], [0.0, 0.0]], [[1.0], [0.0]], [[1.0, 0.0]]), 0, 0)
    assert choice.structure == "pi"


def test_a_double_integrator_gets_a_stabilizing_pid_with_the_reason():
    from autoctl.analysis.pid_rules import mixed_pid_gains

    lin = _siso([[0.0, -0.5], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]])
    out = mixed_pid_gains(lin, [{"cv": "L", "mv": "w"}], dt=0.05, cv_names=["L"], mv_names=["w"],
                          refusal=DesignError("PI refused"))
    loop = out["loops"][0]
    assert loop["structure"] == "pid" and "2 pole(s) at the origin" in loop["reason"]
    assert out["closed_loop"]["stable"] and loop["model"]["kind"] == "integrating_second_order"


def test_the_strategy_chooses_the_structure_once_and_the_scenario_is_sized_with_it(tmp_path):
    import autoctl
    from autoctl.strategies.context import StrategyContext

    # A lightly damped pair (damping 0.1): PID for its goals, chosen by ctx.loop_structures in the template.
    model = write_state_space(tmp_path, [[0.0, 1.0], [-1.0, -0.2]], [[0.0], [1.0]], [[1.0, 0.0]],
                              u_half_range=5.0, name="light_design")
    goals = {"cvs": {"y0": {"settling_time_max": 15.0, "phase_margin_min_deg": 45.0}}}
    ctx = StrategyContext.from_plant(load_plant(model), dt_control_s=0.25, design_goals=goals)
    pi = pi_spec("y0", "u0").model_dump(mode="json")
    chosen = ctx.loop_structures({"loops": pi["loops"], "parameters": pi["parameters"], "decoupler": None})
    assert [lp["structure"] for lp in chosen["loops"]] == ["pid"]
    assert [p["kind"] for p in chosen["parameters"]] == ["kp", "ki", "kd"]
    (choice,) = chosen["structure_choices"]
    assert choice["structure"] == "pid" and "lightly damped pole pair" in choice["reason"]

    result = autoctl.design(model, out_dir=tmp_path / "run", goals=goals, budget=8, n_mesh=0)
    spec = result.controller_spec
    # The generated, validated spec is the one tuned (no stage rewrites it) and carries its reasons.
    assert spec.pid_loops == [0] and [c.structure for c in spec.structure_choices] == ["pid"]
    generate = next(s for s in result.evidence.stages if s.name == "generate")
    assert generate.summary["controller_structure"] == [c.model_dump() for c in spec.structure_choices]
    assert "ctx.loop_structures" in (tmp_path / "run" / "generated" / "controller_strategy.py").read_text()
    # The scenario strategy measured the settling of that PID loop, not of a PI later replaced:
    # its segments follow the PID's settling time, well inside the 15 s goal.
    assert result.scenario.settling_times_s["y0"] <= 15.0


def test_structure_choices_must_follow_the_loops():
    data = pi_spec("y0", "u0").model_dump(mode="json")
    ok = ControllerSpec.model_validate({**data, "structure_choices": [{"cv": "y0", "mv": "u0", "structure": "pi",
                                                                         "reason": "first order"}]})
    assert ok.structure_choices[0].reason == "first order"
    assert "structure_choices" not in pi_spec("y0", "u0").model_dump()  # absent when empty: hashes unchanged
    with pytest.raises(ValueError, match="structure_choices: one entry per loop"):
        ControllerSpec.model_validate({**data, "structure_choices": [{"cv": "y0", "mv": "u0", "structure": "pid"}]})
    with pytest.raises(ValueError, match="at most 4000 characters"):  # backend text, bounded
        ControllerSpec.model_validate({**data, "structure_choices": [{"cv": "y0", "mv": "u0", "structure": "pi",
                                                                        "reason": "x" * 4001}]})
