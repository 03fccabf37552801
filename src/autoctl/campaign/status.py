"""Progress of a campaign, read from its folder alone (works from any machine that shares it).

A design is *finished* (its ``campaign-design.json`` matches the task), *started* (its run folder
has evaluations but no marker: running now, or interrupted when no runner holds the campaign lock)
or *pending*. The bar counts designs, with each started design credited by the fraction of its
evaluation budget already in its ``evaluations.jsonl``.

``autoctl campaign --status`` never executes plant code: it reads the designs the runner recorded
in ``campaign.json`` (:func:`recorded_tasks`); before any run it counts the spec's factor levels.
Expanding the spec would load (execute) every model file.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path

from .results import is_finished, read_marker, run_dir_of
from .spec import Campaign, DesignTask


@dataclass(frozen=True)
class CampaignProgress:
    total: int
    completed: int
    failed: int
    started: int
    pending: int
    fraction: float
    evaluations: int
    running: bool

    @property
    def finished(self) -> int:
        return self.completed + self.failed


def runner_active(out_dir: Path) -> bool:
    """Whether some process holds the campaign lock (a runner is working on this folder now)."""
    from filelock import FileLock, Timeout

    from .execution import LOCK_NAME  # noqa: F401 (execution imports no dask at module level)

    path = Path(out_dir) / LOCK_NAME
    if not path.exists():
        return False
    lock = FileLock(str(path))
    try:
        lock.acquire(timeout=0)
    except Timeout:
        return True
    lock.release()
    return False


def _budget(run_dir: Path, task: DesignTask) -> int | None:
    if task.budget is not None:
        return task.budget
    try:  # the default budget depends on the loop count: design() wrote it into run.json
        return int(json.loads((run_dir / "run.json").read_text())["configuration"]["budget"])
    except (OSError, ValueError, KeyError):
        return None


def recorded_tasks(campaign: Campaign) -> list[DesignTask] | None:
    """The designs the last runner recorded in ``<out>/campaign.json``; ``None`` before any run."""
    try:
        designs = json.loads((campaign.out_dir / "campaign.json").read_text(encoding="utf-8"))["designs"]
        return [DesignTask.model_validate({k: v for k, v in d.items() if k != "design_id"}) for d in designs]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _spec_design_count(campaign: Campaign) -> int:
    """How many designs the spec names, from its factor levels alone (no model file is loaded)."""
    if campaign.designs is not None:
        return len(campaign.designs)
    files = [p for i, pattern in enumerate(campaign.plants) for p in campaign._plant_files(i, pattern)]
    per_plant = sum(1 for path in files for op in campaign.operating_points if not op.plants or path.stem in op.plants)
    return per_plant * len(campaign.presets) * len(campaign.backends) * len(campaign.seeds) * len(campaign.budgets) \
        * len(campaign.goals)


def campaign_progress(campaign: Campaign, tasks: list[DesignTask] | None = None) -> CampaignProgress:
    """Progress from the folder; ``tasks`` default to :func:`recorded_tasks` (no plant code runs)."""
    tasks = tasks if tasks is not None else recorded_tasks(campaign)
    out = campaign.out_dir
    if tasks is None:  # never run: every design the spec names is pending
        total = _spec_design_count(campaign)
        return CampaignProgress(total=total, completed=0, failed=0, started=0, pending=total, fraction=0.0,
                                evaluations=0, running=runner_active(out))
    completed = failed = started = evaluations = 0
    credit = 0.0
    for task in tasks:
        run_dir = run_dir_of(out, task)
        if is_finished(out, task):
            marker = read_marker(run_dir) or {}
            completed += marker.get("status") == "completed"
            failed += marker.get("status") != "completed"
            evaluations += int((marker.get("outcome") or {}).get("evaluations") or 0)
            credit += 1.0
            continue
        log = run_dir / "evaluations.jsonl"
        if log.is_file():
            done = sum(1 for line in log.read_text(encoding="utf-8").splitlines() if line.strip())
            started += 1
            evaluations += done
            budget = _budget(run_dir, task)
            credit += min(done / budget, 0.99) if budget else 0.0
    total = len(tasks)
    return CampaignProgress(total=total, completed=completed, failed=failed, started=started,
                            pending=total - completed - failed - started, fraction=credit / max(total, 1),
                            evaluations=evaluations, running=runner_active(out))


def render(progress: CampaignProgress, width: int = 30) -> str:
    filled = int(round(width * progress.fraction))
    if progress.running:
        state = "running"
    elif progress.finished == progress.total:
        state = "done"
    else:
        state = "not started" if progress.finished == progress.started == 0 else "stopped"
    started = "started" if progress.running else "interrupted"
    return (f"campaign [{'#' * filled}{'-' * (width - filled)}] {progress.finished}/{progress.total} designs "
            f"({progress.completed} completed, {progress.failed} failed, {progress.started} {started}, "
            f"{progress.pending} pending)  {progress.evaluations} evaluations  {state}")


def watch(campaign: Campaign, *, stream=sys.stderr, interval_s: float = 1.0, stop: threading.Event | None = None,
          live: bool = True, tasks: list[DesignTask] | None = None) -> CampaignProgress:
    """Print the bar; while a runner is active (or until ``stop``), redraw it every ``interval_s``.

    ``tasks``: the runner passes its expanded designs; ``None`` reads them from the folder each time.
    """
    tty = getattr(stream, "isatty", lambda: False)()
    last = None
    while True:
        progress = campaign_progress(campaign, tasks)
        if stop is not None and not stop.is_set():  # the caller is the runner: it is running, lock or not yet
            progress = replace(progress, running=True)
        line = render(progress)
        if tty or line != last:  # a log file gets a line per change, not one per second
            stream.write(("\r" if tty else "") + line + ("" if tty else "\n"))
            stream.flush()
        last = line
        keep_going = (not stop.is_set()) if stop is not None else progress.running
        if not live or not keep_going:
            if tty:
                stream.write("\n")
            return progress
        if stop is not None:
            stop.wait(interval_s)
        else:
            time.sleep(interval_s)
