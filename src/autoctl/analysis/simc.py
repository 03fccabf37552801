"""SIMC PI tuning (Skogestad, J. Process Control 13, 2003) from held-step probe responses.

Each paired loop's open-loop response (normalized CV per unit normalized MV) is fitted with either

* an integrating model ``k' e^{-θs} / s`` (the response is still ramping at the end of the window):
  ``k'`` is the final slope, ``θ`` the intercept of the ramp asymptote with zero; or
* a first-order model ``k e^{-θs} / (τ s + 1)``: ``k`` the final gain, ``θ`` the time to leave 2 %
  of the final change, ``τ`` the time to 63 % minus ``θ``.

The SIMC rules then give ``Kc`` and ``τI`` (``Ki = Kc / τI``). The closed-loop time constant ``τc``
defaults to ``max(θ, 4 Δt_c)`` for integrating and ``max(θ, 4 Δt_c, τ/3)`` for first-order loops:
the plants here have almost no dead time, where SIMC's "tight" choice ``τc = θ`` would ask for a
closed loop faster than the control interval can deliver, and ``τ/3`` keeps strongly interacting
plants (RGA diagonal > 1) robust.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FirstOrderFit:
    kind: str  # "first_order" or "integrating"
    gain: float  # k (per unit MV) or k' (per unit MV per second)
    time_constant_s: float | None
    dead_time_s: float


def fit_step_response(t: np.ndarray, y: np.ndarray, step: float, *, integrating: bool, dt_s: float) -> FirstOrderFit:
    """Fit the response ``y(t) - y(0)`` to a unit-normalized step of size ``step`` (see module doc)."""
    t = np.asarray(t, float)
    dy = (np.asarray(y, float) - y[0]) / step
    if integrating:
        n = len(t)
        tail = slice(int(0.7 * n), n)
        slope = float(np.polyfit(t[tail], dy[tail], 1)[0])
        theta = max(float(t[-1] - dy[-1] / slope) if slope != 0 else 0.0, dt_s / 2)
        return FirstOrderFit("integrating", slope, None, theta)
    final = float(dy[-1])
    moved = np.abs(dy) >= 0.02 * abs(final)
    theta = max(float(t[np.argmax(moved)]), dt_s / 2)
    t63 = float(t[np.argmax(np.abs(dy) >= 0.632 * abs(final))])
    tau = max(t63 - theta, dt_s)
    return FirstOrderFit("first_order", final, tau, theta)


def simc_pi(fit: FirstOrderFit, *, dt_control_s: float, tau_c_s: float | None = None) -> dict:
    """SIMC PI gains for ``fit``; returns ``{"kp", "ki", "tau_c_s", "tau_i_s"}`` (gains as magnitudes)."""
    k, theta = abs(fit.gain), fit.dead_time_s
    if fit.kind == "integrating":
        tc = tau_c_s if tau_c_s is not None else max(theta, 4 * dt_control_s)
        kc = 1.0 / (k * (tc + theta))
        ti = 4.0 * (tc + theta)
    else:
        tau = fit.time_constant_s
        tc = tau_c_s if tau_c_s is not None else max(theta, 4 * dt_control_s, tau / 3)
        kc = tau / (k * (tc + theta))
        ti = min(tau, 4.0 * (tc + theta))
    return {"kp": float(kc), "ki": float(kc / ti), "tau_c_s": float(tc), "tau_i_s": float(ti)}
