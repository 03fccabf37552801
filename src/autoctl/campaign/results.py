"""The campaign's tidy table: one row per design, its factors and its outcome figures.

Each finished design leaves ``campaign-design.json`` in its run folder (written by the worker once
design() has returned or failed): the task, the outcome read from ``evidence.json`` and how the run
went (wall time, memory, worker). The table ``campaign.csv`` is rebuilt from those files, so it
always agrees with the run folders, and a rerun that skips finished designs still lists them.

Columns: ``design_id``, the factors (``plant``, ``operating_point``, ``preset``, ``backend``,
``seed``, ``budget``, ``goals``), ``status`` (``completed`` | ``failed`` | ``error`` | ``pending``),
``success``, ``J0``, ``J_star``, ``reduction_percent`` (``(J* − J0)/J0 · 100``, negative is better),
``evaluations``, ``failed_evaluations``, ``goals_met`` (the evidence's ``goals.all_met``; empty
for a design without goals), the optimized controller's ``phase_margin_deg``, ``gain_margin``,
``sensitivity_peak`` (smallest / smallest / largest over the loops) and ``margins_ok`` (the
evidence's ``robustness.optimized``; empty when the plant could not be linearized),
``validation_worse`` (validation steps beyond the scenario that the optimized controller oscillates
on or loses where the initial one does neither; empty for a record without them), ``wall_time_s``,
``rss_peak_mb`` (worker process at its peak during the design),
``design_rss_increase_mb`` (that peak less the worker's size when the design started),
``sandbox_rss_peak_mb`` (the sandbox children together), ``worker``, ``error``.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

from ..evidence.atomic import atomic_write_text
from .spec import DesignTask

MARKER_NAME = "campaign-design.json"
TABLE_NAME = "campaign.csv"
FACTOR_COLUMNS = ("plant", "operating_point", "preset", "backend", "seed", "budget", "goals")
OUTCOME_COLUMNS = ("status", "success", "J0", "J_star", "reduction_percent", "evaluations", "failed_evaluations",
                   "goals_met", "phase_margin_deg", "gain_margin", "sensitivity_peak", "margins_ok",
                   "validation_worse")
RUN_COLUMNS = ("wall_time_s", "rss_peak_mb", "design_rss_increase_mb", "sandbox_rss_peak_mb", "worker", "error")


def run_dir_of(out_dir: Path, task: DesignTask) -> Path:
    return Path(out_dir) / "designs" / task.design_id


def read_marker(run_dir: Path) -> dict[str, Any] | None:
    path = Path(run_dir) / MARKER_NAME
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except ValueError:
        return None  # a torn write cannot happen (atomic), but a hand-edited file is not trusted


def is_finished(out_dir: Path, task: DesignTask) -> bool:
    marker = read_marker(run_dir_of(out_dir, task))
    return marker is not None and marker.get("task_sha256") == task.task_sha256


def outcome_from_evidence(evidence) -> dict[str, Any]:
    """The outcome figures of one finished design, read from its evidence record."""
    raw = evidence.model_dump(mode="json")
    baseline, optimized = raw["comparison"]["baseline"]["metrics"], raw["comparison"]["optimized"]["metrics"]
    goals = raw.get("goals") or {}
    margins = (raw.get("robustness") or {}).get("optimized") or {}
    return {
        "J0": baseline.get("objective"),
        "J_star": optimized.get("objective"),
        "reduction_percent": raw["comparison"]["objective_change_percent"],
        "evaluations": len(raw["tuning"]["evaluations"]),
        "failed_evaluations": sum(bool(e.get("failed")) for e in raw["tuning"]["evaluations"]),
        "goals_met": goals.get("all_met") if goals else None,
        # the optimized controller's loop margins on the linearization (None: not linearizable)
        "phase_margin_deg": margins.get("min_phase_margin_deg"),
        "gain_margin": margins.get("min_gain_margin"),
        "sensitivity_peak": margins.get("max_sensitivity_peak"),
        "margins_ok": margins.get("meets_requirements"),
        "validation_worse": (raw.get("validation") or {}).get("optimized_worse"),
        "optimized_failed": bool(optimized.get("failed")),
    }


def is_success(status: str, outcome: dict[str, Any]) -> bool:
    """Completed, the optimized replay did not fail, J* did not get worse, no goal missed, margins met,
    and no validation step beyond the scenario oscillating or lost where the initial controller held."""
    if status != "completed":
        return False
    j0, js = outcome.get("J0"), outcome.get("J_star")
    return (not outcome.get("optimized_failed") and j0 is not None and js is not None and js <= j0
            and outcome.get("goals_met") is not False and outcome.get("margins_ok") is not False
            and not outcome.get("validation_worse"))


def design_row(task: DesignTask, marker: dict[str, Any] | None, error: str | None = None) -> dict[str, Any]:
    """One table row: the factors, then the outcome (``pending`` / ``error`` when there is none)."""
    row: dict[str, Any] = {"design_id": task.design_id, **task.factors()}
    if marker is None or marker.get("task_sha256") != task.task_sha256:
        row.update({"status": "error" if error else "pending", "success": False, "error": _one_line(error)})
        return row
    outcome = dict(marker.get("outcome") or {})
    outcome.pop("optimized_failed", None)
    memory = marker.get("memory") or {}
    row.update({"status": marker["status"], "success": bool(marker.get("success")), **outcome,
                "wall_time_s": marker.get("wall_time_s"), "rss_peak_mb": memory.get("rss_peak_mb"),
                "design_rss_increase_mb": memory.get("design_rss_increase_mb"),
                "sandbox_rss_peak_mb": memory.get("sandbox_rss_peak_mb"), "worker": marker.get("worker"),
                "error": _one_line(marker.get("error"))})
    return row


def _one_line(text: str | None) -> str | None:
    """Errors carry tracebacks; a table cell reads better on one line (the marker keeps the original)."""
    return None if text is None else " / ".join(part.strip() for part in str(text).splitlines() if part.strip())


def collect_rows(out_dir: Path, tasks: list[DesignTask], errors: dict[str, str] | None = None) -> list[dict[str, Any]]:
    errors = errors or {}
    return [design_row(t, read_marker(run_dir_of(out_dir, t)), errors.get(t.design_id)) for t in tasks]


def table_columns(rows: list[dict[str, Any]]) -> list[str]:
    return ["design_id", *FACTOR_COLUMNS, *OUTCOME_COLUMNS, *RUN_COLUMNS]


def write_table(out_dir: Path, rows: list[dict[str, Any]]) -> Path:
    """Write ``campaign.csv`` (atomically: a reader never sees half a table)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=table_columns(rows), extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if v is None else v for k, v in row.items()})
    return atomic_write_text(Path(out_dir) / TABLE_NAME, buffer.getvalue())


def read_table(path: Path) -> list[dict[str, Any]]:
    """Read ``campaign.csv`` back with numbers and booleans typed (for the report and for users)."""
    with open(path, newline="", encoding="utf-8") as handle:
        return [{k: _typed(v) for k, v in row.items()} for row in csv.DictReader(handle)]


def _typed(text: str):
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text
