"""The generation pipeline: prompt, generate, write, validate, repair; task after task.

For each task (pairing -> controller spec -> scenario):

1. render the prompt (global rules, task rules, embedded context of *validated* upstream artifacts);
2. unless the artifact cache has it, ask the backend; strip a wrapping markdown fence if any;
3. write the module atomically (every attempt is kept under ``attempts/``);
4. validate: syntax, policy, exports (static), then run the entry function in the sandbox (a separate
   process with time and memory limits), then the result schema and the task's semantic rules;
5. on failure, build a repair prompt (original task + error + failed file in full) and try again,
   up to the task's attempt budget. Every attempt is recorded.

Generated code never runs in this process. Hand-written strategies (trusted user code) may be passed
instead of generating a task; they run in-process and their results go through the same schema and
semantic validation.
"""

from __future__ import annotations

import json
import re
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from ..analysis.probes import ProbeSettings
from ..backends.base import Backend, GenerationRequest
from ..controller.spec import ControllerSpec, feedforward_names
from ..errors import ArtifactRejected, GenerationError, UserInputError
from ..simulation.scenario import Scenario
from . import prompts
from .artifacts import PairingResult, validate_controller_spec, validate_pairing, validate_scenario
from .atomic import atomic_write_text
from .cache import ArtifactCache, cache_key
from .policy import check_policy
from .sandbox import SandboxLimits, run_in_sandbox
from .tasks import DESIGN_TASKS, TaskSpec

_FENCE = re.compile(r"^\s*```[a-zA-Z0-9_+-]*\s*\n(?P<body>.*?)\n\s*```\s*$", re.DOTALL)


def strip_code_fence(text: str) -> str:
    """The module inside a single wrapping markdown fence, or the text unchanged."""
    match = _FENCE.match(text)
    return match.group("body") + "\n" if match else text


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

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class GenerationOutcome:
    """The validated artifacts of a design and how they were obtained."""

    pairing: PairingResult
    controller_spec: ControllerSpec
    scenario: Scenario
    attempts: list[AttemptRecord] = field(default_factory=list)
    modules: dict[str, str] = field(default_factory=dict)
    module_hashes: dict[str, str] = field(default_factory=dict)
    prompt_hashes: dict[str, str] = field(default_factory=dict)
    prompt_version: str = prompts.PROMPT_VERSION


#: Initial-gain presets: plant-derived rules (default), the paper's constants, SIMC from probe fits.
PRESETS = ("auto", "paper", "simc")


@dataclass(frozen=True)
class DesignOptions:
    """Choices that shape the generated artifacts (they go to the backend as task values)."""

    preset: str = "paper"
    anti_windup: str = "clamping"
    dt_control_s: float = 0.25
    rk4_substeps: int = 4
    probe_step_n: float = ProbeSettings.step_n
    probe_max_horizon_s: float = ProbeSettings.max_horizon_s
    probe_max_excursion_n: float = ProbeSettings.max_excursion_n
    scenario_step_n: float = 0.1
    settling_band_fraction: float = 0.02
    settling_initial_horizon_s: float = 50.0
    settling_max_horizon_s: float = 2000.0
    #: "setpoint" (auto) or "final_level" (the paper's rule), see analysis/settling.py.
    settling_rule: str = "final_level"
    #: T_block as a multiple of the slowest measured settling time (1 in the paper).
    t_block_factor: float = 1.0

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise UserInputError("preset", f"unknown preset {self.preset!r}.", "use 'auto', 'paper' or 'simc'.")
        if self.settling_rule not in ("setpoint", "final_level"):
            raise UserInputError("settling_rule", f"unknown rule {self.settling_rule!r}.", "use 'setpoint' or 'final_level'.")
        if self.anti_windup not in ("none", "clamping", "back_calculation"):
            raise UserInputError(
                "anti_windup", f"unknown scheme {self.anti_windup!r}.", "use 'none', 'clamping' or 'back_calculation'."
            )


def _validate_result(task: TaskSpec, raw: Any, plant, upstream: dict, options: DesignOptions):
    if task.name == "pairing":
        return validate_pairing(raw, plant, dt_control_s=options.dt_control_s, rk4_substeps=options.rk4_substeps)
    if task.name == "controller_spec":
        return validate_controller_spec(raw, plant, upstream["pairing"])
    if task.name == "scenario":
        return validate_scenario(raw, plant, dt_control_s=options.dt_control_s)
    raise UserInputError("task", f"unknown task {task.name!r}.")


def _as_json(value) -> Any:
    return value.model_dump(mode="json") if hasattr(value, "model_dump") else value


def _task_values(task: TaskSpec, plant, options: DesignOptions) -> dict:
    values = {
        "plant_name": plant.name,
        "preset": options.preset,
        "anti_windup": options.anti_windup,
        "probe_step_n": options.probe_step_n,
        "probe_max_horizon_s": options.probe_max_horizon_s,
        "probe_max_excursion_n": options.probe_max_excursion_n,
        "step_n": options.scenario_step_n,
        "band_fraction": options.settling_band_fraction,
        "max_horizon_s": options.settling_max_horizon_s,
        "initial_horizon_s": options.settling_initial_horizon_s,
        "settling_rule": options.settling_rule,
        "t_block_factor": options.t_block_factor,
        "feedforward_names": ", ".join(feedforward_names(plant)),
        "preset_text": {
            "paper": "Kp = 1.0 and Ki = 0.001 per loop (the paper's conservative preset)",
            "simc": "SIMC PI gains fitted from the probe responses (plant.simc_pi)",
            "auto": "gains from the plant's linearization: SIMC / unstable-process rules, detuned until the "
                    "linearized loop with all loops closed is stable (plant.auto_pi)",
        }[options.preset],
    }
    return values


def _prompt_context(plant, metadata: dict, upstream_modules: dict, upstream_results: dict, task, options) -> dict:
    path = Path(plant.source_path)
    return {
        "model_filename": path.name,
        "model_source": path.read_text(encoding="utf-8"),
        "metadata": metadata,
        "upstream_modules": upstream_modules,
        "upstream_results": upstream_results,
        "task_values": _task_values(task, plant, options),
    }


def run_design_generation(
    plant,
    backend: Backend,
    *,
    workdir: str | Path,
    metadata: Mapping[str, Any],
    options: DesignOptions = DesignOptions(),
    cache_dir: str | Path | None = None,
    strategies: Mapping[str, Callable] | None = None,
    limits: SandboxLimits = SandboxLimits(),
    tasks: tuple[TaskSpec, ...] = DESIGN_TASKS,
    on_attempt: Callable[[AttemptRecord], None] | None = None,
    solve_steady_state: bool = False,
) -> GenerationOutcome:
    """Produce validated pairing, controller spec and scenario for ``plant``.

    Args:
        plant: a PlantContract loaded from a file (the sandbox reloads it from ``plant.source_path``).
        backend: the backend that answers the tasks.
        workdir: where generated modules and attempts are written.
        metadata: the plant description embedded in prompts (JSON-compatible).
        cache_dir: artifact cache folder; ``None`` disables caching.
        strategies: hand-written strategies by task name (``{"pairing": select_pairing}``), called
            in-process as ``fn(StrategyContext, *upstream results)``.
        on_attempt: called after every attempt (for evidence written as it happens).

    Raises:
        GenerationError: a task exhausted its attempts; the message holds the last error.
    """
    if plant.source_path is None:
        raise UserInputError("plant", "generation needs a plant loaded from a source file.", "use load_plant(path).")
    names = [t.name for t in tasks]
    if names != [t.name for t in DESIGN_TASKS]:
        raise UserInputError("tasks", f"got tasks {names}; a design needs {[t.name for t in DESIGN_TASKS]} in this order.",
                             "pass hand-written strategies instead of leaving tasks out.")
    strategies = dict(strategies or {})
    unknown = sorted(set(strategies) - {t.name for t in tasks})
    if unknown:
        raise UserInputError("strategies", f"unknown task names {unknown}.", f"use {[t.name for t in tasks]}.")
    workdir = Path(workdir)
    cache = ArtifactCache(cache_dir) if cache_dir is not None else None
    context_spec = {"plant_path": plant.source_path, "dt_control_s": options.dt_control_s,
                    "rk4_substeps": options.rk4_substeps, "solve_steady_state": solve_steady_state}
    outcome_values: dict[str, Any] = {}
    upstream_modules: dict[str, str] = {}
    upstream_hashes: dict[str, str] = {}
    attempts: list[AttemptRecord] = []
    modules: dict[str, str] = {}
    prompt_hashes: dict[str, str] = {}
    system = prompts.system_prompt()

    def record(rec: AttemptRecord) -> None:
        attempts.append(rec)
        if on_attempt is not None:
            on_attempt(rec)

    for task in tasks:
        upstream_values = {name: outcome_values[name] for name in task.reads}
        upstream_json = {name: _as_json(v) for name, v in upstream_values.items()}
        if task.name in strategies:
            value, source_hash = _run_hand_written(task, strategies[task.name], plant, upstream_values, options)
            outcome_values[task.name] = value
            upstream_hashes[task.name] = source_hash
            record(AttemptRecord(task.name, 1, "hand-written", None, "", None, None, True))
            continue
        ctx = _prompt_context(plant, dict(metadata), upstream_modules, upstream_json, task, options)
        first_prompt = prompts.task_prompt(task, ctx)
        prompt_hash = prompts.sha256_text(system + first_prompt)
        prompt_hashes[task.name] = prompt_hash
        # The task values are hashed too: a template backend reads them directly, so a changed
        # design option must miss even if no prompt wording depends on it.
        values_hash = prompts.sha256_text(json.dumps(ctx["task_values"], sort_keys=True, default=str))
        key = cache_key(task=task.name, prompt_hash=prompt_hash, backend=backend.name,
                        upstream_hashes={k: upstream_hashes[k] for k in task.reads}, plant_hash=plant.source_sha256 or "",
                        context_hash=values_hash)
        target = workdir / task.target_module
        cached = cache.get(key) if cache is not None else None
        if cached is not None:
            t0 = time.perf_counter()
            try:
                value = _validate_module(task, cached["source"], plant, upstream_values, upstream_json, options,
                                         context_spec, limits)
            except ArtifactRejected as exc:
                record(AttemptRecord(task.name, 0, backend.name, None, prompt_hash, None, None, False, exc.stage,
                                     f"cached artifact failed re-validation: {exc.reason}", cached=True))
            else:
                atomic_write_text(target, cached["source"])
                record(AttemptRecord(task.name, 0, backend.name, cached.get("model"), prompt_hash,
                                     prompts.sha256_text(cached["source"]), None, True,
                                     validation_time_s=time.perf_counter() - t0, cached=True, module_path=str(target)))
                outcome_values[task.name] = value
                upstream_modules[task.name] = cached["source"]
                upstream_hashes[task.name] = prompts.sha256_text(cached["source"])
                modules[task.name] = str(target)
                continue
        user_prompt, last_error, last_failed_hash = first_prompt, None, None
        for attempt in range(1, task.max_attempts + 1):
            request = GenerationRequest(
                task_name=task.name, system_prompt=system, user_prompt=user_prompt,
                max_output_tokens=task.max_output_tokens, attempt=attempt,
                context={"task": task.name, "plant_name": plant.name, "task_values": ctx["task_values"],
                         "exports": list(task.exports), "entry": task.entry},
            )
            response = backend.generate(request)
            source = strip_code_fence(response.text)
            if last_error is not None and prompts.sha256_text(source) == last_failed_hash:
                # A deterministic backend answering a repair with the same failed module will not
                # converge: stop now rather than spend the remaining attempts.
                raise GenerationError(
                    f"task {task.name!r}: attempt {attempt} repeated the module that failed attempt {attempt - 1} "
                    f"([{last_error.stage}] {last_error.reason}); the backend does not repair it."
                )
            attempt_path = workdir / "attempts" / f"{Path(task.target_module).stem}.attempt{attempt}.py"
            atomic_write_text(attempt_path, source)
            t0 = time.perf_counter()
            rec = AttemptRecord(
                task.name, attempt, backend.name, response.model, prompts.sha256_text(system + user_prompt),
                prompts.sha256_text(source), response.text, False,
                prompt_tokens=response.usage.prompt_tokens, completion_tokens=response.usage.completion_tokens,
                cost_usd=response.usage.cost_usd, generation_time_s=response.wall_time_s,
                module_path=str(attempt_path),
            )
            try:
                value = _validate_module(task, source, plant, upstream_values, upstream_json, options, context_spec, limits)
            except ArtifactRejected as exc:
                rec.error_stage, rec.error_reason = exc.stage, exc.reason
                rec.validation_time_s = time.perf_counter() - t0
                record(rec)
                last_error, last_failed_hash = exc, prompts.sha256_text(source)
                user_prompt = prompts.repair_prompt(task, ctx, stage=exc.stage, reason=exc.reason, failed_source=source)
                continue
            rec.ok, rec.validation_time_s = True, time.perf_counter() - t0
            atomic_write_text(target, source)
            rec.module_path = str(target)
            record(rec)
            outcome_values[task.name] = value
            upstream_modules[task.name] = source
            upstream_hashes[task.name] = prompts.sha256_text(source)
            modules[task.name] = str(target)
            if cache is not None:
                cache.put(key, {"task": task.name, "source": source, "backend": backend.name, "model": response.model,
                                "prompt_sha256": prompt_hash, "prompt_version": prompts.PROMPT_VERSION})
            break
        else:
            raise GenerationError(
                f"task {task.name!r}: no valid module after {task.max_attempts} attempts; last error "
                f"[{last_error.stage}] {last_error.reason}"
            )
    return GenerationOutcome(
        pairing=outcome_values["pairing"],
        controller_spec=outcome_values["controller_spec"],
        scenario=outcome_values["scenario"],
        attempts=attempts,
        modules=modules,
        module_hashes=dict(upstream_hashes),
        prompt_hashes=prompt_hashes,
    )


def _validate_module(task, source, plant, upstream_values, upstream_json, options, context_spec, limits):
    check_policy(source, filename=task.target_module, required_exports=task.exports)
    outcome = run_in_sandbox(source, entry=task.entry, context_spec=context_spec, args=upstream_json,
                             limits=limits, filename=task.target_module)
    return _validate_result(task, outcome.result, plant, upstream_values, options)


def _run_hand_written(task, fn, plant, upstream_values, options):
    """A trusted, user-supplied strategy: run in-process, validate its result like any other."""
    import hashlib
    import inspect

    from ..strategy_api import StrategyContext

    if not callable(fn):
        raise UserInputError(f"strategies[{task.name!r}]", "must be a callable strategy function.")
    ctx = StrategyContext.from_plant(plant, dt_control_s=options.dt_control_s, rk4_substeps=options.rk4_substeps)
    raw = fn(ctx, *[_as_json(upstream_values[name]) for name in task.reads])
    raw = json.loads(json.dumps(_as_json(raw), default=float))
    try:
        value = _validate_result(task, raw, plant, upstream_values, options)
    except ArtifactRejected as exc:
        raise UserInputError(f"strategies[{task.name!r}]", f"its result failed validation: [{exc.stage}] {exc.reason}") from None
    try:
        text = inspect.getsource(fn)
    except (OSError, TypeError):
        text = repr(fn)
    return value, hashlib.sha256(text.encode()).hexdigest()
