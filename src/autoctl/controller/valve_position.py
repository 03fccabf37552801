"""Valve-position (mid-ranging) control of a spare MV: a spec-level structure, like the decoupler.

A plant may have two MVs acting on one CV: a *fast* one that is a poor long-term handle (a small
range, or costly to hold away from its resting value: a trim valve, a bypass, an electric heater)
and a *slow* one with the range (a main steam or flow valve). Mid-ranging (valve-position control,
Shinskey, *Process Control Systems*, 4th ed., 1996, sec. 8; Allison & Isaksson, J. Process Control
8 (1998) 469-474) keeps both:

* the CV's own loop (any law of :mod:`autoctl.controller.laws`) moves the fast MV, as a
  decentralized loop would;
* a slow valve-position controller (VPC) moves the slow MV so that the fast MV returns to its
  resting value ``r_v`` (normalized) in steady state::

      e_v      = r_v - clip(u_cmd[fast])                  (the fast MV's position: its command, clipped)
      u[slow]  = u_ff[slow] + sign_v * (Kp_v * e_v + Ki_v * I_v),   I_v += dt * e_v

  the PI law of :mod:`autoctl.controller.laws.pi` (one home for its arithmetic) with ``y`` the fast
  MV's position and ``r = r_v``; ``Kp_v`` may be absent (integral-only VPC, ``Kp_v = 0``). The
  position, not the unclipped command: a command past a limit is a number no valve reaches, and a
  tight fast loop's is many times the MV's range, which drove the VPC into a limit cycle on the trim
  heater (J 0.097 with the rule's initial gains, against 0.0489 for the fast loop alone). In the
  linear range both are the same, so the analyses are unchanged.

The VPC's sign is ``-sign(g_fast) * sign(g_slow)`` (:func:`vpc_sign`): the fast loop holds the CV, so
a step ``du_s`` of the slow MV moves the fast MV by ``-(g_s / g_f) du_s`` at steady state; the VPC
sees that channel, whose gain sign is ``-sign(g_f) sign(g_s)``.

The VPC's gains are entries of the spec's parameter vector whose ``loop`` is ``len(spec.loops)`` (the
place after the CV loops), so the tuner's box, the θ layout and the evidence take them like any gain;
its integrator is the last controller state (``I_vp_<slow mv>``). Anti-windup: the spec's scheme,
applied to the VPC as to a loop on the slow MV (clamping freezes ``I_v`` while the slow MV is
saturated and ``e_v`` pushes it further; back-calculation bleeds it by the slow MV's excess).

Linear analysis: in deviations ``e_v = -v_fast`` (the fast loop's output), so the combined controller
from the CVs' errors to the MVs is the decentralized ``K`` with the VPC in series after the fast row
(:func:`with_valve_position`, one extra state).

Public API: :class:`ValvePositionControl`, :func:`vpc_sign`, :func:`with_valve_position`.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from .laws import Matrices, PILaw


class ValvePositionControl(BaseModel):
    """The mid-ranging structure of a controller spec (see the module docstring)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["valve_position"] = "valve_position"
    fast_mv: str = Field(description="the MV of the CV loop that acts fast (it must be a loop's MV)")
    slow_mv: str = Field(description="the spare MV with the range, moved by the VPC (no loop of its own)")
    sign: Literal[1, -1] = Field(description="the VPC's sign: -sign(g_fast) * sign(g_slow) (vpc_sign)")
    resting_value_n: float | None = Field(
        default=None, description="the fast MV's resting value (the VPC's set-point), normalized; "
                                  "None: the fast MV's nominal")
    description: str = Field(default="", description="why mid-ranging was chosen (for the report)")

    def law(self) -> PILaw:
        """The VPC's law: PI from the fast MV's command (``y``) and resting value (``r``) to the slow MV."""
        return PILaw(self.sign, cv=f"vp_{self.slow_mv}", mv=self.slow_mv)

    @property
    def state_name(self) -> str:
        return f"I_vp_{self.slow_mv}"

    def describe(self) -> str:
        rest = "its nominal" if self.resting_value_n is None else f"{self.resting_value_n:.4g} (normalized)"
        return (f"valve-position control: {self.slow_mv} returns {self.fast_mv} to {rest}"
                + (f" ({self.description})" if self.description else ""))


def vpc_sign(sign_fast: int, sign_slow: int) -> int:
    """The VPC's sign from the signs of the two MVs' steady-state gains on the CV (module docstring)."""
    return -int(np.sign(sign_fast)) * int(np.sign(sign_slow))


def with_valve_position(K: Matrices, vpc: Matrices, fast: int, slow: int) -> Matrices:
    """The combined controller (error in, MVs out) of a decentralized ``K`` (``decentralized_feedback``)
    and the VPC's error feedback ``vpc`` (a PI law's :meth:`~autoctl.controller.laws.ControlLaw.error_feedback`,
    same sampling): ``e_v = -(K.C[fast] z + K.D[fast] e)``, ``u[slow] = vpc.C z_v + vpc.D e_v``; the
    VPC's states after ``K``'s. ``slow`` must be a row of ``K`` that no loop drives."""
    if np.any(K.C[slow] != 0) or np.any(K.D[slow] != 0):
        raise ValueError(f"with_valve_position: MV {slow} is driven by a loop of K; the VPC needs a spare MV")
    n, m = K.A.shape[0], vpc.A.shape[0]
    cf, df = K.C[fast:fast + 1], K.D[fast:fast + 1]
    A = np.block([[K.A, np.zeros((n, m))], [-vpc.B @ cf, vpc.A]])
    B = np.vstack([K.B, -vpc.B @ df])
    C = np.hstack([K.C, np.zeros((K.C.shape[0], m))])
    C[slow] = np.hstack([-vpc.D @ cf, vpc.C])[0]
    D = K.D.copy()
    D[slow] = (-vpc.D @ df)[0]
    return Matrices(A, B, C, D)
