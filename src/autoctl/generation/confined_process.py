"""A confined process, parent side: start it under :mod:`~autoctl.generation.isolation`, measure it, kill it.

:class:`StartedProcess` launches a command (an interpreter command line that receives its result
channel's fd) in the strongest confinement the host allows, with a scrubbed environment
(:func:`child_environment`), and owns everything the launch made: the child, the parent's end of
the channel, the launch's descriptors and host folders. :class:`ConfinedChild` measures the child
from ``/proc`` (it reports nothing about itself) and kills its namespace. :class:`Tail` keeps the
bounded, cleaned end of an output stream. :mod:`autoctl.generation.sandbox_process` builds the
worker protocol on top of these.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import tempfile
import time
from collections.abc import Callable, Sequence
from typing import Any

from ..errors import SandboxUnavailable
from ..text_safety import clean_text
from . import isolation, isolation_facts

__all__ = ["STDERR_TAIL_BYTES", "ConfinedChild", "StartedProcess", "Tail", "child_environment", "describe_status",
           "tail_chars", "wait_until"]

# Bytes kept per output stream. Large enough for a traceback, small enough to store as evidence.
STDERR_TAIL_BYTES = 4000


class Tail:
    """The last ``limit`` bytes of a stream, and how many bytes were dropped before them."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.buffer = bytearray()
        self.dropped = 0

    def add(self, data: bytes) -> None:
        self.buffer += data
        excess = len(self.buffer) - self.limit
        if excess > 0:
            del self.buffer[:excess]
            self.dropped += excess

    def text(self) -> str:
        text = clean_text(self.buffer.decode("utf-8", errors="replace"), self.limit)
        return f"[... {self.dropped} bytes truncated ...]\n{text}" if self.dropped else text


def child_environment(home: str) -> dict[str, str]:
    """Only what an interpreter needs; nothing of the parent's (API keys, tokens) is inherited."""
    return {
        "PATH": "/usr/local/bin:/usr/bin:/bin",
        "HOME": home,
        "TMPDIR": home,
        "LANG": "C.UTF-8",
        "LC_ALL": "C.UTF-8",
        # litellm would otherwise fetch its cost map from the network if anything imported it.
        "LITELLM_LOCAL_MODEL_COST_MAP": "True",
        # One thread per BLAS: predictable CPU use, threads count against RLIMIT_NPROC, and the
        # worker stays single-threaded, as a fork server must.
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
    }


class ConfinedChild:
    """The launcher process and, once known, PID 1 of the child's namespace (bwrap's init)."""

    def __init__(self, process: subprocess.Popen, launch: isolation.Launch) -> None:
        self.process = process
        self.launch = launch
        self.info: dict[str, Any] | None = None

    def measure(self) -> tuple[str, ...]:
        if self.info is None:
            self.info = isolation_facts.read_info(self.launch.info_fd, timeout_s=2.0)
        pid = self.info.get("child-pid") if self.launch.info_fd is not None else self.process.pid
        if isinstance(pid, int) and self.launch.info_fd is not None:
            pid = isolation_facts.child_of(pid) or pid  # the worker itself, not bwrap's init
        if not isinstance(pid, int):
            return (f"launcher: {self.launch.mode}", "status: not measurable (no child pid from bubblewrap)")
        return isolation_facts.measure_child(pid, self.launch.mode, self.info)

    def kill(self) -> None:
        """SIGKILL the confined PID 1 (its namespace dies with it) and the launcher's session."""
        if self.info is None and self.launch.info_fd is not None:
            self.info = isolation_facts.read_info(self.launch.info_fd, timeout_s=0.0)
        inner = (self.info or {}).get("child-pid")
        for kill, target in ((os.kill, inner), (os.killpg, self.process.pid)):
            if isinstance(target, int) and target > 1:
                try:
                    kill(target, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
        self.process.wait()
        for stream in (self.process.stdout, self.process.stderr, self.process.stdin):
            if stream is not None:
                stream.close()


class StartedProcess:
    """A confined process just started: the child, the parent's end of its channel, its scratch folder."""

    def __init__(self, command: Callable[[int], Sequence[str]], memory_mb: int, cpu_s: int,
                 read_only_folders: Sequence[str] = ()) -> None:
        self.read_fd, write_fd = os.pipe()
        self.workdir: str | None = None
        self.launch: isolation.Launch | None = None
        self.child: ConfinedChild | None = None
        try:
            self.launch = isolation.prepare_launch(list(command(write_fd)), result_fd=write_fd, memory_mb=memory_mb,
                                                   cpu_s=cpu_s, read_only_folders=read_only_folders)
            if self.launch.mode == "degraded":
                # Without a mount namespace of its own the child gets an empty directory it cannot write.
                self.workdir = tempfile.mkdtemp(prefix="autoctl-sandbox-")
                os.chmod(self.workdir, 0o500)
            self.started = time.monotonic()
            try:
                process = subprocess.Popen(
                    self.launch.argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                    cwd=self.workdir or "/", env=child_environment(self.workdir or "/tmp"), start_new_session=True,
                    pass_fds=self.launch.pass_fds, preexec_fn=self.launch.preexec,
                )
            except (OSError, subprocess.SubprocessError) as error:
                raise SandboxUnavailable(f"could not start the sandbox worker: {type(error).__name__}: {error}") from None
        except BaseException:
            os.close(write_fd)
            self.close()
            raise
        os.close(write_fd)
        for fd in self.launch.close_after_start:
            os.close(fd)
        self.launch.close_after_start = []
        self.child = ConfinedChild(process, self.launch)

    def close(self) -> None:
        """Kill the child (if any) and release every descriptor and folder; idempotent."""
        if self.child is not None:
            self.child.kill()
            self.child = None
        if self.read_fd >= 0:
            os.close(self.read_fd)
            self.read_fd = -1
        if self.launch is not None:
            for fd in self.launch.close_after_start:
                os.close(fd)
            self.launch.close_after_start = []
            if self.launch.info_fd is not None:
                os.close(self.launch.info_fd)
                self.launch.info_fd = None
            for folder in self.launch.host_folders:  # the mount on it lived in the launcher's namespace
                with contextlib.suppress(OSError):
                    os.rmdir(folder)
            self.launch.host_folders = []
        if self.workdir is not None:
            os.chmod(self.workdir, 0o700)
            shutil.rmtree(self.workdir, ignore_errors=True)
            self.workdir = None


def wait_until(process: subprocess.Popen, deadline: float) -> int | None:
    """Wait for the child to exit *without reaping it* (so its process group id stays ours to kill).

    Returns its exit status in ``Popen.returncode`` convention, or ``None`` at the deadline.
    """
    while True:
        try:
            info = os.waitid(os.P_PID, process.pid, os.WEXITED | os.WNOHANG | os.WNOWAIT)
        except ChildProcessError:
            return process.poll()
        if info is not None:
            return -info.si_status if info.si_code in (os.CLD_KILLED, os.CLD_DUMPED) else info.si_status
        if time.monotonic() >= deadline:
            return None
        time.sleep(0.005)


def tail_chars(text: str, limit: int) -> str:
    if len(text) <= limit:
        return text
    return "[... truncated ...]\n" + text[len(text) - limit :] if limit else ""


def describe_status(returncode: int | None) -> str:
    if returncode is None:
        return "unknown status"
    if returncode < 0:
        try:
            return f"killed by {signal.Signals(-returncode).name}"
        except ValueError:
            return f"killed by signal {-returncode}"
    return f"exit status {returncode}"
