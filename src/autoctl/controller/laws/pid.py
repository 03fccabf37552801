"""The ISA PID law with a filtered derivative and set-point weights ``b``, ``c``::

    v      = y - c * r                       # what the derivative acts on (minus)
    r_b    = r_nom + b * (r - r_nom)         # r_nom: the CV's nominal (normalized)
    u      = sign * (Kp * (r_b - y) + Ki * I - Kd * (v - F) / Tf)
    I     += dt * (r - y)                    # the full error (anti-windup may modify it)
    F     += (1 - exp(-dt / Tf)) * (v - F)   # the derivative filter, starts at the first v

which is exactly the zero-order-hold equivalent of ``Kd s / (Tf s + 1)`` acting on ``c r - y``.
``b`` weighs set-point moves away from the nominal (no proportional offset at the operating point,
whatever ``b``); ``c = 0`` puts the derivative on the measurement (no kick on a set-point step).
The weights change the set-point response only, never the loop gain, the margins or the steady
state. ``Kd`` is in normalized MV x model time unit per normalized CV; ``Tf`` in the model's time unit.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field

from .base import CasadiLawStep, ControlLaw, LawParameter, LoopSpec, Matrices
from .pi import KI, KP

KD = LawParameter("kd", "Kd", "normalized MV x model time unit per normalized CV", box_factors="kp",
                  log_scale=True)


class PIDLoopSpec(LoopSpec):
    """A PID loop of a controller spec: the derivative filter and the ISA set-point weights."""

    structure: Literal["pid"] = "pid"
    derivative_filter_s: float = Field(gt=0, description="the derivative filter's time constant Tf (model time "
                                                         "unit), e.g. Td / 10 with Td = Kd / Kp")
    setpoint_weight_b: float = Field(default=1.0, ge=0, le=1, description="proportional set-point weight b")
    setpoint_weight_c: float = Field(default=0.0, ge=0, le=1,
                                     description="derivative set-point weight c (0: derivative on the measurement)")

    def law(self) -> "PIDLaw":
        return PIDLaw(self.sign, self.derivative_filter_s, self.setpoint_weight_b, self.setpoint_weight_c,
                      cv=self.cv, mv=self.mv)


class PIDLaw(ControlLaw):
    """ISA PID with derivative filter ``Tf`` and set-point weights (see the module docstring)."""

    structure = "pid"
    parameters = (KP, KI, KD)
    state_prefixes = ("I", "F")
    starts_from_measurement = True
    loop_spec = PIDLoopSpec

    def __init__(self, sign: int, derivative_filter_s: float, setpoint_weight_b: float = 1.0,
                 setpoint_weight_c: float = 0.0, cv: str = "y", mv: str = "u") -> None:
        super().__init__(sign, cv, mv)
        if not (math.isfinite(derivative_filter_s) and derivative_filter_s > 0):
            raise ValueError(f"PIDLaw.derivative_filter_s: must be > 0, got {derivative_filter_s!r}")
        self.derivative_filter_s = float(derivative_filter_s)
        self.setpoint_weight_b, self.setpoint_weight_c = float(setpoint_weight_b), float(setpoint_weight_c)

    def initial_state(self, y0, r0):
        # The filter starts at the first v = y - c r: the derivative term starts at zero.
        return [0.0, y0 - self.setpoint_weight_c * r0]

    def casadi_step(self, gains, states, signals, dt):
        y, r = signals.y, signals.r
        kp, ki, kd = gains["kp"], gains["ki"], gains["kd"]
        integrator, f = states
        tf = self.derivative_filter_s
        e = r - y
        v = y - self.setpoint_weight_c * r
        r_b = signals.r_nominal + self.setpoint_weight_b * (r - signals.r_nominal)
        u = self.sign * (kp * (r_b - y) + ki * integrator - kd * (v - f) / tf)
        f_next = f + (1.0 - np.exp(-dt / tf)) * (v - f)
        return CasadiLawStep(u=u, integrand=e, next_state=lambda de: [integrator + dt * de, f_next])

    def matrices(self, gains, dt):
        s, kp, ki = self.sign, gains["kp"], gains["ki"]
        tf, b_w, c_w = self.derivative_filter_s, self.setpoint_weight_b, self.setpoint_weight_c
        kd_tf = gains["kd"] / tf
        C = np.array([[s * ki, s * kd_tf]])
        D = np.array([[s * (kp * b_w + kd_tf * c_w), -s * (kp + kd_tf)]])
        if dt is None:
            return Matrices(A=np.diag([0.0, -1.0 / tf]), B=np.array([[1.0, -1.0], [-c_w / tf, 1.0 / tf]]), C=C, D=D)
        alpha = 1.0 - math.exp(-dt / tf)
        return Matrices(A=np.diag([1.0, 1.0 - alpha]), B=np.array([[dt, -dt], [-alpha * c_w, alpha]]), C=C, D=D)

    def error_feedback(self, gains, dt, *, minimal=False):
        # States [I, w], w tracking e (w' = (e - w) / Tf): the derivative term is sign Kd (e - w) / Tf.
        s, kp, ki, tf = self.sign, gains["kp"], gains["ki"], self.derivative_filter_s
        a, b = self._zoh_filter(tf, dt)
        gain = s * gains["kd"] / tf
        keep_integrator = not minimal or ki > 0
        A = np.diag([0.0 if dt is None else 1.0, a])
        B = np.array([[1.0 if dt is None else dt], [b]])
        C = np.array([[s * ki, -gain]])
        D = np.array([[s * kp + gain]])
        if not keep_integrator:
            return Matrices(A[1:, 1:], B[1:], C[:, 1:], D, slots=(1,))
        return Matrices(A, B, C, D)

    def describe(self, time_unit=""):
        unit = f" {time_unit}" if time_unit else ""
        return (f"PID (Tf {self.derivative_filter_s:.4g}{unit}, b {self.setpoint_weight_b:.3g}, "
                f"c {self.setpoint_weight_c:.3g})")
