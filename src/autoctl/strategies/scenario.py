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


#: Segments per stepped channel in the step test (+step, back, -step, back), and how many settling
#: horizons one segment may span (a segment is at most t_block_factor x the slowest settling time,
#: or the goals' segment factor x a settling goal).
SEGMENTS_PER_CHANNEL = 4
SEGMENT_HORIZONS = 2.5
#: Bounded work per evaluation: the scenario holds at most this many state-steps (control intervals x
#: plant states), as much as SEGMENTS_PER_CHANNEL of the plan's bounded settling windows
#: (:data:`autoctl.analysis.timescales.MAX_STATE_STEPS_PER_WINDOW`). Past it, every one of the tuner's
#: evaluations would run for minutes: segments that long come from a slow initial controller.
MAX_STATE_STEPS_PER_EVALUATION = SEGMENTS_PER_CHANNEL * 10_000_000


def max_scenario_duration_s(plant, options: DesignOptions) -> float:
    """The longest scenario a design may simulate: every CV and disturbance stepped, each segment bounded.

    ``SEGMENTS_PER_CHANNEL x channels x max(1, t_block_factor) x SEGMENT_HORIZONS x settling_max_horizon_s``:
    about 20 times what the paper's step test uses, and a bound on the parent's simulation memory.
    """
    channels = len(plant.cvs) + len(plant.disturbances) + len(plant.mvs)
    return (SEGMENTS_PER_CHANNEL * max(channels, 1) * max(1.0, options.t_block_factor) * SEGMENT_HORIZONS
            * options.settling_max_horizon_s)


def check_scenario(scenario: Scenario, plant, *, dt_control_s: float = 0.25, max_duration_s: float | None = None) -> Scenario:
    """Duration bound, channels and ranges, grid alignment, a settling time for every CV, coverage."""
    if max_duration_s is not None and scenario.duration_s > max_duration_s:
        raise ArtifactRejected(
            "semantics", f"duration_s is {scenario.duration_s:g} s, more than the {max_duration_s:g} s this design "
            f"simulates at most ({SEGMENTS_PER_CHANNEL} segments per channel, each at most {SEGMENT_HORIZONS:g} x "
            "settling_max_horizon_s); shorten the segments, or raise settling_max_horizon_s.")
    work = scenario.duration_s / dt_control_s * max(plant.n_states, 1)
    if work > MAX_STATE_STEPS_PER_EVALUATION:
        unit = getattr(plant, "time_unit", "s")
        raise ArtifactRejected(
            "semantics", f"duration_s is {scenario.duration_s:g} {unit}: {scenario.duration_s / dt_control_s:,.0f} control "
            f"intervals of the {plant.n_states}-state plant per evaluation ({work:,.0f} state-steps, more than the "
            f"{MAX_STATE_STEPS_PER_EVALUATION:,} an evaluation may simulate). The segments"
            + (f" (T_block {scenario.t_block_s:g} {unit})" if scenario.t_block_s else "")
            + " follow the initial controller's slowest settling time: faster initial gains shorten them, a longer "
            "control interval (design(dt_control_s=...), --dt) makes fewer steps of each.")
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
        return check_scenario(result, plant, dt_control_s=options.dt_control_s,
                              max_duration_s=max_scenario_duration_s(plant, options))


def validate_scenario(raw: Any, plant, *, dt_control_s: float = 0.25) -> Scenario:
    """Schema, then :func:`check_scenario` (for direct calls and tests)."""
    return ScenarioStrategy().validate(raw, plant, {}, DesignOptions(dt_control_s=dt_control_s))
