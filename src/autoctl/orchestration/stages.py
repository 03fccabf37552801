"""The stages of a design, each a function with typed inputs and outputs that runs and tests alone.

``load -> generate -> configure -> scenario -> tune -> replay -> report``:

=============  ==============================================  =================================
stage          does                                            returns
=============  ==============================================  =================================
load           reads the plant, resolves the backend, run dir  :class:`Loaded`
generate       every strategy, generated or hand-written       :class:`~..generation.pipeline.GenerationOutcome`
configure      tuning configuration, local box, run hash       :class:`Configured`
scenario       compiles the closed loop once                   :class:`~..simulation.engine.ClosedLoopEngine`
tune           BO over the box, evaluations logged as they go  :class:`Tuned`
replay         initial and best θ on the identical scenario    :class:`Replayed`
report         assembles and writes ``evidence.json``          :class:`~..evidence.record.EvidenceRecord`
=============  ==============================================  =================================

Every stage except ``load`` and ``report`` writes ``stages/<name>.json``; the tuning stage is
recorded under the name ``optimize``, as in the evidence schema.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import __version__
from ..backends.base import Backend
from ..backends.registry import resolve_backend
from ..errors import AutoctlError, UserInputError
from ..evidence.atomic import atomic_write_text
from ..evidence.jsonable import jsonable
from ..evidence.record import (
    Comparison, ControllerRun, EvaluationRecord, EvidenceRecord, StageSummary, TuningRecord,
    save_trajectories,
)
from ..generation.pipeline import GenerationOutcome, run_design_generation, start_sandbox_worker
from ..generation.prompts import PROMPT_VERSION, templates_hash
from ..goals.loading import resolve_goals
from ..plant.adapter import load_plant
from ..plant.contract import PlantContract
from ..simulation.engine import ClosedLoopEngine, EngineSettings, Evaluation
from ..simulation.metrics import FAILURE_PENALTY, Metrics, compute_metrics
from ..simulation.result import SimulationResult
from ..strategies import default_strategies
from ..strategies.base import merge_strategies
from ..progress import ProgressSink, as_sink
from ..runfolder import EvaluationLog, check_out_dir
from . import assessment, folder, resume, validation
from .config import DesignConfig, check_work_size
from .design_plan import control_interval, design_options, rk4_substeps, sandbox_limits, tuning_box
from .design_policy import DesignPolicy, TuningRun, design_policy
from .plant_views import controlled_cvs_chosen, plant_description, signal_info
from .time_plan import TimePlan, plan_time_scales, plant_analysis

if TYPE_CHECKING:
    from ..analysis.linear import LinearModel
    from ..analysis.loop_stability import StabilityScreen
    from ..analysis.robustness import MarginCheck
    from ..tuning import ParameterBox, TuningConfig, TuningResult
    from ..tuning.trust_region import TrustRegionConfig


@dataclass(frozen=True)
class Loaded:
    """What the ``load`` stage resolved: the plant, the backend and the run folder."""

    plant: PlantContract
    backend: Backend
    out_dir: Path
    plan: TimePlan  # time scales, settling rule and box of the preset (from the plant, or the paper's)
    policy: DesignPolicy = DesignPolicy()  # what the design is asked for: J alone, or goals (.design_policy)

    @property
    def goals(self):
        """The design's resolved goals (None: a design without goals)."""
        return self.policy.goals


@dataclass(frozen=True)
class Configured:
    """The ``configure`` stage's output: how the closed loop is simulated and the gains are tuned."""

    engine_settings: EngineSettings
    tuning: TuningConfig
    box: ParameterBox
    configuration: dict[str, Any]
    configuration_sha256: str
    trust_region: TrustRegionConfig | None = None  # None: the fixed box (the paper preset)
    # set: candidates below the minimum margins (a valve-position spec: unstable ones) are penalized
    margin_screen: MarginCheck | StabilityScreen | None = None
    # set: a would-be incumbent unstable or oscillating on a validation step where the initial controller
    # is neither is penalized (orchestration.validation)
    penalize_validation: bool = False


@dataclass(frozen=True)
class Tuned:
    """The ``tune`` stage's output: the tuner's result and every evaluation as stored."""

    result: TuningResult
    records: list[EvaluationRecord]
    resumed_from: int
    run: TuningRun  # the policy's tuning run: its verdicts and evidence (goals) where it has any
    validator: validation.Validator | None = None  # the steps beyond the scenario (None: nothing to validate)


@dataclass(frozen=True)
class Replayed:
    """The ``replay`` stage's output: both controllers on the identical scenario, with metrics."""

    baseline: SimulationResult
    best: SimulationResult
    baseline_metrics: Metrics
    best_metrics: Metrics
    comparison: Comparison
    validation: dict[str, Any] | None = None  # both controllers on the validation steps (evidence section)


def record_stage(stages: list[StageSummary], out_dir: Path, name: str, t0: float, summary: dict) -> None:
    """Append a completed stage and write its ``stages/<name>.json``."""
    stage = StageSummary(name=name, status="completed", wall_time_s=time.perf_counter() - t0, summary=summary)
    stages.append(stage)
    atomic_write_text(out_dir / "stages" / f"{name}.json", stage.model_dump_json(indent=1))


def load(plant: str | Path | PlantContract, backend: str | Backend, config: DesignConfig) -> Loaded:
    """Read the plant, resolve the backend and create the run folder; check the budget for its loops.

    Everything that can be checked before anything is spent is checked here: the numbers, the
    folder (:func:`~autoctl.runfolder.check_out_dir`) and the backend's credentials
    (:meth:`~autoctl.backends.Backend.preflight`).
    """
    sink = as_sink(config.progress)
    t0 = time.perf_counter()
    sink.stage_started("load", str(plant) if isinstance(plant, (str, Path)) else getattr(plant, "name", ""))
    if isinstance(plant, PlantContract):
        contract = plant
    elif isinstance(plant, (str, Path)):
        contract = load_plant(plant, solve_steady_state=config.solve_steady_state)
    else:
        raise UserInputError("plant", f"expected a path or a PlantContract, got {type(plant).__name__}.")
    contract = controlled_cvs_chosen(contract).controlled_part()  # monitored CVs get no loop
    # A PI loop per CV has two gains: a budget too small for them is refused before generation.
    config.tuning_config(dim=2 * len(contract.cvs))
    goals = resolve_goals(config.goals, contract)  # bad goals are refused before any work
    out_dir = check_out_dir(config.out_dir if config.out_dir is not None else Path("autoctl-runs") / contract.name)
    backend_obj = resolve_backend(backend, **config.backend_options)
    backend_obj.preflight()
    sink.stage_finished("load", time.perf_counter() - t0, contract.name)
    plan = plan_time_scales(contract, config.preset, config.model_dump())
    loaded = Loaded(contract, backend_obj, out_dir, plan=plan, policy=design_policy(goals))
    check_work_size(contract, plan, goals, control_interval(config, loaded))  # a ms/s slip refused, not run
    return loaded


def start_sandbox(loaded: Loaded, config: DesignConfig):
    """The design's sandbox worker, launched before the stages that precede ``generate`` (or None)."""
    from ..plant.fmu import plant_folders

    return start_sandbox_worker(loaded.backend, sandbox_limits(config), config.strategies,
                                read_only_folders=plant_folders(loaded.plant))


def generate(loaded: Loaded, config: DesignConfig, stages: list[StageSummary], *, on_attempt=None,
             results: dict[str, Any] | None = None, worker=None) -> GenerationOutcome:
    """Every strategy's validated result (generated in the sandbox, cached, or hand-written).

    ``on_attempt`` and ``results`` see each attempt and each accepted result as they happen (so a
    failed design keeps them; see :mod:`.failure`). ``worker``: from :func:`start_sandbox` (closed here).
    """
    t0 = time.perf_counter()
    sink = as_sink(config.progress)
    sink.stage_started("generate", loaded.backend.name)
    attempts: list[dict] = []

    def record_attempt(record) -> None:
        # Written after every attempt, so a failed or killed design still records what the
        # backend was asked, answered and cost.
        attempts.append(jsonable(record.as_dict()))
        folder.write_generation_record(loaded.out_dir, "running", attempts)
        if on_attempt is not None:
            on_attempt(record)

    metadata = plant_description(loaded.plant) | loaded.policy.generation_metadata()  # an LLM sees the goals
    options = design_options(config, loaded)
    try:
        generation = run_design_generation(
            loaded.plant, loaded.backend, workdir=loaded.out_dir / "generated", metadata=metadata,
            options=options, cache_dir=config.cache_path(loaded.out_dir), strategies=config.strategies,
            limits=sandbox_limits(config),
            solve_steady_state=config.solve_steady_state,
            on_attempt=record_attempt, on_request=sink.generation_request, results=results, worker=worker,
        )
    except AutoctlError as exc:
        folder.write_generation_record(loaded.out_dir, "failed", attempts, error=f"{type(exc).__name__}: {exc}")
        raise
    folder.write_generation_record(loaded.out_dir, "completed", attempts)
    scenario, note = loaded.policy.scenario(generation.scenario, loaded.plant, options.dt_control_s)
    if note:
        generation = dataclasses.replace(generation, results={**generation.results, "scenario": scenario})
    # Each loop's structure was chosen inside the controller-spec strategy (ctx.loop_structures where the
    # design has goals): the validated spec is the one tuned, its reasons recorded with the stage.
    structure = [choice.model_dump() for choice in generation.controller_spec.structure_choices]
    record_stage(stages, loaded.out_dir, "generate", t0, {
        "backend": loaded.backend.name, "attempts": len(generation.attempts),
        "pairs": [p.model_dump() for p in generation.pairing.pairs], "t_block_s": generation.scenario.t_block_s,
        "time_unit": loaded.plant.time_unit, "open_loop_unstable": generation.pairing.open_loop_unstable,
        "cached": all(a.cached for a in generation.attempts if a.backend != "hand-written"),
        **({"goal_scenario_note": note} if note else {}),
        **({"controller_structure": structure} if structure else {}),
    })
    sink.stage_finished("generate", stages[-1].wall_time_s, f"{len(generation.attempts)} attempt(s)")
    return generation


def configure(loaded: Loaded, generation: GenerationOutcome, config: DesignConfig,
              stages: list[StageSummary], *, linear: LinearModel | None = None) -> Configured:
    """Engine settings, tuning configuration, the local box and the run's configuration hash.

    Also the trust region and the margin screen (which needs the plant's linearization ``linear``).
    """
    t0 = time.perf_counter()
    spec = generation.controller_spec
    plan = loaded.plan
    engine_settings = EngineSettings(dt_control_s=control_interval(config, loaded),
                                     rk4_substeps=rk4_substeps(config, loaded),
                                     jit=config.jit and loaded.plant.is_traceable)
    tuning = config.tuning_config(spec.n_parameters, constrained=loaded.policy.constrained)
    kp_factors, ki_factors = loaded.policy.box_factors(plan.kp_factors, plan.ki_factors, config.model_fields_set)
    box = tuning_box(spec, kp_factors=kp_factors, ki_factors=ki_factors)
    trust_region = assessment.resolve_trust_region(config.trust_region, config.preset)
    requirements = assessment.resolve_margin_requirements(config.margin_requirements)
    penalize = assessment.resolve_penalize_fragile(config.penalize_fragile, config.preset)
    screen = None
    if penalize and linear is not None:
        screen = assessment.margin_screen(linear, spec, loaded.plant, sample_time_s=engine_settings.dt_control_s,
                                          requirements=requirements)
    configuration = {
        "backend": loaded.backend.name, "preset": config.preset, "anti_windup": config.anti_windup,
        "settling_rule": plan.settling_rule, "settling_band": plan.settling_band,
        "t_block_factor": plan.t_block_factor, "time_unit": loaded.plant.time_unit,
        "time_scales": jsonable(plan.time_scales.as_dict()),
        "seed": config.seed, "budget": tuning.total_evaluations(spec.n_parameters), "n_mesh": config.n_mesh,
        "q": tuning.q,
        "engine": {"dt_control_s": engine_settings.dt_control_s, "rk4_substeps": engine_settings.rk4_substeps,
                   "jit": engine_settings.jit},
        "box": {"names": list(box.names), "lower": list(map(float, box.lower)), "upper": list(map(float, box.upper)),
                "log_scale": list(map(bool, box.log_scale))},
        "tuning": jsonable(tuning.__dict__),
        "trust_region": None if trust_region is None else jsonable(trust_region.__dict__),
        "margin_screen": {"penalize_fragile": penalize, "requirements": jsonable(requirements.__dict__),
                          "available": linear is not None},
        "module_hashes": generation.module_hashes,
        "plant_sha256": loaded.plant.source_sha256,
        "autoctl_version": __version__,
    }
    penalize_validation = assessment.resolve_penalize_validation(config.penalize_validation_failures, config.preset,
                                                                 constrained=loaded.policy.constrained)
    if penalize_validation:  # only then: it changes the tuner's objective; a judged-only validation does not
        configuration["validation"] = {"penalize": True, "step_factor": validation.VALIDATION_STEP_FACTOR,
                                       "oscillation_crossings": validation.OSCILLATION_CROSSINGS}
    configuration |= loaded.policy.configuration()  # the goals (a design without keeps its hash)
    config_hash = hashlib.sha256(json.dumps(configuration, sort_keys=True).encode()).hexdigest()
    record_stage(stages, loaded.out_dir, "configure", t0,
                 {"configuration_sha256": config_hash, "evaluations": configuration["budget"]})
    folder.refuse_changed_modules(loaded.out_dir, configuration, config_hash)
    return Configured(engine_settings, tuning, box, configuration, config_hash, trust_region, screen,
                      penalize_validation)


def scenario(loaded: Loaded, generation: GenerationOutcome, configured: Configured,
             stages: list[StageSummary], sink: ProgressSink | None = None) -> ClosedLoopEngine:
    """The closed loop of the plant, the spec and the scenario, compiled once."""
    from ..tuning import preload

    t0 = time.perf_counter()
    preload.start()  # torch and BoTorch import on a thread while the loop compiles (after the sandboxed stage)
    sink = sink or ProgressSink()
    sink.stage_started("scenario", f"{generation.scenario.duration_s:g} s, {len(generation.scenario.segments)} segments")
    engine = ClosedLoopEngine(loaded.plant, generation.controller_spec, generation.scenario,
                              configured.engine_settings)
    _ = engine.summary_function  # compile now, so the tuning stage times tuning only
    record_stage(stages, loaded.out_dir, "scenario", t0, {
        "duration_s": generation.scenario.duration_s, "n_steps": engine.n_steps,
        "segments": len(generation.scenario.segments), "jit": configured.engine_settings.jit})
    sink.stage_finished("scenario", stages[-1].wall_time_s)
    return engine


def screened_evaluations(engine: ClosedLoopEngine, screen, thetas: np.ndarray,
                         checker: validation.Validator | None = None) -> list[Evaluation]:
    """The engine's evaluation of each row of ``thetas``, one batch; a candidate the margin ``screen``
    refuses is penalized like a failed run, unsimulated, and so is one that would become the
    incumbent but fails the ``checker``'s validation steps (the tuning objective's evaluations)."""
    reasons = [None if screen is None else screen.failure_reason(th) for th in thetas]
    keep = [i for i, why in enumerate(reasons) if why is None]
    evaluations = dict(zip(keep, engine.evaluate_batch(thetas[keep]) if keep else []))
    if checker is not None:
        objectives = [None if i not in evaluations or evaluations[i].failed else evaluations[i].objective
                      for i in range(len(thetas))]
        for i, why in enumerate(checker.screen(thetas, objectives)):
            reasons[i] = reasons[i] or why
    for i, why in enumerate(reasons):
        if why is not None:
            evaluations[i] = Evaluation(FAILURE_PENALTY, float("nan"), float("nan"), True, why)
    return [evaluations[i] for i in range(len(thetas))]


def tune(loaded: Loaded, configured: Configured, engine: ClosedLoopEngine, config: DesignConfig,
         stages: list[StageSummary]) -> Tuned:
    """BO tuning of the gains; every evaluation is appended to ``evaluations.jsonl`` as it happens."""
    t0 = time.perf_counter()
    sink = as_sink(config.progress)
    sink.stage_started("tuning", f"{configured.tuning.total_evaluations(configured.box.dim)} evaluations")
    screen = configured.margin_screen
    run = loaded.policy.start_tuning(engine, config.frequency_analyzer, _stage_note(stages))
    details = run.evaluations  # the engine's evaluation of each θ, to complete the tuner's record

    checker = validation.Validator.for_engine(engine, band_fraction=loaded.plan.settling_band)
    penalized = checker if configured.penalize_validation else None

    def objective(thetas: np.ndarray) -> np.ndarray:
        evaluations = screened_evaluations(engine, screen, thetas, penalized)
        for th, evaluation in zip(thetas, evaluations):
            details[np.asarray(th, float).tobytes()] = evaluation
        return np.array([e.objective for e in evaluations])

    def resimulate(thetas: np.ndarray):
        """What the tuner's objective says of ``thetas`` (the resume's check of the log)."""
        return run.resimulate(objective, thetas)

    history, notices = folder.verified_history(loaded.out_dir, configured.configuration_sha256, resimulate, sink,
                                               penalty_threshold=configured.tuning.penalty_threshold)
    if penalized is not None:  # re-simulating the log moved its screen; the accepted history is where it goes on
        penalized.continue_after(history)
    folder.write_run_file(loaded.out_dir, folder.run_options(config, loaded.plant.source_sha256, loaded.backend.name),
                          configured.configuration, configured.configuration_sha256)
    log = EvaluationLog(loaded.out_dir / "evaluations.jsonl")
    steps, step_log = resume.recorded_steps(loaded.out_dir, configured.configuration_sha256, history, sink)

    total = configured.tuning.total_evaluations(configured.box.dim)
    records: list[EvaluationRecord] = list(history)

    def on_evaluation(rec: EvaluationRecord) -> None:
        item = rec.with_simulation(details.get(np.asarray(rec.theta, float).tobytes()),
                                   penalty_threshold=configured.tuning.penalty_threshold)
        log.append(item)
        records.append(item)
        sink.evaluation(item, total)

    spec = engine.controller
    bounds = (spec.theta_lower, spec.theta_upper)
    result = run.tune(objective, configured.box, configured.tuning, history=history, on_evaluation=on_evaluation,
                      trust_region=configured.trust_region, global_bounds=bounds, steps=steps, on_step=step_log.append)
    if history:
        records[:len(history)], more = folder.reconcile_replayed(
            loaded.out_dir, configured.configuration_sha256, history, result.records[:len(history)], sink)
        notices = notices + more
    record_stage(stages, loaded.out_dir, "optimize", t0, {
        "evaluations": len(result.records), "resumed_from": len(history), "best_objective": result.best_J,
        "best_index": result.best_index, "failures": sum(r.failed for r in records),
        "tuning_wall_time_s": result.wall_time_s, "surrogate_fit_time_s": result.fit_time_s,
        "log_notices": notices,
        "box_moves": len(result.box_history) - 1, "best_interior": list(result.interior),
        **run.stage_summary(),
    })
    sink.stage_finished("tuning", stages[-1].wall_time_s, f"best J {result.best_J:.4e}")
    return Tuned(result, records, len(history), run, checker)


def _stage_note(stages: list[StageSummary]) -> str:
    """The generate stage's note on a scenario lengthened for the goals ('' if none)."""
    return next((s.summary.get("goal_scenario_note", "") for s in stages if s.name == "generate"), "")


def replay(loaded: Loaded, generation: GenerationOutcome, engine: ClosedLoopEngine, tuned: Tuned,
           stages: list[StageSummary], sink: ProgressSink | None = None, *,
           penalize_validation: bool = False) -> Replayed:
    """The initial and the best controller on the identical scenario; trajectories to ``.npz``; both
    judged on the validation steps beyond it (``penalize_validation``: the tuner held candidates to them)."""
    t0 = time.perf_counter()
    sink = sink or ProgressSink()
    sink.stage_started("replay", "baseline and best")
    spec = generation.controller_spec
    baseline = engine.simulate(spec.theta_initial)
    best = engine.simulate(tuned.result.best_theta)
    m_base, m_best = compute_metrics(baseline), compute_metrics(best)
    save_trajectories(loaded.out_dir / "trajectories.npz", {"baseline": baseline, "optimized": best})
    change = (m_best.objective - m_base.objective) / abs(m_base.objective) * 100 if m_base.objective else 0.0
    comparison = Comparison(
        baseline=ControllerRun(label="baseline", theta=dict(zip(spec.parameter_names, map(float, spec.theta_initial))),
                               metrics=jsonable(m_base.as_dict())),
        optimized=ControllerRun(label="optimized",
                                theta=dict(zip(spec.parameter_names, map(float, tuned.result.best_theta))),
                                metrics=jsonable(m_best.as_dict())),
        objective_change_percent=float(change),
    )
    checked = None if tuned.validator is None else tuned.validator.record(
        tuned.result.best_theta, penalized=penalize_validation)
    record_stage(stages, loaded.out_dir, "replay", t0, {
        "baseline_objective": m_base.objective, "optimized_objective": m_best.objective,
        "objective_change_percent": change,
        **({} if checked is None else {"validation_steps": len(checked["steps"]),
                                       "validation_flagged": checked["optimized_flagged"]})})
    sink.stage_finished("replay", stages[-1].wall_time_s, f"J {change:+.2f} %")
    for flagged in ([] if checked is None else checked["optimized_flagged"]):
        sink.notice(f"validation beyond the scenario: the optimized controller {flagged} (see the report)")
    return Replayed(baseline, best, m_base, m_best, comparison, checked)


def report(loaded: Loaded, generation: GenerationOutcome, configured: Configured, tuned: Tuned,
           replayed: Replayed, config: DesignConfig, stages: list[StageSummary], *,
           assessed: assessment.Assessment | None = None) -> EvidenceRecord:
    """Assemble the evidence record of the run and write ``evidence.json``.

    ``assessed`` adds the linearization, the margins of both controllers and the per-CV change.
    """
    box, result = configured.box, tuned.result
    final_box = result.final_box or box
    strategies = merge_strategies(default_strategies(), config.strategies)
    evidence = EvidenceRecord(
        autoctl_version=__version__,
        created_utc=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        plant={**plant_description(loaded.plant), "source_path": loaded.plant.source_path,
               "source_sha256": loaded.plant.source_sha256},
        configuration={**configured.configuration, "configuration_sha256": configured.configuration_sha256},
        prompts={"version": PROMPT_VERSION, "templates_sha256": templates_hash(strategies),
                 "task_prompt_sha256": generation.prompt_hashes},
        generation_attempts=[jsonable(a.as_dict()) for a in generation.attempts],
        modules=generation.modules,
        module_hashes=generation.module_hashes,
        pairing=generation.pairing.model_dump(mode="json", exclude_none=True),  # input_selection only where used
        controller_spec=generation.controller_spec.model_dump(mode="json"),
        scenario=generation.scenario.model_dump(mode="json"),
        tuning=TuningRecord(
            parameter_names=list(box.names), box_lower=list(map(float, box.lower)), box_upper=list(map(float, box.upper)),
            log_scale=list(map(bool, box.log_scale)), config=jsonable(configured.tuning.__dict__),
            evaluations=tuned.records, incumbent_trace=[float(v) for v in result.incumbent_trace],
            best_index=int(result.best_index), best_theta=[float(v) for v in result.best_theta],
            best_objective=float(result.best_J), status="completed", wall_time_s=float(result.wall_time_s),
            surrogate_fit_time_s=float(result.fit_time_s),
            trust_region=configured.configuration.get("trust_region"),
            box_history=[jsonable(m.to_dict()) for m in result.box_history],
            final_box_lower=list(map(float, final_box.lower)), final_box_upper=list(map(float, final_box.upper)),
            best_interior=list(map(bool, result.interior)),
        ),
        comparison=replayed.comparison,
        stages=stages,
        time_unit=loaded.plant.time_unit,
        signals=signal_info(loaded.plant),
        plant_analysis=plant_analysis(loaded.plant, loaded.plan, generation.controller_spec, generation.scenario,
                                      {"baseline": replayed.baseline, "optimized": replayed.best},
                                      step_n=design_options(config, loaded).scenario_step_n),
        **({} if assessed is None else assessed.evidence_fields()),
        goals=tuned.run.evidence(replayed, generation.controller_spec.theta_initial),
        validation=replayed.validation,
    )
    evidence.write(loaded.out_dir)
    return evidence
