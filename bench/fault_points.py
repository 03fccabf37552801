"""Run ``autoctl`` with every write into the run folder numbered, and die (SIGKILL) at the k-th one.

    python bench/fault_points.py K COUNT_FILE -- design MODEL --out DIR ...

A *write event* is one call, on a path inside the run folder (``--out``), of

* ``os.replace`` (the rename of an atomic write: the log's start, ``run.json``, the evidence, a
  stage summary, a figure, the trajectories): killed just *before* it (the temporary is complete,
  the target still the old file) or just *after* it;
* ``os.write`` (an append to ``evaluations.jsonl``): killed before it, after writing only half of
  the line (a torn last line), or after the whole line;
* ``os.truncate`` (a torn tail cut off) and ``shutil.copyfile`` (a damaged log kept): before it.

Event k is killed in one of those ways (all of an event's ways get numbers of their own, so
``K`` = 1, 2, 3, ... walks every kill point of a run in order). ``K = 0`` kills nowhere; in both
cases the number of kill points seen is written to ``COUNT_FILE`` (at exit, or just before the
kill), so a reference run with ``K = 0`` tells the caller how many points there are. Deterministic:
no timer, no polling; the same K kills at the same point of the same run however loaded the machine.
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
from pathlib import Path

_real = {"replace": os.replace, "write": os.write, "truncate": os.truncate, "copyfile": shutil.copyfile}


class KillPoints:
    def __init__(self, kill_at: int, count_file: Path, folder: Path) -> None:
        self.kill_at, self.count_file, self.folder = kill_at, count_file, folder.resolve()
        self.seen = 0
        self.names: list[str] = []

    def _inside(self, path) -> bool:
        try:
            return Path(os.path.abspath(path)).resolve().is_relative_to(self.folder)
        except (OSError, TypeError, ValueError):
            return False

    def _fd_inside(self, fd: int) -> bool:
        try:
            return self._inside(os.readlink(f"/proc/self/fd/{fd}"))
        except OSError:
            return False

    def point(self, what: str) -> bool:
        """Count one kill point; True when this is the one to die at (the count is saved first)."""
        self.seen += 1
        self.names.append(what)
        if self.seen == self.kill_at:
            self.save(what)
            return True
        return False

    def save(self, what: str = "") -> None:
        # First line: the count and the point killed at; then every point seen, in order.
        self.count_file.write_text(f"{self.seen} {what}\n" + "".join(f"{i + 1} {n}\n" for i, n in enumerate(self.names)))

    def die(self) -> None:
        os.kill(os.getpid(), signal.SIGKILL)

    def install(self) -> None:
        def replace(src, dst, *args, **kwargs):
            if not self._inside(dst):
                return _real["replace"](src, dst, *args, **kwargs)
            if self.point(f"before rename to {Path(dst).name}"):
                self.die()
            out = _real["replace"](src, dst, *args, **kwargs)
            if self.point(f"after rename to {Path(dst).name}"):
                self.die()
            return out

        def write(fd, data):
            if not self._fd_inside(fd):
                return _real["write"](fd, data)
            name = os.path.basename(os.readlink(f"/proc/self/fd/{fd}"))
            if self.point(f"before append to {name}"):
                self.die()
            if self.point(f"half an append to {name}"):
                _real["write"](fd, bytes(data)[: max(1, len(data) // 2)])
                self.die()
            out = _real["write"](fd, data)
            if self.point(f"after append to {name}"):
                self.die()
            return out

        def truncate(path, length):
            if self._inside(path) and self.point(f"before truncating {Path(path).name}"):
                self.die()
            return _real["truncate"](path, length)

        def copyfile(src, dst, *args, **kwargs):
            if self._inside(dst) and self.point(f"before copying to {Path(dst).name}"):
                self.die()
            return _real["copyfile"](src, dst, *args, **kwargs)

        os.replace, os.write, os.truncate, shutil.copyfile = replace, write, truncate, copyfile


def main() -> int:
    kill_at, count_file = int(sys.argv[1]), Path(sys.argv[2])
    args = sys.argv[sys.argv.index("--") + 1:]
    folder = Path(args[args.index("--out") + 1])
    folder.mkdir(parents=True, exist_ok=True)
    points = KillPoints(kill_at, count_file, folder)
    points.install()
    from autoctl.cli import main as cli

    try:
        return cli(args)
    finally:
        points.save()


if __name__ == "__main__":
    sys.exit(main())
