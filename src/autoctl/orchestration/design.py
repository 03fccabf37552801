"""One entry point for a whole design: the staged workflow of the paper's orchestrator.

``design(plant, backend="template", out_dir=...)`` validates every option into a
:class:`~.config.DesignConfig` first, then runs the stages of :mod:`.stages` in order:
load, generate, configure, scenario, tune, replay, report. Each stage is a function with typed
inputs and outputs; run them one by one to inspect or replace one. Between replay and report,
:func:`.assessment.assess` adds the margins of both controllers and the per-CV change.

A design that fails after ``load`` still writes ``evidence.json`` (status ``failed``) with what it
established (plant, linearization, generation attempts, pairing, ...) and the failing stage
(:mod:`.failure`), then raises the error.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..backends.base import Backend
from ..evidence.record import StageSummary
from ..plant.contract import PlantContract
from ..errors import RunFolderError
from ..progress import ProgressSink, as_sink
from ..runfolder import RunFolderLock, clean_temporaries
from ..tuning import preload
from . import assessment
from . import stages as st
from .config import DesignConfig
from .failure import DesignProgress
from .folder import claim_folder, run_options
from .plant_views import plant_description
from .result import DesignResult


def design(plant: str | Path | PlantContract, backend: str | Backend = "template", *,
           config: DesignConfig | None = None, **options: Any) -> DesignResult:
    """Design, tune and validate a decentralized PI controller for ``plant``.

    Args:
        plant: a source-model path or a :class:`PlantContract` loaded from one.
        backend: ``"template"``, ``"litellm:<provider/model>"`` or a Backend object.
        config: a validated :class:`DesignConfig`; or pass its fields as keyword options
            (``out_dir``, ``preset``, ``seed``, ``budget``, ``n_mesh``, ``q``, ``anti_windup``, ``jit``,
            ``cache_dir``, ``strategies``, ``backend_options``, ``dt_control_s``, ``rk4_substeps``,
            ``kp_factors``, ``ki_factors``, ``tuning_options``, ``resume``, ``progress``,
            ``sandbox_timeout_s``, ``solve_steady_state``, ``goals``, ``frequency_analyzer``; each field's
            description says what it does).
            ``strategies=[MyPairing(), ...]`` replaces built-in pieces by name or adds pieces of your own.

    A run folder holds one run: it is locked while a design runs, a folder holding a run with
    other options is refused (``resume=False`` moves that run to ``out_dir/previous/<UTC>/``),
    and an interrupted run's log is verified before it is resumed (:mod:`autoctl.runfolder`).
    ``progress`` may be a :class:`~autoctl.progress.ProgressSink` (stages, generation requests,
    evaluations, notices) or a callable ``f(record, total)``.

    Raises:
        UserInputError: an unknown option or a bad value, naming it, before any work starts.
        RunFolderError: ``out_dir`` is unusable, locked by another run, or holds another run.
    """
    if config is None:
        config = DesignConfig.from_options(options)
    elif options:
        config = DesignConfig.from_options({**config.model_dump(exclude_unset=True), **options})
    stages: list[StageSummary] = []
    sink = as_sink(config.progress)
    loaded = st.load(plant, backend, config)  # everything checked before anything is spent
    with RunFolderLock(loaded.out_dir):  # one run per folder, for the whole run
        clean_temporaries(loaded.out_dir)
        # A refusal here or later (RunFolderError) leaves the folder's run as it was: no failure
        # record may overwrite the evidence of the run the folder holds.
        claim_folder(loaded.out_dir, run_options(config, loaded.plant.source_sha256, loaded.backend.name),
                     config.resume, sink)
        progress = DesignProgress(out_dir=loaded.out_dir, stages=stages, plant={
            **plant_description(loaded.plant), "source_path": loaded.plant.source_path,
            "source_sha256": loaded.plant.source_sha256}, signals=st.signal_info(loaded.plant))
        try:
            return _stages(loaded, config, stages, progress, sink)
        except RunFolderError:
            raise
        except Exception as exc:
            progress.write_failure(exc)
            raise
        finally:
            preload.release_frozen()  # the heap frozen after the imports (see _stages) is the caller's again


def _stages(loaded: st.Loaded, config: DesignConfig, stages: list[StageSummary], progress: DesignProgress,
            sink: ProgressSink):
    """The stages after ``load``, telling ``progress`` what each one established."""
    # The sandbox worker imports while the plant is linearized; the generate stage uses and closes it.
    worker = st.start_sandbox(loaded, config)
    try:
        progress.enter("linearize")
        linear, progress.linearization = assessment.linearize_plant(loaded.plant)
        if worker is not None:  # the tuner's and the analysis' imports while the worker starts on another core
            preload.import_while_waiting()  # (and the heap frozen: later collections skip the imported modules)
        progress.enter("generate")
        generation = st.generate(loaded, config, stages, on_attempt=progress.record_attempt,
                                 results=progress.artifacts, worker=worker)
    finally:
        if worker is not None:
            worker.close()
    progress.enter("configure")
    configured = st.configure(loaded, generation, config, stages, linear=linear)
    progress.configuration = {**configured.configuration, "configuration_sha256": configured.configuration_sha256}
    progress.enter("scenario")
    engine = st.scenario(loaded, generation, configured, stages, sink)
    progress.enter("optimize")
    tuned = st.tune(loaded, configured, engine, config, stages)
    progress.enter("replay")
    replayed = st.replay(loaded, generation, engine, tuned, stages, sink,
                         penalize_validation=configured.penalize_validation)
    assessed = assessment.assess(
        linear, progress.linearization, generation.controller_spec, loaded.plant,
        theta_baseline=generation.controller_spec.theta_initial, theta_best=tuned.result.best_theta,
        baseline_metrics=replayed.baseline_metrics, best_metrics=replayed.best_metrics,
        sample_time_s=configured.engine_settings.dt_control_s,
        requirements=assessment.resolve_margin_requirements(config.margin_requirements),
        penalized=configured.margin_screen is not None)
    progress.enter("report")
    evidence = st.report(loaded, generation, configured, tuned, replayed, config, stages, assessed=assessed)
    return DesignResult(
        plant=loaded.plant, pairing=generation.pairing, controller_spec=generation.controller_spec,
        scenario=generation.scenario, baseline=replayed.baseline, baseline_metrics=replayed.baseline_metrics,
        best=replayed.best, best_metrics=replayed.best_metrics, best_theta=np.asarray(tuned.result.best_theta, float),
        tuning=tuned.result, evidence=evidence, out_dir=loaded.out_dir, engine=engine,
        results=dict(generation.results), robustness=assessed.robustness, cv_changes=assessed.cv_changes,
        goal_verdicts=tuned.run.verdicts(tuned.result.best_theta, replayed.best),
        baseline_goal_verdicts=tuned.run.verdicts(generation.controller_spec.theta_initial, replayed.baseline),
    )
