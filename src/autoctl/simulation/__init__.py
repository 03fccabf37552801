"""The closed-loop engine, scenarios, results and metrics."""

from .engine import ClosedLoopEngine, EngineSettings, Evaluation
from .metrics import FAILURE_PENALTY, Metrics, compute_metrics, objective_value
from .result import SimulationResult
from .scenario import Scenario, ScenarioEvent, ScenarioSegment, step_test_scenario

__all__ = [
    "ClosedLoopEngine", "EngineSettings", "Evaluation", "FAILURE_PENALTY", "Metrics", "Scenario",
    "ScenarioEvent", "ScenarioSegment", "SimulationResult", "compute_metrics", "objective_value",
    "step_test_scenario",
]
