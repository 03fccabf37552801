"""Initial PID gains: SIMC PID for stable channels, and a pairing that mixes PID and PI loops.

Two rules, both in normalized coordinates and the model's time unit:

* :func:`simc_pid` (Skogestad, *J. Process Control* 13, 2003, the second-order-plus-dead-time rule):
  the channel's half-rule fit ``k e^{-θs} / ((τ1 s + 1)(τ2 s + 1))`` (the second time constant
  kept, half the third into ``τ2``, the rest into ``θ``) gives the series PID ``Kc = τ1 / (k (τc + θ))``,
  ``τI = min(τ1, 4 (τc + θ))``, ``τD = τ2``, converted to the parallel form the engine runs:
  ``Kp = Kc (1 + τD / τI)``, ``Ki = Kc / τI``, ``Kd = Kc τD``; derivative filter ``Tf = τD / N``.
* :func:`mixed_pid_gains`: where the decentralized PI rules cannot stabilize a pairing because some
  channels have two poles in the closed right half plane, the origin included (:mod:`autoctl.controller.structure`
  places those as PID), the
  other loops stay PI by the rules of :mod:`.pi_rules`, their ``τc`` scaled by
  :data:`~.pi_rules.DETUNE_FACTORS` until the sampled loop with every loop closed is stable.

Public API: :func:`stable_sopdt_fit`, :func:`simc_pid`, :func:`mixed_pid_gains`.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import DesignError
from .linear import LinearModel
from .pi_rules import DETUNE_FACTORS, MS_ACCEPT, channel_poles_zeros, fit_channel, goal_tau_c, rule_gains


def stable_sopdt_fit(lin: LinearModel, i: int, j: int, *, dt: float) -> tuple[float, float, float, float] | None:
    """``(k, τ1, τ2, θ)`` of a stable channel by Skogestad's half rule, or None (unstable, integrating
    or first order: no second time constant for the derivative)."""
    poles, zeros, g = channel_poles_zeros(lin, i, j)
    if poles.size < 2 or np.any(poles.real >= -1e-12 * max(1.0, float(np.max(np.abs(poles))))):
        return None
    taus = sorted((1.0 / abs(p) for p in poles), reverse=True)
    rhp_zero_time = sum(1.0 / abs(z) for z in zeros if np.isfinite(z) and z.real > 0 and abs(z) > 0)
    third = taus[2] if len(taus) > 2 else 0.0
    tau1, tau2 = taus[0], taus[1] + third / 2
    theta = third / 2 + sum(taus[3:]) + rhp_zero_time + dt / 2
    k = float(g(0.0).real)
    if k == 0 or not math.isfinite(k):
        return None
    return k, tau1, tau2, theta


def simc_pid(fit: tuple[float, float, float, float], tau_c: float, filter_n: float = 10.0) -> dict:
    """SIMC PID of a :func:`stable_sopdt_fit` at closed-loop time constant ``tau_c`` (module doc)."""
    k, tau1, tau2, theta = fit
    kc = tau1 / (abs(k) * (tau_c + theta))
    ti = min(tau1, 4.0 * (tau_c + theta))
    return {"sign": 1 if k > 0 else -1, "kp": kc * (1.0 + tau2 / ti), "ki": kc / ti, "kd": kc * tau2,
            "derivative_filter_s": tau2 / filter_n}


def mixed_pid_gains(lin: LinearModel, pairs, *, dt: float, cv_names, mv_names, refusal: DesignError,
                    settling_windows: dict | None = None) -> dict:
    """PID by pole placement on each channel with two unstable or integrating poles, PI by the rules on the others.

    Returns the :func:`~.pi_rules.auto_pi_gains` layout (loops gain ``kd``, ``derivative_filter_s``,
    ``structure`` and ``reason`` where PID), with ``method`` ``"pid_placement"`` (every loop PID) or
    ``"pid_placement+rules"``.

    Raises:
        DesignError: ``refusal`` (the PI rules' own) when no channel has two unstable or integrating poles; a
            placement's error; or, when no detuning of the PI loops gives a stable sampled loop with
            every loop closed, a message that names the loops.
    """
    from ..controller.structure import LoopStructure, loop_structure, pid_loop_gains
    from .robustness import PILoop, analyze_robustness, pid_loop_score

    windows = settling_windows or {}
    choices = [loop_structure(p["cv"], p["mv"], lin, cv_names.index(p["cv"]), mv_names.index(p["mv"])) for p in pairs]
    if all(c.structure == "pi" for c in choices):
        # The PI rules were refused and no channel needs PID by its pole count: before refusing, PID is
        # tried on the channels with an unstable pole (an unstable pole with lags can need the
        # derivative's phase lead too); the placement's score checks each on the sampled loop.
        choices = [LoopStructure(c.cv, c.mv, "pid", f"channel {c.mv}->{c.cv} has an unstable pole and no "
                                 "decentralized PI stabilizes the loop: PID tried", c.unstable_poles, c.origin_poles)
                   if c.unstable_poles else c for c in choices]
    designed: list[dict] = []
    for p, choice in zip(pairs, choices):
        i, j = cv_names.index(p["cv"]), mv_names.index(p["mv"])
        if choice.structure == "pi":
            model = fit_channel(lin, i, j, dt=dt)
            designed.append({"cv": p["cv"], "mv": p["mv"], "i": i, "j": j, "model": model,
                             "tau_c": goal_tau_c(model, dt, windows.get(p["cv"])), "structure": "pi"})
            continue
        reason = choice.reason.replace("derivative action is needed", "PID by pole placement")
        try:
            g = pid_loop_gains(choice, lin, cv_names, mv_names, dt, (windows.get(p["cv"]) or (None, None))[1],
                               score=pid_loop_score(lin, i, j, dt))
        except DesignError as exc:
            raise DesignError(f"{refusal} PID was tried too: {exc}") from None
        designed.append({"cv": p["cv"], "mv": p["mv"], "i": i, "j": j, "structure": "pid", "reason": reason,
                         "sign": g["sign"], "kp": g["kp"], "ki": g["ki"], "kd": g["kd"],
                         "derivative_filter_s": g["derivative_filter_s"], "tau_c": 1.0 / g["w"],
                         "model": {"kind": "integrating_second_order" if choice.origin_poles else
                                   "unstable_second_order"}})
    if all(d["structure"] == "pi" for d in designed):
        raise refusal
    tried, best = [], None
    for factor in DETUNE_FACTORS if any(d["structure"] == "pi" for d in designed) else (None,):
        loops = []
        for d in designed:
            if d["structure"] == "pi":
                kp, ki = rule_gains(d["model"], d["tau_c"] * factor)
                loops.append(PILoop(cv_index=d["i"], mv_index=d["j"], sign=d["model"].sign, kp=kp, ki=ki,
                                    name=f"{d['cv']}<-{d['mv']}"))
            else:
                loops.append(PILoop(cv_index=d["i"], mv_index=d["j"], sign=d["sign"], kp=d["kp"], ki=d["ki"],
                                    kd=d["kd"], derivative_filter_s=d["derivative_filter_s"],
                                    name=f"{d['cv']}<-{d['mv']}"))
        result = analyze_robustness(lin, loops, sample_time_s=dt, mimo=False)
        peak = max(m.sensitivity_peak for m in result.loops) if result.stable else math.inf
        tried.append({"method": "pid_placement+rules", "factor": factor, "stable": bool(result.stable),
                      "max_ms": float(peak)})
        if result.stable and (best is None or peak < best[0]):
            best = (peak, factor, loops, result)
        if result.stable and peak <= MS_ACCEPT:
            break
    if best is None:
        names = ", ".join(f"{d['cv']}<-{d['mv']} ({d['structure'].upper()})" for d in designed)
        raise DesignError(f"{refusal}. With PID on the channels that have two unstable or integrating poles, no detuning of the PI "
                          f"loops ({min(DETUNE_FACTORS)}..{max(DETUNE_FACTORS)} x tau_c) gives a stable sampled loop "
                          f"with every loop closed ({names}); consider another pairing, a shorter control interval "
                          "(dt_control_s), or give the controller spec's gains yourself.")
    peak, factor, loops, result = best
    out = []
    for d, lp, margins in zip(designed, loops, result.loops):
        row = {"cv": d["cv"], "mv": d["mv"], "sign": lp.sign, "kp": lp.kp, "ki": lp.ki,
               "ms": float(margins.sensitivity_peak), "structure": d["structure"]}
        if d["structure"] == "pid":
            row.update(kd=lp.kd, derivative_filter_s=lp.derivative_filter_s, tau_c=d["tau_c"], model=d["model"],
                       reason=d["reason"])
        else:
            row.update(tau_c=d["tau_c"] * factor, model=d["model"].as_dict(),
                       reason="PI by the rules (the channel has fewer than two unstable or integrating poles)")
        out.append(row)
    method = "pid_placement" if all(d["structure"] == "pid" for d in designed) else "pid_placement+rules"
    return {"method": method, "loops": out, "detune_factor": factor,
            "closed_loop": {"stable": True, "verdict": result.verdict}, "tried": tried}
