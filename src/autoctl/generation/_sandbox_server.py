"""The sandbox worker's entry point: a fork server that runs each job in a fresh forked child.

Run only by :mod:`autoctl.generation.sandbox_process`, as
``python -I -B -m autoctl.generation._sandbox_server --result-fd N [--reuse]``; the protocol is in
:mod:`autoctl.generation._sandbox_worker`, whose :func:`~autoctl.generation._sandbox_worker.run_job`
each job's child calls. This module holds the server's side: start-up confinement, framing, the
fork, and what it removes after each job (:class:`_JobServer`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable
from typing import Any

from autoctl.generation._sandbox_worker import _truncate, run_job

#: Processes and threads the worker may have at once: the interpreter and a few helpers. Counted
#: per uid inside the child's own user namespace, so parallel sandboxes do not share it. A job child
#: of a reused worker gets none of its own (:func:`_tasks_in_namespace`).
MAX_PROCESSES = 16
#: Longest job message the worker accepts from the parent (sources and upstream results).
_MAX_JOB_BYTES = 64 * 1024 * 1024
_PR_SET_DUMPABLE, _PR_SET_CHILD_SUBREAPER = 4, 36


def _confine_self(result_fd: int) -> None:
    """First thing the worker does, before any import of note: drop inherited descriptors, cap forks.

    A descriptor of a folder outside the mount view would let ``openat(fd, "..")`` walk the host's
    tree, so only stdio and the result channel stay open.
    """
    os.closerange(3, result_fd)
    os.closerange(result_fd + 1, 65536)
    import resource

    resource.setrlimit(resource.RLIMIT_NPROC, (MAX_PROCESSES, MAX_PROCESSES))


def _prctl(option: int, value: int) -> None:
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(option, value, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), f"prctl({option}, {value}) failed")


def _read_frame(stream: Any) -> bytes | None:
    """One ``<decimal length>\n<bytes>`` message from the parent; ``None`` at end of input."""
    header = stream.readline(32)
    if not header:
        return None
    size = int(header)
    if not 0 <= size <= _MAX_JOB_BYTES:
        raise ValueError(f"a message of {size} bytes")
    data = stream.read(size)
    if len(data) != size:
        return None
    return data


class _JobServer:
    """The worker as a fork server: imports and the plant once, then each job in a fresh forked child.

    The server itself never executes generated code, and nothing flows back into it from a job but
    the job's own result bytes (relayed, not parsed) and its exit status. So what one job's code
    leaves behind (patched modules, caches, globals, threads) dies with its child. With ``reuse``
    (a private PID namespace, bwrap's init as PID 1) the server also removes what could outlive the
    child before it reports the job's end: every other process of the namespace (``kill(-1)``, as a
    child subreaper that then reaps them all) and every file left in the private ``/tmp``. It is not
    dumpable, so a job (same uid) cannot open its memory or descriptors through ``/proc``; catchable
    signals are blocked in it. Resource limits are per process: a job child gets its own CPU-time
    limit, RLIMIT_AS as before, and no POSIX message queues (they would outlive it in the IPC
    namespace).
    """

    def __init__(self, channel: Any, reuse: bool) -> None:
        self.channel = channel
        # Only inside bwrap's PID namespace does kill(-1) mean "this sandbox's processes".
        self.reuse = reuse and os.getppid() == 1
        self.context: Any = None

    def send(self, event: dict[str, Any], payload: bytes = b"") -> None:
        self.channel.write((json.dumps(event, separators=(",", ":"), allow_nan=False) + "\n").encode() + payload)
        self.channel.flush()

    def serve(self, make_context: Callable[[Any], Any]) -> None:
        import signal

        if self.reuse:
            _prctl(_PR_SET_CHILD_SUBREAPER, 1)
        _prctl(_PR_SET_DUMPABLE, 0)
        signal.pthread_sigmask(signal.SIG_BLOCK, signal.valid_signals() - {signal.SIGKILL, signal.SIGSTOP})
        # The parent measures this process while it waits here for the plant.
        self.send({"event": "ready"})
        stdin = sys.stdin.buffer
        plant = _read_frame(stdin)
        if plant is None:
            return
        try:
            self.context = make_context(json.loads(plant.decode("utf-8")))
        except BaseException as error:  # the plant is ours (the user's), not a module's
            self.send({"event": "plant-failed", "reason": f"building the plant context failed: {type(error).__name__}: "
                       f"{_truncate(str(error), 1500)}"})
            return
        self.send({"event": "plant-loaded"})
        while True:
            frame = _read_frame(stdin)
            if frame is None:
                return
            job = json.loads(frame.decode("utf-8"))
            header, payload = self.run_forked(job)
            self.send(header, payload)
            if not self.reuse:
                return

    def run_forked(self, job: dict[str, Any]) -> tuple[dict[str, Any], bytes]:
        import resource
        import select
        import signal

        cap = int(job["channel_cap"])
        cpu_s = int(job["cpu_s"])
        read_end, write_end = os.pipe()
        pid = os.fork()
        if pid == 0:  # the job child: never returns
            try:
                os.close(read_end)
                null = os.open("/dev/null", os.O_RDONLY)
                os.dup2(null, 0)  # the next job's message is not this job's to read
                os.close(null)
                if write_end != 3:  # the job's channel is fd 3; everything else, the server's channel included, closed
                    os.dup2(write_end, 3)
                    write_end = 3
                os.closerange(4, 65536)
                _, hard = resource.getrlimit(resource.RLIMIT_CPU)
                limit = cpu_s if hard == resource.RLIM_INFINITY else min(cpu_s, hard)
                resource.setrlimit(resource.RLIMIT_CPU, (limit, limit + 1 if hard == resource.RLIM_INFINITY else min(limit + 1, hard)))
                resource.setrlimit(resource.RLIMIT_MSGQUEUE, (0, 0))
                if self.reuse:  # no process or thread of the job's own: the sandbox holds at most 2 x memory_mb
                    tasks = _tasks_in_namespace()
                    resource.setrlimit(resource.RLIMIT_NPROC, (tasks, tasks))
                signal.pthread_sigmask(signal.SIG_SETMASK, set())

                def emit(event: dict[str, Any]) -> None:
                    data = memoryview((json.dumps(event, separators=(",", ":"), allow_nan=False) + "\n").encode())
                    while data:
                        data = data[os.write(write_end, data):]

                done = run_job(job, lambda _plant: self.context, lambda: emit({"event": "loaded"}))
                emit(done)
            finally:
                os._exit(0)
        os.close(write_end)
        payload = bytearray()
        overflow = False
        status = None
        open_end = True
        while status is None or open_end:
            if open_end:
                ready, _, _ = select.select([read_end], [], [], 0.02)
                if ready:
                    data = os.read(read_end, 65536)
                    if not data:
                        open_end = False
                    else:
                        payload += data
                        if len(payload) > cap:
                            overflow = True
                            os.kill(pid, signal.SIGKILL)
                            open_end = False
            if status is None:
                finished, wait_status = os.waitpid(pid, 0 if not open_end else os.WNOHANG)
                if finished:
                    status = wait_status
                    if open_end:  # what it wrote before it exited is in the pipe; a daemon's later bytes are not its
                        os.set_blocking(read_end, False)
                        try:
                            while len(payload) <= cap and (data := os.read(read_end, 65536)):
                                payload += data
                        except BlockingIOError:
                            pass
                        overflow = overflow or len(payload) > cap
                        open_end = False
        os.close(read_end)
        clean = self.clear_namespace() if self.reuse else False
        header: dict[str, Any] = {"event": "end", "bytes": 0 if overflow else len(payload), "overflow": overflow,
                                  "clean": clean}
        if os.WIFSIGNALED(status):
            header["signal"] = os.WTERMSIG(status)
        else:
            header["exit"] = os.WEXITSTATUS(status)
        return header, b"" if overflow else bytes(payload)

    def clear_namespace(self) -> bool:
        """Kill every process but this one and PID 1, reap them, empty ``/tmp``; whether it is clean now."""
        import signal

        while True:
            try:
                os.kill(-1, signal.SIGKILL)
            except ProcessLookupError:
                break
            _reap_all()
        _reap_all()
        return _empty_folder("/tmp")


def _tasks_in_namespace() -> int:
    """Processes and threads now in this PID namespace (bwrap's init, the server, this job child).

    ``RLIMIT_NPROC`` counts the tasks of the uid in the sandbox's own user namespace; set to this
    count in a job child, every ``fork``/``clone`` of the job fails with ``EAGAIN``. A job cannot
    multiply its ``RLIMIT_AS`` by forking, so the whole sandbox's memory is bounded by the server's
    and one job's limit, without a cgroup. (The worker runs single-threaded, BLAS included.)
    """
    count = 0
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                count += len(os.listdir(f"/proc/{name}/task"))
            except OSError:
                continue  # exited meanwhile
    return count


def _reap_all() -> None:
    while True:
        try:
            os.waitpid(-1, 0)
        except ChildProcessError:
            return
        except InterruptedError:
            continue


def _empty_folder(folder: str) -> bool:
    """Remove everything a job left under ``folder``; True when nothing of a job's is left.

    Mount points are the parent's, not a job's: a plant folder bound read-only under ``/tmp`` (an
    unzipped FMU) and the folders bubblewrap made on the way to it stay, everything else goes (a job
    cannot mount). A job may have made entries unwritable: folders are unlocked before they are
    emptied.
    """
    import stat

    try:
        os.chmod(folder, stat.S_IRWXU | stat.S_IRGRP | stat.S_IXGRP | stat.S_IROTH | stat.S_IXOTH)
        return _clear_tree(folder, os.lstat(folder).st_dev)
    except (OSError, RecursionError):  # a tree too deep to walk: the worker is retired instead
        return False


def _clear_tree(folder: str, device: int) -> bool:
    """Empty ``folder`` but for mount points (another device) and the folders that lead to them.

    A folder left non-empty here holds only mount points; any entry that cannot go raises.
    """
    import stat

    for name in os.listdir(folder):
        path = os.path.join(folder, name)
        info = os.lstat(path)
        if info.st_dev != device:
            continue  # a bound folder of the sandbox's view
        if stat.S_ISDIR(info.st_mode):
            os.chmod(path, stat.S_IRWXU)
            _clear_tree(path, device)
            if not os.listdir(path):
                os.rmdir(path)
        else:
            os.unlink(path)
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--result-fd", type=int, required=True)
    parser.add_argument("--reuse", action="store_true",
                        help="serve several jobs (only inside a private PID namespace: see _JobServer)")
    options = parser.parse_args(argv)
    _confine_self(options.result_fd)
    # Line-buffered, so that what a module printed before being killed on timeout still reaches
    # the parent as evidence.
    sys.stdout.reconfigure(line_buffering=True)
    with os.fdopen(options.result_fd, "wb") as channel:
        # Imported here, before "ready", so that a broken or too-large import is reported as a
        # start-up failure of the sandbox rather than blamed on the module.
        from autoctl.strategies.context import make_context

        _JobServer(channel, options.reuse).serve(make_context)
    return 0


if __name__ == "__main__":
    sys.exit(main())
