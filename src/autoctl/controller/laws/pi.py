"""The PI law (the paper's controller), in normalized coordinates::

    e     = r - y
    u     = sign * (Kp * e + Ki * I)
    I    += dt * e          (the engine's anti-windup may modify the integrand)

``Kp`` dimensionless (normalized MV per normalized CV), ``Ki`` in 1 / model time unit, ``I`` in
normalized error x model time unit; ``sign`` is the sign of the loop's steady-state gain.
Sampled: ``C(z) = Kp + Ki dt / (z - 1)``; continuous: ``C(s) = Kp + Ki / s``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from .base import CasadiLawStep, ControlLaw, LawParameter, LoopSpec, Matrices

KP = LawParameter("kp", "Kp", "normalized MV per normalized CV", box_factors="kp", log_scale=False)
KI = LawParameter("ki", "Ki", "1 / model time unit", box_factors="ki", log_scale=True)


class PILoopSpec(LoopSpec):
    """A PI loop of a controller spec (no settings beyond the pair and its sign)."""

    structure: Literal["pi"] = "pi"

    def law(self) -> "PILaw":
        return PILaw(self.sign, cv=self.cv, mv=self.mv)


class PILaw(ControlLaw):
    """Proportional-integral control of one loop (see the module docstring)."""

    structure = "pi"
    parameters = (KP, KI)
    state_prefixes = ("I",)
    loop_spec = PILoopSpec

    def casadi_step(self, gains, states, signals, dt):
        y, r = signals.y, signals.r
        kp, ki = gains["kp"], gains["ki"]
        (integrator,) = states
        e = r - y
        return CasadiLawStep(u=self.sign * (kp * e + ki * integrator), integrand=e,
                             next_state=lambda de: [integrator + dt * de])

    def matrices(self, gains, dt):
        s, kp, ki = self.sign, gains["kp"], gains["ki"]
        step = 1.0 if dt is None else dt
        return Matrices(A=np.array([[0.0 if dt is None else 1.0]]), B=np.array([[step, -step]]),
                        C=np.array([[s * ki]]), D=np.array([[s * kp, -s * kp]]))

    def error_feedback(self, gains, dt, *, minimal=False):
        s, kp, ki = self.sign, gains["kp"], gains["ki"]
        if minimal and not ki > 0:
            return Matrices(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[s * kp]]), slots=())
        return Matrices(A=np.array([[0.0 if dt is None else 1.0]]), B=np.array([[1.0 if dt is None else dt]]),
                        C=np.array([[s * ki]]), D=np.array([[s * kp]]))

    def sampled_response(self, gains, z, dt: float):
        """``sign * (Kp + Ki dt / (z - 1))`` at the points ``z`` (complex array)."""
        return self.sign * (gains["kp"] + gains["ki"] * dt / (z - 1.0))
