"""Strategies: the pieces of a design that a backend generates or a user writes.

One module per piece, each owning its task, result model, validation and templates
(``templates/<piece>.md.j2`` for the prompt, ``templates/<piece>.py.j2`` for the offline backend):

* :mod:`.pairing`: which MV controls which CV (:class:`PairingStrategy`);
* :mod:`.controller_spec`: loops, PI parameters, feedforward (:class:`ControllerSpecStrategy`);
* :mod:`.scenario`: the evaluation scenario (:class:`ScenarioStrategy`);
* :mod:`.base`: :class:`Strategy`, :class:`TaskSpec`, :class:`DesignOptions`;
* :mod:`.context`: :class:`StrategyContext`, what a strategy's entry function receives as ``ctx``.
"""

from .base import DesignOptions, Strategy, TaskSpec, merge_strategies, ordered
from .context import StrategyContext
from .controller_spec import CONTROLLER_SPEC, ControllerSpecStrategy
from .pairing import PAIRING, Pair, PairingResult, PairingStrategy
from .scenario import SCENARIO, ScenarioStrategy

#: The design tasks in execution order.
DESIGN_TASKS: tuple[TaskSpec, ...] = (PAIRING, CONTROLLER_SPEC, SCENARIO)


def default_strategies() -> list[Strategy]:
    """Fresh instances of the built-in pieces, in execution order."""
    return [PairingStrategy(), ControllerSpecStrategy(), ScenarioStrategy()]


__all__ = [
    "CONTROLLER_SPEC", "DESIGN_TASKS", "PAIRING", "SCENARIO", "ControllerSpecStrategy", "DesignOptions", "Pair",
    "PairingResult", "PairingStrategy", "ScenarioStrategy", "Strategy", "StrategyContext", "TaskSpec",
    "default_strategies", "merge_strategies", "ordered",
]
