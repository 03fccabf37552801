"""Cascade control (structure ``"cascade"``): an outer PI on the CV sets the set-point of an inner PI on a
secondary measurement ``m`` that the same MV moves faster, in normalized coordinates::

    e     = r - y
    r2    = m_nom + sign * inner_sign * (Kp * e + Ki * I)            # the inner loop's set-point ...
            + g_m * (u_ff - u_nom) + sum_k g_k * (d_k - d_k,nom)      # ... and where the feedforward puts m
    e2    = r2 - m
    u     = inner_sign * (Kp_inner * e2 + Ki_inner * J)
    J    += dt * e2        (the engine's anti-windup modifies this integrand, the one that drives u)
    I    += dt * e         (held while the anti-windup holds J: the outer loop does not wind up either)

``sign`` is the sign of the loop's steady-state gain d(cv)/d(mv), ``inner_sign`` that of d(m)/d(mv), so
``sign * inner_sign`` is the sign of d(cv)/d(m). The engine adds the MV's feedforward ``u_ff`` to ``u``
as for every loop; the inner set-point moves with it to where that feedforward and the measured
disturbances hold ``m`` at steady state (``g_m``, ``secondary_gain``: d(m)/d(mv); ``g_k``,
``secondary_disturbance_gains``: d(m)/d(d_k) of measured disturbances; normalized), so that the inner
loop's integrator does not undo the feedforward: the feedforward to the secondary set-point of Seborg
et al. sec. 16.1 (all 0: the feedforward on ``u`` is only a transient kick). The inner loop corrects what enters between the MV and
``m`` (a coolant temperature, a flow's supply pressure) before it reaches the CV, which the outer loop
then sees only as a small residue. ``m`` is one of the plant's secondary measurements
(``PlantContract.measurements``: a CV the model lists under ``control.monitored_cvs``), which has no
set-point or share of the objective of its own.

Linear forms: inputs ``[r, y, m]`` (:meth:`CascadeLaw.matrices`; the feedforward acts on measured
signals outside the loops, so margins and eigenvalues do not hold it); the error feedback has inputs
``[e, -m]`` (the measurement's error from a zero set-point), so the analyses close it on the plant's
CVs and measurements together (``LinearModel.measured``).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from ...errors import SpecError
from .base import CasadiLawStep, ControlLaw, LawParameter, LoopSpec, Matrices
from .pi import KI, KP

KP_INNER = LawParameter("kp_inner", "Kp_inner", "normalized MV per normalized secondary measurement",
                        box_factors="kp", log_scale=False)
KI_INNER = LawParameter("ki_inner", "Ki_inner", "1 / model time unit", box_factors="ki", log_scale=True)


class CascadeLoopSpec(LoopSpec):
    """A cascade loop: the CV's PI sets the set-point of an inner PI on ``secondary``, which moves the MV."""

    structure: Literal["cascade"] = "cascade"
    secondary: str = Field(description="the secondary measurement the inner loop closes on")
    inner_sign: Literal[1, -1] = Field(description="sign of the steady-state gain d(secondary)/d(mv)")
    secondary_gain: float = Field(0.0, allow_inf_nan=False,
                                  description="steady-state gain d(secondary)/d(mv) (normalized), which carries "
                                              "the MV's feedforward into the inner set-point; 0: it does not")
    secondary_disturbance_gains: dict[str, float] = Field(
        default_factory=dict, description="steady-state gain d(secondary)/d(d) (normalized) per measured disturbance, "
                                          "which moves the inner set-point with the feedforward")

    def law(self) -> "CascadeLaw":
        return CascadeLaw(self.sign, self.secondary, self.inner_sign, cv=self.cv, mv=self.mv,
                          secondary_gain=self.secondary_gain,
                          secondary_disturbance_gains=self.secondary_disturbance_gains)

    def check_against(self, plant, index: int) -> None:
        names = [m.name for m in getattr(plant, "measurements", ())]
        if self.secondary not in names:
            raise SpecError(f"loops[{index}].secondary", f"{self.secondary!r} is not a secondary measurement of "
                            f"{plant.name} (measurements: {names or 'none'}).",
                            "name one of them, or list the signal under MODEL_METADATA['control']['monitored_cvs'] "
                            "so the plant keeps it as a measurement without a loop of its own.")
        measured = [d.name for d in plant.disturbances if d.measured]
        for name, gain in self.secondary_disturbance_gains.items():
            if name not in measured or not np.isfinite(gain):
                raise SpecError(f"loops[{index}].secondary_disturbance_gains.{name}",
                                f"{name!r} is not a measured disturbance of {plant.name}, or its gain {gain!r} is "
                                "not a finite number.", f"use measured disturbances ({measured}) and finite gains.")


class CascadeLaw(ControlLaw):
    """Outer PI on the CV, inner PI on a secondary measurement (see the module docstring)."""

    structure = "cascade"
    parameters = (KP, KI, KP_INNER, KI_INNER)
    state_prefixes = ("I", "I_inner")
    loop_spec = CascadeLoopSpec

    def __init__(self, sign: int, secondary: str, inner_sign: int, cv: str = "y", mv: str = "u",
                 secondary_gain: float = 0.0, secondary_disturbance_gains: dict | None = None) -> None:
        super().__init__(sign, cv, mv)
        if inner_sign not in (1, -1):
            raise ValueError(f"CascadeLaw.inner_sign: must be +1 or -1, got {inner_sign!r}")
        self.secondary, self.inner_sign, self.secondary_gain = secondary, int(inner_sign), float(secondary_gain)
        self.secondary_disturbance_gains = {str(k): float(v) for k, v in (secondary_disturbance_gains or {}).items()}

    @property
    def outer_sign(self) -> int:
        """The sign of d(cv)/d(secondary): the outer loop's direction."""
        return self.sign * self.inner_sign

    @property
    def measurement_inputs(self) -> tuple[str, ...]:
        return (self.secondary,)

    def casadi_step(self, gains, states, signals, dt):
        import casadi as ca

        outer, inner = states
        e = signals.r - signals.y
        r2 = (signals.measurement_nominals[self.secondary] + self.outer_sign * (gains["kp"] * e + gains["ki"] * outer)
              + self.secondary_gain * signals.feedforward)
        for name, gain in self.secondary_disturbance_gains.items():
            r2 = r2 + gain * (signals.disturbances[name] - signals.disturbance_nominals[name])
        e2 = r2 - signals.measurements[self.secondary]
        u = self.inner_sign * (gains["kp_inner"] * e2 + gains["ki_inner"] * inner)

        def next_state(de2):
            held = ca.if_else(de2 == e2, 1.0, 0.0)  # the anti-windup changed the inner integrand: hold both
            return [outer + dt * held * e, inner + dt * de2]

        return CasadiLawStep(u=u, integrand=e2, next_state=next_state, integrand_sign=self.inner_sign,
                             integrand_gains={"kp": gains["kp_inner"], "ki": gains["ki_inner"]})

    def _forms(self, gains, dt):
        """``(A, B_e, B_m, C, D_e, D_m)``: the law with inputs the outer error ``e`` and the measurement ``m``."""
        so, si = self.outer_sign, self.inner_sign
        kp, ki, kp2, ki2 = gains["kp"], gains["ki"], gains["kp_inner"], gains["ki_inner"]
        step = 1.0 if dt is None else dt
        identity = 0.0 if dt is None else 1.0
        A = np.array([[identity, 0.0], [step * so * ki, identity]])
        B_e, B_m = np.array([[step], [step * so * kp]]), np.array([[0.0], [-step]])
        C = np.array([[si * kp2 * so * ki, si * ki2]])
        D_e, D_m = np.array([[si * kp2 * so * kp]]), np.array([[-si * kp2]])
        return A, B_e, B_m, C, D_e, D_m

    def matrices(self, gains, dt):
        A, B_e, B_m, C, D_e, D_m = self._forms(gains, dt)
        return Matrices(A, np.hstack([B_e, -B_e, B_m]), C, np.hstack([D_e, -D_e, D_m]))

    def error_feedback(self, gains, dt, *, minimal=False):
        A, B_e, B_m, C, D_e, D_m = self._forms(gains, dt)
        B, D = np.hstack([B_e, -B_m]), np.hstack([D_e, -D_m])  # inputs e and -m
        keep = (0, 1)
        if minimal:
            # An integrator at zero gain has no effect on u (outer: nor on the inner one): leave it out.
            keep = tuple(k for k, gain in ((0, gains["ki"]), (1, gains["ki_inner"])) if gain > 0)
        rows = list(keep)
        return Matrices(A[np.ix_(rows, rows)], B[rows, :], C[:, rows], D, slots=keep)

    def describe(self, time_unit=""):
        return f"cascade: PI on {self.cv} sets the set-point of an inner PI on {self.secondary}"
