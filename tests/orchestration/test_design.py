"""design(): short-budget runs through the public API, determinism, resume, failures, evidence."""

from __future__ import annotations

import json

import numpy as np
import pytest

import autoctl
from autoctl.errors import UserInputError
from autoctl.evidence.record import EvaluationLog, EvidenceRecord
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
