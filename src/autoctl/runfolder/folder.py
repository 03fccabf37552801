"""Checks on a run folder (``--out``) before anything is spent, and what happens to an old run in it.

Policy (docs/quickstart.md, "The run folder"):

* an ``--out`` that is empty, a file, under a file, or not writable is a :class:`RunFolderError`
  at once, before any model is loaded or request sent;
* a folder that holds a run with the *same* configuration resumes it;
* a folder that holds a run with a *different* configuration is **refused**, naming what differs:
  silently replacing a finished run with another is the one thing a run folder must not do.
  ``--fresh`` (``resume=False``) starts over; the previous run's files are then **moved aside**
  into ``previous/<UTC time>/`` inside the folder, never deleted;
* temporaries (``.<name>.<random>.tmp`` and the like) that a killed run left are removed when the
  next run takes the folder's lock.
"""

from __future__ import annotations

import datetime as _dt
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from ..errors import RunFolderError

FIELD = "out_dir (--out)"

RUN_FILES = ("run.json", "evaluations.jsonl", "tuner_steps.jsonl", "evidence.json", "trajectories.npz", "generation.json", "stages",
             "generated", "report",
             "failed")
"""What belongs to one run (the artifact cache ``cache/`` does not: it is keyed and shared); ``failed/``
holds the failure records of reruns that failed on a folder whose run had finished."""

_TEMPORARY_SUFFIXES = (".tmp", ".tmp.png", ".tmp.npz", ".tmp.svg", ".tmp.html")


def check_out_dir(value: Any) -> Path:
    """The run folder ``value`` as a Path, created if missing, checked writable.

    Raises:
        RunFolderError: empty, a file, under a file, or not writable; the message says which.
    """
    if value is None or (isinstance(value, str) and not value.strip()):
        raise RunFolderError(FIELD, "is empty.", "name a folder, e.g. --out runs/my_plant.")
    if not isinstance(value, (str, os.PathLike)):
        raise RunFolderError(FIELD, f"must be a path, got {type(value).__name__}.")
    path = Path(value).expanduser()
    if path.exists() and not path.is_dir():
        raise RunFolderError(FIELD, f"{path} is a file, not a folder.", "choose a folder name, or move the file away.")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise RunFolderError(FIELD, f"{path} lies under {parent}, which is a file.",
                                     "choose a folder whose parents are folders.")
            break
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".autoctl-write-check.", suffix=".tmp", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise RunFolderError(FIELD, f"{path} cannot be written: {exc.strerror or exc}.",
                             "choose a folder you can write to, or fix its permissions.") from None
    return path


def clean_temporaries(folder: Path) -> list[Path]:
    """Remove the hidden temporaries a killed writer left under ``folder``; returns what was removed.

    Only names this package's writers use (a leading dot and a ``.tmp`` marker) are touched; call
    it only while holding the folder's lock, so no live writer owns them.
    """
    removed = []
    for path in Path(folder).rglob(".*"):
        if path.is_file() and ".tmp" in path.name and path.name.endswith(_TEMPORARY_SUFFIXES):
            try:
                path.unlink()
                removed.append(path)
            except OSError:
                pass
    for path in Path(folder).rglob("*.tmp.npz"):  # numpy's savez names the temporary itself
        path.unlink(missing_ok=True)
        removed.append(path)
    return removed


def configuration_differences(previous: dict, current: dict, prefix: str = "") -> list[str]:
    """Human-readable ``key: old -> new`` lines for every leaf that differs."""
    out = []
    for key in sorted(set(previous) | set(current)):
        old, new = previous.get(key, "<absent>"), current.get(key, "<absent>")
        name = f"{prefix}{key}"
        if isinstance(old, dict) and isinstance(new, dict):
            out.extend(configuration_differences(old, new, prefix=name + "."))
        elif old != new:
            out.append(f"{name}: {_short(old)} -> {_short(new)}")
    return out


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def move_previous_run(folder: Path) -> Path | None:
    """Move the files of the run in ``folder`` into ``folder/previous/<UTC>/``; None if there was none."""
    present = [folder / name for name in RUN_FILES if (folder / name).exists()]
    if not present:
        return None
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%S.%fZ")
    target = folder / "previous" / stamp
    target.mkdir(parents=True)
    for path in present:
        shutil.move(str(path), str(target / path.name))
    return target
