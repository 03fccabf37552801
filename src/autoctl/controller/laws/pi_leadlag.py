"""PI feedback plus a lead-lag feedforward from one measured disturbance (structure ``"pi_leadlag"``)::

    e      = r - y
    δd     = d - d_nom                              # the disturbance's deviation (normalized)
    a      = exp(-dt / T_lag)
    u      = sign * (Kp * e + Ki * I) + ff_sign * Kff * (T_lead / T_lag * δd + (1 - T_lead / T_lag) * X)
    I     += dt * e                                 # (the engine's anti-windup may modify it)
    X     += (1 - a) * (δd - X)                     # the lag state, zero at the nominal

so the feedforward is ``ff_sign * Kff * (T_lead s + 1) / (T_lag s + 1)`` on ``δd`` (its zero-order-hold
equivalent, as the PID filter is). It is the dynamic form of the static inversion: with first-order
channels ``G_u = k_u / (τ_u s + 1)`` (MV) and ``G_d = k_d / (τ_d s + 1)`` (disturbance), the ideal
feedforward ``-G_d / G_u`` is ``Kff = |k_d / k_u|``, ``ff_sign = -sign(k_d / k_u)``, ``T_lead = τ_u``,
``T_lag = τ_d``. ``Kff`` (normalized MV per normalized disturbance, a magnitude like every gain) is
tuned with the ``kp`` box factors; the times and the sign are the loop's settings. The feedforward
acts on a measured signal outside the loop, so margins and closed-loop eigenvalues are the PI's.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field

from ...errors import SpecError
from .base import CasadiLawStep, ControlLaw, LawParameter, LoopSpec, Matrices
from .pi import KI, KP, PILaw

KFF = LawParameter("kff", "Kff", "normalized MV per normalized disturbance", box_factors="kp", log_scale=False)


class PILeadLagLoopSpec(LoopSpec):
    """A PI loop with lead-lag feedforward from ``disturbance``."""

    structure: Literal["pi_leadlag"] = "pi_leadlag"
    disturbance: str = Field(description="the measured disturbance the feedforward acts on")
    feedforward_sign: Literal[1, -1] = Field(description="sign of the feedforward (minus the sign of d(cv)/d(d) "
                                                         "over d(cv)/d(mv))")
    lead_time_s: float = Field(ge=0, description="T_lead (model time unit): the MV channel's time constant")
    lag_time_s: float = Field(gt=0, description="T_lag (model time unit): the disturbance channel's time constant")

    def law(self) -> "PILeadLagLaw":
        return PILeadLagLaw(self.sign, self.disturbance, self.feedforward_sign, self.lead_time_s, self.lag_time_s,
                            cv=self.cv, mv=self.mv)

    def check_against(self, plant, index: int) -> None:
        names = [c.name for c in plant.disturbances if c.measured]
        if self.disturbance not in names:
            raise SpecError(f"loops[{index}].disturbance", f"{self.disturbance!r} is not a measured disturbance of "
                            f"{plant.name}.", f"use one of {names}." if names else "use a PI loop: it has none.")


class PILeadLagLaw(ControlLaw):
    """PI with lead-lag feedforward (see the module docstring)."""

    structure = "pi_leadlag"
    parameters = (KP, KI, KFF)
    state_prefixes = ("I", "X")
    loop_spec = PILeadLagLoopSpec

    def __init__(self, sign: int, disturbance: str, feedforward_sign: int, lead_time_s: float, lag_time_s: float,
                 cv: str = "y", mv: str = "u") -> None:
        super().__init__(sign, cv, mv)
        if not (math.isfinite(lag_time_s) and lag_time_s > 0 and math.isfinite(lead_time_s) and lead_time_s >= 0):
            raise ValueError(f"PILeadLagLaw: lag_time_s must be > 0 and lead_time_s >= 0, got {lag_time_s!r}, "
                             f"{lead_time_s!r}")
        self.disturbance, self.feedforward_sign = disturbance, int(feedforward_sign)
        self.lead_time_s, self.lag_time_s = float(lead_time_s), float(lag_time_s)
        self._pi = PILaw(sign, cv, mv)

    @property
    def disturbance_inputs(self) -> tuple[str, ...]:
        return (self.disturbance,)

    def casadi_step(self, gains, states, signals, dt):
        integrator, x = states
        pi = self._pi.casadi_step(gains, [integrator], signals, dt)
        dd = signals.disturbances[self.disturbance] - signals.disturbance_nominals[self.disturbance]
        ratio = self.lead_time_s / self.lag_time_s
        u = pi.u + self.feedforward_sign * gains["kff"] * (ratio * dd + (1.0 - ratio) * x)
        x_next = x + (1.0 - np.exp(-dt / self.lag_time_s)) * (dd - x)
        return CasadiLawStep(u=u, integrand=pi.integrand, next_state=lambda de: [*pi.next_state(de), x_next])

    def matrices(self, gains, dt):
        pi = self._pi.matrices(gains, dt)
        ff = self.feedforward_sign * gains["kff"]
        ratio = self.lead_time_s / self.lag_time_s
        if dt is None:
            a, b = -1.0 / self.lag_time_s, 1.0 / self.lag_time_s
        else:
            a = math.exp(-dt / self.lag_time_s)
            a, b = a, 1.0 - a
        A = np.array([[pi.A[0, 0], 0.0], [0.0, a]])
        B = np.array([[pi.B[0, 0], pi.B[0, 1], 0.0], [0.0, 0.0, b]])
        C = np.array([[pi.C[0, 0], ff * (1.0 - ratio)]])
        D = np.array([[pi.D[0, 0], pi.D[0, 1], ff * ratio]])
        return Matrices(A, B, C, D)

    def error_feedback(self, gains, dt, *, minimal=False):
        # The lag state is driven by the disturbance only: no part of the feedback path.
        m = self._pi.error_feedback(gains, dt, minimal=minimal)
        return Matrices(m.A, m.B, m.C, m.D, slots=m.state_slots)

    def describe(self, time_unit=""):
        unit = f" {time_unit}" if time_unit else ""
        return (f"PI + lead-lag feedforward from {self.disturbance} (T_lead {self.lead_time_s:.4g}{unit}, "
                f"T_lag {self.lag_time_s:.4g}{unit}, sign {self.feedforward_sign:+d})")
