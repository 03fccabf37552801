"""Evaluation scenarios: set-point, disturbance and manual-MV events on the control grid.

A :class:`Scenario` starts at the nominal operating point (every set-point, disturbance and manual
MV at its nominal, normalized value) and applies step events: from ``time_s`` on, ``channel`` holds
``value_n`` (normalized, absolute). Events take effect at the first control instant at or after
``time_s``; a scenario is meant to be built on the grid (``time_s`` a multiple of ``dt_control_s``).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..errors import SpecError

Signal = Literal["setpoint", "disturbance", "mv"]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ScenarioEvent(_Model):
    time_s: float = Field(ge=0)
    signal: Signal
    channel: str
    value_n: float = Field(description="normalized value held from time_s on")


class ScenarioSegment(_Model):
    """A labelled interval of the scenario (for reports and per-segment metrics)."""

    label: str
    start_s: float
    end_s: float
    channel: str | None = None
    offset_n: float = 0.0


class Scenario(_Model):
    """A deterministic evaluation scenario."""

    schema_version: Literal[1] = 1
    name: str = "scenario"
    duration_s: float = Field(gt=0)
    events: list[ScenarioEvent] = []
    segments: list[ScenarioSegment] = []
    t_block_s: float | None = Field(default=None, gt=0, description="segment length, if built in blocks")
    settling_times_s: dict[str, float] = Field(default_factory=dict, description="measured settling time per CV")
    rationale: str = ""

    @model_validator(mode="after")
    def _events_in_horizon(self):
        for i, e in enumerate(self.events):
            if e.time_s >= self.duration_s:
                raise ValueError(f"events[{i}] at {e.time_s} s is not before the end ({self.duration_s} s)")
            if not math.isfinite(e.value_n):
                raise ValueError(f"events[{i}].value_n must be finite")
        return self

    def n_steps(self, dt_control_s: float) -> int:
        return int(round(self.duration_s / dt_control_s))

    def check_against(self, plant, dt_control_s: float | None = None) -> None:
        """Events name real channels of the right role and stay inside their ranges."""
        if dt_control_s is not None:
            steps = self.duration_s / dt_control_s
            if abs(steps - round(steps)) > 1e-6:
                raise SpecError(
                    "duration_s", f"{self.duration_s} s is not a whole number of {dt_control_s} s control intervals.",
                    f"use a multiple of {dt_control_s} s.",
                )
        roles = {"setpoint": plant.cvs, "disturbance": plant.disturbances, "mv": plant.mvs}
        for i, e in enumerate(self.events):
            channels = {c.name: c for c in roles[e.signal]}
            if e.channel not in channels:
                raise SpecError(
                    f"events[{i}].channel",
                    f"{e.channel!r} is not a {e.signal} channel of {plant.name}.",
                    f"use one of {sorted(channels)}.",
                )
            c = channels[e.channel]
            lo, hi = c.bounds_n if c.bounds_n is not None else (0.0, 1.0)
            if not lo - 1e-12 <= e.value_n <= hi + 1e-12:
                raise SpecError(
                    f"events[{i}].value_n",
                    f"{e.value_n} is outside the range of {e.channel} ([{lo:.4g}, {hi:.4g}] normalized).",
                    "keep events inside the channel's range.",
                )
            if dt_control_s is not None:
                k = e.time_s / dt_control_s
                if abs(k - round(k)) > 1e-6:
                    raise SpecError(
                        f"events[{i}].time_s", f"{e.time_s} s is not on the {dt_control_s} s control grid."
                    )


def exogenous_signals(scenario: Scenario, nplant, dt_control_s: float) -> dict[str, np.ndarray]:
    """Per-step normalized signals ``r_n``, ``d_n``, ``u_manual_n``, each ``(n_steps, n_channels)``."""
    p = nplant.plant
    n = scenario.n_steps(dt_control_s)
    table = {
        "setpoint": (np.tile(nplant.y_nominal_n, (n, 1)), [c.name for c in p.cvs]),
        "disturbance": (np.tile(nplant.d_nominal_n, (n, 1)), [c.name for c in p.disturbances]),
        "mv": (np.tile(nplant.u_nominal_n, (n, 1)), [c.name for c in p.mvs]),
    }
    for e in sorted(scenario.events, key=lambda ev: ev.time_s):
        k = int(math.ceil(e.time_s / dt_control_s - 1e-9))
        array, names = table[e.signal]
        array[k:, names.index(e.channel)] = e.value_n
    return {
        "t": np.arange(n) * dt_control_s,
        "r_n": table["setpoint"][0],
        "d_n": table["disturbance"][0],
        "u_manual_n": table["mv"][0],
    }


def step_test_scenario(
    plant,
    t_block_s: float,
    *,
    step_n: float = 0.1,
    include_setpoints: bool = True,
    include_disturbances: bool = True,
    dt_control_s: float = 0.25,
    settling_times_s: dict[str, float] | None = None,
    name: str = "step_test",
    offsets_n: dict[str, tuple[float, float]] | None = None,
) -> Scenario:
    """The paper's evaluation scenario.

    Starting from nominal, each set-point channel and then each measured-disturbance channel is
    stepped by ``+step_n``, returned to nominal, stepped by ``-step_n`` and returned again, one
    channel at a time, each segment ``t_block_s`` long (rounded up to the control grid).
    4 segments per channel: 16 for the gas preheater (2 CVs + 2 disturbances), 8 for the quadruple tank.
    ``offsets_n`` replaces a channel's two excursions ``(+step_n, -step_n)`` by its own (a set-point
    step that cannot be held at steady state moved smaller or the other way: analysis.reachability).
    """
    block = math.ceil(t_block_s / dt_control_s - 1e-9) * dt_control_s
    channels = []
    if include_setpoints:
        channels += [("setpoint", c) for c in plant.cvs]
    if include_disturbances:
        channels += [("disturbance", c) for c in plant.disturbances]
    events, segments, t = [], [], 0.0
    for signal, c in channels:
        first, second = (offsets_n or {}).get(c.name, (step_n, -step_n))
        for offset in (first, 0.0, second, 0.0):
            value = c.nominal_n + offset
            events.append(ScenarioEvent(time_s=t, signal=signal, channel=c.name, value_n=value))
            label = f"{c.name} {'+' if offset > 0 else '-' if offset < 0 else ''}{abs(offset) if offset else 'nominal'}"
            segments.append(ScenarioSegment(label=label, start_s=t, end_s=t + block, channel=c.name, offset_n=offset))
            t += block
    if not events:
        raise SpecError("scenario", "no set-point or disturbance channel to step.")
    return Scenario(
        name=name,
        duration_s=t,
        events=events,
        segments=segments,
        t_block_s=block,
        settling_times_s=dict(settling_times_s or {}),
    )
