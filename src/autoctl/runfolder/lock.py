"""An exclusive, process-wide lock on a run folder for the whole of a run (``filelock``).

The lock is an OS file lock on ``<folder>/.autoctl.lock``: the kernel drops it when the holder
exits, however it exits (``kill -9`` included), so a stale lock never blocks a rerun. Who holds it
is written beside it (``.autoctl.lock.holder.json``: pid, host, start time, command) so that a
refused run can say whom it waits for.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import socket
import sys
from pathlib import Path

from ..errors import RunFolderError
from ..evidence.atomic import atomic_write_text

LOCK_NAME = ".autoctl.lock"
HOLDER_NAME = ".autoctl.lock.holder.json"


class RunFolderLock:
    """Context manager: ``with RunFolderLock(out_dir): ...`` holds the folder or raises at once.

    Raises:
        RunFolderError: another process holds the folder (the message names its pid and start time).
    """

    def __init__(self, folder: str | Path, *, purpose: str = "design") -> None:
        from filelock import FileLock

        self.folder = Path(folder)
        self.purpose = purpose
        # thread_local=False: the lock belongs to the run, which may hop threads (a notebook).
        self._lock = FileLock(self.folder / LOCK_NAME, timeout=0, thread_local=False)

    def holder(self) -> dict | None:
        """The recorded holder of the lock, if any (it may be stale when nobody holds the lock)."""
        try:
            return json.loads((self.folder / HOLDER_NAME).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None

    def acquire(self) -> RunFolderLock:
        from filelock import Timeout

        try:
            self._lock.acquire()
        except Timeout:
            holder = self.holder() or {}
            who = (f"pid {holder.get('pid', '?')} on {holder.get('host', '?')}, started {holder.get('started_utc', '?')}"
                   f" ({holder.get('purpose', 'a run')})")
            raise RunFolderError(
                "out_dir (--out)",
                f"{self.folder} is in use by another autoctl run: {who}. Nothing was started.",
                "wait for that run to finish (or stop it), or choose another --out folder.",
            ) from None
        atomic_write_text(self.folder / HOLDER_NAME, json.dumps({
            "pid": os.getpid(), "host": socket.gethostname(), "purpose": self.purpose,
            "started_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "command": " ".join(sys.argv[:1] + sys.argv[1:8]),
        }))
        return self

    def release(self) -> None:
        if self._lock.is_locked:
            try:
                (self.folder / HOLDER_NAME).unlink()
            except FileNotFoundError:
                pass
            self._lock.release()

    def __enter__(self) -> RunFolderLock:
        return self.acquire()

    def __exit__(self, *exc_info: object) -> None:
        self.release()
