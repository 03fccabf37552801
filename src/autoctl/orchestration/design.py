"""One entry point for a whole design: the staged workflow of the paper's orchestrator.

``design(plant, backend="template", out_dir=...)`` validates every option into a
:class:`~.config.DesignConfig` first, then runs the stages of :mod:`.stages` in order:
load, generate, configure, scenario, tune, replay, report. Each stage is a function with typed
inputs and outputs; run them one by one to inspect or replace one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..backends.base import Backend
from ..evidence.record import StageSummary
from ..plant.contract import PlantContract
from . import stages as st
from .config import DesignConfig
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
            ``sandbox_timeout_s``, ``solve_steady_state``; each field's description says what it does).
            ``strategies=[MyPairing(), ...]`` replaces built-in pieces by name or adds pieces of your own.

    Raises:
        UserInputError: an unknown option or a bad value, naming it, before any work starts.
    """
    if config is None:
        config = DesignConfig.from_options(options)
    elif options:
        config = DesignConfig.from_options({**config.model_dump(exclude_unset=True), **options})
    stages: list[StageSummary] = []
    loaded = st.load(plant, backend, config)
    generation = st.generate(loaded, config, stages)
    configured = st.configure(loaded, generation, config, stages)
    engine = st.scenario(loaded, generation, configured, stages)
    tuned = st.tune(loaded, configured, engine, config, stages)
    replayed = st.replay(loaded, generation, engine, tuned, stages)
    evidence = st.report(loaded, generation, configured, tuned, replayed, config, stages)
    return DesignResult(
        plant=loaded.plant, pairing=generation.pairing, controller_spec=generation.controller_spec,
        scenario=generation.scenario, baseline=replayed.baseline, baseline_metrics=replayed.baseline_metrics,
        best=replayed.best, best_metrics=replayed.best_metrics, best_theta=np.asarray(tuned.result.best_theta, float),
        tuning=tuned.result, evidence=evidence, out_dir=loaded.out_dir, engine=engine,
        results=dict(generation.results),
    )
