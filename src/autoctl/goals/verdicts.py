"""Per-goal verdicts: the measured value, the bound, met or missed, and by how much.

A :class:`GoalVerdict` is one goal on one channel (the worst case over the steps it is measured on).
``slack`` is the signed, normalized distance to the bound: ``(measured - bound) / scale`` for a
maximum, ``(bound - measured) / scale`` for a minimum, with ``scale = |bound|`` (or the goal's
natural unit when the bound is 0). ``slack <= 0`` means met. The tuner uses the slacks as its
constraint outcomes; the report prints ``margin = bound - measured`` (or the reverse for minimums)
in the goal's unit.

``judged_on`` says which loop the figure was measured on (:func:`judged_on_simulation`,
:func:`judged_on_linearization`, the one home of that wording): a sampled loop and the continuous
loop it stands for can disagree (a PID whose filter is a few control intervals long), so a verdict
names its loop.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

#: Largest slack handed to the tuner; a goal that cannot be measured (failed run, no step) gets it.
SLACK_CAP = 1000.0


class GoalVerdict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    goal: str = Field(description="the DesignGoals field, e.g. settling_time_max")
    channel: str | None = Field(default=None, description="CV or MV name; None for a global goal")
    bound: float
    sense: Literal["max", "min"]
    unit: str = ""
    measured: float | None = Field(default=None, description="None: not measured (see note)")
    met: bool | None = Field(default=None, description="None: not measured")
    margin: float | None = Field(default=None, description="bound - measured (max) or measured - bound (min)")
    slack: float = Field(description="signed normalized violation; <= 0 is met")
    where: str = Field(default="", description="the step or loop that gave the worst value")
    note: str = ""
    judged_on: str = Field(default="", description="the loop the figure was measured on: sampled (the digital "
                                                     "controller the engine runs) or continuous")

    @property
    def label(self) -> str:
        return f"{self.channel}.{self.goal}" if self.channel else self.goal

    def describe(self) -> str:
        value = ("not measured" if self.met is None else "not reached") if self.measured is None \
            else f"{self.measured:.4g}"
        op = "<=" if self.sense == "max" else ">="
        state = {True: "met", False: "MISSED", None: "not measured"}[self.met]
        by = "" if self.met is not False or self.margin is None else f" by {abs(self.margin):.4g} {self.unit}".rstrip()
        extra = f" ({self.note})" if self.note else ""
        loop = f" [{self.judged_on}]" if self.judged_on else ""
        return f"{self.label}: {value} {op} {self.bound:g} {self.unit} -> {state}{by}{extra}{loop}".replace("  ", " ")


def judged_on_simulation(dt_control_s: float, time_unit: str) -> str:
    """The loop of a time-domain goal: the engine's simulation, i.e. the sampled loop."""
    return f"sampled loop: the model simulated, the controller every {dt_control_s:g} {time_unit}".rstrip()


def judged_on_linearization(dt_control_s: float, time_unit: str, *, continuous_too: bool) -> str:
    """The loop of a frequency-domain goal: the linearization, sampled (and continuous for a PID)."""
    sampled = f"linearization, sampled loop (zero-order hold, {dt_control_s:g} {time_unit})".replace(" )", ")")
    return sampled + (" and continuous loop, the worse of the two" if continuous_too else "")


def make_verdict(goal: str, channel: str | None, bound: float, sense: str, measured: float | None, *,
                 unit: str = "", where: str = "", note: str = "", slack_value: float | None = None,
                 zero_scale: float = 1.0, judged_on: str = "") -> GoalVerdict:
    """One verdict. ``slack_value`` overrides the slack computed from ``measured`` (a graded stand-in
    for values that are infinite, e.g. a response that never settles)."""
    scale = abs(bound) if bound != 0 else zero_scale
    if measured is None or not math.isfinite(measured):
        met = None if measured is None else False
        margin = None
        slack = SLACK_CAP if slack_value is None else slack_value
    else:
        diff = measured - bound if sense == "max" else bound - measured
        margin = -diff
        met = diff <= 0
        slack = diff / scale if slack_value is None else slack_value
    if measured is not None and not math.isfinite(measured):
        measured_out = None
        note = note or "not reached"
        met = False
    else:
        measured_out = measured
    slack = float(min(max(slack, -SLACK_CAP), SLACK_CAP))
    return GoalVerdict(goal=goal, channel=channel, bound=float(bound), sense=sense, unit=unit, measured=measured_out,
                       met=met, margin=margin, slack=slack, where=where, note=note, judged_on=judged_on)


def all_met(verdicts: Sequence[GoalVerdict]) -> bool:
    """True when every measured goal is met (unmeasured goals do not count as met: see ``unmeasured``)."""
    return all(v.met is True for v in verdicts)


def unmet(verdicts: Sequence[GoalVerdict]) -> list[GoalVerdict]:
    return [v for v in verdicts if v.met is False]


def unmeasured(verdicts: Sequence[GoalVerdict]) -> list[GoalVerdict]:
    return [v for v in verdicts if v.met is None]


def total_violation(verdicts: Sequence[GoalVerdict]) -> float:
    """Sum of the positive slacks: how far a design is from meeting every goal (0 when it does)."""
    return float(sum(max(v.slack, 0.0) for v in verdicts if v.met is not None))
