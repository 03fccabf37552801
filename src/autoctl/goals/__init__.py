"""Design to specifications: the goal language, its measurement and per-goal verdicts.

* :mod:`~autoctl.goals.spec` -- :class:`DesignGoals`, the pydantic goal language;
* :mod:`~autoctl.goals.loading` -- goals from ``MODEL_METADATA``, a TOML/JSON file or ``design(goals=...)``;
* :mod:`~autoctl.goals.time_domain` -- settling, rise, overshoot, steady-state error, disturbance, MV goals;
* :mod:`~autoctl.goals.frequency_domain` -- margins, Ms and closed-loop poles (figures from analysis);
* :mod:`~autoctl.goals.verdicts` -- :class:`GoalVerdict`: measured, bound, met, margin, slack;
* :mod:`~autoctl.goals.evaluation` -- :class:`GoalEvaluator`, the tuner's constrained objective.
"""

from .frequency_domain import FrequencyFigures, LoopFigures
from .loading import parse_goals, read_goals_file, resolve_goals
from .spec import CVGoals, DesignGoals, DisturbanceGoals, MVGoals
from .verdicts import GoalVerdict, all_met, total_violation, unmeasured, unmet

__all__ = [
    "CVGoals", "DesignGoals", "DisturbanceGoals", "FrequencyFigures", "GoalVerdict", "LoopFigures", "MVGoals",
    "all_met", "parse_goals", "read_goals_file", "resolve_goals", "total_violation", "unmeasured", "unmet",
]
