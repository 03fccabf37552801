"""autoctl: from a dynamic process model to a tuned, validated multi-loop controller.

    >>> import autoctl
    >>> plant = autoctl.load_plant("examples/gas_preheater/gas_preheater_model.py")   # doctest: +SKIP
    >>> result = autoctl.design(plant, backend="template", out_dir="runs/gas")          # doctest: +SKIP
    >>> result.write_report()                                                            # doctest: +SKIP

The public names are imported on first use, so ``import autoctl`` stays light (no CasADi, torch,
botorch, litellm or matplotlib until they are needed).
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "load_plant": "autoctl.plant.adapter",
    "PlantContract": "autoctl.plant.contract",
    "NormalizedPlant": "autoctl.plant.normalized",
    "ControllerSpec": "autoctl.controller.spec",
    "Scenario": "autoctl.simulation.scenario",
    "step_test_scenario": "autoctl.simulation.scenario",
    "ClosedLoopEngine": "autoctl.simulation.engine",
    "EngineSettings": "autoctl.simulation.engine",
    "compute_metrics": "autoctl.simulation.metrics",
    "design": "autoctl.orchestration.design",
    "DesignResult": "autoctl.orchestration.result",
    "DesignConfig": "autoctl.orchestration.config",
    "Strategy": "autoctl.strategies.base",
    "PairingStrategy": "autoctl.strategies.pairing",
    "ControllerSpecStrategy": "autoctl.strategies.controller_spec",
    "ScenarioStrategy": "autoctl.strategies.scenario",
    "EvidenceRecord": "autoctl.evidence.record",
    "write_report": "autoctl.report.writer",
    "resolve_backend": "autoctl.backends.registry",
    "StrategyContext": "autoctl.strategies.context",
    "Campaign": "autoctl.campaign.spec",
    "load_campaign": "autoctl.campaign.spec",
    "run_campaign": "autoctl.campaign.execution",
    "load_controller": "autoctl.export.runtime",
    # what users write or read: goals, their own backend, the result and margin types, the laws
    "DesignGoals": "autoctl.goals.spec",
    "GoalVerdict": "autoctl.goals.verdicts",
    "Backend": "autoctl.backends.base",
    "GenerationRequest": "autoctl.backends.base",
    "GenerationResponse": "autoctl.backends.base",
    "TokenUsage": "autoctl.backends.base",
    "RobustnessResult": "autoctl.analysis.robustness",
    "LoopMargins": "autoctl.analysis.robustness",
    "MarginRequirements": "autoctl.analysis.robustness",
    "ControlLaw": "autoctl.controller.laws",
    "check_strategy": "autoctl.conformance",
    "check_backend": "autoctl.conformance",
    "ConformanceError": "autoctl.errors",
    "AutoctlError": "autoctl.errors",
    "UserInputError": "autoctl.errors",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'autoctl' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
