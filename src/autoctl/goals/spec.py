"""The goal language: what a designed controller must achieve, per CV, per MV and for the whole loop.

A :class:`DesignGoals` document says, in the model's own units (times in its ``time_unit``, CV and MV
values in their physical units), what a design must meet. Every field is optional; a goal that is
not given is not checked. ``all_cvs`` holds goals that apply to every CV unless that CV's own entry
sets the same field.

Time-domain goals are measured on the design's scenario, per set-point step (settling, rise,
overshoot, steady-state error) or per measured-disturbance step (peak, recovery), on the one
simulation path; frequency-domain goals (phase and gain margin, Ms, closed-loop poles) on the
linearization. The definitions are in docs/source-model.md ("Design goals").

Example (TOML, the same keys as the ``goals`` section of ``MODEL_METADATA``)::

    [all_cvs]
    phase_margin_min_deg = 45
    steady_state_error_max_percent = 1

    [cvs.T_out]
    settling_time_max = 120      # model time unit
    settling_time_min = 40
    overshoot_max_percent = 10

    [mvs.valve]
    rate_max = 0.05              # valve unit per model time unit
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator


class _Strict(BaseModel):
    # inf and nan are refused as every bound: a goal of inf is no goal, and nan compares false to all.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class DisturbanceGoals(_Strict):
    """How one CV must reject a step of one measured disturbance (the scenario's disturbance steps)."""

    peak_max: float | None = Field(default=None, gt=0, description="largest |y - r| after the step, CV unit")
    recovery_time_max: float | None = Field(
        default=None, gt=0, description="time after the step until |y - r| stays within recovery_band, time unit")
    recovery_band: float | None = Field(
        default=None, gt=0, description="band of the recovery time, CV unit (default: half of peak_max)")

    @model_validator(mode="after")
    def _band_for_recovery(self):
        if self.recovery_time_max is not None and self.recovery_band is None and self.peak_max is None:
            raise ValueError("recovery_time_max needs recovery_band (or peak_max, whose half is the default band)")
        return self


class CVGoals(_Strict):
    """Goals of one CV's loop. Percentages are of the set-point step size."""

    settling_time_max: float | None = Field(default=None, gt=0, description="time unit")
    settling_time_min: float | None = Field(default=None, gt=0, description="time unit")
    settling_band_percent: float = Field(default=2.0, gt=0, lt=100, description="band of the settling time")
    rise_time_max: float | None = Field(default=None, gt=0, description="10 % to 90 % of the step, time unit")
    overshoot_max_percent: float | None = Field(default=None, ge=0)
    steady_state_error_max_percent: float | None = Field(default=None, ge=0,
                                                         description="|r - y| at the end of each step segment")
    end_offset_max: float | None = Field(default=None, ge=0,
                                         description="worst |r - y| at the end of any segment, CV unit")
    phase_margin_min_deg: float | None = Field(default=None, gt=0, lt=180, description="this loop, others closed")
    gain_margin_min_db: float | None = Field(default=None, gt=0, description="this loop, others closed")
    disturbances: dict[str, DisturbanceGoals] = Field(default_factory=dict, description="by disturbance name")

    @model_validator(mode="after")
    def _window_ordered(self):
        lo, hi = self.settling_time_min, self.settling_time_max
        if lo is not None and hi is not None and lo >= hi:
            raise ValueError(f"settling_time_min ({lo}) must be below settling_time_max ({hi})")
        return self

    def merged_over(self, defaults: "CVGoals | None") -> "CVGoals":
        """These goals, with every field this entry leaves unset taken from ``defaults``."""
        if defaults is None:
            return self
        own = self.model_dump(exclude_unset=True)
        merged = {**defaults.model_dump(exclude_unset=True), **own}
        merged["disturbances"] = {**defaults.disturbances, **self.disturbances}
        return CVGoals.model_validate(merged)


class MVGoals(_Strict):
    """Limits on how one MV moves (measured over the whole scenario)."""

    rate_max: float | None = Field(default=None, gt=0, description="largest |du/dt|, MV unit per time unit")
    total_variation_max: float | None = Field(
        default=None, gt=0, description="largest sum of |du| within one scenario segment, MV unit")


class DesignGoals(_Strict):
    """Every goal of a design. ``all_cvs`` applies to each CV not overriding the same field."""

    schema_version: int = Field(default=1, ge=1, le=1)
    all_cvs: CVGoals | None = None
    cvs: dict[str, CVGoals] = Field(default_factory=dict, description="by CV name")
    mvs: dict[str, MVGoals] = Field(default_factory=dict, description="by MV name")
    sensitivity_peak_max: float | None = Field(default=None, gt=1, description="Ms of every loop, others closed")
    closed_loop_pole_real_max: float | None = Field(
        default=None, description="every closed-loop pole's real part below this, 1 / time unit (e.g. -0.05)")

    def for_cv(self, name: str) -> CVGoals | None:
        """The goals of CV ``name`` after merging ``all_cvs`` (None when nothing applies)."""
        own = self.cvs.get(name)
        if own is None:
            return self.all_cvs
        return own.merged_over(self.all_cvs)

    @property
    def is_empty(self) -> bool:
        return not (self.all_cvs or self.cvs or self.mvs or self.sensitivity_peak_max is not None
                    or self.closed_loop_pole_real_max is not None)

    def largest_settling_time_max(self, cv_names) -> float | None:
        values = [g.settling_time_max for g in (self.for_cv(c) for c in cv_names)
                  if g is not None and g.settling_time_max is not None]
        return max(values) if values else None

    def smallest_settling_time_max(self, cv_names) -> float | None:
        values = [g.settling_time_max for g in (self.for_cv(c) for c in cv_names)
                  if g is not None and g.settling_time_max is not None]
        return min(values) if values else None

    @property
    def needs_frequency_analysis(self) -> bool:
        cv_goals = [self.all_cvs, *self.cvs.values()]
        return (self.sensitivity_peak_max is not None or self.closed_loop_pole_real_max is not None
                or any(g is not None and (g.phase_margin_min_deg is not None or g.gain_margin_min_db is not None)
                       for g in cv_goals))
