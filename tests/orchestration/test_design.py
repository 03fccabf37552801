"""design(): short-budget runs through the public API, determinism, resume, failures, evidence."""

from __future__ import annotations

import json

import numpy as np
import pytest

import autoctl
import autoctl.progress
from pathlib import Path
from autoctl.errors import UserInputError
from autoctl.evidence.record import EvidenceRecord
from autoctl.runfolder import EvaluationLog
from support.plants import GAS_PREHEATER, QUADRUPLE_TANK, REPO

FRAGILE_TANK = REPO / "tests" / "support" / "models" / "fragile_tank.py"
SHORT = {"budget": 14, "n_mesh": 2}  # 1 initial + 8 seed + 2 mesh + 3 BO for two loops


def _sequence(evidence: EvidenceRecord):
    return [(e.phase, tuple(e.theta), e.objective) for e in evidence.tuning.evaluations]


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("artifact_cache")


@pytest.fixture(scope="module")
def gas_run(tmp_path_factory, cache_dir):
    out = tmp_path_factory.mktemp("gas_run")
    return autoctl.design(GAS_PREHEATER, backend="template", out_dir=out, cache_dir=cache_dir, seed=3, **SHORT)


def test_gas_preheater_short_design_improves_and_pairs_physically(gas_run):
    assert [(p.cv, p.mv) for p in gas_run.pairing.pairs] == [("P", "m_out"), ("T", "Q")]
    assert len(gas_run.tuning.records) == SHORT["budget"]
    assert gas_run.best_metrics.objective <= gas_run.baseline_metrics.objective
    assert gas_run.improvement_percent < 0
    assert "<table>" in gas_run._repr_html_()


def test_the_design_leaves_the_collector_as_it_found_it(gas_run):
    """The heap frozen after the design's imports (autoctl.tuning.preload) is thawed when it returns."""
    import gc

    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_evidence_validates_against_its_schema_and_matches_the_result(gas_run):
    raw = json.loads((gas_run.out_dir / "evidence.json").read_text())
    evidence = EvidenceRecord.model_validate(raw)
    assert evidence.schema_id == "autoctl.evidence/1"
    assert len(evidence.tuning.evaluations) == SHORT["budget"]
    assert evidence.tuning.best_objective == pytest.approx(gas_run.best_metrics.objective, rel=1e-9)
    assert evidence.comparison.baseline.metrics["objective"] == pytest.approx(gas_run.baseline_metrics.objective)
    assert [s.name for s in evidence.stages] == ["generate", "configure", "scenario", "optimize", "replay"]
    for stage in evidence.stages:
        assert (gas_run.out_dir / "stages" / f"{stage.name}.json").is_file()
    # The streamed log holds the same evaluations as the final record.
    streamed = EvaluationLog(gas_run.out_dir / "evaluations.jsonl").read()
    assert [r.objective for r in streamed] == [e.objective for e in evidence.tuning.evaluations]
    assert all(a["ok"] for a in evidence.generation_attempts)


def test_same_seed_gives_an_identical_evaluation_sequence(gas_run, tmp_path, cache_dir):
    again = autoctl.design(GAS_PREHEATER, out_dir=tmp_path / "again", cache_dir=cache_dir, seed=3, **SHORT)
    assert _sequence(again.evidence) == _sequence(gas_run.evidence)
    # The rerun replayed the cached artifacts: no generation attempt was a fresh one.
    assert all(a["cached"] for a in again.evidence.generation_attempts)


def test_an_interrupted_run_resumes_to_the_same_result(gas_run, tmp_path, cache_dir):
    out = tmp_path / "interrupted"

    def interrupt_after_seven(record, total):
        if record.index == 6:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        autoctl.design(GAS_PREHEATER, out_dir=out, cache_dir=cache_dir, seed=3, progress=interrupt_after_seven, **SHORT)
    assert len(EvaluationLog(out / "evaluations.jsonl").read()) == 7
    resumed = autoctl.design(GAS_PREHEATER, out_dir=out, cache_dir=cache_dir, seed=3, **SHORT)
    assert _sequence(resumed.evidence) == _sequence(gas_run.evidence)
    assert resumed.evidence.stages[3].summary["resumed_from"] == 7


def test_quadruple_tank_short_design(tmp_path, cache_dir):
    result = autoctl.design(QUADRUPLE_TANK, out_dir=tmp_path / "qt", cache_dir=cache_dir, **SHORT)
    assert [(p.cv, p.mv) for p in result.pairing.pairs] == [("y1", "v1"), ("y2", "v2")]
    assert len(result.scenario.segments) == 8
    assert result.best_metrics.objective <= result.baseline_metrics.objective


def test_a_simulation_failure_is_a_penalised_evaluation_and_the_run_continues(tmp_path):
    # Kp up to 10x its initial value: the discrete P loop is unstable above Kp = 8, so the seed
    # point at the upper Kp bound drives the level out of its guard band.
    result = autoctl.design(FRAGILE_TANK, out_dir=tmp_path / "ft", preset="paper", budget=10, n_mesh=2,
                            kp_factors=(0.5, 10.0), jit=False)
    evaluations = result.evidence.tuning.evaluations
    failed = [e for e in evaluations if e.failed]
    assert failed, "the unstable seed point should fail"
    assert all(e.objective == 1e3 and "bound" in e.failure_reason for e in failed)
    assert len(evaluations) == 10
    assert not result.best_metrics.failed and result.best_metrics.objective < 1e3


def test_unknown_option_and_bad_values_are_clear_errors(tmp_path):
    with pytest.raises(UserInputError, match="unknown option"):
        autoctl.design(GAS_PREHEATER, out_dir=tmp_path, budgett=10)
    with pytest.raises(UserInputError, match="budget"):
        autoctl.design(GAS_PREHEATER, out_dir=tmp_path, budget=3)
    with pytest.raises(UserInputError, match="preset"):
        autoctl.design(GAS_PREHEATER, out_dir=tmp_path, preset="fast")
    with pytest.raises(UserInputError, match="seed"):
        autoctl.design(GAS_PREHEATER, out_dir=tmp_path, seed=-1)
    with pytest.raises(UserInputError, match="backend"):
        autoctl.design(GAS_PREHEATER, "gpt", out_dir=tmp_path)
    with pytest.raises(UserInputError, match="plant"):
        autoctl.design(42, out_dir=tmp_path)


def test_report_tables_hold_the_numbers_in_the_evidence(gas_run):
    files = gas_run.write_report()
    text = files.markdown.read_text()
    for path in files.figures.values():
        assert path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    base = gas_run.evidence.comparison.baseline.theta
    opt = gas_run.evidence.comparison.optimized.theta
    table_two = text.split("Table II")[1].split("## Figures")[0]
    for name in base:
        row = next(line for line in table_two.splitlines() if line.startswith(f"| {name} |"))
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert float(cells[2]) == pytest.approx(base[name], rel=1e-3)
        assert float(cells[3]) == pytest.approx(opt[name], rel=1e-3)
    aggregate = next(line for line in text.split("Table I")[1].splitlines() if line.startswith("| Aggregate | MAE"))
    mae = [float(c) for c in aggregate.strip("|").split("|")[2:4]]
    assert mae[0] == pytest.approx(gas_run.evidence.comparison.baseline.metrics["aggregate"]["mae"], rel=1e-3)
    assert mae[1] == pytest.approx(gas_run.evidence.comparison.optimized.metrics["aggregate"]["mae"], rel=1e-3)
    assert f"{gas_run.evidence.comparison.objective_change_percent:.2f}" in text


def test_import_autoctl_is_light():
    import subprocess
    import sys

    code = ("import sys, autoctl; heavy = [m for m in ('torch', 'botorch', 'litellm', 'matplotlib', 'casadi') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]"


def test_public_api_surface():
    assert callable(autoctl.load_plant) and callable(autoctl.design)
    with pytest.raises(AttributeError):
        autoctl.not_a_name  # noqa: B018
    plant = autoctl.load_plant(GAS_PREHEATER)
    assert np.isclose(plant.x_nominal[0] * plant.states[0].scale, 503.6267, atol=1e-4)


# ---------------------------------------------------------------------- run-folder integrity
def summary_of(result) -> dict:
    return next(s.summary for s in result.evidence.stages if s.name == "optimize")


def _log_lines(out) -> list[bytes]:
    return (out / "evaluations.jsonl").read_bytes().split(b"\n")[:-1]


def _corrupt(out, kind: str) -> None:
    path = out / "evaluations.jsonl"
    lines = _log_lines(out)
    if kind == "torn":
        path.write_bytes(b"\n".join(lines[:9]) + b"\n" + lines[9][:40])
    elif kind == "garbage_mid_file":
        path.write_bytes(b"\n".join(lines[:5] + [b"#### not json ####"] + lines[5:]) + b"\n")
    elif kind == "duplicated_last_line":
        path.write_bytes(b"\n".join(lines + [lines[-1]]) + b"\n")
    elif kind == "edited_objective":
        line = json.loads(lines[-1])
        line["record"]["objective"] = 1e-9
        path.write_bytes(b"\n".join(lines[:-1] + [json.dumps(line).encode()]) + b"\n")
    elif kind == "edited_and_rechained":  # checksums recomputed: only the replay of the best J can tell
        log = EvaluationLog(path)
        readout = log.inspect()
        records = list(readout.records)
        records[-1] = records[-1].model_copy(update={"objective": 1e-9, "incumbent": 1e-9})
        log.start(readout.configuration_sha256, records)
    elif kind in ("non_best_rechained", "error_norm_rechained", "incumbent_rechained"):
        log = EvaluationLog(path)  # an edit of a record that is not the best one, checksums recomputed
        readout = log.inspect()
        records = list(readout.records)
        best = min(range(len(records)), key=lambda i: records[i].objective)
        i = 4 if best != 4 else 5
        update = {"non_best_rechained": {"objective": records[i].objective * 1.01},
                  "error_norm_rechained": {"mae_n": (records[i].mae_n or 0.0) * 2 + 1e-6},
                  "incumbent_rechained": {"incumbent": records[i].incumbent / 3}}[kind]
        records[i] = records[i].model_copy(update=update)
        log.start(readout.configuration_sha256, records)
    elif kind == "emptied":  # a log cut to nothing (the header too) beside the run's run.json
        path.write_bytes(b"")
    else:
        raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["torn", "garbage_mid_file", "duplicated_last_line", "edited_objective",
                                  "edited_and_rechained", "non_best_rechained", "error_norm_rechained",
                                  "incumbent_rechained", "emptied"])
def test_a_damaged_log_resumes_to_the_uninterrupted_result(gas_run, tmp_path, cache_dir, kind):
    import shutil

    out = Path(shutil.copytree(gas_run.out_dir, tmp_path / "run"))
    _corrupt(out, kind)
    notices = []

    class Notices(autoctl.progress.ProgressSink):
        def notice(self, text):
            notices.append(text)

    again = autoctl.design(GAS_PREHEATER, out_dir=out, cache_dir=cache_dir, seed=3, progress=Notices(), **SHORT)
    assert _sequence(again.evidence) == _sequence(gas_run.evidence)
    assert again.evidence.tuning.best_objective == gas_run.evidence.tuning.best_objective
    assert [r.index for r in EvaluationLog(out / "evaluations.jsonl").read()] == list(range(SHORT["budget"]))
    assert kind == "emptied" or notices, "a repaired log must be reported"
    expected = {"torn": "cut off by an interrupted write", "garbage_mid_file": "line 6: not a log record",
                "duplicated_last_line": "a repeat of line", "edited_objective": "checksum mismatch for evaluation #13",
                "edited_and_rechained": "evaluation #14 records J = 1e-09 but simulates to",
                "non_best_rechained": "records J = ", "error_norm_rechained": "records mae_n = ",
                "incumbent_rechained": "records incumbent that the tuner does not derive",
                "emptied": None}[kind]
    if expected is None:
        assert summary_of(again)["resumed_from"] == 0
        return
    assert any(expected in n for n in notices), notices
    if kind in ("garbage_mid_file", "edited_objective", "edited_and_rechained", "non_best_rechained",
                "error_norm_rechained", "incumbent_rechained"):
        assert list(out.glob("evaluations.jsonl.damaged-*")), "the log as found must be kept"
    summary = again.evidence.stages[3].summary
    assert summary["log_notices"] == notices
    if kind == "garbage_mid_file":
        assert summary["resumed_from"] == SHORT["budget"]  # the records after the garbage were kept


def test_a_resume_takes_the_recorded_rounds_and_refuses_a_forged_one(gas_run, tmp_path, cache_dir):
    """tuner_steps.jsonl holds every BO round; the last covered round is always recomputed on resume."""
    import shutil

    from autoctl.orchestration.resume import step_log
    from autoctl.tuning.steps import TunerStep

    steps = step_log(gas_run.out_dir).read()
    # 3 BO evaluations: one round of the auto preset's batch (q >= 3), or three of one.
    assert steps and [s.index for s in steps] == list(range(len(steps))) and all(s.intact() for s in steps)
    assert sum(len(s.proposal) for s in steps) == 3
    out = Path(shutil.copytree(gas_run.out_dir, tmp_path / "run"))
    log = step_log(out)
    readout = log.inspect()
    forged = steps[-1].model_copy(update={"proposal": [[0.5] * 4] * len(steps[-1].proposal)})
    forged = forged.model_copy(update={"sha256": TunerStep.digest(forged.hyperparameters, forged.shapes,
                                                                   forged.proposal)})
    log.start(readout.configuration_sha256, [*steps[:-1], forged])  # re-chained: only recomputing can tell
    with pytest.raises(UserInputError, match=f"BO round {len(steps) - 1}"):
        autoctl.design(GAS_PREHEATER, out_dir=out, cache_dir=cache_dir, seed=3, **SHORT)


def test_a_changed_configuration_is_refused_and_fresh_moves_the_old_run_aside(gas_run, tmp_path, cache_dir):
    import shutil

    from autoctl.errors import RunFolderError

    out = Path(shutil.copytree(gas_run.out_dir, tmp_path / "run"))
    before = (out / "evidence.json").read_bytes()
    with pytest.raises(RunFolderError, match=r"holds a run with a different configuration \(budget: 14 -> 15\)") as info:
        autoctl.design(GAS_PREHEATER, out_dir=out, cache_dir=cache_dir, seed=3, budget=15, n_mesh=2)
    assert "--fresh" in str(info.value)
    assert (out / "evidence.json").read_bytes() == before  # untouched
    fresh = autoctl.design(GAS_PREHEATER, out_dir=out, cache_dir=cache_dir, seed=3, budget=15, n_mesh=2, resume=False)
    assert len(fresh.evidence.tuning.evaluations) == 15
    (previous,) = (out / "previous").iterdir()
    assert (previous / "evidence.json").read_bytes() == before


@pytest.mark.allow_network
def test_a_budget_too_small_is_refused_before_any_backend_request(openai_server, tmp_path):
    options = {"api_base": openai_server.url + "/v1", "api_key": "sk-test-budget"}
    for bad in ({"budget": 3}, {"budget": "20"}, {"n_mesh": -1}, {"n_mesh": 2.5}, {"seed": "1"}):
        with pytest.raises(UserInputError) as info:
            autoctl.design(GAS_PREHEATER, "litellm:openai/test-model", out_dir=tmp_path / "o", backend_options=options,
                           **bad)
        assert "(--" in info.value.field  # the option is named as the CLI user typed it
    assert openai_server.requests == []
    assert not (tmp_path / "o" / "generated").exists()


def test_a_failed_design_keeps_every_attempt_with_its_errors_tokens_and_cost(tmp_path):
    from autoctl.backends import BackendError, ScriptedBackend
    from autoctl.errors import GenerationError

    # Attempt 1 fails validation, attempt 2 repeats it (the pipeline stops: no repair coming).
    backend = ScriptedBackend(["x = 1\n", "x = 1\n"], name="scripted-failing")
    with pytest.raises(GenerationError, match="repeated the module"):
        autoctl.design(GAS_PREHEATER, backend, out_dir=tmp_path / "gen", cache_dir=False, **SHORT)
    record = json.loads((tmp_path / "gen" / "generation.json").read_text())
    assert record["status"] == "failed" and "GenerationError" in record["error"]
    (first,) = record["attempts"]  # the repeat is refused before it is validated
    assert (first["task"], first["attempt"], first["ok"]) == ("pairing", 1, False)
    assert first["error_stage"] and first["error_reason"] and first["response_sha256"] and first["prompt_sha256"]
    assert first["prompt_tokens"] > 0 and first["completion_tokens"] == 3 and first["cost_usd"] == 0
    assert record["new_request_totals"]["prompt_tokens"] == first["prompt_tokens"]

    down = ScriptedBackend([BackendError("provider down")], name="scripted-down")
    with pytest.raises(BackendError, match="provider down"):
        autoctl.design(GAS_PREHEATER, down, out_dir=tmp_path / "down", cache_dir=False, **SHORT)
    record = json.loads((tmp_path / "down" / "generation.json").read_text())
    assert record["status"] == "failed" and record["attempts"][0]["error_stage"] == "backend"
    assert "provider down" in record["attempts"][0]["error_reason"]


@pytest.mark.allow_network
def test_retries_of_a_backend_that_gave_up_are_counted_in_generation_json(openai_server, tmp_path):
    from autoctl.backends import BackendError
    from support.openai_server import Reply

    openai_server.enqueue(*[Reply.error(500)] * 5)  # the first try and 4 retries, all refused
    options = {"api_base": openai_server.url + "/v1", "api_key": "sk-test-retries", "max_retries": 4,
               "backoff_s": 0.01}
    with pytest.raises(BackendError, match=r"after 5 attempt\(s\)"):
        autoctl.design(GAS_PREHEATER, "litellm:openai/test-model", out_dir=tmp_path / "o", backend_options=options,
                       cache_dir=False, allow_weak_sandbox=True, **SHORT)
    record = json.loads((tmp_path / "o" / "generation.json").read_text())
    (attempt,) = record["attempts"]
    assert attempt["error_stage"] == "backend" and attempt["retries"] == 4
    assert len(openai_server.chat_requests) == 5
