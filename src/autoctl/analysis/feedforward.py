"""When a measured disturbance needs a dynamic (lead-lag) feedforward, and its settings.

The static feedforward (steady-state inversion, ``ctx.static_feedforward``) is exact only where the
disturbance and the MV move the CV on the same time scale. With first-order channels
``G_u = k_u / (τ_u s + 1)`` (MV to CV) and ``G_d = k_d / (τ_d s + 1)`` (disturbance to CV) the ideal
feedforward is ``-G_d / G_u = -(k_d / k_u) (τ_u s + 1) / (τ_d s + 1)``: a lead-lag
(:mod:`autoctl.controller.laws.pi_leadlag`) with ``T_lead = τ_u``, ``T_lag = τ_d``. Where the two time
constants differ by :data:`LEADLAG_TIME_RATIO` or more, a static inversion arrives a time constant
late (disturbance faster) or kicks the CV the other way first (disturbance slower), and the lead-lag
is chosen instead. Both channels are read from the linearization
(:func:`autoctl.analysis.pi_rules.fit_channel`: the dominant lag, half the second one added); a
channel that integrates or is unstable keeps the static rule (its inversion has no lead-lag form).

Public API: :func:`leadlag_feedforward`.
"""

from __future__ import annotations

import math

from .linear import LinearModel
from .pi_rules import fit_channel

#: A lead-lag is chosen where ``τ_u / τ_d`` or ``τ_d / τ_u`` is at least this.
LEADLAG_TIME_RATIO = 2.0


def leadlag_feedforward(lin: LinearModel, cv: int, mv: int, disturbance: int, *, dt: float) -> dict:
    """Whether disturbance ``disturbance`` (index into ``lin.Bd``'s columns) needs a lead-lag on the
    loop of CV ``cv`` and MV ``mv``, and its settings.

    Returns ``{"chosen": bool, "reason": str}``, and where chosen also ``"feedforward_sign"``,
    ``"lead_time_s"`` (τ_u), ``"lag_time_s"`` (τ_d) and ``"kff"`` (``|k_d / k_u|``), in the model's
    time unit and normalized coordinates.
    """
    u = fit_channel(lin, cv, mv, dt=dt)
    d_only = LinearModel(lin.A, lin.Bd[:, [disturbance]], lin.Bd[:, :0], lin.C, lin.Dd[:, [disturbance]],
                         lin.Dd[:, :0])
    d = fit_channel(d_only, cv, 0, dt=dt)
    if u.kind != "first_order" or d.kind != "first_order":
        return {"chosen": False, "reason": f"the {'MV' if u.kind != 'first_order' else 'disturbance'} channel is "
                f"{(u if u.kind != 'first_order' else d).kind.replace('_', ' ')}: static feedforward"}
    if not (u.gain and d.gain and math.isfinite(u.gain) and math.isfinite(d.gain)):
        return {"chosen": False, "reason": "a zero steady-state gain: nothing to invert"}
    ratio = u.time_constant / d.time_constant
    if 1.0 / LEADLAG_TIME_RATIO < ratio < LEADLAG_TIME_RATIO:
        return {"chosen": False, "reason": f"the disturbance (τ {d.time_constant:.4g}) and the MV (τ "
                f"{u.time_constant:.4g}) act on one time scale: static feedforward"}
    return {"chosen": True, "feedforward_sign": -1 if d.gain / u.gain > 0 else 1,
            "lead_time_s": float(u.time_constant), "lag_time_s": float(d.time_constant),
            "kff": float(abs(d.gain / u.gain)),
            "reason": (f"the disturbance moves the CV {'faster' if ratio > 1 else 'slower'} than the MV does: τ "
                       f"{d.time_constant:.4g} against {u.time_constant:.4g}, ratio {max(ratio, 1 / ratio):.3g} >= "
                       f"{LEADLAG_TIME_RATIO:g}; T_lead = τ_u, T_lag = τ_d")}
