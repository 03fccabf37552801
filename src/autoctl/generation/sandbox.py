"""Parent side of the sandbox: run one generated module in a separate, limited process.

:func:`run_in_sandbox` is the only way autoctl executes generated code. It

1. re-runs :func:`~autoctl.generation.policy.check_policy` (defense in depth: callers may forget);
2. starts ``python -I -B -m autoctl.generation._sandbox_worker`` in a fresh, read-only temporary
   directory, with a scrubbed environment (no API keys), in its own session/process group, and, in
   ``preexec_fn`` before the interpreter starts: a private network namespace when the kernel allows
   it, rlimits (address space, CPU, file size 0, open files, core dumps, processes) and, when we
   run as root, a switch to the unprivileged ``nobody`` user;
3. sends the job as JSON on stdin and reads the answer on a dedicated pipe (never stdout, which the
   module may print to), keeping only the tail of stdout/stderr;
4. kills the whole process group on timeout, and classifies every failure as an
   :class:`~autoctl.errors.ArtifactRejected` with a stage the repair loop understands.

Failures that are *not* the module's fault (the worker cannot start, the context spec is broken)
raise :class:`SandboxUnavailable` instead, so that they are not sent to the backend as feedback.
See ``docs/threat-model.md`` for what this does and does not stop.
"""

from __future__ import annotations

import ctypes
import json
import math
import os
import resource
import selectors
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

from ..errors import ArtifactRejected, SandboxUnavailable, UserInputError
from .policy import check_policy

__all__ = ["SandboxLimits", "SandboxOutcome", "SandboxUnavailable", "run_in_sandbox"]

WORKER_MODULE = "autoctl.generation._sandbox_worker"

#: uid/gid the child switches to when the parent runs as root ("nobody" on Debian-like systems).
UNPRIVILEGED_ID = 65534

#: Open files the child may hold: the interpreter needs ~10 while importing numpy; 64 is ample.
_MAX_OPEN_FILES = 64
#: Processes/threads the unprivileged user may own (only enforced once we are not root); bounds a
#: fork bomb should one ever become reachable, while leaving room for parallel sandboxes.
_MAX_PROCESSES = 32
# Bytes kept per output stream. Large enough for a traceback, small enough to store as evidence.
_STDERR_TAIL_BYTES = 4000
# Allowance on top of max_result_bytes on the result channel (the envelope and JSON escaping).
_CHANNEL_SLACK_BYTES = 64 * 1024

_CLONE_NEWNET = 0x40000000
_CLONE_NEWNS = 0x00020000
_MS_RDONLY, _MS_NOSUID, _MS_NODEV, _MS_NOEXEC = 1, 2, 4, 8
_MS_REMOUNT, _MS_NOATIME, _MS_NODIRATIME, _MS_BIND = 32, 1024, 2048, 4096
_MS_REC, _MS_PRIVATE, _MS_RELATIME = 16384, 1 << 18, 1 << 21
# Per-mount flags that must be kept on a bind remount (the kernel refuses to clear locked ones).
_MOUNT_OPTION_FLAGS = {
    "nosuid": _MS_NOSUID, "nodev": _MS_NODEV, "noexec": _MS_NOEXEC,
    "noatime": _MS_NOATIME, "nodiratime": _MS_NODIRATIME, "relatime": _MS_RELATIME,
}
_PR_SET_PDEATHSIG = 1
_PR_CAPBSET_DROP = 24
_PR_SET_NO_NEW_PRIVS = 38
_HIGHEST_CAPABILITY = 63  # above the kernel's last capability; extra drops fail harmlessly


@dataclass(frozen=True)
class SandboxLimits:
    """Resource limits of one sandboxed run.

    Attributes:
        timeout_s: wall-clock limit, including interpreter start-up (~0.2-0.5 s), in seconds.
        memory_mb: address-space limit (``RLIMIT_AS``) of the child in MiB. Importing numpy,
            RestrictedPython and casadi and running a CVODES integrator and IPOPT peaks at about
            330 MiB of address space; 2048 leaves room for real numerical work.
        cpu_s: CPU-time limit (``RLIMIT_CPU``) in seconds; ``None`` derives ``ceil(timeout_s) + 1``.
            The wall clock normally fires first; this is the backstop if the parent dies.
        max_result_bytes: maximum size of the JSON-encoded result.
        stdout_tail_chars: how much of the module's stdout is kept in the outcome.
        drop_privileges: when the parent runs as root, run the child as uid/gid 65534 if that
            user can read the interpreter and packages; otherwise stay uid 0 but with an empty
            capability set (no DAC override, no raising of rlimits, no mounts).
    """

    timeout_s: float = 60.0
    memory_mb: int = 2048
    cpu_s: int | None = None
    max_result_bytes: int = 2_000_000
    stdout_tail_chars: int = 4000
    drop_privileges: bool = True

    def __post_init__(self) -> None:
        if not (self.timeout_s > 0 and math.isfinite(self.timeout_s)):
            raise UserInputError("SandboxLimits.timeout_s", f"must be a positive number of seconds, got {self.timeout_s!r}")
        if self.memory_mb < 128:
            raise UserInputError("SandboxLimits.memory_mb", f"must be at least 128 MiB (numpy alone needs more), got {self.memory_mb!r}")
        if self.cpu_s is not None and self.cpu_s < 1:
            raise UserInputError("SandboxLimits.cpu_s", f"must be >= 1 s or None, got {self.cpu_s!r}")
        if self.max_result_bytes < 1 or self.stdout_tail_chars < 0:
            raise UserInputError("SandboxLimits", "max_result_bytes must be >= 1 and stdout_tail_chars >= 0")

    @property
    def effective_cpu_s(self) -> int:
        return self.cpu_s if self.cpu_s is not None else math.ceil(self.timeout_s) + 1


@dataclass(frozen=True)
class SandboxOutcome:
    """A successful sandboxed run.

    Attributes:
        result: the JSON-decoded return value of the entry function.
        wall_time_s: seconds from process start to the answer, start-up included.
        stdout_tail: the end of what the module printed (truncated at the front).
        stderr_tail: the end of the child's stderr (warnings from numpy and the like).
        isolation: human-readable facts about the confinement actually in effect, for evidence.
    """

    result: Any
    wall_time_s: float
    stdout_tail: str
    stderr_tail: str = ""
    isolation: tuple[str, ...] = field(default=())


def run_in_sandbox(
    source: str,
    *,
    entry: str,
    context_spec: Mapping[str, Any],
    args: Mapping[str, Any] | None = None,
    limits: SandboxLimits = SandboxLimits(),
    filename: str = "generated_module.py",
) -> SandboxOutcome:
    """Run ``entry(make_context(context_spec), **args)`` from a generated module in a child process.

    Args:
        source: the generated module's text.
        entry: name of the top-level function to call.
        context_spec: JSON-compatible spec handed to ``autoctl.strategies.context.make_context``.
        args: JSON-compatible keyword arguments for the entry function.
        limits: resource limits.
        filename: the module's name in messages and tracebacks.

    Returns:
        The outcome with the JSON-decoded result.

    Raises:
        ArtifactRejected: ``stage`` is ``"syntax"``/``"policy"``/``"exports"`` (static checks),
            ``"sandbox"`` (the module raised; type, message and its own traceback lines),
            ``"timeout"``, ``"memory"`` or ``"result"`` (too large, not JSON data, NaN/inf).
        SandboxUnavailable: the sandbox itself failed; not the module's fault.
        UserInputError: ``context_spec`` or ``args`` are not JSON-compatible.

    Example:
        >>> outcome = run_in_sandbox("def f(ctx, k):\\n    return {'k': k * 2}\\n",
        ...                          entry="f", context_spec={}, args={"k": 21})  # doctest: +SKIP
        >>> outcome.result
        {'k': 42}
    """
    check_policy(source, filename=filename, required_exports=[entry])
    job = _encode_job(source, filename, entry, context_spec, dict(args or {}), limits)

    def worker_command(result_fd: int) -> list[str]:
        return [sys.executable, "-I", "-B", "-m", WORKER_MODULE, "--result-fd", str(result_fd)]

    raw = _launch(worker_command, job, limits)
    return _interpret(raw, limits, filename)


# --- job ----------------------------------------------------------------------------------------


def _encode_job(
    source: str, filename: str, entry: str, context_spec: Mapping[str, Any], args: dict[str, Any], limits: SandboxLimits
) -> bytes:
    for key in args:
        if not (isinstance(key, str) and key.isidentifier()):
            raise UserInputError("args", f"keyword {key!r} is not a valid Python identifier")
    job = {
        "source": source,
        "filename": filename,
        "entry": entry,
        "context_spec": dict(context_spec),
        "args": args,
        "max_result_bytes": limits.max_result_bytes,
    }
    try:
        return json.dumps(job, allow_nan=False).encode("utf-8")
    except (TypeError, ValueError) as error:
        raise UserInputError("context_spec/args", f"must be finite JSON data to cross into the sandbox: {error}") from None


# --- launching ----------------------------------------------------------------------------------


@dataclass
class _RawRun:
    """What came back from one child process, before interpretation."""

    returncode: int | None
    timed_out: bool
    channel: bytes
    channel_overflow: bool
    stdout_tail: str
    stderr_tail: str
    wall_time_s: float


class _Tail:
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
        text = self.buffer.decode("utf-8", errors="replace")
        return f"[... {self.dropped} bytes truncated ...]\n{text}" if self.dropped else text


def _child_environment(home: str) -> dict[str, str]:
    """Only what an interpreter needs; nothing of the parent's (API keys, tokens) is inherited."""
    return {
        "PATH": "/usr/local/bin:/usr/bin:/bin",
        "HOME": home,
        "TMPDIR": home,
        "LANG": "C.UTF-8",
        "LC_ALL": "C.UTF-8",
        # litellm would otherwise fetch its cost map from the network if anything imported it.
        "LITELLM_LOCAL_MODEL_COST_MAP": "True",
        # One thread per BLAS: predictable CPU use, and threads count against RLIMIT_NPROC.
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
    }


@lru_cache(maxsize=1)
def _libc() -> Any | None:
    """libc via ctypes, resolved in the parent so the forked child only calls ready functions."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.unshare.argtypes = [ctypes.c_int]
        libc.mount.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_ulong, ctypes.c_void_p]
        libc.prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
        return libc
    except (OSError, AttributeError):
        return None


def _make_preexec(limits: SandboxLimits) -> Callable[[], None]:
    """The function run in the forked child just before ``exec``.

    Order matters: ``unshare`` needs root's capabilities, so it precedes the uid switch or the
    capability drop; ``RLIMIT_NPROC`` is set before the switch so that it binds the new user; the
    parent-death signal is reset by credential changes, so it comes last. Everything here is a
    plain system call: no imports and little allocation between ``fork`` and ``exec``.
    """
    libc = _libc()
    as_root = os.geteuid() == 0
    switch_user = as_root and limits.drop_privileges and _unprivileged_user_can_run_worker()
    strip_capabilities = as_root and limits.drop_privileges and not switch_user
    memory_bytes = limits.memory_mb * 1024 * 1024
    cpu_s = limits.effective_cpu_s

    def clamp(kind: int, soft: int, hard: int) -> None:
        _, current_hard = resource.getrlimit(kind)
        if current_hard != resource.RLIM_INFINITY:
            soft, hard = min(soft, current_hard), min(hard, current_hard)
        resource.setrlimit(kind, (soft, hard))

    mounts = _mount_points() if as_root else []

    def preexec() -> None:
        if libc is not None:
            # Fails with EPERM when unprivileged: then network and filesystem are shared.
            if libc.unshare(_CLONE_NEWNET | _CLONE_NEWNS) == 0:
                _make_filesystem_read_only(libc, mounts)
            else:
                libc.unshare(_CLONE_NEWNET)
        clamp(resource.RLIMIT_AS, memory_bytes, memory_bytes)
        clamp(resource.RLIMIT_CPU, cpu_s, cpu_s + 1)  # soft: SIGXCPU, hard: SIGKILL a second later
        clamp(resource.RLIMIT_FSIZE, 0, 0)
        clamp(resource.RLIMIT_NOFILE, _MAX_OPEN_FILES, _MAX_OPEN_FILES)
        clamp(resource.RLIMIT_CORE, 0, 0)
        if switch_user:
            clamp(resource.RLIMIT_NPROC, _MAX_PROCESSES, _MAX_PROCESSES)
            os.setgroups([])
            os.setgid(UNPRIVILEGED_ID)
            os.setuid(UNPRIVILEGED_ID)
        if libc is not None:
            if strip_capabilities:
                # An empty bounding set means root gets no capabilities at exec: it cannot raise
                # the rlimits above back, override file permissions, mount or trace.
                for capability in range(_HIGHEST_CAPABILITY + 1):
                    libc.prctl(_PR_CAPBSET_DROP, capability, 0, 0, 0)
            libc.prctl(_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0)  # setuid binaries grant nothing
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)

    return preexec


def _mount_points() -> list[tuple[bytes, int]]:
    """The parent's mount points and the per-mount flags to keep, read before ``fork``."""
    points = []
    try:
        with open("/proc/self/mountinfo", "rb") as mountinfo:
            for line in mountinfo:
                fields = line.split()
                if len(fields) < 6:
                    continue
                # Mount points escape blanks as octal (``\040``).
                path = fields[4].decode("unicode_escape").encode("latin-1")
                options = fields[5].decode().split(",")
                flags = sum(_MOUNT_OPTION_FLAGS.get(option, 0) for option in options)
                points.append((path, flags))
    except OSError:
        pass
    return points


def _make_filesystem_read_only(libc: Any, mounts: list[tuple[bytes, int]]) -> None:
    """In the child's fresh mount namespace, remount every mount point read-only.

    The namespace is first made private so that none of this propagates back to the parent; if
    that fails, nothing is remounted. Individual remounts may fail (e.g. locked mounts) and are
    skipped: the worker reports whether its root and working directory ended up read-only.
    """
    if libc.mount(None, b"/", None, _MS_REC | _MS_PRIVATE, None) != 0:
        return
    for path, flags in mounts:
        libc.mount(None, path, None, _MS_REMOUNT | _MS_BIND | _MS_RDONLY | flags, None)


@lru_cache(maxsize=1)
def _unprivileged_user_can_run_worker() -> bool:
    """Whether uid 65534 can traverse to and read the interpreter, stdlib and our packages.

    A pyenv interpreter under a 0700 ``/root`` is a common reason it cannot; then the child stays
    uid 0 without capabilities instead (see :func:`_make_preexec`).
    """
    import numpy
    import RestrictedPython

    import autoctl

    paths = [
        sys.executable,
        os.path.realpath(sys.executable),
        os.path.dirname(os.__file__),
        os.path.dirname(numpy.__file__),
        os.path.dirname(RestrictedPython.__file__),
        os.path.dirname(autoctl.__file__),
    ]
    return all(_world_readable(path) for path in paths)


def _world_readable(path: str) -> bool:
    path = os.path.realpath(path)
    try:
        leaf = os.stat(path)
        if not leaf.st_mode & stat.S_IROTH:
            return False
        directory = path if stat.S_ISDIR(leaf.st_mode) else os.path.dirname(path)
        while True:
            if not os.stat(directory).st_mode & stat.S_IXOTH:
                return False
            parent = os.path.dirname(directory)
            if parent == directory:
                return True
            directory = parent
    except OSError:
        return False


def _launch(build_command: Callable[[int], Sequence[str]], stdin_data: bytes, limits: SandboxLimits) -> _RawRun:
    """Start a limited child, feed it ``stdin_data``, collect its channel and output tails.

    ``build_command`` receives the child's fd number of the result channel. The command is the
    worker in production; tests pass probes to check the confinement itself.
    """
    workdir = tempfile.mkdtemp(prefix="autoctl-sandbox-")
    read_fd, write_fd = os.pipe()
    try:
        # Read-only for its owner and closed to others: the child (nobody, or our own uid without
        # root's override) cannot create files in its working directory.
        os.chmod(workdir, 0o500)
        started = time.monotonic()
        try:
            process = subprocess.Popen(
                list(build_command(write_fd)),
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                cwd=workdir,
                env=_child_environment(workdir),
                start_new_session=True,
                pass_fds=(write_fd,),
                preexec_fn=_make_preexec(limits),
            )
        except (OSError, subprocess.SubprocessError) as error:
            raise SandboxUnavailable(f"could not start the sandbox worker: {type(error).__name__}: {error}") from None
        os.close(write_fd)
        write_fd = -1
        try:
            return _communicate(process, read_fd, stdin_data, limits, started)
        finally:
            _kill_group(process)
    finally:
        os.close(read_fd)
        if write_fd >= 0:
            os.close(write_fd)
        os.chmod(workdir, 0o700)
        shutil.rmtree(workdir, ignore_errors=True)


def _communicate(process: subprocess.Popen, channel_fd: int, stdin_data: bytes, limits: SandboxLimits, started: float) -> _RawRun:
    """Pump stdin, stdout, stderr and the channel until the child is done or the deadline passes."""
    deadline = started + limits.timeout_s
    stdout = _Tail(max(limits.stdout_tail_chars * 4, 1))  # UTF-8: up to 4 bytes per character
    stderr = _Tail(_STDERR_TAIL_BYTES)
    channel = bytearray()
    channel_cap = 2 * limits.max_result_bytes + _CHANNEL_SLACK_BYTES
    overflow = timed_out = False
    pending = memoryview(stdin_data)
    assert process.stdin and process.stdout and process.stderr
    sinks = {process.stdout.fileno(): stdout.add, process.stderr.fileno(): stderr.add, channel_fd: channel.extend}

    with selectors.DefaultSelector() as selector:
        for fd in sinks:
            os.set_blocking(fd, False)
            selector.register(fd, selectors.EVENT_READ)
        stdin_fd = process.stdin.fileno()
        os.set_blocking(stdin_fd, False)
        selector.register(stdin_fd, selectors.EVENT_WRITE)
        while sinks or pending is not None:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                timed_out = True
                break
            for key, _ in selector.select(timeout=remaining):
                fd = key.fd
                if fd == stdin_fd:
                    try:
                        written = os.write(fd, pending[:65536])
                        pending = pending[written:]
                    except BrokenPipeError:
                        pending = memoryview(b"")  # the child died before reading; its exit says why
                    if not pending:
                        selector.unregister(fd)
                        process.stdin.close()
                        pending = None
                    continue
                data = os.read(fd, 65536)
                if not data:
                    selector.unregister(fd)
                    del sinks[fd]
                    continue
                sinks[fd](data)
                if fd == channel_fd and len(channel) > channel_cap:
                    overflow = True
                    break
            if overflow:
                break
    if pending is not None:
        process.stdin.close()

    returncode = None if timed_out or overflow else _wait_until(process, deadline)
    if returncode is None and not overflow:
        timed_out = True
    return _RawRun(
        returncode=returncode,
        timed_out=timed_out,
        channel=bytes(channel),
        channel_overflow=overflow,
        stdout_tail=_tail_chars(stdout.text(), limits.stdout_tail_chars),
        stderr_tail=stderr.text(),
        wall_time_s=time.monotonic() - started,
    )


def _wait_until(process: subprocess.Popen, deadline: float) -> int | None:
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


def _kill_group(process: subprocess.Popen) -> None:
    """SIGKILL everything in the child's session, then reap the child.

    The leader is not reaped before this (see :func:`_wait_until`), so the group id cannot have
    been recycled for an unrelated process group.
    """
    try:
        os.killpg(process.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    process.wait()
    for stream in (process.stdout, process.stderr, process.stdin):
        if stream is not None:
            stream.close()


def _tail_chars(text: str, limit: int) -> str:
    if len(text) <= limit:
        return text
    return "[... truncated ...]\n" + text[len(text) - limit :] if limit else ""


# --- interpretation -----------------------------------------------------------------------------

_MEMORY_HINTS = ("MemoryError", "bad_alloc", "Cannot allocate memory", "out of memory")


def _interpret(raw: _RawRun, limits: SandboxLimits, filename: str) -> SandboxOutcome:
    """Turn a raw run into an outcome, or the most specific rejection the evidence supports."""
    ready, done = _parse_channel(raw.channel)
    if raw.channel_overflow:
        raise ArtifactRejected(
            "result", f"{filename} produced more than {limits.max_result_bytes} bytes of result data; return less"
        )
    if done is not None:
        return _from_done_event(done, ready, raw, filename)
    if raw.timed_out:
        if ready is None:
            raise SandboxUnavailable(
                f"the sandbox worker did not start within {limits.timeout_s:g} s; stderr: {raw.stderr_tail[-1500:]}"
            )
        raise ArtifactRejected(
            "timeout",
            f"{filename} did not finish within the {limits.timeout_s:g} s wall-clock limit and was killed; "
            "look for unbounded loops or do less work per call" + _output_hint(raw),
        )
    returncode = raw.returncode
    if returncode == -signal.SIGXCPU:
        raise ArtifactRejected(
            "timeout", f"{filename} exceeded the CPU-time limit of {limits.effective_cpu_s} s and was killed"
        )
    if ready is None:
        raise SandboxUnavailable(
            f"the sandbox worker exited ({_describe_status(returncode)}) before it was ready; "
            f"stderr: {raw.stderr_tail[-1500:]}"
        )
    if any(hint in raw.stderr_tail for hint in _MEMORY_HINTS) or returncode == -signal.SIGKILL:
        raise ArtifactRejected(
            "memory",
            f"{filename} exceeded the {limits.memory_mb} MiB memory limit ({_describe_status(returncode)}); "
            "use smaller arrays or fewer simultaneous copies",
        )
    raise ArtifactRejected(
        "sandbox",
        f"the process running {filename} died ({_describe_status(returncode)}) without an answer; "
        f"stderr: {raw.stderr_tail[-1500:]}",
    )


def _from_done_event(done: dict[str, Any], ready: dict[str, Any] | None, raw: _RawRun, filename: str) -> SandboxOutcome:
    status = done.get("status")
    if status == "ok":
        try:
            result = json.loads(done["result_json"])
        except (KeyError, TypeError, ValueError) as error:
            raise SandboxUnavailable(f"the sandbox worker sent an unreadable result: {error}") from None
        return SandboxOutcome(
            result=result,
            wall_time_s=raw.wall_time_s,
            stdout_tail=raw.stdout_tail,
            stderr_tail=raw.stderr_tail,
            isolation=_isolation_summary(ready),
        )
    if status == "rejected":
        stage, reason = str(done.get("stage", "sandbox")), str(done.get("reason", ""))
        if stage == "sandbox":
            reason += _output_hint(raw)
        raise ArtifactRejected(stage, reason)
    raise SandboxUnavailable(f"the sandbox worker failed: {done.get('reason', done)}")


def _parse_channel(channel: bytes) -> tuple[dict[str, Any] | None, dict[str, Any] | None]:
    """The ``ready`` and ``done`` events, each ``None`` if absent or garbled (e.g. cut by a kill)."""
    ready = done = None
    for line in channel.splitlines():
        try:
            event = json.loads(line)
        except ValueError:
            continue
        if isinstance(event, dict) and event.get("event") == "ready":
            ready = event
        elif isinstance(event, dict) and event.get("event") == "done":
            done = event
    return ready, done


def _output_hint(raw: _RawRun) -> str:
    """The module's last printed lines: what an author would look at first when debugging."""
    printed = raw.stdout_tail.strip()
    return f"\nLast output of the module:\n{printed[-600:]}" if printed else ""


def _describe_status(returncode: int | None) -> str:
    if returncode is None:
        return "unknown status"
    if returncode < 0:
        try:
            return f"killed by {signal.Signals(-returncode).name}"
        except ValueError:
            return f"killed by signal {-returncode}"
    return f"exit status {returncode}"


@lru_cache(maxsize=1)
def _own_network_namespace() -> str | None:
    try:
        return os.readlink("/proc/self/ns/net")
    except OSError:
        return None


def _isolation_summary(ready: dict[str, Any] | None) -> tuple[str, ...]:
    if ready is None:
        return ()
    facts = []
    child_netns, parent_netns = ready.get("netns"), _own_network_namespace()
    if child_netns and parent_netns and child_netns != parent_netns:
        facts.append("network: private namespace (loopback only)")
    else:
        facts.append("network: shared with the parent (network namespaces unavailable)")
    uid, capabilities = ready.get("uid"), ready.get("capabilities")
    if uid == 0:
        facts.append(f"user: uid 0, effective capabilities {capabilities}" + ("" if capabilities == "0000000000000000" else " (NOT dropped)"))
    else:
        facts.append(f"user: uid {uid}")
    if ready.get("read_only_filesystem"):
        facts.append("filesystem: read-only (private mount namespace)")
    else:
        facts.append("filesystem: writable where permissions allow (mount namespaces unavailable)")
    facts.append("rlimits: address space, CPU time, file size 0, open files, no core dumps")
    facts.append("environment: scrubbed; cwd: empty read-only temporary directory")
    return tuple(facts)
