"""Measure every goal of one design for many parameter vectors: the tuner's constrained objective.

:class:`GoalEvaluator` runs the closed loop (full trajectories: time-domain goals need them),
computes ``J`` exactly as the unconstrained path does, and the verdicts of every goal; its
``constrained_objective`` has the shape :func:`autoctl.tuning.constrained.tune_constrained` wants:
``thetas (q x d) -> (J (q,), slacks (q x m))``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..simulation.metrics import objective_value
from .frequency_domain import FrequencyAnalyzer, measure_frequency_domain
from .spec import DesignGoals
from .time_domain import measure_time_domain
from .verdicts import GoalVerdict


@dataclass
class GoalEvaluator:
    """Goals of one engine (plant, controller structure, scenario)."""

    goals: DesignGoals
    engine: object
    analyzer: FrequencyAnalyzer | None = None

    def __post_init__(self) -> None:
        self.cache: dict[bytes, tuple[float, list[GoalVerdict], object]] = {}
        self._labels: list[str] | None = None

    def verdicts(self, theta, sim=None) -> list[GoalVerdict]:
        """Every goal's verdict for ``theta`` (``sim``: its simulation, if already run)."""
        theta = np.asarray(theta, float)
        sim = self.engine.simulate(theta) if sim is None else sim
        eng = self.engine
        out = measure_time_domain(self.goals, sim, eng.scenario, eng.plant)
        if self.goals.needs_frequency_analysis:
            figures = None if self.analyzer is None else self.analyzer(theta)
            out += measure_frequency_domain(self.goals, figures, eng.plant, eng.controller.loops)
        return out

    @property
    def constraint_labels(self) -> list[str]:
        """The measured goals, in the order of the slack columns."""
        if self._labels is None:
            theta = self.engine.controller.theta_initial
            self._labels = [v.label for v in self.verdicts(theta) if v.met is not None]
        return self._labels

    def constrained_objective(self, thetas: np.ndarray):
        """``(J, slacks)`` for the rows of ``thetas``; unmeasured goals are not constraints."""
        thetas = np.atleast_2d(np.asarray(thetas, float))
        labels = self.constraint_labels
        J = np.empty(len(thetas))
        S = np.empty((len(thetas), len(labels)))
        # In chunks: a batch of a long goal scenario's full trajectories would hold GiBs at once.
        for b, (theta, sim) in enumerate(zip(thetas, self.engine.iter_simulations(thetas))):
            verdicts = self.verdicts(theta, sim)
            J[b] = objective_value(sim)
            by_label = {v.label: v.slack for v in verdicts}
            S[b] = [by_label[label] for label in labels]
            self.cache[theta.tobytes()] = (float(J[b]), verdicts, summary_evaluation(sim, float(J[b])))
        return J, S


def summary_evaluation(sim, J: float):
    """The engine's :class:`~autoctl.simulation.engine.Evaluation` of a full simulation (for the log)."""
    from ..simulation.engine import Evaluation

    if sim.failed:
        return Evaluation(J, float("nan"), float("nan"), True, sim.failure_reason, sim.failure_time_s)
    a = np.abs(sim.e_n)
    return Evaluation(J, float(np.mean(a)), float(np.max(a)), False, None, None)
