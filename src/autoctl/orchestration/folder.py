"""What the design stages do with the run folder: claim it, verify its log, record generation.

The rules live in :mod:`autoctl.runfolder`; this module applies them at the right stage:

* before generation (:func:`claim_folder`): a previous run with other options is refused (or,
  with ``resume=False``, moved aside), so nothing is spent on a run that would overwrite it;
* after configuration (:func:`refuse_changed_modules`): the same for a changed set of generated
  modules, which the options cannot show;
* before tuning (:func:`verified_history`): the log is read strictly and its best J replayed;
* during generation (:func:`write_generation_record`): every attempt goes to ``generation.json``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import RunFolderError
from ..evidence.atomic import atomic_write_text
from ..evidence.jsonable import jsonable
from ..progress import ProgressSink
from ..runfolder import EvaluationLog, configuration_differences, move_previous_run
from ..runfolder.folder import FIELD
from .config import DesignConfig

RUN_FILE = "run.json"
# Options that do not change what a run computes (where it is written, how it is shown, secrets).
_NOT_PART_OF_A_RUN = {"out_dir", "cache_dir", "resume", "progress", "backend_options", "strategies",
                      "sandbox_timeout_s"}


def run_options(config: DesignConfig, plant_sha256: str | None, backend_name: str) -> dict[str, Any]:
    """The choices that shape a run, known before generation (compared when a folder is reused)."""
    options = config.model_dump(exclude=_NOT_PART_OF_A_RUN)
    strategies = config.strategies or []
    names = sorted(map(str, strategies)) if isinstance(strategies, dict) else sorted(
        str(getattr(s, "name", s)) for s in strategies)
    return jsonable({**options, "strategies": names, "backend": backend_name, "plant_sha256": plant_sha256,
                     "autoctl_version": __version__})


def previous_run(out_dir: Path) -> dict | None:
    """``run.json`` of the run already in ``out_dir``; ``{}`` when unreadable, ``None`` when absent."""
    try:
        return json.loads((out_dir / RUN_FILE).read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except ValueError:
        return {}


def _refusal(out_dir: Path, what: str, differences: list[str]) -> RunFolderError:
    shown = "; ".join(differences[:6]) + (f"; and {len(differences) - 6} more" if len(differences) > 6 else "")
    return RunFolderError(
        FIELD,
        f"{out_dir} holds a run with a different {what} ({shown}); it was left untouched.",
        "rerun with --fresh (design(..., resume=False)) to start over (the previous run is moved to "
        f"{out_dir / 'previous'}/), or choose another --out folder.",
    )


def claim_folder(out_dir: Path, options: dict[str, Any], resume: bool, sink: ProgressSink) -> None:
    """Refuse a folder holding a run with other options; with ``resume=False`` move that run aside."""
    previous = previous_run(out_dir)
    if previous is None:
        return
    if not resume:
        moved = move_previous_run(out_dir)
        if moved is not None:
            sink.notice(f"--fresh: the previous run in {out_dir} was moved to {moved}.")
        return
    if previous.get("options") != options:
        raise _refusal(out_dir, "configuration",
                       configuration_differences(previous.get("options") or {}, options)
                       or ["written by an older autoctl"])


def refuse_changed_modules(out_dir: Path, configuration: dict, configuration_sha256: str) -> None:
    """A run with the same options but other generated modules (an LLM without cache) is refused too."""
    previous = previous_run(out_dir)
    if previous is not None and previous.get("configuration_sha256") != configuration_sha256:
        raise _refusal(out_dir, "set of generated modules",
                       configuration_differences(previous.get("configuration") or {}, configuration)
                       or ["configuration hash differs"])


def write_run_file(out_dir: Path, options: dict, configuration: dict, configuration_sha256: str) -> None:
    atomic_write_text(out_dir / RUN_FILE, json.dumps({"configuration_sha256": configuration_sha256,
                                                      "options": options, "configuration": configuration},
                                                     indent=1))


def write_generation_record(out_dir: Path, status: str, attempts: list, error: str | None = None) -> None:
    """``generation.json``: every generation attempt so far (hashes, latency, tokens, cost, reason)."""
    usage = {key: sum(a.get(key) or 0 for a in attempts if not a.get("cached"))
             for key in ("prompt_tokens", "completion_tokens", "cost_usd")}
    atomic_write_text(out_dir / "generation.json", json.dumps(
        {"status": status, "error": error, "new_request_totals": usage, "attempts": attempts}, indent=1))


def verified_history(out_dir: Path, configuration_sha256: str, engine, sink: ProgressSink):
    """The records of an interrupted run that can be trusted, and the notices of what was found.

    The log is read strictly (:class:`~autoctl.runfolder.EvaluationLog`); then the best record's
    J is simulated again: checksums catch an edit, but not one whose author recomputed them. A
    record that fails is not trusted, nor is anything after it; the log is rewritten with the
    verified records, the file as found kept beside it.
    """
    log = EvaluationLog(out_dir / "evaluations.jsonl")
    if previous_run(out_dir) is None:
        log.start(configuration_sha256, [])
        return [], []
    readout = log.inspect()
    notices = list(readout.notices)
    history = list(readout.records)
    if readout.configuration_sha256 not in (None, configuration_sha256):
        notices.append("evaluations.jsonl belongs to another configuration; none of its records is used.")
        history, readout.damaged = [], True
    if history:
        best = min(history, key=lambda r: r.objective)
        replayed = float(engine.evaluate_batch(np.asarray([best.theta], float))[0].objective)
        if not np.isclose(replayed, best.objective, rtol=1e-9, atol=0.0):
            notices.append(f"evaluation #{best.index + 1} records J = {best.objective:.6g} but simulates to "
                           f"{replayed:.6g}; it and the evaluations after it are run again.")
            history, readout.damaged = history[:best.index], True
    if readout.damaged or readout.needs_rewrite or len(history) != len(readout.records):
        kept = log.start(configuration_sha256, history, keep_damaged=readout.damaged)
        if kept is not None:
            notices.append(f"the log as found is kept in {kept.name}.")
    for text in notices:
        sink.notice(text)
    return history, notices
