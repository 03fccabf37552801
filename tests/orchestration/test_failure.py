"""A failed design keeps its evidence, and `autoctl report` renders it."""

from __future__ import annotations

import pytest

import autoctl
from autoctl.cli import EXIT_DESIGN_FAILED, EXIT_OK, EXIT_USER_ERROR, main
from autoctl.errors import ScenarioError
from autoctl.evidence.record import EvidenceRecord
from support.plants import GAS_PREHEATER

SHORT = {"budget": 14, "n_mesh": 2}


def never_settles(ctx, *upstream):
    raise ScenarioError("T never settles within 2000 s: still moving 0.4 % per 100 s at the end of the window.")


def test_failed_scenario_stage_writes_what_was_established(tmp_path, capsys):
    out = tmp_path / "failed"
    with pytest.raises(ScenarioError, match="never settles"):
        autoctl.design(GAS_PREHEATER, out_dir=out, strategies={"scenario": never_settles}, **SHORT)
    ev = EvidenceRecord.read(out)
    assert ev.status == "failed" and ev.comparison is None and ev.tuning is None
    assert ev.failure.stage == "generate" and ev.failure.error_type == "ScenarioError"
    assert "never settles" in ev.failure.message
    # Established before the failure: the plant, its linearization, the pairing with its probes,
    # the controller spec, and every generation attempt.
    assert ev.plant["name"] == "gas_preheater"
    assert len(ev.linearization["eigenvalues"]) == 2
    assert [(p["cv"], p["mv"]) for p in ev.pairing["pairs"]] == [("P", "m_out"), ("T", "Q")]
    assert len(ev.pairing["gain_matrix"]) == 2
    assert [lp["cv"] for lp in ev.controller_spec["loops"]] == ["P", "T"]
    assert ev.scenario is None
    assert [a["task"] for a in ev.generation_attempts][:2] == ["pairing", "controller_spec"]
    assert [s.status for s in ev.stages] == ["failed"]

    assert main(["report", str(out)]) == EXIT_OK
    text = (out / "report" / "report.md").read_text()
    assert "(FAILED)" in text and "Failed in stage** `generate` with `ScenarioError`" in text
    assert "never settles" in text and "## Pairing" in text and "Relative gain array" in text
    assert "Open-loop eigenvalues" in text and "## Controller structure" in text
    assert (out / "report" / "report.html").is_file()


def test_failure_during_tuning_keeps_the_evaluations_so_far(tmp_path):
    out = tmp_path / "tuning_failure"

    def broken_progress(record, total):
        if record.index == 4:
            raise RuntimeError("progress display broke")

    with pytest.raises(RuntimeError, match="progress display broke"):
        autoctl.design(GAS_PREHEATER, out_dir=out, progress=broken_progress, **SHORT)
    ev = EvidenceRecord.read(out)
    assert ev.failure.stage == "optimize" and ev.failure.error_type == "RuntimeError"
    assert ev.configuration["evaluations_before_failure"] == 5
    assert ev.scenario is not None and ev.configuration["configuration_sha256"]
    assert [s.name for s in ev.stages] == ["generate", "configure", "scenario", "optimize"]
    assert ev.stages[-1].status == "failed"


def test_cli_points_at_the_failure_evidence(tmp_path, capsys, monkeypatch):
    from autoctl.orchestration import stages

    def no_closed_loop(*args, **kwargs):
        raise ScenarioError("the closed loop could not be compiled")

    monkeypatch.setattr(stages, "scenario", no_closed_loop)
    out = tmp_path / "cli"
    code = main(["design", str(GAS_PREHEATER), "--out", str(out), "--budget", "14", "--n-mesh", "2", "--quiet",
                 "--no-report"])
    assert code == EXIT_DESIGN_FAILED
    ev = EvidenceRecord.read(out)
    assert ev.failure.stage == "scenario" and "could not be compiled" in ev.failure.message
    assert ev.pairing is not None and ev.configuration["configuration_sha256"]
    assert [s.name for s in ev.stages] == ["generate", "configure", "scenario"]
    assert f"render it with 'autoctl report {out}'" in capsys.readouterr().err
    assert main(["report", str(out)]) == EXIT_OK


def test_errors_before_any_work_leave_no_record(tmp_path, capsys):
    out = tmp_path / "early"
    assert main(["design", str(GAS_PREHEATER), "--out", str(out), "--budget", "3", "--quiet"]) == EXIT_USER_ERROR
    assert not (out / "evidence.json").exists()
    assert "autoctl report" not in capsys.readouterr().err


def test_a_failed_rerun_never_replaces_a_finished_runs_evidence(tmp_path, capsys, monkeypatch):
    from autoctl.orchestration import stages

    out = tmp_path / "finished"
    args = ["design", str(GAS_PREHEATER), "--out", str(out), "--budget", "14", "--n-mesh", "2", "--quiet",
            "--no-report"]
    assert main(args) == EXIT_OK
    finished = (out / "evidence.json").read_bytes()

    def no_closed_loop(*args, **kwargs):
        raise ScenarioError("the closed loop could not be compiled")

    monkeypatch.setattr(stages, "scenario", no_closed_loop)
    capsys.readouterr()
    assert main(args) == EXIT_DESIGN_FAILED
    assert (out / "evidence.json").read_bytes() == finished, "the finished run's evidence was replaced"
    [record] = list((out / "failed").glob("*/evidence.json"))
    ev = EvidenceRecord.read(record)
    assert ev.status == "failed" and ev.failure.stage == "scenario"
    err = capsys.readouterr().err
    assert f"render it with 'autoctl report {record.parent}'" in err and "was left as it was" in err
    assert main(["report", str(record.parent)]) == EXIT_OK
