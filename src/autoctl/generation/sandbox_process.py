"""The sandbox's confined process, parent side: start it, measure it, frame jobs, read bounded answers.

:class:`SandboxLimits` (re-exported by :mod:`autoctl.generation.sandbox`) are the limits of a run.

:class:`WorkerProcess` is one ``python -I -B -m autoctl.generation._sandbox_server`` confined by
:mod:`autoctl.generation.isolation` (bubblewrap, seccomp, rlimits, a scrubbed environment; started
and killed by :mod:`autoctl.generation.confined_process`). It
reports ``ready`` before any generated code exists in it; the parent then *measures* it from
``/proc`` (the child reports nothing about itself), sends the plant, and then one job after another
(the worker runs each in a fresh forked child, see ``_sandbox_server._JobServer``).

Every byte that comes back is hostile: the result channel is read into a buffer with a hard cap per
job, each frame header is a short line checked field by field, a frame's payload is handed on
unparsed (:mod:`autoctl.generation.sandbox` interprets it), stdout and stderr are kept as bounded
tails, and anything off-protocol (a bad header, bytes after a frame, a channel that closes early)
marks the process as lost, so that the caller kills it and starts another.

:func:`_launch` starts the same confinement around any command and reads one answer: the OS-layer
tests probe the confinement with it.
"""

from __future__ import annotations

import json
import math
import os
import selectors
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from ..errors import SandboxUnavailable, UserInputError
from ..text_safety import clean_text
from . import isolation, isolation_facts
from .mount_view import interpreter
from .confined_process import STDERR_TAIL_BYTES, StartedProcess, Tail, describe_status, tail_chars, wait_until

WORKER_MODULE = "autoctl.generation._sandbox_server"
# Allowance on top of max_result_bytes on the result channel (the envelope and JSON escaping).
CHANNEL_SLACK_BYTES = 64 * 1024
# Longest server line outside a job's payload (ready, plant-loaded, plant-failed with its reason, end).
_MAX_EVENT_LINE_BYTES = 8192
_READY = b'{"event":"ready"}'


@dataclass(frozen=True)
class SandboxLimits:
    """Resource limits and isolation requirements of one sandboxed run.

    Attributes:
        timeout_s: wall-clock limit of the module's own work, in seconds. It starts when the worker
            reports ready (interpreter, imports and plant loaded), so a slow start on a loaded
            machine does not eat into the module's time.
        startup_timeout_s: wall-clock limit for the worker to report ready, in seconds (bubblewrap,
            interpreter start-up and imports take ~0.3-1 s on an idle machine, several seconds
            on a loaded one, and past 30 s on a 2-core machine beside a CPU hog of twice its
            cores: the default is a hang guard, not a performance bound).
        memory_mb: address-space limit (``RLIMIT_AS``) of the child in MiB. Importing numpy,
            RestrictedPython and casadi and running a CVODES integrator and IPOPT peaks at about
            330 MiB of address space; 2048 leaves room for real numerical work.
        cpu_s: CPU-time limit (``RLIMIT_CPU``) in seconds; ``None`` derives ``ceil(timeout_s) + 2``.
            The wall clock normally fires first; this is the backstop if the parent dies.
        max_result_bytes: maximum size of the JSON-encoded result.
        stdout_tail_chars: how much of the module's stdout is kept in the outcome.
        require_full_isolation: refuse to run (``SandboxUnavailable``) unless the parent measured
            the full confinement (see :func:`autoctl.generation.isolation_facts.isolation_is_full`).
            The pipeline sets this for every backend but the template backend, unless the user
            opted into a weak sandbox (``allow_weak_sandbox``).
    """

    timeout_s: float = 60.0
    startup_timeout_s: float = 120.0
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



@dataclass
class _RawRun:
    """What came back from one job (or one probe process), before interpretation.

    ``returncode`` is the job child's status (``-N`` when killed by signal ``N``) or, when the worker
    itself died (``worker_lost``), the worker's. ``channel`` is the job's payload (the worker's
    ``loaded``/``done`` lines) or a probe's whole channel. ``protocol_error`` names an off-protocol
    message from the worker; ``clean`` says the worker removed everything the job left behind.
    """

    returncode: int | None
    timed_out: bool
    channel: bytes
    channel_overflow: bool
    stdout_tail: str
    stderr_tail: str
    wall_time_s: float
    isolation: tuple[str, ...] = ()
    ready: bool = True
    worker_lost: bool = False
    protocol_error: str | None = None
    clean: bool = False


def worker_cpu_s(limits: SandboxLimits) -> int:
    """CPU-time limit of the worker process itself: its start-up and plant, plus one job's allowance.

    Each job runs in a forked child whose CPU clock starts at zero and which lowers its own limit to
    ``limits.effective_cpu_s``; the worker's own use (imports, the plant, a few ms per job) is
    bounded by this.
    """
    return limits.effective_cpu_s + math.ceil(limits.startup_timeout_s)


class WorkerProcess:
    """One confined worker: ``ready`` and measured, then the plant, then jobs until it is lost.

    ``reusable`` (full isolation with a private PID namespace, measured) says it may serve more
    than one job; otherwise the worker exits after one and the caller starts another.
    """

    def __init__(self, limits: SandboxLimits, read_only_folders: Sequence[str] = ()) -> None:
        """``read_only_folders``: the plant's (an unzipped FMU), bound read-only at the same path."""
        self.limits = limits
        self.lost = False
        self.facts: tuple[str, ...] = ()
        self.reusable = False
        self._channel = bytearray()
        self._channel_open = True
        self._cap = _MAX_EVENT_LINE_BYTES
        self._pending = memoryview(b"")
        self._stdout = self._stderr = Tail(1)
        self._reset_tails()
        self._full_mode = isolation.host_support().full
        self._started = StartedProcess(self._command, limits.memory_mb, worker_cpu_s(limits), read_only_folders)
        self.started_at = self._started.started
        child = self._started.child
        assert child is not None and child.process.stdin and child.process.stdout and child.process.stderr
        self._process = child.process
        self._selector = selectors.DefaultSelector()
        self._sinks = {child.process.stdout.fileno(): lambda data: self._stdout.add(data),
                       child.process.stderr.fileno(): lambda data: self._stderr.add(data),
                       self._started.read_fd: self._on_channel}
        for fd in self._sinks:
            os.set_blocking(fd, False)
            self._selector.register(fd, selectors.EVENT_READ)
        self._stdin_fd = child.process.stdin.fileno()
        os.set_blocking(self._stdin_fd, False)

    def _command(self, result_fd: int) -> list[str]:
        # --reuse only where the launcher gives the worker a PID namespace of its own (bwrap).
        return [interpreter(), "-I", "-B", "-m", WORKER_MODULE, "--result-fd", str(result_fd),
                *(["--reuse"] if self._full_mode else [])]

    # --- the life cycle -------------------------------------------------------------------------

    def wait_ready(self) -> tuple[str, ...]:
        """Wait for ``ready``, then measure the child; the measured facts. ``SandboxUnavailable`` if it fails."""
        if not self._pump(self.started_at + self.limits.startup_timeout_s, lambda: b"\n" in self._channel):
            if self._channel_open and not self.lost:
                self.close()
                raise SandboxUnavailable(f"the sandbox worker did not start within {self.limits.startup_timeout_s:g} s; "
                                         f"stderr: {self._stderr.text()[-1500:]}")
            status = self._exit_status(time.monotonic() + 2.0)
            self.close()
            raise SandboxUnavailable(f"the sandbox worker exited ({describe_status(status)}) before it was ready; "
                                     f"stderr: {self._stderr.text()[-1500:]}")
        line = self._take_line()
        if line != _READY:
            self.close()
            raise SandboxUnavailable("the sandbox worker's first message was not its ready message")
        child = self._started.child
        assert child is not None
        self.facts = child.measure()
        if self.limits.require_full_isolation and not isolation_facts.isolation_is_full(self.facts):
            self.close()
            raise SandboxUnavailable(_weak_isolation_message(self.facts))
        namespaces = next((fact for fact in self.facts if fact.startswith("namespaces: private ")), "")
        private = namespaces.removeprefix("namespaces: private ").split(";")[0].split(",")
        self.reusable = self._full_mode and "pid" in private
        return self.facts

    def load_plant(self, plant: Any) -> None:
        """Send the plant description and wait until the worker has built the strategy context."""
        self._cap = _MAX_EVENT_LINE_BYTES
        self._send(json.dumps(plant, allow_nan=False).encode("utf-8"))
        deadline = time.monotonic() + self.limits.startup_timeout_s + self.limits.timeout_s
        if not self._pump(deadline, lambda: b"\n" in self._channel):
            status = None if self._channel_open else self._exit_status(time.monotonic() + 2.0)
            self.close()
            raise SandboxUnavailable("the sandbox worker did not load the plant ("
                                     + ("timed out" if status is None else describe_status(status))
                                     + f"); stderr: {self._stderr.text()[-1500:]}")
        event = _event(self._take_line())
        if event.get("event") == "plant-failed":
            self.close()
            raise SandboxUnavailable(f"the sandbox worker failed: {clean_text(str(event.get('reason')), 3000)}")
        if event != {"event": "plant-loaded"}:
            self.close()
            raise SandboxUnavailable("the sandbox worker answered the plant with something other than plant-loaded")

    def run_job(self, job: bytes, *, channel_cap: int) -> _RawRun:
        """Send one job and read its end frame and payload, within ``limits.timeout_s`` of sending it.

        Afterwards the worker is closed (and ``lost``) unless the job ended by the protocol and the
        worker reported that it removed everything the job left behind.
        """
        self._reset_tails()
        began = time.monotonic()
        deadline = began + self.limits.timeout_s
        self._cap = channel_cap
        self._send(job)
        header: dict[str, Any] | None = None
        protocol_error = None
        if self._pump(deadline, lambda: b"\n" in self._channel[:_MAX_EVENT_LINE_BYTES + 1]
                      or len(self._channel) > _MAX_EVENT_LINE_BYTES):
            try:
                header = _end_header(self._take_line(), channel_cap)
            except ValueError as error:
                protocol_error = str(error)
        payload = b""
        if header is not None:
            size = header["bytes"]
            if self._pump(deadline, lambda: len(self._channel) >= size):
                payload = bytes(self._channel[:size])
                del self._channel[:size]
            else:
                header = None
        self._drain_outputs()
        overflow = self._overflow_seen or bool(header and header["overflow"])
        if header is not None and self._channel:
            protocol_error, header = "the result channel carried bytes after a job's end", None
        timed_out = worker_lost = False
        returncode: int | None = None
        if header is not None:
            returncode = -header["signal"] if "signal" in header else header["exit"]
        elif not overflow and protocol_error is None:
            if self._channel_open:
                timed_out = True
            else:
                worker_lost = True
                returncode = self._exit_status(time.monotonic() + 2.0)
        if header is None or overflow or returncode != 0 or not (self.reusable and header["clean"]):
            self.close()  # a crash, a kill, a flood, anything left behind: the next job gets a new worker
        return _RawRun(
            returncode=returncode, timed_out=timed_out, channel=payload, channel_overflow=overflow,
            stdout_tail=tail_chars(self._stdout.text(), self.limits.stdout_tail_chars),
            stderr_tail=self._stderr.text(), wall_time_s=time.monotonic() - began, isolation=self.facts,
            worker_lost=worker_lost, protocol_error=protocol_error, clean=bool(header and header["clean"]),
        )

    def close(self) -> None:
        """Kill the worker and everything in its namespace; idempotent."""
        self.lost = True
        if self._started is not None:
            try:
                self._selector.close()
            except (AttributeError, OSError):
                pass
            self._started.close()
            self._started = None

    # --- the pipes ------------------------------------------------------------------------------

    def _reset_tails(self) -> None:
        self._stdout = Tail(max(self.limits.stdout_tail_chars * 4, 1))  # UTF-8: up to 4 bytes per character
        self._stderr = Tail(STDERR_TAIL_BYTES)
        self._overflow_seen = False

    def _on_channel(self, data: bytes) -> None:
        self._channel += data
        if len(self._channel) > self._cap + _MAX_EVENT_LINE_BYTES:  # the payload plus its header line
            self._overflow_seen = True
            raise _Overflow

    def _send(self, message: bytes) -> None:
        self._pending = memoryview(b"%d\n" % len(message) + message)
        self._selector.register(self._stdin_fd, selectors.EVENT_WRITE)

    def _take_line(self) -> bytes:
        line, _, rest = bytes(self._channel).partition(b"\n")
        self._channel = bytearray(rest)
        return line

    def _pump(self, deadline: float, done: Callable[[], bool]) -> bool:
        """Move bytes (stdin out; channel, stdout, stderr in) until ``done()``; False at the deadline or EOF."""
        if self._started is None:
            return False
        try:
            while not done():
                if not self._channel_open:
                    return False
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                for key, _ in self._selector.select(timeout=remaining):
                    if key.fd == self._stdin_fd:
                        self._write_stdin()
                        continue
                    data = os.read(key.fd, 65536)
                    if not data:
                        self._selector.unregister(key.fd)
                        if key.fd == self._started.read_fd:
                            self._channel_open = False
                        continue
                    self._sinks[key.fd](data)
        except _Overflow:
            self.lost = True
            return False
        return True

    def _write_stdin(self) -> None:
        try:
            written = os.write(self._stdin_fd, self._pending[:65536])
            self._pending = self._pending[written:]
        except BrokenPipeError:
            self._pending = memoryview(b"")  # the worker died; its channel's end says so
        except BlockingIOError:
            return
        if not self._pending:
            self._selector.unregister(self._stdin_fd)

    def _drain_outputs(self) -> None:
        """What the job printed is in the pipes once its end is reported (it is dead by then)."""
        assert self._process.stdout and self._process.stderr
        for stream, tail in ((self._process.stdout, self._stdout), (self._process.stderr, self._stderr)):
            for _ in range(1024):
                try:
                    data = os.read(stream.fileno(), 65536)
                except (BlockingIOError, OSError, ValueError):
                    break
                if not data:
                    break
                tail.add(data)

    def _exit_status(self, deadline: float) -> int | None:
        status = wait_until(self._process, deadline)
        if status is not None and status > 128 and self._started is not None and self._started.launch.info_fd is not None:
            status = -(status - 128)  # bwrap reports a child killed by signal N as 128 + N
        return status


class _Overflow(Exception):
    """The channel grew past the current phase's cap."""


def _event(line: bytes) -> dict[str, Any]:
    try:
        event = json.loads(line)
    except (ValueError, RecursionError):
        return {}
    return event if isinstance(event, dict) else {}


def _end_header(line: bytes, channel_cap: int) -> dict[str, Any]:
    """A job's end frame header, checked field by field; ``ValueError`` names what is wrong."""
    event = _event(line)
    if event.get("event") != "end":
        raise ValueError("the result channel carried something other than a job's end")
    size, overflow, clean = event.get("bytes"), event.get("overflow"), event.get("clean")
    if type(size) is not int or not 0 <= size <= channel_cap or type(overflow) is not bool or type(clean) is not bool:
        raise ValueError("a job's end message is malformed")
    status_keys = {"exit", "signal"} & set(event)
    if len(status_keys) != 1 or set(event) - {"event", "bytes", "overflow", "clean", "exit", "signal"}:
        raise ValueError("a job's end message is malformed")
    status = event[status_keys.pop()]
    if type(status) is not int or not 0 <= status <= 255:
        raise ValueError("a job's end message is malformed")
    return event


def _weak_isolation_message(facts: Sequence[str]) -> str:
    support = isolation.host_support()
    missing = "; ".join(support.missing) or "the measured confinement is incomplete"
    return (
        "refusing to run generated code without full OS isolation: " + missing
        + ". Measured: " + "; ".join(facts)
        + ". Fix the host (see docs/threat-model.md), or accept the risk explicitly with "
        "--allow-weak-sandbox (design option allow_weak_sandbox=True)."
    )


# --- a one-shot confined process (the OS-layer probes) -------------------------------------------


def _launch(build_command: Callable[[int], Sequence[str]], stdin_data: bytes, limits: SandboxLimits) -> _RawRun:
    """Run a command confined exactly like the worker, feed it ``stdin_data``, collect its channel and tails.

    ``build_command`` receives the child's fd number of the result channel. Used to probe the
    confinement itself with plain Python (tests); generated code runs only through :class:`WorkerProcess`.
    """
    started = StartedProcess(build_command, limits.memory_mb, limits.effective_cpu_s)
    try:
        child = started.child
        assert child is not None and child.process.stdin and child.process.stdout and child.process.stderr
        process = child.process
        facts = child.measure()
        deadline = started.started + limits.startup_timeout_s + limits.timeout_s
        stdout, stderr = Tail(max(limits.stdout_tail_chars * 4, 1)), Tail(STDERR_TAIL_BYTES)
        channel = bytearray()
        channel_cap = 2 * limits.max_result_bytes + CHANNEL_SLACK_BYTES
        overflow = timed_out = False
        pending = memoryview(stdin_data)
        sinks = {process.stdout.fileno(): stdout.add, process.stderr.fileno(): stderr.add, started.read_fd: channel.extend}
        with selectors.DefaultSelector() as selector:
            for fd in sinks:
                os.set_blocking(fd, False)
                selector.register(fd, selectors.EVENT_READ)
            stdin_fd = process.stdin.fileno()
            os.set_blocking(stdin_fd, False)
            selector.register(stdin_fd, selectors.EVENT_WRITE)
            while (sinks or pending is not None) and not overflow:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    timed_out = True
                    break
                for key, _ in selector.select(timeout=remaining):
                    if key.fd == stdin_fd:
                        try:
                            pending = pending[os.write(stdin_fd, pending[:65536]):]
                        except BrokenPipeError:
                            pending = memoryview(b"")
                        if not pending:
                            selector.unregister(stdin_fd)
                            process.stdin.close()
                            pending = None
                        continue
                    data = os.read(key.fd, 65536)
                    if not data:
                        selector.unregister(key.fd)
                        del sinks[key.fd]
                        continue
                    sinks[key.fd](data)
                    if key.fd == started.read_fd and len(channel) > channel_cap:
                        overflow = True
                        break
        returncode = None if timed_out or overflow else wait_until(process, deadline)
        if returncode is None and not overflow:
            timed_out = True
        if returncode is not None and returncode > 128 and child.launch.info_fd is not None:
            returncode = -(returncode - 128)
        return _RawRun(returncode=returncode, timed_out=timed_out, channel=bytes(channel), channel_overflow=overflow,
                       stdout_tail=tail_chars(stdout.text(), limits.stdout_tail_chars), stderr_tail=stderr.text(),
                       wall_time_s=time.monotonic() - started.started, isolation=facts)
    finally:
        started.close()
