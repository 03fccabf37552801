"""Run some of a report's rendering tasks in a forked child while this process runs the others.

A report's figures take one to two seconds of one core, nearly all of it matplotlib's Python code
(text layout, tick placement, path drawing), which threads cannot share under the GIL. A forked
child inherits the imported matplotlib and the loaded evidence for nothing, renders its share of the
figures into the same folder and exits; the parent renders the rest meanwhile, then waits for it.

It forks only where that is safe and pays: on POSIX, with at least two CPUs to run on, and with no
other Python thread alive (a lock that another thread held at the fork -- a stream's, a logging
handler's -- would stay held forever in the child). A child that fails, crashes or overruns its
deadline costs time, never a figure: the parent then runs its tasks itself. Each task writes its
own file atomically (:func:`autoctl.report.figures._save`), so a killed child leaves no partial file.

Example:
    >>> results = run_split({"a": lambda: 1}, {"b": lambda: 2})
    >>> results == {"a": 1, "b": 2}
    True
"""

from __future__ import annotations

import json
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["fork_is_safe", "run_split"]

#: How long the parent waits for the child once its own tasks are done [s]; then it kills the child
#: and runs the child's tasks itself. A child's share of a report takes about a second.
CHILD_DEADLINE_S = 120.0


def fork_is_safe() -> bool:
    """Whether :func:`run_split` may fork here: POSIX, two CPUs or more, and no other Python thread."""
    if not hasattr(os, "fork") or threading.active_count() != 1:
        return False
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return cpus >= 2


def run_split(in_child: Mapping[str, Callable[[], Any]], in_parent: Mapping[str, Callable[[], Any]], *,
              deadline_s: float = CHILD_DEADLINE_S) -> dict[str, Any]:
    """Run every task and return ``{name: result}``; ``in_child`` in a forked child where that is safe.

    A child task's result must be JSON-serializable (paths as strings, or None); it comes back through
    a pipe. An exception in a parent task propagates (after the child is reaped); a child task that
    raises, like a child that dies or overruns ``deadline_s``, is run again in the parent, where its
    exception propagates as usual.
    """
    if not in_child or not fork_is_safe():
        return {name: task() for name, task in {**in_child, **in_parent}.items()}
    read_fd, write_fd = os.pipe()
    for stream in (sys.stdout, sys.stderr):  # buffered text would otherwise be written twice
        try:
            stream.flush()
        except (AttributeError, OSError, ValueError):
            pass
    pid = os.fork()
    if pid == 0:  # the child: never returns into the caller's stack
        status = 1
        try:
            os.close(read_fd)
            signal.signal(signal.SIGINT, signal.SIG_DFL)  # an interrupt ends the child, not a task in it
            done = {name: task() for name, task in in_child.items()}
            with os.fdopen(write_fd, "wb") as pipe:
                pipe.write(json.dumps(done).encode())
            status = 0
        except BaseException:  # noqa: BLE001 - the parent runs these tasks again and sees the error there
            status = 1
        finally:
            os._exit(status)
    os.close(write_fd)
    results: dict[str, Any] = {}
    try:
        results.update({name: task() for name, task in in_parent.items()})
    finally:
        child = _collect(pid, read_fd, deadline_s)
    for name, task in in_child.items():
        results[name] = child[name] if child is not None and name in child else task()
    return results


def _collect(pid: int, read_fd: int, deadline_s: float) -> dict[str, Any] | None:
    """The child's results, or None if it failed, died or overran ``deadline_s`` (then it is killed)."""
    chunks: list[bytes] = []
    deadline = time.monotonic() + deadline_s
    try:
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                os.kill(pid, signal.SIGKILL)
                break
            ready, _, _ = select.select([read_fd], [], [], left)
            if not ready:
                continue
            chunk = os.read(read_fd, 1 << 16)
            if not chunk:
                break
            chunks.append(chunk)
    finally:
        os.close(read_fd)
        _, status = os.waitpid(pid, 0)
    if not (os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0):
        return None
    try:
        done = json.loads(b"".join(chunks))
    except ValueError:
        return None
    return done if isinstance(done, dict) else None
