"""Parent side of the sandbox: run one generated module in a separate, confined process.

:func:`run_in_sandbox` is the only way autoctl executes generated code. It

1. re-runs :func:`~autoctl.generation.policy.check_policy` (defense in depth: callers may forget);
2. starts ``python -I -B -m autoctl.generation._sandbox_worker`` confined by the operating-system
   layer of :mod:`autoctl.generation.isolation` (bubblewrap: unprivileged uid, PID/IPC/network/
   mount namespaces, a minimal read-only file view, seccomp; rlimits; a scrubbed environment);
3. waits for the worker's ``ready`` line, *measures* the child's confinement from ``/proc`` (the
   child reports nothing about itself), and only then sends the job on stdin;
4. reads exactly one answer on a dedicated pipe (never stdout, which the module may print to),
   with a strict, bounded parser, and keeps only the tails of stdout/stderr;
5. kills the child on timeout, and classifies every failure as an
   :class:`~autoctl.errors.ArtifactRejected` with a stage the repair loop understands.

Failures that are *not* the module's fault (the worker cannot start, the plant cannot be loaded,
the host cannot confine the child as required) raise :class:`SandboxUnavailable` instead, so that
they are not sent to the backend as feedback. Text that comes back from the child (reasons,
printed output) is length-bounded and stripped of control characters before anyone sees it
(:func:`outward_text`). See ``docs/threat-model.md``.
"""

from __future__ import annotations

import json
import math
import os
import re
import selectors
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ArtifactRejected, SandboxUnavailable, UserInputError
from ..text_safety import clean_text
from . import isolation
from .policy import check_policy

__all__ = ["SandboxLimits", "SandboxOutcome", "SandboxUnavailable", "outward_text", "run_in_sandbox"]

WORKER_MODULE = "autoctl.generation._sandbox_worker"
UNPRIVILEGED_ID = isolation.UNPRIVILEGED_ID

# Bytes kept per output stream. Large enough for a traceback, small enough to store as evidence.
_STDERR_TAIL_BYTES = 4000
# Allowance on top of max_result_bytes on the result channel (the envelope and JSON escaping).
_CHANNEL_SLACK_BYTES = 64 * 1024
#: Nesting depth a result may have (a controller spec is ~6 deep).
MAX_RESULT_DEPTH = 64
#: Characters of one string in a result, and of a rejection reason, that leave the sandbox.
MAX_RESULT_STRING_CHARS = 4000
MAX_REASON_CHARS = 3000
_READY = b'{"event":"ready"}'
_LOADED = b'{"event":"loaded"}'
_STAGES = {"syntax", "policy", "exports", "sandbox", "timeout", "memory", "result"}


@dataclass(frozen=True)
class SandboxLimits:
    """Resource limits and isolation requirements of one sandboxed run.

    Attributes:
        timeout_s: wall-clock limit of the module's own work, in seconds. It starts when the worker
            reports ready (interpreter, imports and plant loaded), so a slow start on a loaded
            machine does not eat into the module's time.
        startup_timeout_s: wall-clock limit for the worker to report ready, in seconds (bubblewrap,
            interpreter start-up and imports take ~0.3-1 s on an idle machine, several seconds
            on a loaded one).
        memory_mb: address-space limit (``RLIMIT_AS``) of the child in MiB. Importing numpy,
            RestrictedPython and casadi and running a CVODES integrator and IPOPT peaks at about
            330 MiB of address space; 2048 leaves room for real numerical work.
        cpu_s: CPU-time limit (``RLIMIT_CPU``) in seconds; ``None`` derives ``ceil(timeout_s) + 2``.
            The wall clock normally fires first; this is the backstop if the parent dies.
        max_result_bytes: maximum size of the JSON-encoded result.
        stdout_tail_chars: how much of the module's stdout is kept in the outcome.
        require_full_isolation: refuse to run (``SandboxUnavailable``) unless the parent measured
            the full confinement (see :func:`autoctl.generation.isolation.isolation_is_full`).
            The pipeline sets this for every backend but the template backend, unless the user
            opted into a weak sandbox (``allow_weak_sandbox``).
    """

    timeout_s: float = 60.0
    startup_timeout_s: float = 30.0
    memory_mb: int = 2048
    cpu_s: int | None = None
    max_result_bytes: int = 2_000_000
    stdout_tail_chars: int = 4000
    require_full_isolation: bool = False

    def __post_init__(self) -> None:
        if not (self.timeout_s > 0 and math.isfinite(self.timeout_s)):
            raise UserInputError("SandboxLimits.timeout_s", f"must be a positive number of seconds, got {self.timeout_s!r}")
        if not (self.startup_timeout_s > 0 and math.isfinite(self.startup_timeout_s)):
            raise UserInputError(
                "SandboxLimits.startup_timeout_s", f"must be a positive number of seconds, got {self.startup_timeout_s!r}"
            )
        if self.memory_mb < 128:
            raise UserInputError("SandboxLimits.memory_mb", f"must be at least 128 MiB (numpy alone needs more), got {self.memory_mb!r}")
        if self.cpu_s is not None and self.cpu_s < 1:
            raise UserInputError("SandboxLimits.cpu_s", f"must be >= 1 s or None, got {self.cpu_s!r}")
        if self.max_result_bytes < 1 or self.stdout_tail_chars < 0:
            raise UserInputError("SandboxLimits", "max_result_bytes must be >= 1 and stdout_tail_chars >= 0")

    @property
    def effective_cpu_s(self) -> int:
        # Start-up (imports) costs CPU too; about 1 s of it on this kind of machine.
        return self.cpu_s if self.cpu_s is not None else math.ceil(self.timeout_s) + 2


@dataclass(frozen=True)
class SandboxOutcome:
    """A successful sandboxed run.

    Attributes:
        result: the decoded return value of the entry function (plain JSON data).
        wall_time_s: seconds from process start to the answer, start-up included.
        stdout_tail: the end of what the module printed (truncated at the front, sanitized).
        stderr_tail: the end of the child's stderr (sanitized).
        isolation: the confinement the parent measured on the child, for evidence.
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
    """Run ``entry(context, **args)`` from a generated module in a confined child process.

    Args:
        source: the generated module's text.
        entry: name of the top-level function to call.
        context_spec: ``{}`` (no plant: an empty context) or ``{"plant_path", "plant_description",
            "dt_control_s", "solve_steady_state", "design_goals"}`` (the goals as JSON data, optional). The parent sends the plant description
            (:func:`autoctl.plant.description.describe_plant`) or, for a NumPy-only model, the
            text of the file it names; the child never opens a path of anyone's choosing.
        args: JSON-compatible keyword arguments for the entry function.
        limits: resource limits and isolation requirement.
        filename: the module's name in messages and tracebacks.

    Returns:
        The outcome with the decoded result and the measured isolation.

    Raises:
        ArtifactRejected: ``stage`` is ``"syntax"``/``"policy"``/``"exports"`` (static checks),
            ``"sandbox"`` (the module raised; type, message and its own traceback lines),
            ``"timeout"``, ``"memory"`` or ``"result"`` (too large, too deep, not strict JSON,
            NaN/inf, a broken protocol).
        SandboxUnavailable: the sandbox itself failed or cannot confine as required.
        UserInputError: ``context_spec`` or ``args`` are not JSON-compatible.

    Example:
        >>> outcome = run_in_sandbox("def f(ctx, k):\\n    return {'k': k * 2}\\n",
        ...                          entry="f", context_spec={}, args={"k": 21})  # doctest: +SKIP
        >>> outcome.result
        {'k': 42}
    """
    check_policy(source, filename=filename, required_exports=[entry])
    job = _encode_job(source, filename, entry, context_spec, dict(args or {}), limits, unrestricted=False)
    raw = _launch(_worker_command, job, limits, handshake=True, plant_folders=_plant_folders(context_spec))
    return _interpret(raw, limits, filename)


def run_unrestricted_in_sandbox(source: str, *, entry: str, limits: SandboxLimits = SandboxLimits(),
                                context_spec: Mapping[str, Any] | None = None) -> SandboxOutcome:
    """TEST ONLY: run ``entry()`` of ``source`` in the real worker *without* policy or guards.

    The OS-layer tests use this to stand in for a policy bypass: the module gets real builtins,
    ``open``, ``os``, ``ctypes``. Everything else (launch, confinement, channel, parsing) is the
    production path. Never called by the library.
    """
    job = _encode_job(source, "unrestricted_probe.py", entry, context_spec or {}, {}, limits, unrestricted=True)
    raw = _launch(_worker_command, job, limits, handshake=True, plant_folders=_plant_folders(context_spec or {}))
    return _interpret(raw, limits, "unrestricted_probe.py")


def _worker_command(result_fd: int) -> list[str]:
    return [sys.executable, "-I", "-B", "-m", WORKER_MODULE, "--result-fd", str(result_fd)]


# --- job ----------------------------------------------------------------------------------------


def _encode_job(
    source: str, filename: str, entry: str, context_spec: Mapping[str, Any], args: dict[str, Any],
    limits: SandboxLimits, *, unrestricted: bool,
) -> bytes:
    for key in args:
        if not (isinstance(key, str) and key.isidentifier()):
            raise UserInputError("args", f"keyword {key!r} is not a valid Python identifier")
    job = {
        "source": source,
        "filename": filename,
        "entry": entry,
        "plant": _plant_description(context_spec),
        "args": args,
        "max_result_bytes": limits.max_result_bytes,
        "unrestricted": unrestricted,
    }
    try:
        return json.dumps(job, allow_nan=False).encode("utf-8")
    except (TypeError, ValueError) as error:
        raise UserInputError("context_spec/args", f"must be finite JSON data to cross into the sandbox: {error}") from None


def _plant_description(context_spec: Mapping[str, Any]) -> dict[str, Any] | None:
    """What the child needs to rebuild the plant: the parent-read text of the file the parent names."""
    spec = dict(context_spec)
    if not spec:
        return None
    unknown = sorted(set(spec) - {"plant_path", "plant_description", "dt_control_s", "rk4_substeps", "solve_steady_state",
                                  "design_goals"})
    if unknown or "plant_path" not in spec:
        raise UserInputError("context_spec", f"unknown or missing keys: {unknown or ['plant_path']}",
                             "pass {'plant_path', 'plant_description', 'dt_control_s', 'solve_steady_state', 'design_goals'}.")
    if spec.get("plant_description") is not None:
        # The contract as data (autoctl.plant.description): the model file is not executed again.
        return {"description": spec["plant_description"], "dt_control_s": float(spec.get("dt_control_s", 0.25)),
                "rk4_substeps": int(spec.get("rk4_substeps", 4)), "design_goals": spec.get("design_goals")}
    path = Path(spec["plant_path"])
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise SandboxUnavailable(f"cannot read the plant file {path} for the sandbox: {error.strerror}") from None
    return {
        "source": text,
        "filename": path.name,
        "dt_control_s": float(spec.get("dt_control_s", 0.25)),
        "rk4_substeps": int(spec.get("rk4_substeps", 4)),
        "solve_steady_state": bool(spec.get("solve_steady_state", False)),
        "design_goals": spec.get("design_goals"),
    }


def _plant_folders(context_spec: Mapping[str, Any]) -> tuple[str, ...]:
    """Folders the plant's functions load from at run time (an unzipped FMU), bound read-only into the view.

    They come from the parent's own plant description (:func:`autoctl.plant.description.describe_plant`),
    never from a backend; each must be an existing absolute folder without symlinks, and not ``/``.
    """
    description = dict(context_spec).get("plant_description")
    folders = (description.get("folders") or []) if isinstance(description, Mapping) else []
    for folder in folders:
        if not (isinstance(folder, str) and os.path.isabs(folder) and folder != "/" and os.path.isdir(folder)
                and os.path.realpath(folder) == folder):
            raise UserInputError("context_spec.plant_description.folders", f"{folder!r} is not an absolute folder "
                                 "path without symlinks", "describe the plant with autoctl.plant.description.describe_plant.")
    return tuple(folders)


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
    isolation: tuple[str, ...] = ()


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
        text = outward_text(self.buffer.decode("utf-8", errors="replace"), self.limit)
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


def _launch(build_command: Callable[[int], Sequence[str]], stdin_data: bytes, limits: SandboxLimits,
            *, handshake: bool = False, plant_folders: Sequence[str] = ()) -> _RawRun:
    """Start a confined child, feed it ``stdin_data``, collect its channel and output tails.

    ``plant_folders`` are bound read-only into the child's view (:func:`_plant_folders`).

    ``build_command`` receives the child's fd number of the result channel. With ``handshake``
    (the worker), stdin is sent only after the child's first channel line, once the parent has
    measured the child; probes in tests report without one.
    """
    read_fd, write_fd = os.pipe()
    workdir = None
    launch = None
    try:
        launch = isolation.prepare_launch(list(build_command(write_fd)), result_fd=write_fd,
                                          memory_mb=limits.memory_mb, cpu_s=limits.effective_cpu_s,
                                          read_only_folders=plant_folders)
        if launch.mode == "degraded":
            # Without a mount namespace of its own the child gets an empty directory it cannot write.
            workdir = tempfile.mkdtemp(prefix="autoctl-sandbox-")
            os.chmod(workdir, 0o500)
        home = workdir or "/tmp"
        started = time.monotonic()
        try:
            process = subprocess.Popen(
                launch.argv,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                cwd=workdir or "/",
                env=_child_environment(home),
                start_new_session=True,
                pass_fds=launch.pass_fds,
                preexec_fn=launch.preexec,
            )
        except (OSError, subprocess.SubprocessError) as error:
            raise SandboxUnavailable(f"could not start the sandbox worker: {type(error).__name__}: {error}") from None
        os.close(write_fd)
        write_fd = -1
        for fd in launch.close_after_start:
            os.close(fd)
        launch.close_after_start = []
        child = _Child(process, launch)
        try:
            return _communicate(child, read_fd, stdin_data, limits, started, handshake)
        finally:
            child.kill()
    finally:
        os.close(read_fd)
        if write_fd >= 0:
            os.close(write_fd)
        if launch is not None:
            for fd in launch.close_after_start:
                os.close(fd)
            if launch.info_fd is not None:
                os.close(launch.info_fd)
        if workdir is not None:
            os.chmod(workdir, 0o700)
            shutil.rmtree(workdir, ignore_errors=True)


class _Child:
    """The launcher process and, once known, PID 1 of the child's namespace (bwrap's init)."""

    def __init__(self, process: subprocess.Popen, launch: isolation.Launch) -> None:
        self.process = process
        self.launch = launch
        self.info: dict[str, Any] | None = None

    def measure(self) -> tuple[str, ...]:
        if self.info is None:
            self.info = isolation.read_info(self.launch.info_fd, timeout_s=2.0)
        pid = self.info.get("child-pid") if self.launch.info_fd is not None else self.process.pid
        if isinstance(pid, int) and self.launch.info_fd is not None:
            pid = isolation.child_of(pid) or pid  # the worker itself, not bwrap's init
        if not isinstance(pid, int):
            return (f"launcher: {self.launch.mode}", "status: not measurable (no child pid from bubblewrap)")
        return isolation.measure_child(pid, self.launch.mode, self.info)

    def kill(self) -> None:
        """SIGKILL the confined PID 1 (its namespace dies with it) and the launcher's session."""
        if self.info is None and self.launch.info_fd is not None:
            self.info = isolation.read_info(self.launch.info_fd, timeout_s=0.0)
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


def _communicate(child: _Child, channel_fd: int, stdin_data: bytes, limits: SandboxLimits, started: float,
                 handshake: bool) -> _RawRun:
    """Pump stdin, stdout, stderr and the channel until the child is done or the deadline passes."""
    process = child.process
    # Until the worker is ready only the start-up allowance runs; the module's own clock starts then.
    deadline = started + (limits.startup_timeout_s if handshake else limits.startup_timeout_s + limits.timeout_s)
    stdout = _Tail(max(limits.stdout_tail_chars * 4, 1))  # UTF-8: up to 4 bytes per character
    stderr = _Tail(_STDERR_TAIL_BYTES)
    channel = bytearray()
    channel_cap = 2 * limits.max_result_bytes + _CHANNEL_SLACK_BYTES
    overflow = timed_out = False
    pending = memoryview(stdin_data)
    facts: tuple[str, ...] = ()
    assert process.stdin and process.stdout and process.stderr
    sinks = {process.stdout.fileno(): stdout.add, process.stderr.fileno(): stderr.add, channel_fd: channel.extend}

    with selectors.DefaultSelector() as selector:
        for fd in sinks:
            os.set_blocking(fd, False)
            selector.register(fd, selectors.EVENT_READ)
        stdin_fd = process.stdin.fileno()
        os.set_blocking(stdin_fd, False)
        if not handshake:
            facts = child.measure()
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
                    if fd == channel_fd and handshake and not facts:
                        pending = None  # the worker died before it was ready: no job to send
                        process.stdin.close()
                    continue
                sinks[fd](data)
                if fd == channel_fd and handshake and not facts and b"\n" in channel:
                    # The worker is ready and blocks on stdin: no generated code has run yet.
                    facts = child.measure()
                    deadline = time.monotonic() + limits.timeout_s
                    if limits.require_full_isolation and not isolation.isolation_is_full(facts):
                        raise SandboxUnavailable(_weak_isolation_message(facts))
                    selector.register(stdin_fd, selectors.EVENT_WRITE)
                if fd == channel_fd and len(channel) > channel_cap:
                    overflow = True
                    break
            if overflow:
                break
    if pending is not None and not process.stdin.closed:
        process.stdin.close()

    returncode = None if timed_out or overflow else _wait_until(process, deadline)
    if returncode is None and not overflow:
        timed_out = True
    if returncode is not None and returncode > 128 and child.launch.info_fd is not None:
        returncode = -(returncode - 128)  # bwrap reports a child killed by signal N as 128 + N
    return _RawRun(
        returncode=returncode,
        timed_out=timed_out,
        channel=bytes(channel),
        channel_overflow=overflow,
        stdout_tail=_tail_chars(stdout.text(), limits.stdout_tail_chars),
        stderr_tail=stderr.text(),
        wall_time_s=time.monotonic() - started,
        isolation=facts,
    )


def _weak_isolation_message(facts: Sequence[str]) -> str:
    support = isolation.host_support()
    missing = "; ".join(support.missing) or "the measured confinement is incomplete"
    return (
        "refusing to run generated code without full OS isolation: " + missing
        + ". Measured: " + "; ".join(facts)
        + ". Fix the host (see docs/threat-model.md), or accept the risk explicitly with "
        "--allow-weak-sandbox (design option allow_weak_sandbox=True)."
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


def _tail_chars(text: str, limit: int) -> str:
    if len(text) <= limit:
        return text
    return "[... truncated ...]\n" + text[len(text) - limit :] if limit else ""


# --- outward text -------------------------------------------------------------------------------

def outward_text(text: str, limit: int = MAX_REASON_CHARS) -> str:
    """Text from the child made safe to store, print and send to a provider (:func:`autoctl.text_safety.clean_text`).

    Terminal escapes, control characters, bidi, zero-width and tag characters are removed or marked
    and the text is cut to ``limit`` characters, so a module cannot rewrite a terminal, hide text in
    a report or a repair prompt, or flood the evidence.
    """
    return clean_text(text, limit)


# --- interpretation -----------------------------------------------------------------------------

_MEMORY_HINTS = ("MemoryError", "bad_alloc", "Cannot allocate memory", "out of memory")


def _interpret(raw: _RawRun, limits: SandboxLimits, filename: str) -> SandboxOutcome:
    """Turn a raw run into an outcome, or the most specific rejection the evidence supports."""
    if raw.channel_overflow:
        raise ArtifactRejected(
            "result", f"{filename} produced more than {limits.max_result_bytes} bytes of result data; return less"
        )
    ready, loaded, done = _parse_channel(raw.channel)
    if done is not None:
        return _from_done_event(done, loaded, raw, filename)
    if raw.timed_out:
        if not ready:
            raise SandboxUnavailable(
                f"the sandbox worker did not start within {limits.startup_timeout_s:g} s; stderr: {raw.stderr_tail[-1500:]}"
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
    if not ready:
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


def _from_done_event(done: dict[str, Any], loaded: bool, raw: _RawRun, filename: str) -> SandboxOutcome:
    status = done.get("status")
    if status == "ok":
        text = done.get("result_json")
        if not isinstance(text, str):
            raise ArtifactRejected("result", "the result message carries no result")
        result = _clean_result(strict_json(text.encode("utf-8", errors="replace"), what="the result"))
        return SandboxOutcome(
            result=result,
            wall_time_s=raw.wall_time_s,
            stdout_tail=raw.stdout_tail,
            stderr_tail=raw.stderr_tail,
            isolation=raw.isolation,
        )
    reason = outward_text(done.get("reason", ""), MAX_REASON_CHARS)
    if status == "internal" and not loaded:
        # Before the plant was loaded no generated code had run: this is ours, not the module's.
        raise SandboxUnavailable(f"the sandbox worker failed: {reason}")
    stage = done.get("stage")
    stage = stage if isinstance(stage, str) and stage in _STAGES else "sandbox"
    if stage == "sandbox":
        reason += _output_hint(raw)
    raise ArtifactRejected(stage, reason)


def _parse_channel(channel: bytes) -> tuple[bool, bool, dict[str, Any] | None]:
    """``(ready, loaded, done)`` from the channel; anything but that exact sequence is rejected.

    The channel carries ``ready``, then ``loaded`` (the plant is built, generated code is about to
    run), then exactly one ``done``. A line cut short by a kill is ignored; a second ``done``, an
    unknown line or bytes after ``done`` are a protocol violation (``ArtifactRejected("result")``).
    """
    lines = channel.split(b"\n")
    tail = lines.pop()  # after the last newline: empty, or a message cut short by a kill
    ready = bool(lines) and lines[0] == _READY
    if not ready:
        if lines:
            raise ArtifactRejected("result", "the result channel did not start with the worker's ready message")
        return False, False, None
    rest = lines[1:]
    loaded = bool(rest) and rest[0] == _LOADED
    if loaded:
        rest = rest[1:]
    if not rest:
        return True, loaded, None
    if tail:
        raise ArtifactRejected("result", "the result channel carried bytes after the result message")
    if len(rest) > 1:
        raise ArtifactRejected("result", f"the result channel carried {len(rest)} result messages; exactly one is accepted")
    done = strict_json(rest[0], what="the result message")
    if not isinstance(done, dict) or done.get("event") != "done":
        raise ArtifactRejected("result", "the result channel carried something other than a result message")
    return True, loaded, done


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a finite number")


def strict_json(data: bytes, *, what: str) -> Any:
    """Strict JSON (no NaN/Infinity, depth <= :data:`MAX_RESULT_DEPTH`); only ``ArtifactRejected`` escapes."""
    depth = _max_depth(data)
    if depth > MAX_RESULT_DEPTH:
        raise ArtifactRejected("result", f"{what} is nested deeper than {MAX_RESULT_DEPTH} levels; flatten it")
    try:
        return json.loads(data, parse_constant=_refuse_constant)
    except (ValueError, RecursionError, MemoryError, TypeError) as error:
        raise ArtifactRejected("result", f"{what} is not strict JSON: {outward_text(str(error), 200)}") from None


_OPENERS = re.compile(rb'"(?:[^"\\]|\\.)*"|[\[\]{}]')


def _max_depth(data: bytes) -> int:
    """Bracket nesting outside strings, counted without recursion (a cheap bound before parsing)."""
    if data.count(b"[") + data.count(b"{") <= MAX_RESULT_DEPTH:
        return 0
    depth = deepest = 0
    for match in _OPENERS.finditer(data):
        token = match.group()
        if token in (b"[", b"{"):
            depth += 1
            if depth > deepest:
                deepest = depth
                if deepest > MAX_RESULT_DEPTH:
                    return deepest
        elif token in (b"]", b"}"):
            depth -= 1
    return deepest


def _clean_result(value: Any) -> Any:
    """Every string in the result bounded and sanitized (it may reach evidence, reports, prompts)."""
    if isinstance(value, str):
        return outward_text(value, MAX_RESULT_STRING_CHARS)
    if isinstance(value, list):
        return [_clean_result(item) for item in value]
    if isinstance(value, dict):
        return {outward_text(key, 200): _clean_result(item) for key, item in value.items()}
    return value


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
