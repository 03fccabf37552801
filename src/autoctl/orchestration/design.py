"""One entry point for a whole design: the recorded stages of the paper's orchestrator.

``design(plant, backend="template", out_dir=...)`` runs, each stage writing a summary:

1. ``generate``: pairing, controller spec and scenario from the backend (or replayed from the
   artifact cache and re-validated);
2. ``configure``: resolve the tuning configuration and the local box;
3. ``scenario``: compile the fixed scenario once (CasADi, optional JIT);
4. ``optimize``: BoTorch tuning of the PI gains; every evaluation is appended to
   ``evaluations.jsonl`` as it happens, and a run started again on the same folder resumes;
5. ``replay``: the initial and the best controller on the identical scenario, with all metrics.

The result carries the artifacts, both replays, the evidence record and ``write_report()``.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .. import __version__
from ..backends.base import Backend
from ..backends.registry import resolve_backend
from ..errors import UserInputError
from ..evidence.atomic import atomic_write_text
from ..generation.pipeline import run_design_generation
from ..generation.prompts import PROMPT_VERSION, templates_hash
from ..generation.sandbox import SandboxLimits
from ..plant.adapter import load_plant
from ..strategies import default_strategies
from ..strategies.base import DesignOptions, merge_strategies
from ..plant.contract import PlantContract
from ..simulation.engine import ClosedLoopEngine, EngineSettings
from ..simulation.metrics import compute_metrics
from ..evidence.record import (
    Comparison, ControllerRun, EvaluationLog, EvaluationRecord, EvidenceRecord, StageSummary, TuningRecord,
    save_trajectories,
)
from .options import check_design_options
from .time_plan import plan_time_scales, plant_analysis

@dataclass
class DesignResult:
    """What :func:`design` returns: artifacts, replays, tuning record, evidence, report writer."""

    plant: PlantContract
    pairing: Any
    controller_spec: Any
    scenario: Any
    baseline: Any
    baseline_metrics: Any
    best: Any
    best_metrics: Any
    best_theta: np.ndarray
    tuning: Any
    evidence: EvidenceRecord
    out_dir: Path
    engine: ClosedLoopEngine = field(repr=False)

    @property
    def improvement_percent(self) -> float:
        return self.evidence.comparison.objective_change_percent

    def write_report(self, out_dir: str | Path | None = None):
        """Write report.md/report.html with the paper's figures and tables; returns the file paths."""
        from ..report.writer import write_report

        return write_report(self.out_dir, out_dir=out_dir)

    def summary_rows(self) -> list[tuple[str, str, str, str]]:
        rows = [("objective J", f"{self.baseline_metrics.objective:.4g}", f"{self.best_metrics.objective:.4g}",
                 f"{self.improvement_percent:+.2f}%")]
        for name, b, o in zip(self.controller_spec.parameter_names, self.controller_spec.theta_initial, self.best_theta):
            rows.append((name, f"{b:.4g}", f"{o:.4g}", f"{(o - b) / abs(b) * 100:+.1f}%" if b else "—"))
        for cv in self.baseline_metrics.per_cv:
            b, o = self.baseline_metrics.per_cv[cv].mae, self.best_metrics.per_cv[cv].mae
            rows.append((f"MAE {cv}", f"{b:.4g}", f"{o:.4g}", f"{(o - b) / abs(b) * 100:+.1f}%" if b else "—"))
        return rows

    def _repr_html_(self) -> str:
        head = "<tr><th></th><th>baseline</th><th>optimized</th><th>change</th></tr>"
        body = "".join(f"<tr><td>{a}</td><td>{b}</td><td>{c}</td><td>{d}</td></tr>" for a, b, c, d in self.summary_rows())
        pairs = ", ".join(f"{p.cv}↔{p.mv}" for p in self.pairing.pairs)
        return (f"<div><b>autoctl design: {self.plant.name}</b> — pairing {pairs}, "
                f"{len(self.tuning.records)} evaluations<table>{head}{body}</table></div>")

    def __repr__(self) -> str:
        return (f"DesignResult(plant={self.plant.name!r}, J {self.baseline_metrics.objective:.4g} -> "
                f"{self.best_metrics.objective:.4g} ({self.improvement_percent:+.2f}%), out_dir={str(self.out_dir)!r})")


def _stage(stages: list, out_dir: Path, name: str, t0: float, summary: dict) -> None:
    stage = StageSummary(name=name, status="completed", wall_time_s=time.perf_counter() - t0, summary=summary)
    stages.append(stage)
    atomic_write_text(out_dir / "stages" / f"{name}.json", stage.model_dump_json(indent=1))


def _metadata_for_prompt(plant: PlantContract) -> dict:
    return {
        "name": plant.name,
        "description": plant.description,
        "time_unit": plant.time_unit,
        "states": [{"name": s.name, "unit": s.unit, "scale": s.scale, "nominal": s.nominal,
                    "lower": s.lower, "upper": s.upper} for s in plant.states],
        "channels": {c.name: {"role": c.role, "unit": c.unit, "nominal": c.nominal, "lower": c.lower,
                              "upper": c.upper, "normalization": c.normalization.to_dict(),
                              "description": c.description} for c in plant.channels},
        "constants": dict(plant.constants),
    }


def tuning_box(spec, *, kp_factors=(0.5, 1.5), ki_factors=(0.25, 4.0)):
    """The paper's local box around ``spec``'s initial gains, clipped to its global ranges."""
    from ..tuning import local_box

    return local_box(spec.theta_initial, [p.kind for p in spec.parameters], spec.theta_lower, spec.theta_upper,
                     spec.parameter_names, kp_factors=kp_factors, ki_factors=ki_factors)


def design(plant: str | Path | PlantContract, backend: str | Backend = "template", **options) -> DesignResult:
    """Design, tune and validate a decentralized PI controller for ``plant``.

    Args:
        plant: a source-model path or a :class:`PlantContract` loaded from one.
        backend: ``"template"``, ``"litellm:<provider/model>"`` or a Backend object.
        out_dir: run folder (default ``autoctl-runs/<plant name>``).
        preset: ``"auto"`` (default: time scales, gains and stability from the plant's linearization,
            settling judged against the set-point), ``"paper"`` (Kp = 1, Ki = 0.001, the paper's fixed
            time scales and final-level settling rule) or ``"simc"`` (SIMC from probe fits).
        seed: tuning seed (the same inputs and seed repeat the evaluation sequence exactly).
        budget: total tuning evaluations (default 55: 1 initial + 2d seeds + 6 mesh + the rest BO).
        n_mesh, q: startup-mesh size and BO batch size.
        anti_windup: ``"clamping"`` (default), ``"back_calculation"`` or ``"none"`` (the paper).
        jit: compile the closed loop with CasADi's JIT (default True; needs gcc).
        cache_dir: artifact cache (default ``<out_dir>/cache``); ``False`` disables it.
        strategies: hand-written strategies by task name.
        backend_options: keyword options for the backend (e.g. ``api_base``).
        dt_control_s, rk4_substeps: engine settings (default: from the plant; 0.25 and 4 with ``paper``),
            in the model's ``time_unit``.
        max_horizon: longest closed-loop settling window; probe_horizon: longest open-loop probe window.
        settling_band: settling band as a fraction of the step (0.02).
        kp_factors, ki_factors: the local box (default (0.5, 1.5) and (0.25, 4.0)).
        Overrides also come from ``MODEL_METADATA["control"]`` (docs/source-model.md); arguments win.
        tuning_options: further :class:`~autoctl.tuning.TuningConfig` fields.
        resume: continue an interrupted run in ``out_dir`` (default True).
        progress: callable ``f(record, total)`` called after every evaluation (the CLI's bar).
        sandbox_timeout_s: time limit of each sandboxed strategy run (default 120 s).
        solve_steady_state: solve for the nominal steady state when loading a path.

    Raises:
        UserInputError: an unknown option or a bad value, naming it.
    """
    check_design_options(options)
    from ..tuning import TuningConfig, tune

    stages: list[StageSummary] = []
    solve_ss = bool(options.get("solve_steady_state", False))
    if isinstance(plant, PlantContract):
        contract = plant
    elif isinstance(plant, (str, Path)):
        contract = load_plant(plant, solve_steady_state=solve_ss)
    else:
        raise UserInputError("plant", f"expected a path or a PlantContract, got {type(plant).__name__}.")
    # The budget's lower bound depends only on the number of loops (one PI per CV): check it before any work.
    n_mesh_early = options.get("n_mesh", 6)
    minimum = 1 + 2 * (2 * contract.n_cvs) + n_mesh_early + 1
    if options.get("budget") is not None and options["budget"] < minimum:
        raise UserInputError("budget", f"must be an integer of at least {minimum} (1 initial + {4 * contract.n_cvs} "
                             f"seed points + {n_mesh_early} mesh + 1 BO for {contract.n_cvs} PI loops), got "
                             f"{options['budget']!r}.", "raise the budget or lower n_mesh.")
    out_dir = Path(options.get("out_dir") or Path("autoctl-runs") / contract.name)
    out_dir.mkdir(parents=True, exist_ok=True)
    backend_obj = resolve_backend(backend, **dict(options.get("backend_options") or {}))
    preset = options.get("preset") or "auto"
    plan = plan_time_scales(contract, preset, options)
    ts = plan.time_scales
    design_opts = DesignOptions(
        preset=preset,
        anti_windup=options.get("anti_windup", "clamping"),
        dt_control_s=float(ts.dt_control),
        rk4_substeps=int(ts.rk4_substeps),
        probe_max_horizon_s=float(ts.probe_horizon),
        settling_band_fraction=plan.settling_band,
        settling_initial_horizon_s=float(ts.settling_initial_horizon),
        settling_max_horizon_s=float(ts.settling_max_horizon),
        settling_rule=plan.settling_rule,
        t_block_factor=plan.t_block_factor,
    )
    engine_settings = EngineSettings(
        dt_control_s=design_opts.dt_control_s,
        rk4_substeps=design_opts.rk4_substeps,
        jit=bool(options.get("jit", True)) and contract.is_traceable,
    )
    seed = options.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise UserInputError("seed", f"must be a non-negative integer, got {seed!r}.")
    cache_opt = options.get("cache_dir", None)
    cache_dir = None if cache_opt is False else Path(cache_opt) if cache_opt else out_dir / "cache"
    timeout = float(options.get("sandbox_timeout_s", 120.0))

    # 1. generate -----------------------------------------------------------------------------
    t0 = time.perf_counter()
    generation = run_design_generation(
        contract, backend_obj, workdir=out_dir / "generated", metadata=_metadata_for_prompt(contract),
        options=design_opts, cache_dir=cache_dir, strategies=options.get("strategies"),
        limits=SandboxLimits(timeout_s=timeout), solve_steady_state=solve_ss,
    )
    spec, scenario, pairing = generation.controller_spec, generation.scenario, generation.pairing
    _stage(stages, out_dir, "generate", t0, {
        "backend": backend_obj.name, "attempts": len(generation.attempts),
        "pairs": [p.model_dump() for p in pairing.pairs], "t_block_s": scenario.t_block_s,
        "time_unit": contract.time_unit, "open_loop_unstable": pairing.open_loop_unstable,
        "cached": all(a.cached for a in generation.attempts if a.backend != "hand-written"),
    })

    # 2. configure ----------------------------------------------------------------------------
    t0 = time.perf_counter()
    dim = spec.n_parameters
    budget = options.get("budget", None)
    n_mesh = int(options.get("n_mesh", 6))
    fixed = 1 + 2 * dim + n_mesh
    if budget is None:
        budget = fixed + 40
    if not isinstance(budget, int) or budget < fixed + 1:
        raise UserInputError("budget", f"must be an integer of at least {fixed + 1} "
                             f"(1 initial + {2 * dim} seed points + {n_mesh} mesh + 1 BO), got {budget!r}.",
                             "raise the budget or lower n_mesh.")
    tuning_extra = dict(options.get("tuning_options") or {})
    try:
        config = TuningConfig(n_mesh=n_mesh, n_bo_evaluations=budget - fixed, q=int(options.get("q", 1)), seed=seed,
                              **tuning_extra)
    except TypeError as exc:
        raise UserInputError("tuning_options", str(exc)) from None
    box = tuning_box(spec, kp_factors=plan.kp_factors, ki_factors=plan.ki_factors)
    configuration = {
        "backend": backend_obj.name, "preset": design_opts.preset, "anti_windup": design_opts.anti_windup,
        "settling_rule": design_opts.settling_rule, "settling_band": design_opts.settling_band_fraction,
        "t_block_factor": design_opts.t_block_factor, "time_unit": contract.time_unit,
        "time_scales": plan.time_scales.as_dict(),
        "seed": seed, "budget": budget, "n_mesh": n_mesh, "q": config.q,
        "engine": {"dt_control_s": engine_settings.dt_control_s, "rk4_substeps": engine_settings.rk4_substeps,
                   "jit": engine_settings.jit},
        "box": {"names": list(box.names), "lower": list(map(float, box.lower)), "upper": list(map(float, box.upper)),
                "log_scale": list(map(bool, box.log_scale))},
        "tuning": _jsonable(config.__dict__),
        "module_hashes": generation.module_hashes,
        "plant_sha256": contract.source_sha256,
        "autoctl_version": __version__,
    }
    config_hash = hashlib.sha256(json.dumps(configuration, sort_keys=True).encode()).hexdigest()
    _stage(stages, out_dir, "configure", t0, {"configuration_sha256": config_hash, "evaluations": budget})

    # 3. scenario -----------------------------------------------------------------------------
    t0 = time.perf_counter()
    engine = ClosedLoopEngine(contract, spec, scenario, engine_settings)
    _ = engine.summary_function  # compile now, so the optimize stage times tuning only
    _stage(stages, out_dir, "scenario", t0, {"duration_s": scenario.duration_s, "n_steps": engine.n_steps,
                                              "segments": len(scenario.segments), "jit": engine_settings.jit})

    # 4. optimize -----------------------------------------------------------------------------
    t0 = time.perf_counter()
    log = EvaluationLog(out_dir / "evaluations.jsonl")
    run_file = out_dir / "run.json"
    history: list[EvaluationRecord] = []
    if run_file.is_file() and options.get("resume", True):
        previous = json.loads(run_file.read_text())
        if previous.get("configuration_sha256") == config_hash:
            history = log.read()
        else:
            log.rewrite([])
    else:
        log.rewrite([])
    atomic_write_text(run_file, json.dumps({"configuration_sha256": config_hash, "configuration": configuration}, indent=1))
    details: dict[bytes, Any] = {}

    def objective(thetas: np.ndarray) -> np.ndarray:
        evaluations = engine.evaluate_batch(thetas)
        for th, ev in zip(thetas, evaluations):
            details[np.asarray(th, float).tobytes()] = ev
        return np.array([ev.objective for ev in evaluations])

    progress: Callable | None = options.get("progress")
    total = config.total_evaluations(dim)
    records: list[EvaluationRecord] = list(history)

    def on_evaluation(rec) -> None:
        ev = details.get(np.asarray(rec.theta, float).tobytes())
        item = EvaluationRecord(
            index=rec.index, phase=rec.phase, theta=list(rec.theta), z=list(rec.z), objective=float(rec.J),
            mae_n=None if ev is None or ev.failed else ev.mae_n, max_abs_n=None if ev is None or ev.failed else ev.max_abs_n,
            failed=bool(ev.failed) if ev is not None else rec.J >= config.penalty_threshold,
            failure_reason=None if ev is None else ev.failure_reason, wall_time_s=rec.wall_time_s,
            incumbent=float(rec.incumbent_J),
        )
        log.append(item)
        records.append(item)
        if progress is not None:
            progress(item, total)

    result = tune(objective, box, config,
                  history=[{"theta": r.theta, "J": r.objective, "wall_time_s": r.wall_time_s} for r in history],
                  on_evaluation=on_evaluation)
    _stage(stages, out_dir, "optimize", t0, {
        "evaluations": len(result.records), "resumed_from": len(history), "best_objective": result.best_J,
        "best_index": result.best_index, "failures": sum(r.failed for r in records),
        "tuning_wall_time_s": result.wall_time_s, "surrogate_fit_time_s": result.fit_time_s,
    })

    # 5. replay -------------------------------------------------------------------------------
    t0 = time.perf_counter()
    baseline = engine.simulate(spec.theta_initial)
    best = engine.simulate(result.best_theta)
    m_base, m_best = compute_metrics(baseline), compute_metrics(best)
    analysis = plant_analysis(contract, plan, spec, scenario, {"baseline": baseline, "optimized": best},
                              step_n=design_opts.scenario_step_n)
    save_trajectories(out_dir / "trajectories.npz", {"baseline": baseline, "optimized": best})
    change = (m_best.objective - m_base.objective) / abs(m_base.objective) * 100 if m_base.objective else 0.0
    comparison = Comparison(
        baseline=ControllerRun(label="baseline", theta=dict(zip(spec.parameter_names, map(float, spec.theta_initial))),
                               metrics=_jsonable(m_base.as_dict())),
        optimized=ControllerRun(label="optimized", theta=dict(zip(spec.parameter_names, map(float, result.best_theta))),
                                metrics=_jsonable(m_best.as_dict())),
        objective_change_percent=float(change),
    )
    _stage(stages, out_dir, "replay", t0, {"baseline_objective": m_base.objective, "optimized_objective": m_best.objective,
                                            "objective_change_percent": change})

    evidence = EvidenceRecord(
        autoctl_version=__version__,
        created_utc=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        plant={**_metadata_for_prompt(contract), "source_path": contract.source_path,
               "source_sha256": contract.source_sha256},
        configuration={**configuration, "configuration_sha256": config_hash},
        prompts={"version": PROMPT_VERSION,
                 "templates_sha256": templates_hash(merge_strategies(default_strategies(), options.get("strategies"))),
                 "task_prompt_sha256": generation.prompt_hashes},
        generation_attempts=[_jsonable(a.as_dict()) for a in generation.attempts],
        modules=generation.modules,
        module_hashes=generation.module_hashes,
        pairing=pairing.model_dump(mode="json"),
        controller_spec=spec.model_dump(mode="json"),
        scenario=scenario.model_dump(mode="json"),
        tuning=TuningRecord(
            parameter_names=list(box.names), box_lower=list(map(float, box.lower)), box_upper=list(map(float, box.upper)),
            log_scale=list(map(bool, box.log_scale)), config=_jsonable(config.__dict__), evaluations=records,
            incumbent_trace=[float(v) for v in result.incumbent_trace], best_index=int(result.best_index),
            best_theta=[float(v) for v in result.best_theta], best_objective=float(result.best_J),
            status="completed", wall_time_s=float(result.wall_time_s), surrogate_fit_time_s=float(result.fit_time_s),
        ),
        comparison=comparison,
        stages=stages,
        plant_analysis=analysis,
    )
    evidence.write(out_dir)
    return DesignResult(
        plant=contract, pairing=pairing, controller_spec=spec, scenario=scenario, baseline=baseline,
        baseline_metrics=m_base, best=best, best_metrics=m_best, best_theta=np.asarray(result.best_theta, float),
        tuning=result, evidence=evidence, out_dir=out_dir, engine=engine,
    )


def _jsonable(value):
    """JSON-safe copy: NaN/inf become None, NumPy scalars plain numbers, tuples lists."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if np.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (str, int, bool)) or value is None:
        return value
    return str(value)
