"""Parent side of the sandbox: run generated modules in a separate, confined process.

:class:`SandboxWorker` (and :func:`run_in_sandbox`, one job on a fresh worker) is the only way
autoctl executes generated code. For each job it

1. re-runs :func:`~autoctl.generation.policy.check_policy` (defense in depth: callers may forget);
2. uses, or starts, ``python -I -B -m autoctl.generation._sandbox_server`` confined by the
   operating-system layer of :mod:`autoctl.generation.isolation` (bubblewrap: unprivileged uid,
   PID/IPC/network/mount namespaces, a minimal read-only file view, seccomp; rlimits; a scrubbed
   environment). A new worker's ``ready`` line comes before any generated code exists in it; the
   parent then *measures* its confinement from ``/proc`` (the child reports nothing about itself)
   and sends the plant (:mod:`autoctl.generation.sandbox_process`);
3. sends the job; the worker runs it in a fresh forked child of itself (pre-imported, plant
   loaded), so no state of one job's code reaches the next, and then removes whatever the job left
   in the sandbox (processes, files) before it reports the job's end (``_sandbox_server._JobServer``);
4. reads the job's answer on a dedicated pipe (never stdout, which the module may print to), with a
   strict, bounded parser, and keeps only the tails of stdout/stderr;
5. kills the worker on timeout, crash, protocol violation or an oversize answer (the next job
   starts a new one), and classifies every failure as an :class:`~autoctl.errors.ArtifactRejected`
   with a stage the repair loop understands.

Failures that are *not* the module's fault (the worker cannot start, the plant cannot be loaded,
the host cannot confine the child as required) raise :class:`SandboxUnavailable` instead, so that
they are not sent to the backend as feedback. Text that comes back from the child (reasons,
printed output) is length-bounded and stripped of control characters before anyone sees it
(:func:`outward_text`). See ``docs/threat-model.md``.
"""

from __future__ import annotations

import json
import math
import re
import os
import signal
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from ..errors import ArtifactRejected, SandboxUnavailable, UserInputError
from ..text_safety import clean_text
from . import isolation
from .policy import check_policy
from .sandbox_process import CHANNEL_SLACK_BYTES, SandboxLimits, WorkerProcess, _RawRun, describe_status

if TYPE_CHECKING:
    from ..plant.transport import PlantTransport

__all__ = ["SandboxLimits", "SandboxOutcome", "SandboxUnavailable", "SandboxWorker", "outward_text", "run_in_sandbox"]

UNPRIVILEGED_ID = isolation.UNPRIVILEGED_ID

#: Nesting depth a result may have (a controller spec is ~6 deep).
MAX_RESULT_DEPTH = 64
#: Characters of one string in a result, and of a rejection reason, that leave the sandbox.
MAX_RESULT_STRING_CHARS = 4000
MAX_REASON_CHARS = 3000
_LOADED = b'{"event":"loaded"}'
_STAGES = {"syntax", "policy", "exports", "sandbox", "timeout", "memory", "result"}
# Rejections after which the worker that ran the job may serve the next one: the job's own child
# caught the fault and answered by the protocol. Anything else (a timeout, a memory bomb, a broken
# or oversize answer, a crash) retires the worker.
_WORKER_SURVIVES = {"syntax", "policy", "exports", "sandbox"}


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
    """Run ``entry(context, **args)`` from a generated module on a fresh :class:`SandboxWorker`.

    Args:
        source: the generated module's text.
        entry: name of the top-level function to call.
        context_spec: ``{}`` (no plant: an empty context), or a
            :class:`~autoctl.plant.transport.PlantTransport` or its fields (``plant_path`` required;
            ``plant_description``, ``dt_control_s``, ``rk4_substeps``, ``solve_steady_state``,
            ``design_goals``; a field spelt wrong is refused by name). The parent sends the plant description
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
    check_policy(source, filename=filename, required_exports=[entry])  # before any process starts
    with SandboxWorker(context_spec, limits) as worker:
        return worker.run(source, entry=entry, args=args, filename=filename)


def run_unrestricted_in_sandbox(source: str, *, entry: str, limits: SandboxLimits = SandboxLimits(),
                                context_spec: Mapping[str, Any] | None = None) -> SandboxOutcome:
    """TEST ONLY: run ``entry()`` of ``source`` in the real worker *without* policy or guards.

    The OS-layer tests use this to stand in for a policy bypass: the module gets real builtins,
    ``open``, ``os``, ``ctypes``. Everything else (launch, confinement, channel, parsing) is the
    production path. Never called by the library.
    """
    with SandboxWorker(context_spec or {}, limits) as worker:
        return worker._run_job(source, "unrestricted_probe.py", entry, {}, unrestricted=True)


@dataclass(frozen=True)
class JobTiming:
    """Where one job's time went, for the evidence: ``startup_s`` is what this job waited for a
    worker to start and load the plant (0 when a running one served it), ``job_s`` the job itself
    (sending it, the forked child's run, the answer); ``worker`` numbers the design's workers (1, 2, ...)."""

    startup_s: float
    job_s: float
    worker: int


class SandboxWorker:
    """One sandboxed worker serving every job of a design (strategies, repairs, re-validations).

    ``start()`` launches it early (the interpreter imports while the caller does other work); the
    first job waits for its ``ready``, measures it and sends the plant. Each job then runs in a
    fresh forked child of the pre-imported worker (isolation per job, no import cost). A job that
    times out, crashes, breaks the protocol, answers too much or leaves something the worker could
    not remove retires the worker; the next job starts a new one. Where the host gives no private
    PID namespace (the degraded launcher) nothing can guarantee that a job's processes are gone, so
    every job gets a worker of its own, as before.

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, context_spec: Mapping[str, Any] | None, limits: SandboxLimits = SandboxLimits(), *,
                 read_only_folders: tuple[str, ...] = ()) -> None:
        """``read_only_folders``: the plant's (an unzipped FMU), for a worker started before the plant is
        attached; the attached plant's own folders decide (a worker started without them is replaced)."""
        self.limits = limits
        self._plant: dict[str, Any] | None = None
        self._folders: tuple[str, ...] = tuple(read_only_folders)  # bound read-only into the worker's view
        self._started_with: tuple[str, ...] = ()
        self._plant_known = False
        if context_spec is not None:
            self.attach_plant(context_spec)
        self._process: WorkerProcess | None = None
        self._prepared = False
        self.workers_started = 0
        self.last_timing: JobTiming | None = None

    def __enter__(self) -> SandboxWorker:
        return self

    def __exit__(self, *_exc: Any) -> None:
        self.close()

    def attach_plant(self, context_spec: Mapping[str, Any]) -> None:
        """The plant every job of this worker sees (see :func:`run_in_sandbox`); a worker may be started
        before the plant is known (it imports meanwhile) but serves no job before this is called."""
        if self._plant_known:
            raise RuntimeError("SandboxWorker: the plant is already attached")
        self._plant = _plant_description(context_spec)
        self._folders = _plant_folders(context_spec)
        self._plant_known = True

    def start(self) -> None:
        """Launch a worker if none is running (returns at once; its imports proceed on their own)."""
        if self._process is None:
            self._process = WorkerProcess(self.limits, read_only_folders=self._folders)
            self._started_with = self._folders
            self._prepared = False
            self.workers_started += 1

    def close(self) -> None:
        if self._process is not None:
            self._process.close()
            self._process = None

    def run(self, source: str, *, entry: str, args: Mapping[str, Any] | None = None,
            filename: str = "generated_module.py") -> SandboxOutcome:
        """Run ``entry(context, **args)`` of ``source`` in a forked child of the worker (see :func:`run_in_sandbox`)."""
        check_policy(source, filename=filename, required_exports=[entry])
        return self._run_job(source, filename, entry, dict(args or {}), unrestricted=False)

    def _ready(self) -> tuple[WorkerProcess, float]:
        """The worker, ready and measured with the plant loaded; and how long this call waited for it."""
        if not self._plant_known:
            raise RuntimeError("SandboxWorker: attach_plant() before the first job")
        began = time.monotonic()
        if self._process is not None and not self._prepared and not set(self._folders) <= set(self._started_with):
            self.close()  # started before the plant was known, without the folders its plant loads from
        self.start()
        process = self._process
        assert process is not None
        if not self._prepared:
            try:
                process.wait_ready()
                process.load_plant(self._plant)
            except BaseException:
                self.close()
                raise
            self._prepared = True
        return process, time.monotonic() - began

    def _run_job(self, source: str, filename: str, entry: str, args: dict[str, Any], *,
                 unrestricted: bool) -> SandboxOutcome:
        job = _encode_job(source, filename, entry, args, self.limits, unrestricted=unrestricted)
        process, waited = self._ready()
        raw = process.run_job(job, channel_cap=_channel_cap(self.limits))
        self.last_timing = JobTiming(startup_s=waited, job_s=raw.wall_time_s, worker=self.workers_started)
        if process.lost:
            self._process = None  # run_job has killed it; the next job starts another
        try:
            outcome = _interpret(raw, self.limits, filename)
        except ArtifactRejected as rejection:
            if rejection.stage not in _WORKER_SURVIVES:
                self.close()
            raise
        return outcome


def _channel_cap(limits: SandboxLimits) -> int:
    return 2 * limits.max_result_bytes + CHANNEL_SLACK_BYTES


# --- job ----------------------------------------------------------------------------------------


def _encode_job(source: str, filename: str, entry: str, args: dict[str, Any], limits: SandboxLimits, *,
                unrestricted: bool) -> bytes:
    for key in args:
        if not (isinstance(key, str) and key.isidentifier()):
            raise UserInputError("args", f"keyword {key!r} is not a valid Python identifier")
    job = {
        "source": source,
        "filename": filename,
        "entry": entry,
        "args": args,
        "max_result_bytes": limits.max_result_bytes,
        "cpu_s": limits.effective_cpu_s,
        "channel_cap": _channel_cap(limits),
        "unrestricted": unrestricted,
    }
    try:
        return json.dumps(job, allow_nan=False).encode("utf-8")
    except (TypeError, ValueError) as error:
        raise UserInputError("context_spec/args", f"must be finite JSON data to cross into the sandbox: {error}") from None


def _plant_description(context_spec: PlantTransport | Mapping[str, Any]) -> dict[str, Any] | None:
    """What the child needs to rebuild the plant (:class:`~autoctl.plant.transport.ChildPlant` as
    JSON data), from the parent's :class:`~autoctl.plant.transport.PlantTransport` (or its fields);
    ``None`` for an empty spec (a job without a plant)."""
    from ..plant.transport import PlantTransport

    if not isinstance(context_spec, PlantTransport) and not dict(context_spec):
        return None
    return PlantTransport.parse(context_spec).to_child().model_dump(mode="json", exclude_none=True)


def _plant_folders(context_spec: Mapping[str, Any]) -> tuple[str, ...]:
    """Folders the plant's functions load from at run time (an unzipped FMU), bound read-only into the view.

    They come from the parent's own plant description (:func:`autoctl.plant.description.describe_plant`),
    never from a backend; each must be an existing absolute folder without symlinks, and not ``/``.
    """
    description = (context_spec.plant_description if hasattr(context_spec, "plant_description")
                   else dict(context_spec).get("plant_description"))
    folders = (description.get("folders") or []) if isinstance(description, Mapping) else []
    for folder in folders:
        if not (isinstance(folder, str) and os.path.isabs(folder) and folder != "/" and os.path.isdir(folder)
                and os.path.realpath(folder) == folder):
            raise UserInputError("context_spec.plant_description.folders", f"{folder!r} is not an absolute folder "
                                 "path without symlinks", "describe the plant with autoctl.plant.description.describe_plant.")
    return tuple(folders)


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
    """Turn a job's raw run into an outcome, or the most specific rejection the evidence supports.

    The worker was ready and had loaded the plant before the job was sent, so from here on every
    failure is the job's, except an ``internal`` answer given before the job's ``loaded``.
    """
    if raw.channel_overflow:
        raise ArtifactRejected(
            "result", f"{filename} produced more than {limits.max_result_bytes} bytes of result data; return less"
        )
    if raw.protocol_error is not None:
        raise ArtifactRejected("result", f"the result channel broke the protocol: {outward_text(raw.protocol_error, 200)}")
    loaded, done = _parse_payload(raw.channel)
    if done is not None:
        return _from_done_event(done, loaded, raw, filename)
    if raw.timed_out:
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
    if any(hint in raw.stderr_tail for hint in _MEMORY_HINTS) or returncode == -signal.SIGKILL:
        raise ArtifactRejected(
            "memory",
            f"{filename} exceeded the {limits.memory_mb} MiB memory limit ({describe_status(returncode)}); "
            "use smaller arrays or fewer simultaneous copies",
        )
    raise ArtifactRejected(
        "sandbox",
        f"the process running {filename} died ({describe_status(returncode)}) without an answer; "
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
    reason = outward_text(str(done.get("reason", "")), MAX_REASON_CHARS)
    if status == "internal" and not loaded:
        # Before the job's "loaded" no generated code had run: this is ours, not the module's.
        raise SandboxUnavailable(f"the sandbox worker failed: {reason}")
    stage = done.get("stage")
    stage = stage if isinstance(stage, str) and stage in _STAGES else "sandbox"
    if stage == "sandbox":
        reason += _output_hint(raw)
    raise ArtifactRejected(stage, reason)


def _parse_payload(channel: bytes) -> tuple[bool, dict[str, Any] | None]:
    """``(loaded, done)`` from a job's payload; anything but that exact sequence is rejected.

    The payload carries ``loaded`` (generated code is about to run), then exactly one ``done``. A
    line cut short by a kill is ignored; a second ``done``, an unknown line or bytes after ``done``
    are a protocol violation (``ArtifactRejected("result")``).
    """
    lines = channel.split(b"\n")
    tail = lines.pop()  # after the last newline: empty, or a message cut short by a kill
    loaded = bool(lines) and lines[0] == _LOADED
    rest = lines[1:] if loaded else lines
    if not rest:
        return loaded, None
    if tail:
        raise ArtifactRejected("result", "the result channel carried bytes after the result message")
    if len(rest) > 1:
        raise ArtifactRejected("result", f"the result channel carried {len(rest)} result messages; exactly one is accepted")
    done = strict_json(rest[0], what="the result message")
    if not isinstance(done, dict) or done.get("event") != "done":
        raise ArtifactRejected("result", "the result channel carried something other than a result message")
    return loaded, done


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a finite number")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):  # "1e999" is valid JSON and parses to inf
        raise ValueError(f"{text[:40]} is not a finite number")
    return value


def strict_json(data: bytes, *, what: str) -> Any:
    """Strict JSON (no NaN/Infinity, nor a number that overflows to it, depth <= :data:`MAX_RESULT_DEPTH`);
    only ``ArtifactRejected`` escapes."""
    depth = _max_depth(data)
    if depth > MAX_RESULT_DEPTH:
        raise ArtifactRejected("result", f"{what} is nested deeper than {MAX_RESULT_DEPTH} levels; flatten it")
    try:
        return json.loads(data, parse_constant=_refuse_constant, parse_float=_finite_float)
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
