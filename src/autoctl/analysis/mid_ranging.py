"""The mid-ranging rule: when a CV with a fast, short-ranged MV and a slow MV with the range gets
valve-position control (:mod:`autoctl.controller.valve_position`), and the VPC's initial gains.

For a loop's CV and a spare MV that also moves it, each channel's low-order fit
(:func:`autoctl.analysis.pi_rules.fit_channel`: gain ``k``, lag ``tau``, effective dead time
``theta``) gives

* its **speed**: SIMC's tightest closed-loop time constant is ``tau_c = max(theta, 4 dt)``
  (:func:`~autoctl.analysis.pi_rules.initial_tau_c`), so the MV with the smaller one is the fast MV;
* its **authority**: the CV range it covers at steady state over its whole range,
  ``|k| (u_max - u_min)`` (normalized).

Mid-ranging is chosen where the fast MV is at least ``SPEED_RATIO`` times faster (a loop on it
settles at least that much sooner than one on the slow MV: worth a second loop) and covers at most
``1 / AUTHORITY_RATIO`` of the slow MV's range (so it is a poor long-term handle: alone, a
disturbance or set-point change of the slow MV's size saturates it). Both ratios are 2: below that
a single loop on either MV loses little. Only stable, self-regulating channels (first-order fits)
qualify; an integrating or unstable channel has no steady-state resting position to return to.

The VPC's channel, with the fast loop holding the CV, is the slow MV to the fast MV's command:
``-G_s(s) / G_f(s)``, steady-state gain ``k_v = -k_s / k_f``; its lags are the slow channel's lags
that the fast channel does not share (the common dominant lag, the tank or the process itself,
cancels), half-rule folded as in :func:`~autoctl.analysis.pi_rules.fit_channel`. The VPC is SIMC PI
on that model with ``tau_c_v = max(theta_v, VPC_SLOWDOWN * tau_c_fast)``: at least
``VPC_SLOWDOWN`` (5) times slower than the fast loop, the usual separation of an outer loop from its
inner loop (Skogestad & Postlethwaite, *Multivariable Feedback Control*, 2nd ed., sec. 10.6), so
the VPC never fights the fast loop.

Public API: :func:`choose_mid_ranging`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .linear import LinearModel
from .pi_rules import channel_poles_zeros, fit_channel, initial_tau_c

__all__ = ["AUTHORITY_RATIO", "SPEED_RATIO", "VPC_SLOWDOWN", "choose_mid_ranging"]

SPEED_RATIO = 2.0
AUTHORITY_RATIO = 2.0
VPC_SLOWDOWN = 5.0


def _lags(lin: LinearModel, i: int, j: int) -> list[float]:
    poles, _, _ = channel_poles_zeros(lin, i, j)
    return sorted((1.0 / abs(p) for p in poles if abs(p) > 0), reverse=True)


def _unshared(slow: list[float], fast: list[float], rel: float = 1e-6) -> list[float]:
    """The slow channel's lags not among the fast channel's (each fast lag cancels one slow lag)."""
    left = list(slow)
    for tau in fast:
        match = next((k for k, t in enumerate(left) if abs(t - tau) <= rel * max(t, tau)), None)
        if match is not None:
            left.pop(match)
    return left


def choose_mid_ranging(lin: LinearModel, pairs: Sequence[dict], cv_names: Sequence[str], mv_names: Sequence[str],
                       mv_bounds_n: tuple[Sequence[float], Sequence[float]], *, dt: float, force: bool = False) -> dict:
    """Whether a loop of ``pairs`` (``[{"cv", "mv"}]``) should get valve-position control of a spare MV.

    Returns ``{"chosen", "reason", "pairs", "valve_position", "gains", "candidates"}``: ``pairs`` the
    pairing to use (the CV re-paired with its fast MV where mid-ranging is chosen), ``valve_position``
    the spec's entry (None when not chosen), ``gains`` the VPC's ``{"kp", "ki"}``, ``candidates`` the
    figures of every (CV, fast, slow) triple looked at. ``force``: choose the best-qualifying triple
    even where the ratios are not met (still only stable, self-regulating channels).
    """
    cv_names, mv_names = list(cv_names), list(mv_names)
    lower, upper = (np.asarray(b, float) for b in mv_bounds_n)
    used = {p["mv"] for p in pairs}
    spare = [m for m in mv_names if m not in used]
    candidates = []
    for index, pair in enumerate(pairs):
        i = cv_names.index(pair["cv"])
        for other in spare:
            fits = {m: fit_channel(lin, i, mv_names.index(m), dt=dt) for m in (pair["mv"], other)}
            if any(f.kind != "first_order" or f.gain == 0 or not np.isfinite(f.gain) for f in fits.values()):
                continue
            speed = {m: initial_tau_c(f, dt) for m, f in fits.items()}
            fast, slow = sorted(fits, key=lambda m: (speed[m], m != pair["mv"]))
            authority = {m: abs(fits[m].gain) * float(upper[mv_names.index(m)] - lower[mv_names.index(m)])
                         for m in fits}
            candidates.append({"loop": index, "cv": pair["cv"], "fast_mv": fast, "slow_mv": slow,
                               "speed_ratio": speed[slow] / speed[fast], "authority_ratio": authority[slow] / authority[fast],
                               "tau_c_fast": speed[fast], "fits": {m: f.as_dict() for m, f in fits.items()}})
    if not candidates:
        return {"chosen": False, "reason": "no loop's CV is moved by a spare MV through a stable, self-regulating channel",
                "pairs": [dict(p) for p in pairs], "valve_position": None, "gains": None, "candidates": []}
    qualifies = [c for c in candidates if c["speed_ratio"] >= SPEED_RATIO and c["authority_ratio"] >= AUTHORITY_RATIO]
    pool = qualifies or (candidates if force else [])
    if not pool:
        best = max(candidates, key=lambda c: min(c["speed_ratio"], c["authority_ratio"]))
        return {"chosen": False, "pairs": [dict(p) for p in pairs], "valve_position": None, "gains": None,
                "candidates": candidates,
                "reason": (f"{best['cv']}: {best['fast_mv']} is {best['speed_ratio']:.3g}x faster than {best['slow_mv']} "
                           f"and {best['slow_mv']} covers {best['authority_ratio']:.3g}x its range; mid-ranging needs "
                           f">= {SPEED_RATIO:g}x both")}
    pick = max(pool, key=lambda c: min(c["speed_ratio"], c["authority_ratio"]))
    i = cv_names.index(pick["cv"])
    fast_j, slow_j = mv_names.index(pick["fast_mv"]), mv_names.index(pick["slow_mv"])
    k_f, k_s = pick["fits"][pick["fast_mv"]]["gain"], pick["fits"][pick["slow_mv"]]["gain"]
    sign = -int(np.sign(k_f)) * int(np.sign(k_s))
    taus = _unshared(_lags(lin, i, slow_j), _lags(lin, i, fast_j)) or [dt]
    tau_v = taus[0] + (taus[1] / 2 if len(taus) > 1 else 0.0)
    theta_v = (taus[1] / 2 if len(taus) > 1 else 0.0) + sum(taus[2:]) + dt / 2
    tau_c_v = max(theta_v, VPC_SLOWDOWN * pick["tau_c_fast"])
    k_v = abs(k_s / k_f)
    kp = tau_v / (k_v * (tau_c_v + theta_v))
    ki = kp / min(tau_v, 4.0 * (tau_c_v + theta_v))
    new_pairs = [dict(p) for p in pairs]
    new_pairs[pick["loop"]]["mv"] = pick["fast_mv"]
    reason = (f"{pick['cv']}: {pick['fast_mv']} is {pick['speed_ratio']:.3g}x faster (SIMC tau_c) but "
              f"{pick['slow_mv']} covers {pick['authority_ratio']:.3g}x its range; the loop moves {pick['fast_mv']}, "
              f"a VPC (tau_c {tau_c_v:.3g}) moves {pick['slow_mv']} until {pick['fast_mv']} is back at its nominal"
              + ("" if pick in qualifies else " (forced)"))
    return {"chosen": True, "reason": reason, "pairs": new_pairs, "candidates": candidates,
            "gains": {"kp": float(kp), "ki": float(ki)},
            "valve_position": {"kind": "valve_position", "fast_mv": pick["fast_mv"], "slow_mv": pick["slow_mv"],
                               "sign": sign, "description": reason}}
