"""The generation pipeline: prompt, generate, write, validate, repair; strategy after strategy.

For each strategy (in dependency order; by default pairing -> controller spec -> scenario):

1. render the prompt (global rules, the strategy's task rules, embedded context of *validated*
   upstream artifacts);
2. unless the artifact cache has it, ask the backend; strip a wrapping markdown fence if any;
3. write the module atomically (every attempt is kept under ``attempts/``);
4. validate: syntax, policy, exports (static), then run the entry function in the sandbox (a separate
   process with time and memory limits), then the strategy's ``validate`` (schema, then semantics);
5. on failure, build a repair prompt (original task + error + failed file in full) and try again,
   up to the task's attempt budget. Every attempt is recorded.

Generated code never runs in this process. Hand-written strategies (trusted user code, a
:class:`~autoctl.strategies.Strategy` that defines ``run``) run in-process instead, and their
results go through the same ``validate``. The pipeline knows no piece by name.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from ..backends.base import Backend, GenerationRequest
from ..errors import ArtifactRejected, BackendError, GenerationError, UserInputError
from ..evidence.atomic import atomic_write_text
from ..plant.description import describe_plant
from ..plant.transport import PlantTransport
from ..strategies import default_strategies
from ..strategies.base import DesignOptions, Strategy, merge_strategies
from ..text_safety import clean_text
from . import prompts
from .answers import check_answer, quoted_answer, strip_code_fence
from .cache import ArtifactCache, cache_key
from .policy import check_policy
from .sandbox import MAX_REASON_CHARS, SandboxLimits, SandboxWorker

__all__ = ["AttemptRecord", "GenerationOutcome", "run_design_generation", "start_sandbox_worker", "strip_code_fence"]

# What a hostile result can make the library's own checks raise (an overflow converting a huge
# horizon to steps, a NaN reaching an integer, ...): a rejected attempt with repair feedback, never
# a traceback out of the design.
_CHECK_FAILURES = (ArithmeticError, ValueError, TypeError, LookupError, MemoryError, RecursionError)


@dataclass
class AttemptRecord:
    """One generation attempt, as stored in the evidence record."""

    task: str
    attempt: int
    backend: str
    model: str | None
    prompt_sha256: str
    response_sha256: str | None
    response_text: str | None
    ok: bool
    error_stage: str | None = None
    error_reason: str | None = None
    prompt_tokens: int | None = None
    completion_tokens: int | None = None
    cost_usd: float | None = None
    generation_time_s: float = 0.0
    validation_time_s: float = 0.0
    cached: bool = False
    module_path: str | None = None
    retries: int = 0
    transient_errors: list[str] = field(default_factory=list)
    #: The sandbox confinement the parent measured for this attempt's run (None: not run).
    isolation: list[str] | None = None
    #: Seconds this attempt waited for the design's sandbox worker to start and load the plant
    #: (0 when a running worker served it), seconds of the sandboxed job itself, and which of the
    #: design's workers ran it (1 for the first; a later one after a timeout or crash). None: not run.
    sandbox_startup_time_s: float | None = None
    sandbox_job_time_s: float | None = None
    sandbox_worker: int | None = None

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> AttemptRecord:
        """Inverse of :meth:`as_dict`; unknown keys (a newer cache entry) are ignored."""
        known = {f for f in cls.__dataclass_fields__}
        return cls(**{k: v for k, v in data.items() if k in known})


@dataclass
class GenerationOutcome:
    """The validated results of a design's strategies, by name, and how they were obtained."""

    results: dict[str, Any]
    attempts: list[AttemptRecord] = field(default_factory=list)
    modules: dict[str, str] = field(default_factory=dict)
    module_hashes: dict[str, str] = field(default_factory=dict)
    prompt_hashes: dict[str, str] = field(default_factory=dict)
    prompt_version: str = prompts.PROMPT_VERSION

    def __getitem__(self, name: str) -> Any:
        return self.results[name]

    @property
    def pairing(self):
        return self.results["pairing"]

    @property
    def controller_spec(self):
        return self.results["controller_spec"]

    @property
    def scenario(self):
        return self.results["scenario"]


def _as_json(value) -> Any:
    return value.model_dump(mode="json") if hasattr(value, "model_dump") else value


def _prompt_context(plant, metadata: dict, upstream_modules: dict, upstream_results: dict, values: dict) -> dict:
    path = Path(plant.source_path)
    summary = getattr(plant, "fmu_summary", "")  # an FMU is a binary: its description and side file instead
    return {
        "model_filename": path.name,
        "model_source": summary or path.read_text(encoding="utf-8"),
        "metadata": metadata,
        "upstream_modules": upstream_modules,
        "upstream_results": upstream_results,
        "task_values": values,
    }


def run_design_generation(
    plant,
    backend: Backend,
    *,
    workdir: str | Path,
    metadata: Mapping[str, Any],
    options: DesignOptions = DesignOptions(),
    cache_dir: str | Path | None = None,
    strategies: Sequence[Strategy] | Mapping[str, Callable] | None = None,
    limits: SandboxLimits = SandboxLimits(),
    on_attempt: Callable[[AttemptRecord], None] | None = None,
    on_request: Callable[[str, int], None] | None = None,
    solve_steady_state: bool = False,
    results: dict[str, Any] | None = None,
    worker: SandboxWorker | None = None,
) -> GenerationOutcome:
    """Produce the validated result of every strategy for ``plant``.

    Args:
        plant: a PlantContract loaded from a file (the sandbox reloads it from ``plant.source_path``).
        backend: the backend that answers the generated strategies.
        workdir: where generated modules and attempts are written.
        metadata: the plant description embedded in prompts (JSON-compatible).
        cache_dir: artifact cache folder; ``None`` disables caching.
        strategies: :class:`~autoctl.strategies.Strategy` objects that replace built-in pieces by
            name or add pieces of their own (run in dependency order); or, the older form, trusted
            functions by piece name (``{"pairing": select_pairing}``) called in-process as
            ``fn(ctx, *upstream results)``.
        on_attempt: called after every attempt (for evidence written as it happens).
        on_request: called as ``f(task_name, attempt)`` just before the backend is asked (progress).
        results: a dict the validated result of each strategy is stored in as soon as it is
            accepted, so a caller keeps the pairing when a later strategy fails.
        worker: a worker from :func:`start_sandbox_worker` (started early, its plant not yet
            attached); used if its limits are this run's, and closed at the end either way.

    Raises:
        GenerationError: a strategy exhausted its attempts; the message holds the last error.
        UserInputError: a hand-written strategy's result failed validation, or the strategies do not
            fit together (names, reads).
    """
    if plant.source_path is None:
        raise UserInputError("plant", "generation needs a plant loaded from a source file.", "use load_plant(path).")
    limits = _effective_limits(backend, limits)
    context_spec = PlantTransport(plant_path=str(plant.source_path), dt_control_s=float(options.dt_control_s),
                                  rk4_substeps=int(options.rk4_substeps), solve_steady_state=bool(solve_steady_state),
                                  plant_description=describe_plant(plant),
                                  # the goals reach the strategy code as ctx.design_goals (the prompt has them too)
                                  design_goals=metadata.get("design_goals"))
    chosen = merge_strategies(default_strategies(), strategies)
    if worker is not None and worker.limits != limits:
        worker.close()  # started for other limits: not this run's
        worker = None
    if worker is None:
        worker = SandboxWorker(None, limits)
    worker.attach_plant(context_spec)
    # One sandbox worker for every generated strategy, repair and re-validation of the design,
    # started (if the caller has not) now, so that it imports while prompts are rendered and the
    # backend answers.
    with worker:
        if any(not strategy.hand_written for strategy in chosen):
            worker.start()
        run = _GenerationRun(plant, backend, Path(workdir), dict(metadata), options,
                             ArtifactCache(cache_dir) if cache_dir is not None else None, limits, on_attempt,
                             context_spec, worker, on_request=on_request)
        if results is not None:
            run.results = results
        for strategy in chosen:
            if strategy.hand_written:
                run.hand_written(strategy)
            elif not run.from_cache(strategy):
                run.generate(strategy)
    return GenerationOutcome(results=run.results, attempts=run.attempts, modules=run.modules,
                             module_hashes=dict(run.hashes), prompt_hashes=run.prompt_hashes)


def _effective_limits(backend: Backend, limits: SandboxLimits) -> SandboxLimits:
    if backend.name == "template":
        # The template backend's modules are the library's own text: they may run under whatever
        # confinement the host offers (the evidence records which).
        return replace(limits, require_full_isolation=False)
    return limits


def start_sandbox_worker(backend: Backend, limits: SandboxLimits = SandboxLimits(),
                         strategies: Sequence[Strategy] | Mapping[str, Callable] | None = None, *,
                         read_only_folders: tuple[str, ...] = ()) -> SandboxWorker | None:
    """A design's sandbox worker, launched now so that it imports while the caller does other work.

    ``read_only_folders``: the plant's (:func:`autoctl.plant.fmu.plant_folders`), bound into its view.
    Pass it to :func:`run_design_generation` (which attaches the plant and closes it); ``None`` when
    every strategy is hand-written (nothing would run in a sandbox). The caller closes it if the
    generation never runs.
    """
    try:
        chosen = merge_strategies(default_strategies(), strategies)
    except UserInputError:
        return None  # the generation itself reports it, at its own stage
    if all(strategy.hand_written for strategy in chosen):
        return None
    worker = SandboxWorker(None, _effective_limits(backend, limits), read_only_folders=read_only_folders)
    worker.start()
    return worker


class _GenerationRun:
    """The state of one :func:`run_design_generation` call: results so far, records, cache."""

    def __init__(self, plant, backend, workdir, metadata, options, cache, limits, on_attempt, context_spec,
                 worker: SandboxWorker, on_request=None):
        self.plant, self.backend, self.workdir, self.metadata = plant, backend, workdir, metadata
        self.options, self.cache, self.limits, self.on_attempt = options, cache, limits, on_attempt
        self.on_request = on_request
        self.context_spec = context_spec
        self.worker = worker
        self.results: dict[str, Any] = {}
        self.sources: dict[str, str] = {}  # validated generated module text by strategy name
        self.hashes: dict[str, str] = {}  # module (or hand-written source) hash by strategy name
        self.attempts: list[AttemptRecord] = []
        self.modules: dict[str, str] = {}
        self.prompt_hashes: dict[str, str] = {}
        self.system = prompts.system_prompt()

    def stamp(self, rec: AttemptRecord) -> AttemptRecord:
        """``rec`` with the timing of the sandboxed job just run for it (left as is when none ran)."""
        timing, self.worker.last_timing = self.worker.last_timing, None  # one job, one record
        if timing is not None:
            rec.sandbox_startup_time_s, rec.sandbox_job_time_s, rec.sandbox_worker = timing.startup_s, timing.job_s, timing.worker
        return rec

    def record(self, rec: AttemptRecord) -> None:
        self.attempts.append(rec)
        if self.on_attempt is not None:
            self.on_attempt(rec)

    def upstream(self, strategy: Strategy) -> dict[str, Any]:
        return {name: self.results[name] for name in strategy.reads}

    def accept(self, strategy: Strategy, value, source: str, target: Path) -> None:
        self.results[strategy.name] = value
        self.sources[strategy.name] = source
        self.hashes[strategy.name] = prompts.sha256_text(source)
        self.modules[strategy.name] = str(target)

    def validate(self, strategy: Strategy, source: str):
        """Static policy, the sandbox, then the strategy's own validation; ArtifactRejected on failure."""
        task, upstream = strategy.task, self.upstream(strategy)
        self.worker.last_timing = None
        check_policy(source, filename=task.target_module, required_exports=task.exports)
        outcome = self.worker.run(source, entry=task.entry, args={k: _as_json(v) for k, v in upstream.items()},
                                  filename=task.target_module)
        try:
            value = strategy.validate(outcome.result, self.plant, upstream, self.options)
        except _CHECK_FAILURES as exc:
            raise ArtifactRejected("semantics", f"the {strategy.name} result could not be checked "
                                   f"({type(exc).__name__}: {exc}); return finite values within the task's "
                                   "bounds") from None
        return value, list(outcome.isolation)

    def hand_written(self, strategy: Strategy) -> None:
        """A trusted, user-supplied strategy: run in-process, validate its result like any other."""
        from ..strategies.context import StrategyContext

        ctx = StrategyContext.from_plant(self.plant, dt_control_s=self.options.dt_control_s,
                                        rk4_substeps=self.options.rk4_substeps,
                                        design_goals=self.context_spec.design_goals)
        upstream = self.upstream(strategy)
        raw = strategy.run(ctx, *[_as_json(upstream[name]) for name in strategy.reads])
        raw = json.loads(json.dumps(_as_json(raw), default=float))
        try:
            value = strategy.validate(raw, self.plant, upstream, self.options)
        except ArtifactRejected as exc:
            raise UserInputError(f"strategies[{strategy.name!r}]",
                                 f"its result failed validation: [{exc.stage}] {exc.reason}") from None
        self.results[strategy.name] = value
        self.hashes[strategy.name] = hashlib.sha256(strategy.source_text().encode()).hexdigest()
        self.record(AttemptRecord(strategy.name, 1, "hand-written", None, "", None, None, True))

    def prompt(self, strategy: Strategy) -> tuple[dict, str, str, str]:
        """Prompt context, first prompt, its hash and the cache key of ``strategy``."""
        upstream_json = {name: _as_json(v) for name, v in self.upstream(strategy).items()}
        ctx = _prompt_context(self.plant, dict(self.metadata), dict(self.sources), upstream_json,
                              strategy.task_values(self.plant, self.options))
        first_prompt = prompts.task_prompt(strategy, ctx)
        prompt_hash = prompts.sha256_text(self.system + first_prompt)
        self.prompt_hashes[strategy.name] = prompt_hash
        # The task values are hashed too: a template backend reads them directly, so a changed
        # design option must miss even if no prompt wording depends on it.
        values_hash = prompts.sha256_text(json.dumps(ctx["task_values"], sort_keys=True, default=str))
        key = cache_key(task=strategy.name, prompt_hash=prompt_hash, backend=self.backend.name,
                        upstream_hashes={k: self.hashes[k] for k in strategy.reads},
                        plant_hash=self.plant.source_sha256 or "", context_hash=values_hash)
        return ctx, first_prompt, prompt_hash, key

    def from_cache(self, strategy: Strategy) -> bool:
        """Reuse a cached module if it still validates; False when there is none or it fails."""
        if self.cache is None:
            return False
        _, _, prompt_hash, key = self.prompt(strategy)
        cached = self.cache.get(key)
        if cached is None:
            return False
        t0 = time.perf_counter()
        target = self.workdir / strategy.task.target_module
        if self.on_request is not None:
            self.on_request(strategy.name, 0)
        try:
            value, isolation = self.validate(strategy, cached["source"])
        except ArtifactRejected as exc:
            self.record(self.stamp(AttemptRecord(strategy.name, 0, self.backend.name, None, prompt_hash, None, None,
                                                 False, exc.stage, f"cached artifact failed re-validation: {exc.reason}",
                                                 cached=True)))
            return False
        atomic_write_text(target, cached["source"])
        original = [AttemptRecord.from_dict(a) for a in cached.get("attempts") or []]
        if original:
            # The attempts that produced the artifact, with their original tokens and cost, marked
            # cached: the accounting of a design does not vanish on a rerun.
            for rec in original:
                rec.cached = True
            # The last one holds this run's re-validation: where, how confined, how long.
            original[-1].module_path, original[-1].isolation = str(target), isolation
            self.stamp(original[-1])
            for rec in original:
                self.record(rec)
        else:  # an entry written before attempts were cached
            self.record(self.stamp(AttemptRecord(strategy.name, 0, self.backend.name, cached.get("model"), prompt_hash,
                                                 prompts.sha256_text(cached["source"]), None, True,
                                                 validation_time_s=time.perf_counter() - t0, cached=True,
                                                 module_path=str(target), isolation=isolation)))
        self.accept(strategy, value, cached["source"], target)
        return True

    def _attempt(self, task, attempt: int, response, user_prompt: str, text: str, module: str,
                 module_path: str | None) -> AttemptRecord:
        """The record of one answered attempt (not yet judged): the answer ``text``, the hash of ``module``."""
        return AttemptRecord(
            task.name, attempt, self.backend.name, clean_text(response.model, 200) if response.model else None,
            prompts.sha256_text(self.system + user_prompt), prompts.sha256_text(module), text, False,
            prompt_tokens=response.usage.prompt_tokens, completion_tokens=response.usage.completion_tokens,
            cost_usd=response.usage.cost_usd, generation_time_s=response.wall_time_s, module_path=module_path,
            retries=response.retries, transient_errors=[clean_text(e, MAX_REASON_CHARS) for e in response.transient_errors],
        )

    def _reject(self, rec: AttemptRecord, exc: ArtifactRejected, validation_time_s: float) -> None:
        # The reason may echo generated text (a policy message quotes the offending line): cleaned
        # before it reaches the evidence, the report or the repair prompt.
        rec.error_stage, rec.error_reason = exc.stage, clean_text(exc.reason, MAX_REASON_CHARS)
        rec.validation_time_s = validation_time_s
        self.record(self.stamp(rec))

    def generate(self, strategy: Strategy) -> None:
        """Ask the backend, validate, repair; up to the task's attempt budget."""
        task = strategy.task
        ctx, user_prompt, prompt_hash, key = self.prompt(strategy)
        last_error, last_failed_hash = None, None
        for attempt in range(1, task.max_attempts + 1):
            context = {"task": task.name, "plant_name": self.plant.name, "task_values": ctx["task_values"],
                       "exports": list(task.exports), "entry": task.entry}
            offline = strategy.offline_text()
            if offline is not None:
                context["offline_template"] = offline
            if self.on_request is not None:
                self.on_request(task.name, attempt)
            t_request = time.perf_counter()
            try:
                response = self.backend.generate(GenerationRequest(
                    task_name=task.name, system_prompt=self.system, user_prompt=user_prompt,
                    max_output_tokens=task.max_output_tokens, attempt=attempt, context=context))
            except BackendError as exc:
                # Recorded before it propagates, so a failed design still says what the backend did.
                self.record(AttemptRecord(task.name, attempt, self.backend.name, None,
                                          prompts.sha256_text(self.system + user_prompt), None, None, False,
                                          "backend", clean_text(exc, MAX_REASON_CHARS),
                                          generation_time_s=time.perf_counter() - t_request,
                                          retries=_retries_of(exc)))
                raise
            try:
                source = strip_code_fence(check_answer(response.text))
            except ArtifactRejected as exc:
                # Nothing of an oversized or undecodable answer is parsed; only a bounded, cleaned
                # quote of it is stored and sent back.
                quoted = quoted_answer(response.text)
                rec = self._attempt(task, attempt, response, user_prompt, quoted, quoted, None)
                self._reject(rec, exc, 0.0)
                last_error, last_failed_hash = exc, prompts.sha256_text(quoted)
                user_prompt = prompts.repair_prompt(strategy, ctx, stage=exc.stage, reason=rec.error_reason,
                                                    failed_source=quoted)
                continue
            if last_error is not None and prompts.sha256_text(source) == last_failed_hash:
                # A deterministic backend answering a repair with the same failed module will not
                # converge: stop now rather than spend the remaining attempts.
                raise GenerationError(
                    f"task {task.name!r}: attempt {attempt} repeated the module that failed attempt {attempt - 1} "
                    f"([{last_error.stage}] {clean_text(last_error.reason, MAX_REASON_CHARS)}); the backend does not "
                    "repair it."
                )
            attempt_path = self.workdir / "attempts" / f"{Path(task.target_module).stem}.attempt{attempt}.py"
            atomic_write_text(attempt_path, source)
            t0 = time.perf_counter()
            rec = self._attempt(task, attempt, response, user_prompt, response.text, source, str(attempt_path))
            try:
                value, rec.isolation = self.validate(strategy, source)
            except ArtifactRejected as exc:
                self._reject(rec, exc, time.perf_counter() - t0)
                last_error, last_failed_hash = exc, prompts.sha256_text(source)
                user_prompt = prompts.repair_prompt(strategy, ctx, stage=exc.stage, reason=rec.error_reason,
                                                    failed_source=source)
                continue
            target = self.workdir / task.target_module
            rec.ok, rec.validation_time_s = True, time.perf_counter() - t0
            atomic_write_text(target, source)
            rec.module_path = str(target)
            self.record(self.stamp(rec))
            self.accept(strategy, value, source, target)
            if self.cache is not None:
                task_attempts = [a.as_dict() for a in self.attempts if a.task == task.name and not a.cached]
                self.cache.put(key, {"task": task.name, "source": source, "backend": self.backend.name,
                                     "model": response.model, "prompt_sha256": prompt_hash,
                                     "prompt_version": prompts.PROMPT_VERSION, "attempts": task_attempts})
            return
        raise GenerationError(
            f"task {task.name!r}: no valid module after {task.max_attempts} attempts; last error "
            f"[{last_error.stage}] {clean_text(last_error.reason, MAX_REASON_CHARS)}"
        )


def _retries_of(exc: BaseException) -> int:
    """The tries after the first that a backend's error says it made (0 unless a sane count)."""
    retries = getattr(exc, "retries", 0)  # set by the backend: any backend's value, checked, never trusted
    return retries if isinstance(retries, int) and not isinstance(retries, bool) and 0 <= retries <= 10_000 else 0
