"""The scenario strategy: the fixed evaluation scenario and every CV's measured settling time.

Everything about the scenario piece lives here: the task (``scenario_strategy.py`` exporting
``build_scenario(ctx, pairing, controller_spec)``), the result model
(:class:`~autoctl.simulation.scenario.Scenario`), the semantic rules (channels, ranges and grid
alignment, a positive settling time for every CV, every set-point and disturbance stepped), and the
templates ``templates/scenario.md.j2`` and ``templates/scenario.py.j2`` (the paper's step test).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ArtifactRejected, AutoctlError
from ..simulation.scenario import Scenario
from .base import DesignOptions, Strategy, TaskSpec

SCENARIO = TaskSpec(
    "scenario", "scenario_strategy.py", "build_scenario", ("build_scenario",), ("pairing", "controller_spec")
)


def check_scenario(scenario: Scenario, plant, *, dt_control_s: float = 0.25) -> Scenario:
    """Channels and ranges, grid alignment, a settling time for every CV, coverage."""
    try:
        scenario.check_against(plant, dt_control_s)
    except AutoctlError as exc:
        raise ArtifactRejected("semantics", str(exc)) from None
    cvs = [c.name for c in plant.cvs]
    missing = [cv for cv in cvs if cv not in scenario.settling_times_s]
    if missing:
        raise ArtifactRejected("semantics", f"settling_times_s: no measured settling time for {missing}.")
    bad = {k: v for k, v in scenario.settling_times_s.items() if not (np.isfinite(v) and v > 0)}
    if bad:
        raise ArtifactRejected("semantics", f"settling_times_s: not positive finite times: {bad}.")
    stepped = {(e.signal, e.channel) for e in scenario.events}
    uncovered = [cv for cv in cvs if ("setpoint", cv) not in stepped]
    uncovered += [d.name for d in plant.disturbances if ("disturbance", d.name) not in stepped]
    if uncovered:
        raise ArtifactRejected("semantics", f"events: channels {uncovered} are never stepped; the scenario must cover them.")
    return scenario


class ScenarioStrategy(Strategy):
    """The built-in scenario piece."""

    task = SCENARIO
    result_model = Scenario
    what = "scenario"
    prompt_template = "scenario.md.j2"
    offline_template = "scenario.py.j2"

    def check(self, result, plant, upstream: dict[str, Any], options: DesignOptions):
        return check_scenario(result, plant, dt_control_s=options.dt_control_s)


def validate_scenario(raw: Any, plant, *, dt_control_s: float = 0.25) -> Scenario:
    """Schema, then :func:`check_scenario` (for direct calls and tests)."""
    return ScenarioStrategy().validate(raw, plant, {}, DesignOptions(dt_control_s=dt_control_s))
