"""The design policy: what a design does differently for what it is asked, resolved once in ``load``.

A design is asked either to lower the objective ``J`` (no goals) or to meet design goals while
lowering ``J``. The stages do not branch on which: they ask the design's policy, resolved once in
:func:`~.stages.load` by :func:`design_policy`:

=======================  =========================================  ==============================================
the stages ask           :class:`DesignPolicy` (no goals, default)  :class:`GoalPolicy` (:mod:`autoctl.goals`)
=======================  =========================================  ==============================================
control interval         the time plan's                            fine enough for the tightest settling goal
settling probe horizon   the time plan's                            5x the largest settling goal where longer
what generation sees     the plant                                  the plant and the goals (``design_goals``)
scenario                 as generated                               segments 2.5x the largest settling goal
tuning box factors       the time plan's                            Kp 0.1-10x, Ki 0.01-100x (unless user-set)
configuration (hashed)   nothing added                              the goals
tuner                    BO of ``J``                                constrained BO of ``J`` s.t. every goal
evidence, verdicts       none                                       the ``goals`` section, per-goal verdicts
=======================  =========================================  ==============================================

The goal policy's rules and constants are :mod:`autoctl.goals.design_stage`'s; this module only
says which apply. Each loop's structure (PID where only a PID meets a loop's goals) is not a policy
choice made after generation: the controller-spec strategy makes it once, through
``ctx.loop_structures``, so the spec that is validated and cached is the one tuned. A design with another kind of request (say, a robustness target of its own) is a
new :class:`DesignPolicy` subclass, not a branch in the stages.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np


class TuningRun:
    """The tuning stage's objective and tuner under the default policy: BO of ``J``.

    ``evaluations`` maps each θ (its float64 bytes) to the engine's
    :class:`~autoctl.simulation.engine.Evaluation` of it, filled by the stage's objective, so the
    stored records carry each run's summary.
    """

    def __init__(self) -> None:
        self.evaluations: dict[bytes, Any] = {}

    def resimulate(self, objective: Callable[[np.ndarray], np.ndarray], thetas: np.ndarray):
        """``(J, evaluations, slacks)`` of ``thetas`` as the tuner saw them (a resume's check of the log)."""
        J = objective(thetas)
        return J, [self.evaluations[np.asarray(th, float).tobytes()] for th in thetas], None

    def tune(self, objective, box, tuning, **options):
        """:func:`autoctl.tuning.tune` of ``objective`` over ``box`` (``options``: history, callbacks,
        trust region, global bounds, recorded steps)."""
        from ..tuning import tune as run_tuner

        return run_tuner(objective, box, tuning, **options)

    def stage_summary(self) -> dict:
        """What the ``optimize`` stage record adds (nothing)."""
        return {}

    def verdicts(self, theta, sim) -> list | None:
        """Per-goal verdicts of ``theta``'s run ``sim`` (None: no goals)."""
        return None

    def evidence(self, replayed, baseline_theta) -> dict | None:
        """The evidence's ``goals`` section (None: no goals)."""
        return None


class DesignPolicy:
    """A design without goals: every choice is the time plan's and the strategies' (see the module docstring)."""

    goals = None
    #: whether the tuner minimizes J subject to constraints (the tuning schedule keeps one candidate per round)
    constrained = False

    def control_interval(self, plant, base: float) -> float:
        """The control interval (model time unit) given the time plan's ``base``."""
        return base

    def settling_probe_horizon(self, plant, base: float) -> float:
        """The initial controller's settling probe window (model time unit) given the time plan's ``base``."""
        return base

    def generation_metadata(self) -> dict:
        """What the generation prompts and the strategy code see besides the plant (``metadata`` fields)."""
        return {}

    def scenario(self, scenario, plant, dt_control_s: float) -> tuple[Any, str]:
        """``(the scenario to tune on, a note on what changed or '')`` from the generated one."""
        return scenario, ""

    def box_factors(self, kp_factors, ki_factors, user_set: frozenset[str] | set[str]):
        """The tuning box's ``(kp_factors, ki_factors)`` given the time plan's; ``user_set`` names the
        design options the user set (their values are already the plan's)."""
        return kp_factors, ki_factors

    def configuration(self) -> dict:
        """What the hashed run configuration adds (nothing: a design without goals keeps its hash)."""
        return {}

    def start_tuning(self, engine, frequency_analyzer=None, note: str = "") -> TuningRun:
        """The tuning stage's run on ``engine`` (``note``: the generate stage's note on the scenario)."""
        return TuningRun()


class _GoalTuningRun(TuningRun):
    """Constrained BO on the goal evaluator (:class:`autoctl.goals.design_stage.GoalRun`)."""

    def __init__(self, run) -> None:
        self.run = run
        self.evaluations = run.evaluations  # the goal evaluator simulates each θ; its summaries complete the records

    def resimulate(self, objective, thetas):
        J, slacks = self.run.evaluator.constrained_objective(thetas)
        return J, [self.evaluations[np.asarray(th, float).tobytes()] for th in thetas], slacks

    def tune(self, objective, box, tuning, **options):
        return self.run.tune(box, tuning, **options)  # the goal evaluator is the objective

    def stage_summary(self) -> dict:
        return self.run.stage_summary()

    def verdicts(self, theta, sim):
        return self.run.verdicts(theta, sim)

    def evidence(self, replayed, baseline_theta):
        return self.run.evidence(replayed, baseline_theta)


class GoalPolicy(DesignPolicy):
    """A design to :class:`~autoctl.goals.spec.DesignGoals` (see the module docstring)."""

    constrained = True

    def __init__(self, goals) -> None:
        self.goals = goals

    def control_interval(self, plant, base):
        from ..goals import design_stage

        return design_stage.control_interval(self.goals, plant, base)

    def settling_probe_horizon(self, plant, base):
        from ..goals import design_stage

        return design_stage.settling_probe_horizon(self.goals, plant, base)

    def generation_metadata(self):
        return {"design_goals": self.goals.model_dump(mode="json", exclude_defaults=True)}

    def scenario(self, scenario, plant, dt_control_s):
        from ..goals import design_stage

        return design_stage.goal_scenario(self.goals, scenario, plant, dt_control_s)

    def box_factors(self, kp_factors, ki_factors, user_set):
        # Goals may need gains far from the initial ones: a wider box, unless the user set one.
        from ..goals import design_stage

        return (kp_factors if "kp_factors" in user_set else design_stage.GOAL_KP_FACTORS,
                ki_factors if "ki_factors" in user_set else design_stage.GOAL_KI_FACTORS)

    def configuration(self):
        return {"goals": self.goals.model_dump(mode="json", exclude_defaults=True)}

    def start_tuning(self, engine, frequency_analyzer=None, note=""):
        from ..goals import design_stage

        return _GoalTuningRun(design_stage.GoalRun.start(self.goals, engine, frequency_analyzer, note))


def design_policy(goals: Any) -> DesignPolicy:
    """The policy of a design with these resolved goals (:func:`autoctl.goals.loading.resolve_goals`;
    None: the default policy)."""
    return DesignPolicy() if goals is None else GoalPolicy(goals)


__all__ = ["DesignPolicy", "GoalPolicy", "TuningRun", "design_policy"]
