"""The controller specification: the machine-readable form of a decentralized PI controller.

A :class:`ControllerSpec` is what the controller-spec strategy produces and what the engine compiles.
It fixes:

* the loop ordering (CV–MV pairs) and each loop's sign convention,
* the parameter vector ``theta`` layout, with initial values and global admissible ranges,
* the controller-state layout (one error integrator per loop),
* the feedforward rules (safe expressions, see :mod:`autoctl.controller.expressions`),
* the anti-windup scheme.

The control law of loop ``i`` (CV ``c``, MV ``m``), in normalized coordinates, is::

    e     = r_n[c] - y_n[c]
    u_cmd = u_ff_n[m] + sign * (Kp * e + Ki * I)
    u_n[m] = clip(u_cmd, lower_n[m], upper_n[m])      # actuator bounds
    I    += dt * e        (modified by anti-windup)

with ``I`` in normalized error × seconds, ``Kp`` dimensionless and ``Ki`` in 1/s. ``sign`` is the
sign of the steady-state gain from ``m`` to ``c`` so that positive gains act in the right direction.

A loop with a ``kd`` parameter is a PID loop in the ISA form with set-point weights ``b``
(``loop.setpoint_weight_b``, proportional) and ``c`` (``loop.setpoint_weight_c``, derivative): by
default ``b = 1``, ``c = 0``, the derivative on the measurement (no kick on a set-point step). The
derivative goes through a first-order filter of time constant ``Tf = loop.derivative_filter_s``,
discretized step-invariantly (zero-order hold) on the engine's control interval ``dt``::

    v      = y_n[c] - c * r_n[c]                 # what the derivative acts on (minus)
    a      = exp(-dt / Tf)
    D      = Kd * (v - F) / Tf                   # filtered dv/dt, normalized CV per s, times Kd
    r_b    = r_nom + b * (r_n[c] - r_nom)            # r_nom: the CV's nominal (normalized)
    u_cmd  = u_ff_n[m] + sign * (Kp * (r_b - y_n[c]) + Ki * I - D)
    F     += (1 - a) * (v - F)                   # filter state, starts at the first v

which is exactly the ZOH equivalent of ``Kd s / (Tf s + 1)`` acting on ``c r - y``; ``b`` weighs
set-point moves away from the nominal operating point, so a loop at its nominal has no proportional
offset whatever ``b`` is (bumpless). The integrator
always integrates the full error ``e`` (the weights change the set-point response, never the loop
gain, the margins or the steady state). ``Kd`` is in normalized MV × s per normalized CV. Loops
without ``kd`` are PI, compiled exactly as before.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..errors import SpecError
from .expressions import parse_expression
from .laws import ControlLaw, PIDLaw, PILaw, state_layout


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Loop(_Model):
    """One CV–MV pair."""

    cv: str
    mv: str
    sign: Literal[1, -1] = Field(description="sign of the steady-state gain d(cv)/d(mv)")
    derivative_filter_s: float | None = Field(
        default=None, gt=0, description="PID loops only: the derivative filter's time constant Tf (model time unit)"
    )
    setpoint_weight_b: float = Field(default=1.0, ge=0, le=1,
                                     description="PID loops only: proportional set-point weight b (ISA form)")
    setpoint_weight_c: float = Field(default=0.0, ge=0, le=1,
                                     description="PID loops only: derivative set-point weight c (0: derivative "
                                                 "on the measurement)")


class ParameterSpec(_Model):
    """One entry of the parameter vector ``theta``."""

    name: str
    loop: int = Field(ge=0, description="index into ControllerSpec.loops")
    kind: Literal["kp", "ki", "kd"]
    initial: float
    lower: float = Field(description="global admissible lower bound")
    upper: float = Field(description="global admissible upper bound")

    @model_validator(mode="after")
    def _ordered(self):
        values = (self.initial, self.lower, self.upper)
        if not all(np.isfinite(values)):
            raise ValueError(f"parameter {self.name}: initial and bounds must be finite")
        if not self.lower < self.upper:
            raise ValueError(f"parameter {self.name}: bounds not ordered ({self.lower} >= {self.upper})")
        if not self.lower <= self.initial <= self.upper:
            raise ValueError(f"parameter {self.name}: initial {self.initial} outside [{self.lower}, {self.upper}]")
        if self.lower < 0:
            raise ValueError(f"parameter {self.name}: gains are magnitudes (the loop sign carries direction); lower must be >= 0")
        return self


class FeedforwardRule(_Model):
    """``u_ff[mv] = expression``; signals in the given coordinates (constants always physical)."""

    mv: str
    expression: str
    coordinates: Literal["physical", "normalized"] = "physical"
    description: str = ""


class AntiWindup(_Model):
    """``none`` (the paper), ``clamping`` (conditional integration) or ``back_calculation``."""

    kind: Literal["none", "clamping", "back_calculation"] = "clamping"
    tracking_time_s: float | None = Field(
        default=None, gt=0, description="back-calculation tracking time; default Ti = Kp/Ki per loop"
    )


class ControllerSpec(_Model):
    """A decentralized PI controller with feedforward, in normalized coordinates."""

    schema_version: Literal[1] = 1
    kind: Literal["decentralized_pi"] = "decentralized_pi"
    loops: list[Loop] = Field(min_length=1)
    parameters: list[ParameterSpec]
    feedforward: list[FeedforwardRule] = []
    anti_windup: AntiWindup = AntiWindup()
    rationale: str = ""

    @model_validator(mode="after")
    def _layout(self):
        cvs = [lp.cv for lp in self.loops]
        mvs = [lp.mv for lp in self.loops]
        for label, names in (("cv", cvs), ("mv", mvs)):
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise ValueError(f"loops: {label} {dup} used by more than one loop; pairing must be one-to-one")
        seen = set()
        for p in self.parameters:
            if p.loop >= len(self.loops):
                raise ValueError(f"parameter {p.name}: loop {p.loop} does not exist ({len(self.loops)} loops)")
            if (p.loop, p.kind) in seen:
                raise ValueError(f"parameter {p.name}: loop {p.loop} already has a {p.kind}")
            seen.add((p.loop, p.kind))
        missing = [(i, k) for i in range(len(self.loops)) for k in ("kp", "ki") if (i, k) not in seen]
        if missing:
            raise ValueError(f"parameters: missing {['%s of loop %d' % (k, i) for i, k in missing]}")
        for i, lp in enumerate(self.loops):
            has_kd = (i, "kd") in seen
            if has_kd and lp.derivative_filter_s is None:
                raise ValueError(f"loops[{i}].derivative_filter_s: a loop with a kd parameter needs its derivative "
                                 "filter time constant (e.g. Td / 10 with Td = Kd / Kp)")
            if not has_kd and lp.derivative_filter_s is not None:
                raise ValueError(f"loops[{i}].derivative_filter_s: set on a loop without a kd parameter; "
                                 "add a kd parameter or remove the filter")
            if not has_kd and (lp.setpoint_weight_b != 1.0 or lp.setpoint_weight_c != 0.0):
                raise ValueError(f"loops[{i}].setpoint_weight_b/c: set-point weights are for PID loops (a kd "
                                 "parameter); a PI loop keeps b = 1, c = 0")
        names = [p.name for p in self.parameters]
        if len(set(names)) != len(names):
            raise ValueError("parameters: names must be unique")
        ff_mvs = [r.mv for r in self.feedforward]
        if len(set(ff_mvs)) != len(ff_mvs):
            raise ValueError("feedforward: at most one rule per MV")
        return self

    # --------------------------------------------------------------- layout helpers
    @property
    def n_parameters(self) -> int:
        return len(self.parameters)

    @property
    def parameter_names(self) -> list[str]:
        return [p.name for p in self.parameters]

    @property
    def theta_initial(self) -> np.ndarray:
        return np.array([p.initial for p in self.parameters], float)

    @property
    def theta_lower(self) -> np.ndarray:
        return np.array([p.lower for p in self.parameters], float)

    @property
    def theta_upper(self) -> np.ndarray:
        return np.array([p.upper for p in self.parameters], float)

    @property
    def pid_loops(self) -> list[int]:
        """Indices of the loops with derivative action (a ``kd`` parameter), in loop order."""
        kinds = {(p.loop, p.kind) for p in self.parameters}
        return [i for i in range(len(self.loops)) if (i, "kd") in kinds]

    @property
    def laws(self) -> list[ControlLaw]:
        """Each loop's control law (:mod:`autoctl.controller.laws`), in loop order."""
        pid = set(self.pid_loops)
        return [PIDLaw(lp.sign, lp.derivative_filter_s, lp.setpoint_weight_b, lp.setpoint_weight_c, cv=lp.cv, mv=lp.mv)
                if i in pid else PILaw(lp.sign, cv=lp.cv, mv=lp.mv) for i, lp in enumerate(self.loops)]

    def loop_gains(self, theta, loop: int) -> dict[str, float]:
        """Loop ``loop``'s gains by kind (``{"kp": ..., "ki": ...}``) at the parameter vector ``theta``."""
        theta = np.asarray(theta, float).ravel()
        kinds = sorted(p.kind for p in self.parameters if p.loop == loop)
        return {kind: float(theta[self.parameter_index(loop, kind)]) for kind in kinds}

    @property
    def n_controller_states(self) -> int:
        """Every law's states: one integrator per loop, then one derivative-filter state per PID loop."""
        return len(state_layout(self.laws))

    @property
    def controller_state_names(self) -> list[str]:
        """One error integrator per loop (normalized error × s), then each PID loop's filter state."""
        laws = self.laws
        return [laws[i].state_names[slot] for i, slot in state_layout(laws)]

    def parameter_index(self, loop: int, kind: str) -> int:
        for j, p in enumerate(self.parameters):
            if p.loop == loop and p.kind == kind:
                return j
        raise KeyError((loop, kind))

    def with_theta(self, theta) -> "ControllerSpec":
        """A copy whose initial parameters are ``theta`` (clipped checks still apply)."""
        theta = np.asarray(theta, float).ravel()
        params = [p.model_copy(update={"initial": float(v)}) for p, v in zip(self.parameters, theta)]
        return self.model_copy(update={"parameters": params})

    # --------------------------------------------------------------- plant-dependent checks
    def check_against(self, plant) -> None:
        """Check the spec fits ``plant`` (a PlantContract); raises SpecError naming the field."""
        cv_names = [c.name for c in plant.cvs]
        mv_names = [c.name for c in plant.mvs]
        for i, lp in enumerate(self.loops):
            if lp.cv not in cv_names:
                raise SpecError(f"loops[{i}].cv", f"{lp.cv!r} is not a CV of {plant.name}.", f"use one of {cv_names}.")
            if lp.mv not in mv_names:
                raise SpecError(f"loops[{i}].mv", f"{lp.mv!r} is not an MV of {plant.name}.", f"use one of {mv_names}.")
        missing = sorted(set(cv_names) - {lp.cv for lp in self.loops})
        if missing:
            raise SpecError("loops", f"CVs {missing} have no loop.", "pair every CV with one MV.")
        allowed = feedforward_names(plant)
        for i, rule in enumerate(self.feedforward):
            if rule.mv not in mv_names:
                raise SpecError(f"feedforward[{i}].mv", f"{rule.mv!r} is not an MV of {plant.name}.")
            parse_expression(rule.expression, allowed, field=f"feedforward[{i}].expression")


def feedforward_names(plant) -> list[str]:
    """Names a feedforward expression may use for ``plant``.

    ``<disturbance>`` and ``<cv>`` are current measurements, ``<cv>_sp`` set-points, ``<channel>_nom``
    nominal values of any channel, and the plant's named constants (physical units), plus ``t``.
    """
    names = [c.name for c in plant.disturbances] + [c.name for c in plant.cvs]
    names += [f"{c.name}_sp" for c in plant.cvs]
    names += [f"{c.name}_nom" for c in plant.channels]
    names += list(plant.constants) + ["t"]
    return names
