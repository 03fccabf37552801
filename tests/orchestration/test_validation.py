"""Validation beyond the tuning scenario: the verdict of one step, the validation scenario, the
shared compiled loop, and the buffered pH tank whose tuned gain limit-cycles on a 1 pH step."""

from __future__ import annotations

import importlib.util
from types import SimpleNamespace

import numpy as np
import pytest

import autoctl
from autoctl.orchestration import validation
from autoctl.plant import load_plant
from autoctl.simulation.engine import ClosedLoopEngine, EngineSettings
from autoctl.simulation.scenario import step_test_scenario
from tests.support.plants import EXAMPLES, GAS_PREHEATER

PH_TANK = EXAMPLES / "plantwide" / "ph_buffer_model.py"
STEP = validation.ValidationStep(channel="y", signal="setpoint", step_n=0.3, start=0, stop=400)


def _sim(y, *, failed=False, failure_time_s=None):
    """A one-CV simulation of a +0.3 set-point step held over 400 samples of 0.1 time units."""
    t = np.arange(400) * 0.1
    return SimpleNamespace(t=t, y_n=np.asarray(y, float)[:, None], r_n=np.full((400, 1), 0.8), cv_names=("y",),
                           failed=failed, failure_time_s=failure_time_s, failure_reason="non-finite state at t = 3",
                           dt_control_s=0.1)


def test_a_decaying_response_passes_and_says_when_it_settled():
    t = np.arange(400) * 0.1
    verdict = validation.judge(_sim(0.8 - 0.3 * np.exp(-t / 2) * np.cos(t)), STEP, 0.02)
    assert verdict.verdict == "passed" and 0 < verdict.settling_time < 40


def test_a_sustained_oscillation_is_flagged_with_its_crossings_and_amplitude():
    t = np.arange(400) * 0.1
    verdict = validation.judge(_sim(0.8 + 0.1 * np.sin(2 * t)), STEP, 0.02)
    assert verdict.verdict == "oscillates"
    assert "crosses the ±2 % band" in verdict.detail and "33.3 % of the step" in verdict.detail


def test_an_offset_is_not_settled_and_a_failed_run_is_unstable():
    t = np.arange(400) * 0.1
    offset = validation.judge(_sim(0.8 - 0.3 * np.exp(-t) + 0.03), STEP, 0.02)
    assert offset.verdict == "not settled" and "10 % of the step" in offset.detail
    failed = validation.judge(_sim(np.full(400, 0.5), failed=True, failure_time_s=3.0), STEP, 0.02)
    assert failed.verdict == "unstable" and "non-finite state" in failed.detail


def test_a_failure_after_the_step_leaves_its_verdict_alone():
    t = np.arange(400) * 0.1
    later = validation.judge(_sim(0.8 - 0.3 * np.exp(-t), failed=True, failure_time_s=100.0), STEP, 0.02)
    assert later.verdict == "passed"


def _gas_engine():
    """The gas preheater under the paper's initial PI on a short step-test scenario (no JIT)."""
    module_spec = importlib.util.spec_from_file_location("validation_paper_controller",
                                                         EXAMPLES / "gas_preheater" / "paper_controller.py")
    module = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(module)
    plant = load_plant(GAS_PREHEATER)
    scenario = step_test_scenario(plant, 20.0, dt_control_s=0.25)
    spec = module.paper_controller_spec()
    return plant, scenario, ClosedLoopEngine(plant, spec, scenario, EngineSettings(dt_control_s=0.25, jit=False))


def test_the_validation_scenario_has_the_tuning_length_and_three_times_its_steps_both_ways():
    plant, scenario, _ = _gas_engine()
    pairs = [{"cv": "P", "mv": "m_out"}, {"cv": "T", "mv": "Q"}]
    checked, notices = validation.validation_scenario(plant, scenario, pairs, 0.25)
    assert checked.duration_s == scenario.duration_s and notices == []
    steps = validation.steps_of(checked, 0.25)
    assert [(s.channel, s.signal, round(s.step_n, 12)) for s in steps] == [
        ("P", "setpoint", 0.3), ("P", "setpoint", -0.3), ("T", "setpoint", 0.3), ("T", "setpoint", -0.3),
        ("m_in", "disturbance", 0.3), ("m_in", "disturbance", -0.3), ("T_in", "disturbance", 0.3),
        ("T_in", "disturbance", -0.3)]
    assert all(s.stop - s.start == round(scenario.t_block_s / 0.25) for s in steps)
    assert checked.segments[-1].end_s == scenario.duration_s  # the last segment held to the end


def test_the_validation_engine_shares_the_compiled_loop_and_simulates_like_a_fresh_one():
    plant, scenario, engine = _gas_engine()
    theta = engine.controller.theta_initial
    engine.simulate(theta)
    checked, _ = validation.validation_scenario(plant, scenario, [{"cv": "P", "mv": "m_out"}], 0.25)
    shared = engine.with_scenario(checked)
    assert shared.horizon_function is engine.horizon_function
    fresh = ClosedLoopEngine(plant, engine.controller, checked, engine.settings)
    np.testing.assert_array_equal(shared.simulate(theta).y_n, fresh.simulate(theta).y_n)
    assert not np.array_equal(shared.simulate(theta).r_n, engine.simulate(theta).r_n)


def test_a_step_larger_than_the_cv_range_allows_is_cut_and_said():
    plant, scenario, _ = _gas_engine()
    checked, notices = validation.validation_scenario(plant, scenario, [{"cv": "T", "mv": "Q"}], 0.25, factor=6.0)
    assert [round(s.step_n, 12) for s in validation.steps_of(checked, 0.25)][:2] == [0.45, -0.45]
    assert "T: the +0.6 validation step is cut to +0.45 to stay inside its range" in notices
    assert "T_in: the -0.6 validation step is cut to -0.45 to stay inside its range" in notices


def test_a_load_the_mvs_cannot_reject_at_steady_state_is_cut_and_said():
    # The blending tank: 3x the diluent step (±0.225, inside its range) needs more concentrate than
    # the feeds give; the simulation then ends with the level off its set-point, whatever the gains.
    plant = load_plant(EXAMPLES / "blending_tank" / "blending_tank_model.py")
    scenario = step_test_scenario(plant, 20.0, step_n=0.1, include_disturbances=True, dt_control_s=0.25)
    pairs = [{"cv": "level", "mv": "w2"}, {"cv": "conc", "mv": "w1"}]
    checked, notices = validation.validation_scenario(plant, scenario, pairs, 0.25)
    loads = [round(s.step_n, 4) for s in validation.steps_of(checked, 0.25) if s.signal == "disturbance"]
    assert loads == [0.1125, -0.1125]
    assert any(n.startswith("w_w: +0.225 cannot be rejected at steady state within the MV bounds (an MV reaches "
                            "its bound first); stepped +0.113 instead") for n in notices)


def test_each_operating_point_the_plant_lists_is_moved_to_held_and_judged_or_named_when_it_cannot_be_held():
    import dataclasses

    plant = load_plant(EXAMPLES / "cstr_unstable" / "cstr_model.py")  # lists "hot feed" and "lean"
    runaway = {"name": "runaway", "setpoints": {"T": 395.0}, "disturbances": {}, "description": ""}
    plant = dataclasses.replace(plant, control=dict(plant.control) | {
        "operating_points": [*plant.control["operating_points"], runaway]})
    scenario = step_test_scenario(plant, 2.0, step_n=0.1, include_disturbances=True, dt_control_s=0.025)
    pairs = [{"cv": "C_A", "mv": "q"}, {"cv": "T", "mv": "T_c"}]
    checked, notices = validation.validation_scenario(plant, scenario, pairs, 0.025)
    points = [s for s in validation.steps_of(checked, 0.025) if s.signal == "operating_point"]
    assert [(s.channel, s.label) for s in points] == [("hot feed", "operating point hot feed"),
                                                      ("lean", "operating point lean")]
    # Judged on the point's largest set-point move (normalized), each segment as long as the tuning's.
    assert points[0].step_n == pytest.approx((352.0 - plant.cvs[1].nominal) / 10.0)
    assert all(s.stop - s.start == round(2.0 / 0.025) for s in points)
    assert checked.duration_s > scenario.duration_s  # 16 segments against 12: compiled apart
    moved = {(e.channel, round(e.value_n, 6)) for e in checked.events if e.time_s == points[0].start * 0.025}
    assert moved == {("T", round(plant.cvs[1].normalization.normalize(352.0), 6)),
                     ("T_f", round(plant.disturbances[0].normalization.normalize(355.0), 6))}
    assert any(n.startswith("operating point runaway: the paired MVs cannot hold it at steady state") for n in notices)


def test_an_operating_point_step_is_judged_on_every_cv():
    t = np.arange(400) * 0.1
    sim = SimpleNamespace(t=t, y_n=np.column_stack([0.8 - 0.3 * np.exp(-t), 0.5 + 0.05 * np.exp(-t / 50)]),
                          r_n=np.column_stack([np.full(400, 0.8), np.full(400, 0.5)]), cv_names=("a", "b"),
                          failed=False, failure_time_s=None, failure_reason="", dt_control_s=0.1)
    step = validation.ValidationStep(channel="high", signal="operating_point", step_n=0.3, start=0, stop=400)
    verdict = validation.judge(sim, step, 0.02)
    assert verdict.verdict == "not settled" and verdict.detail.startswith("b is")


@pytest.fixture(scope="module")
def ph_design(tmp_path_factory):
    out = tmp_path_factory.mktemp("ph") / "run"
    return autoctl.design(PH_TANK, "template", out_dir=out, budget=12, resume=False)


def test_the_ph_tank_gain_that_limit_cycles_on_a_one_ph_step_is_penalized(ph_design):
    checker = validation.Validator.for_engine(ph_design.engine, band_fraction=0.02)
    assert [v.verdict for v in checker.initial] == ["passed"] * 4
    # The gains an unpenalized auto design of this tank ends at (GM 3.1, PM 51 deg: 'ok' margins).
    aggressive, initial = np.array([[2.008, 0.232]]), np.asarray(ph_design.controller_spec.theta_initial)[None, :]
    [reason] = checker.failure_reasons(aggressive)
    assert reason.startswith("validation: oscillates on the pH +0.3 set-point step")
    assert "which the initial controller settles" in reason
    assert checker.failure_reasons(initial) == [None]


def test_a_design_records_both_controllers_on_the_validation_steps_and_the_report_shows_them(ph_design):
    checked = ph_design.evidence.validation
    assert checked["tuner_penalizes"] is True
    assert [(row["channel"], row["signal"]) for row in checked["steps"]] == [
        ("pH", "setpoint"), ("pH", "setpoint"), ("F_a", "disturbance"), ("F_a", "disturbance")]
    assert ph_design.evidence.configuration["validation"]["penalize"] is True
    from autoctl.campaign.results import outcome_from_evidence

    assert checked["optimized_worse"] == 0 and outcome_from_evidence(ph_design.evidence)["validation_worse"] == 0
    assert any(row[0].startswith("validation (3x steps)") for row in ph_design.summary_rows())
    autoctl.write_report(ph_design.out_dir, formats=("md",))
    text = (ph_design.out_dir / "report" / "report.md").read_text()
    assert "## Validation beyond the tuning scenario" in text and "| pH | set-point | +0.3 |" in text
    assert "| F\\_a | disturbance | +0.3 |" in text or "| F_a | disturbance | +0.3 |" in text


def test_the_penalty_is_on_for_the_auto_preset_without_goals_only():
    from autoctl.errors import UserInputError
    from autoctl.orchestration.assessment import resolve_penalize_validation as resolve

    assert resolve(None, "auto", constrained=False) and not resolve(None, "paper", constrained=False)
    assert not resolve(None, "auto", constrained=True) and not resolve(True, "auto", constrained=True)
    assert not resolve(False, "auto", constrained=False) and resolve(True, "paper", constrained=False)
    with pytest.raises(UserInputError, match="penalize_validation_failures"):
        resolve("yes", "auto", constrained=False)


class _ScreenOnly(validation.Validator):
    """The screen's rule alone: candidates whose θ[0] is negative fail validation; every check is counted."""

    def __init__(self):
        self.checked = []
        self.continue_after([])

    def failure_reasons(self, thetas):
        self.checked += [float(t[0]) for t in thetas]
        return ["validation: oscillates" if t[0] < 0 else None for t in thetas]


def test_the_screen_validates_only_would_be_incumbents_in_order_and_resumes_from_the_records():
    screen = _ScreenOnly()
    # J in order: 5 (new best, passes), 7 (worse: not checked), 3 (would be best, fails), 4 (best: passes)
    thetas = np.array([[1.0], [2.0], [-3.0], [4.0]])
    assert screen.screen(thetas, [5.0, 7.0, 3.0, 4.0]) == [None, None, "validation: oscillates", None]
    assert screen._incumbent == 4.0
    # Candidates above the incumbent, and failed runs, are never simulated again for validation.
    screen.checked.clear()
    assert screen.screen(np.array([[5.0], [-6.0], [-8.0]]), [None, 3.5, 6.0]) == [None, "validation: oscillates", None]
    assert screen.checked == [-6.0]

    # The same evaluations in one batch (a resume's re-simulation) give the same penalties ...
    again = _ScreenOnly()
    all_thetas = np.array([[1.0], [2.0], [-3.0], [4.0], [5.0], [-6.0], [-8.0]])
    assert again.screen(all_thetas, [5.0, 7.0, 3.0, 4.0, None, 3.5, 6.0]) == [
        None, None, "validation: oscillates", None, None, "validation: oscillates", None]
    # ... and a screen started from the records goes on where the run stood.
    records = [SimpleNamespace(objective=J, failed=failed) for J, failed in
               [(5.0, False), (7.0, False), (1000.0, True), (4.0, False)]]
    resumed = _ScreenOnly()
    resumed.continue_after(records)
    assert resumed._incumbent == 4.0


@pytest.mark.parametrize("interrupt_after", [10, 19])
def test_a_resumed_design_penalizes_the_same_candidates(tmp_path, interrupt_after):
    """Budget 20 on the pH tank: the tuner's last candidate (#20) would be the incumbent and limit-cycles.
    Interrupted before it, the resume's screen goes on from the records; interrupted after it, the
    resume re-simulates the penalized record and must find the same penalty (else the log is refused)."""
    from autoctl.runfolder import EvaluationLog

    reference = autoctl.design(PH_TANK, "template", out_dir=tmp_path / "ref", budget=20, resume=False)
    sequence = [(e.objective, e.failure_reason) for e in reference.evidence.tuning.evaluations]
    assert sequence[19][1].startswith("validation: oscillates")

    def interrupt(record, total):
        if record.index == interrupt_after:
            raise KeyboardInterrupt

    out = tmp_path / "interrupted"
    with pytest.raises(KeyboardInterrupt):
        autoctl.design(PH_TANK, "template", out_dir=out, budget=20, progress=interrupt)
    assert len(EvaluationLog(out / "evaluations.jsonl").read()) == interrupt_after + 1
    resumed = autoctl.design(PH_TANK, "template", out_dir=out, budget=20)
    optimize = next(s for s in resumed.evidence.stages if s.name == "optimize")
    assert optimize.summary["resumed_from"] == interrupt_after + 1 and not optimize.summary["log_notices"]
    assert [(e.objective, e.failure_reason) for e in resumed.evidence.tuning.evaluations] == sequence


def test_a_design_validates_the_listed_operating_points_and_reports_them(tmp_path):
    result = autoctl.design(EXAMPLES / "cstr_unstable" / "cstr_model.py", backend="template", out_dir=tmp_path / "run",
                            seed=0, n_mesh=0, tuning_options={"n_bo_evaluations": 1}, jit=False)
    steps = [s for s in result.evidence.validation["steps"] if s["signal"] == "operating_point"]
    assert [s["channel"] for s in steps] == ["hot feed", "lean"]
    assert all(s["initial"]["verdict"] == "passed" and s["optimized"]["verdict"] == "passed" for s in steps)
    autoctl.write_report(result.out_dir, formats=("md",))
    text = (result.out_dir / "report" / "report.md").read_text()
    assert "| hot feed | operating point | +0.199 |" in text and "An operating point the plant lists" in text
