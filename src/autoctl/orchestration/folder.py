"""What the design stages do with the run folder: claim it, verify its log, record generation.

The rules live in :mod:`autoctl.runfolder`; this module applies them at the right stage:

* before generation (:func:`claim_folder`): a previous run with other options is refused (or,
  with ``resume=False``, moved aside), so nothing is spent on a run that would overwrite it;
* after configuration (:func:`refuse_changed_modules`): the same for a changed set of generated
  modules, which the options cannot show;
* before tuning (:func:`verified_history`): the log is read strictly and every recorded θ simulated
  again (a re-checksummed edit of any record is caught); after it (:func:`reconcile_replayed`), the
  tuner's own phase, unit-cube point and incumbent of the resumed records are kept;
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


def verified_history(out_dir: Path, configuration_sha256: str, resimulate, sink: ProgressSink, *,
                     penalty_threshold: float):
    """The records of an interrupted run that can be trusted, and the notices of what was found.

    The log is read strictly (:class:`~autoctl.runfolder.EvaluationLog`): checksums catch an edit,
    but not one whose author recomputed them. So every recorded θ that the resume depends on is
    simulated again, in one batch (``resimulate(thetas) -> (J, evaluations, slacks or None)``, the
    tuning stage's own objective: milliseconds per evaluation), and each record must say what its
    θ simulates to: J, the failure and its reason, the error norms, the goal slacks. The first record
    that does not is not trusted, nor is anything after it; the log is rewritten with the verified
    records, the file as found kept beside it.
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
        J, evaluations, slacks = resimulate(np.asarray([r.theta for r in history], float))
        for i, record in enumerate(history):
            problem = _disagreement(record, float(J[i]), evaluations[i], None if slacks is None else slacks[i],
                                    penalty_threshold)
            if problem is not None:
                notices.append(f"evaluation #{record.index + 1} {problem}; it and the evaluations after it are "
                               "run again.")
                history, readout.damaged = history[:i], True
                break
    if readout.configuration_sha256 is None or readout.damaged or readout.needs_rewrite \
            or len(history) != len(readout.records):
        # A missing, empty or headless log is started afresh too: the tuning stage appends to it.
        kept = log.start(configuration_sha256, history, keep_damaged=readout.damaged)
        if kept is not None:
            notices.append(f"the log as found is kept in {kept.name}.")
    for text in notices:
        sink.notice(text)
    return history, notices


def _close(recorded, simulated) -> bool:
    if recorded is None or simulated is None:
        return recorded is None and simulated is None
    a, b = np.asarray(recorded, float), np.asarray(simulated, float)
    return a.shape == b.shape and bool(np.all(np.isclose(a, b, rtol=1e-9, atol=0.0, equal_nan=True)))


def _disagreement(record, J: float, evaluation, slacks, penalty_threshold: float) -> str | None:
    """How ``record`` differs from what its θ simulates to (``None``: it agrees)."""
    if not _close(record.objective, J):
        return f"records J = {record.objective:.6g} but simulates to {J:.6g}"
    expected = record.with_simulation(evaluation, penalty_threshold=penalty_threshold)
    for name in ("failed", "failure_reason"):
        if getattr(record, name) != getattr(expected, name):
            return f"records {name} = {getattr(record, name)!r} but simulates to {getattr(expected, name)!r}"
    for name in ("mae_n", "max_abs_n"):
        if not _close(getattr(record, name), getattr(expected, name)):
            return f"records {name} = {getattr(record, name)!r} but simulates to {getattr(expected, name)!r}"
    if not _close(record.constraints, None if slacks is None else tuple(map(float, slacks))):
        return f"records goal slacks {record.constraints!r} but simulates to {None if slacks is None else list(slacks)!r}"
    return None


def reconcile_replayed(out_dir: Path, configuration_sha256: str, history: list, replayed: list,
                       sink: ProgressSink) -> tuple[list, list[str]]:
    """The resumed records with the tuner's own bookkeeping (phase, unit-cube point, incumbent).

    The tuner re-derives these from the verified θ and J as it replays the history; a log whose
    record says otherwise was edited (checksums recomputed), so the log is rewritten with the
    tuner's values, the file as found kept beside it.
    """
    notices, fixed = [], list(history)
    for i, (record, derived) in enumerate(zip(history, replayed)):
        update = {name: getattr(derived, name) for name in ("phase", "z", "incumbent")
                  if not _close_field(getattr(record, name), getattr(derived, name))}
        if update:
            notices.append(f"evaluation #{record.index + 1} records {', '.join(update)} that the tuner does not "
                           "derive from the verified history; the tuner's values are kept.")
            fixed[i] = record.model_copy(update=update)
    if notices:
        log = EvaluationLog(out_dir / "evaluations.jsonl")
        kept = log.start(configuration_sha256, fixed + log.read()[len(history):], keep_damaged=True)
        if kept is not None:
            notices.append(f"the log as found is kept in {kept.name}.")
        for text in notices:
            sink.notice(text)
    return fixed, notices


def _close_field(recorded, derived) -> bool:
    return recorded == derived if isinstance(recorded, str) else _close(recorded, derived)
