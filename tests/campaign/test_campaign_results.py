"""The campaign table, the success rule, the per-factor report and the evidence comparison."""

from __future__ import annotations

import json

import numpy as np
import pytest

from autoctl.campaign.compare import comparable_evidence, evidence_differences
from autoctl.campaign.report import BOX_PLOT, HEAT_MAP, factor_summary, write_campaign_report
from autoctl.campaign.results import (
    MARKER_NAME, collect_rows, design_row, is_success, read_table, run_dir_of, write_table,
)
from support.campaigns import small_campaign


def _marker(task, status="completed", reduction=-20.0, **outcome):
    return {"task_sha256": task.task_sha256, "status": status, "success": status == "completed",
            "outcome": {"J0": 1.0, "J_star": 1.0 + reduction / 100, "reduction_percent": reduction, "evaluations": 13,
                        "failed_evaluations": 0, "goals_met": None, **outcome},
            "error": None if status == "completed" else "GenerationError: no valid pairing\nTraceback ...",
            "wall_time_s": 4.2, "memory": {"rss_peak_mb": 500.0, "design_rss_increase_mb": 20.0,
                                           "sandbox_rss_peak_mb": 90.0}, "worker": "host:1"}


@pytest.mark.parametrize("status, outcome, expected", [
    ("completed", {"J0": 2.0, "J_star": 1.0}, True),
    ("completed", {"J0": 2.0, "J_star": 2.0}, True),
    ("completed", {"J0": 1.0, "J_star": 2.0}, False),
    ("completed", {"J0": 2.0, "J_star": 1.0, "optimized_failed": True}, False),
    ("completed", {"J0": 2.0, "J_star": 1.0, "goals_met": False}, False),
    ("completed", {"J0": 2.0, "J_star": 1.0, "goals_met": True, "margins_ok": False}, False),
    ("completed", {"J0": 2.0, "J_star": 1.0, "goals_met": True, "margins_ok": True}, True),
    ("completed", {"J0": 2.0, "J_star": 1.0, "margins_ok": True, "validation_worse": 1}, False),
    ("completed", {"J0": 2.0, "J_star": 1.0, "margins_ok": True, "validation_worse": 0}, True),
    ("failed", {}, False),
])
def test_success_needs_a_completed_design_that_did_not_get_worse(status, outcome, expected):
    assert is_success(status, outcome) is expected


def test_the_table_has_one_row_per_design_with_factors_and_outcome(tmp_path):
    campaign = small_campaign(tmp_path)
    tasks = campaign.expand()
    folder = run_dir_of(campaign.out_dir, tasks[0])
    folder.mkdir(parents=True)
    (folder / MARKER_NAME).write_text(json.dumps(_marker(tasks[0])))
    rows = collect_rows(campaign.out_dir, tasks, errors={tasks[1].design_id: "KilledWorker: twice"})
    path = write_table(campaign.out_dir, rows)
    back = read_table(path)
    assert [r["status"] for r in back] == ["completed", "error", "pending", "pending"]
    first = back[0]
    assert (first["plant"], first["preset"], first["seed"], first["budget"]) == ("quadruple_tank", "paper", 0, 13)
    assert first["reduction_percent"] == -20.0 and first["success"] is True and first["rss_peak_mb"] == 500.0
    assert back[1]["error"] == "KilledWorker: twice" and back[2]["J0"] is None


def test_a_marker_of_another_task_does_not_count(tmp_path):
    campaign = small_campaign(tmp_path)
    task, other = campaign.expand()[:2]
    assert design_row(task, _marker(other))["status"] == "pending"


def test_factor_summaries_give_median_and_iqr_over_completed_designs():
    rows = [{"preset": "paper", "status": "completed", "success": True, "reduction_percent": v} for v in (-10, -20, -30, -40)]
    rows.append({"preset": "paper", "status": "failed", "success": False, "reduction_percent": None})
    rows.append({"preset": "simc", "status": "completed", "success": False, "reduction_percent": 5.0})
    paper, simc = factor_summary(rows, "preset")
    assert (paper["designs"], paper["completed"], paper["success_rate"]) == (5, 4, 0.8)
    assert paper["median_reduction_percent"] == pytest.approx(-25.0)
    assert paper["iqr_reduction_percent"] == pytest.approx(tuple(np.percentile([-10, -20, -30, -40], [25, 75])))
    assert simc["median_reduction_percent"] == 5.0 and simc["success_rate"] == 0.0


def test_the_report_has_summaries_figures_and_the_failures(tmp_path):
    campaign = small_campaign(tmp_path)
    tasks = campaign.expand()
    rows = [design_row(t, _marker(t, reduction=-10.0 * (i + 1))) for i, t in enumerate(tasks[:3])]
    rows.append(design_row(tasks[3], _marker(tasks[3], status="failed")))
    report = write_campaign_report(campaign.out_dir, rows, title="unit")
    text = report.read_text()
    assert "### by preset" in text and "### by seed" in text and "### by plant" not in text  # plant did not vary
    assert "no valid pairing / Traceback" in text
    for figure in (BOX_PLOT, HEAT_MAP):
        assert (campaign.out_dir / figure).stat().st_size > 5000


def _evidence():
    return {"created_utc": "2026-01-01T00:00:00", "plant": {"name": "p", "source_path": "/a/model.py"},
            "generation_attempts": [{"task": "pairing", "ok": False, "response_sha256": "x", "cached": False},
                                    {"task": "pairing", "ok": True, "response_sha256": "y", "cached": False,
                                     "validation_time_s": 1.0, "module_path": "/a/generated/p.py"}],
            "modules": {"pairing": "/a/generated/p.py"},
            "tuning": {"evaluations": [{"theta": [1.0, 2.0], "objective": 0.5, "wall_time_s": 0.1}]},
            "stages": [{"name": "optimize", "wall_time_s": 3.0, "summary": {"resumed_from": 0, "best_objective": 0.5}}]}


def test_evidence_comparison_ignores_timings_paths_and_history_only():
    a, b = _evidence(), _evidence()
    b["created_utc"] = "2027-01-01T00:00:00"
    b["plant"]["source_path"] = "/b/model.py"
    b["modules"] = {"pairing": "/b/generated/p.py"}
    b["generation_attempts"] = [dict(a["generation_attempts"][1], cached=True, validation_time_s=2.0,
                                     module_path="/b/generated/p.py")]
    b["tuning"]["evaluations"][0]["wall_time_s"] = 9.0
    b["stages"][0].update(wall_time_s=1.0, summary={"resumed_from": 7, "best_objective": 0.5})
    assert evidence_differences(a, b) == []
    assert comparable_evidence(a) == comparable_evidence(b)
    b["tuning"]["evaluations"][0]["theta"] = [1.0, 2.0000001]
    assert evidence_differences(a, b) == ["tuning.evaluations[0].theta[1]: 2.0 != 2.0000001"]
