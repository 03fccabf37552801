"""Goals through design() and the CLI: verdicts in result, evidence and report; exit code 4 when unmet."""

from __future__ import annotations

import json

import pytest

import autoctl
from autoctl.cli import EXIT_GOALS_UNMET, EXIT_USER_ERROR, main
from autoctl.evidence import EvidenceRecord
from support.plants import first_order_metadata, write_first_order

SHORT = ["--budget", "11", "--n-mesh", "2", "--quiet"]  # 1 initial + 4 seed + 2 mesh + 4 BO


def test_unmet_goal_gives_exit_4_with_least_violating_design_in_evidence_and_report(tmp_path, capsys):
    model = write_first_order(tmp_path)
    goals = tmp_path / "goals.toml"
    # Settling a 0.4 m step in 15 s needs the MV to move 0.2 m; at 1e-4 m/s that takes 2000 s: infeasible.
    goals.write_text("[cvs.y]\nsettling_time_max = 15\n\n[mvs.u]\nrate_max = 0.0001\n")
    code = main(["design", str(model), "--out", str(tmp_path / "run"), "--goals", str(goals), "--preset", "simc",
                 *SHORT])
    out = capsys.readouterr()
    assert code == EXIT_GOALS_UNMET == 4
    assert "✗" in out.out and "u.rate_max" in out.out and "least-violating" in out.out
    assert "not every goal is met (exit 4)" in out.err
    evidence = EvidenceRecord.read(tmp_path / "run")
    g = evidence.goals
    assert g["all_met"] is False and g["feasible_found"] is False and g["feasible_evaluations"] == 0
    assert g["infeasible"] and set(g["infeasible"]) <= {"y.settling_time_max", "u.rate_max"}
    assert all(v > 0 for v in g["infeasible"].values())
    assert [v["goal"] for v in g["optimized"]] == ["settling_time_max", "rate_max"]
    assert all(e.constraints is not None and len(e.constraints) == 2 for e in evidence.tuning.evaluations)
    # The chosen evaluation is the one with the smallest total violation.
    totals = [sum(max(c, 0) for c in e.constraints) for e in evidence.tuning.evaluations]
    assert totals[evidence.tuning.best_index] == min(totals)
    report = (tmp_path / "run" / "report" / "report.md").read_text()
    assert "## Design goals" in report and "✗ missed" in report and "`u.rate_max`" in report


def test_malformed_goals_file_is_a_user_error_before_any_tuning(tmp_path, capsys):
    model = write_first_order(tmp_path)
    goals = tmp_path / "goals.json"
    goals.write_text(json.dumps({"cvs": {"y": {"settling_time": 3}}}))
    assert main(["design", str(model), "--out", str(tmp_path / "run"), "--goals", str(goals), *SHORT]) == EXIT_USER_ERROR
    err = capsys.readouterr().err
    assert "goals.json:goals.cvs.y.settling_time" in err and "spelling" in err
    run = tmp_path / "run"
    if (run / "evidence.json").exists():  # a failed design records why, and has tuned nothing
        evidence = EvidenceRecord.read(run)
        assert evidence.status == "failed" and evidence.tuning is None


def test_metadata_goals_met_by_design_with_verdicts_on_the_result(tmp_path):
    meta = first_order_metadata(goals={"cvs": {"y": {"settling_time_max": 15.0, "steady_state_error_max_percent": 2.0}},
                                       "mvs": {"u": {"rate_max": 100.0}}})
    result = autoctl.design(write_first_order(tmp_path, meta), out_dir=tmp_path / "run", preset="simc", budget=11,
                            n_mesh=2)
    assert result.goals_met is True
    assert [v.label for v in result.goal_verdicts] == ["y.settling_time_max", "y.steady_state_error_max_percent",
                                                      "u.rate_max"]
    assert result.evidence.goals["all_met"] and result.evidence.goals["feasible_found"]
    assert result.evidence.configuration["goals"]["cvs"]["y"]["settling_time_max"] == 15.0
    # J is minimized among feasible evaluations only.
    feasible = [e for e in result.evidence.tuning.evaluations if all(c <= 0 for c in e.constraints)]
    assert result.evidence.tuning.best_objective == pytest.approx(min(e.objective for e in feasible))
