"""Tuning: minimize an objective ``J(theta)`` over a box of controller parameters.

The tuner sees an objective and a :class:`ParameterBox`, never the plant or the controller.

* :mod:`~autoctl.tuning.box` -- the box and its unit-cube map; the paper's local box.
* :mod:`~autoctl.tuning.schedule` -- :class:`TuningConfig` and the fixed design points.
* :mod:`~autoctl.tuning.bo` -- :func:`tune`, the Bayesian-optimization loop.
* :mod:`~autoctl.tuning.baselines` -- random search, Nelder-Mead and differential evolution
  under the same objective/box interface, for benchmarks.

torch and botorch are imported only when a tuning run starts, so importing this package is cheap.
"""

from ..evidence.record import EvaluationRecord
from .baselines import SearchResult, differential_evolution_reference, nelder_mead, random_search
from .bo import tune
from .box import ParameterBox, local_box
from .result import TuningResult, evaluate_objective
from .schedule import PHASES, Design, TuningConfig, design_points

__all__ = [
    "PHASES",
    "Design",
    "EvaluationRecord",
    "ParameterBox",
    "SearchResult",
    "TuningConfig",
    "TuningResult",
    "design_points",
    "differential_evolution_reference",
    "evaluate_objective",
    "local_box",
    "nelder_mead",
    "random_search",
    "tune",
]
