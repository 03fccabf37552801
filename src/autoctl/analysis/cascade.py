"""The cascade rule: when a loop gets an inner loop on a secondary measurement
(:mod:`autoctl.controller.laws.cascade`), and the two loops' initial gains, inner first.

For a loop's CV ``y``, its MV ``u`` and a secondary measurement ``m`` of the plant
(``PlantContract.measurements``), each channel's speed is its *ultimate frequency*: where the sampled
channel (zero-order hold and the one-interval measurement delay, as the engine runs it,
:func:`autoctl.analysis.loop_design.closed_channel`) first lags 180 degrees, the limit of any
loop closed on it (the Nyquist frequency where it never does). A low-order fit would not serve: the
inner channel of a jacket or a flow holds the slow process modes too, nearly cancelled by zeros,
and a fit by its slowest lag would call it as slow as the outer one. A cascade is chosen where

* the inner channel's ultimate frequency is at least ``SPEED_RATIO`` (3) times the outer one's: the
  inner loop then settles before the outer loop has moved, the separation a cascade needs (Seborg,
  Edgar, Mellichamp & Doyle, *Process Dynamics and Control*, 4th ed., sec. 16.1: the secondary loop
  should respond at least three times faster than the primary); and
* a disturbance of the plant moves ``m`` at steady state by at least ``DISTURBANCE_SHARE`` of its
  largest effect on ``y`` (normalized units): the inner loop has something to correct before ``y``
  sees it, which is what a cascade is for (sec. 16.1: "disturbances in the secondary loop are
  corrected before they affect the primary output").

The gains are designed inner first, each by the Ms-constrained PI
(:func:`autoctl.analysis.loop_design.ms_constrained_pi`, the largest integral gain within an Ms bound;
it needs no low-order model): the inner PI on ``u -> m`` within the rules' tighter bound
(``MS_DESIGN_BOUNDS[1]``, 1.4), because the margins read at the MV hold the inner loop and the outer one
together, and the outer loop needs room inside the requirements' ``Ms <= 2`` on top of it; then the
outer PI on the inner loop's set-point to ``y`` with the inner loop closed (the sampled loop of
:func:`autoctl.analysis.loop_stability.sampled_loop`) within ``MS_DESIGN_BOUNDS[0]`` (1.6), its
proportional gain bounded so that the MV's move on the scenario's set-point step (``Kp_inner Kp
step``) stays inside the MV's room: the inner loop is fast enough that the linear margins alone would
allow an outer loop that saturates the MV on every step. Both are halved together until the sampled
closed loop with every loop closed is stable (the loops that stay PI keep the rules' gains).

Public API: :func:`choose_cascade`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .linear import LinearModel
from .loop_design import closed_channel

__all__ = ["DISTURBANCE_SHARE", "SPEED_RATIO", "choose_cascade"]

SPEED_RATIO = 3.0
DISTURBANCE_SHARE = 0.1
#: Halvings of both loops' gains tried before the cascade is given up as not stabilizable.
MAX_DETUNES = 8


def choose_cascade(lin: LinearModel, pairs: Sequence[dict], cv_names: Sequence[str], mv_names: Sequence[str],
                   measurement_names: Sequence[str], other_gains: Sequence[dict], *, dt: float,
                   slow_time: float | None = None, mv_room: Sequence[float] | None = None, step_n: float = 0.1,
                   force: bool = False) -> dict:
    """Whether a loop of ``pairs`` (``[{"cv", "mv"}]``) should get an inner loop on a secondary measurement.

    ``other_gains``: each loop's initial PI ``{"sign", "kp", "ki"}`` (the rules' design), which the loops
    that stay PI keep in the stability check. ``slow_time``: the plant's slowest relevant time constant
    (``LinearDynamics.slow_time``), which sets the low end of the frequency grid. ``mv_room``: each MV's normalized room around its nominal, and
    ``step_n``: the scenario's set-point step; together they bound the outer loop's proportional gain (the
    MV's move on the step, ``Kp_inner Kp step_n``, stays inside the room). ``force``: the fastest inner
    channel even where the ratios are not met.

    Returns ``{"chosen", "reason", "loop", "secondary", "sign", "inner_sign", "secondary_gain",
    "secondary_disturbance_gains", "gains", "candidates"}``: ``sign`` the sign of d(cv)/d(mv),
    ``inner_sign`` that of d(secondary)/d(mv), ``secondary_gain`` its steady-state value and
    ``secondary_disturbance_gains`` the steady-state d(secondary)/d(d) per disturbance (normalized; 0 and
    [] for a singular ``A``), ``gains`` the loop's ``{"kp", "ki", "kp_inner", "ki_inner"}`` (None when not
    chosen), ``candidates`` the figures of every (loop, measurement) pair looked at.
    """
    cv_names, mv_names, measurement_names = list(cv_names), list(mv_names), list(measurement_names)
    none = {"chosen": False, "loop": None, "secondary": None, "sign": None, "inner_sign": None,
            "secondary_gain": None, "secondary_disturbance_gains": None, "gains": None, "candidates": []}
    if lin.n_measurements == 0:
        return {**none, "reason": "the plant has no secondary measurement (list one under control.monitored_cvs)"}
    measured = lin.measured()
    n_cv = lin.C.shape[0]
    from .loop_design import frequency_grid

    # The frequency grid as the rules' Ms-constrained design reads it (analysis.pi_rules).
    omega = frequency_grid(dt, slow_time if slow_time and np.isfinite(slow_time) else 1000.0 * dt)
    G_d = _static(measured, "disturbance")
    candidates = []
    for index, pair in enumerate(pairs):
        i, j = cv_names.index(pair["cv"]), mv_names.index(pair["mv"])
        outer_speed = _ultimate_frequency(closed_channel(measured, dt, [], i, j), omega)
        for k, name in enumerate(measurement_names):
            inner = closed_channel(measured, dt, [], n_cv + k, j)
            if not np.any(np.abs(inner.frequency_response(omega[:1])) > 0):
                continue  # the MV does not move this measurement
            top = float(np.max(np.abs(G_d[i]), initial=0.0)) if G_d is not None else 0.0
            share = float(np.max(np.abs(G_d[n_cv + k]), initial=0.0)) / top if top > 0 else 0.0
            candidates.append({"loop": index, "cv": pair["cv"], "mv": pair["mv"], "secondary": name,
                               "measurement_index": k, "disturbance_share": share,
                               "speed_ratio": _ultimate_frequency(inner, omega) / outer_speed})
    if not candidates:
        return {**none, "reason": "no loop's MV moves a secondary measurement"}
    qualifies = [c for c in candidates if c["speed_ratio"] >= SPEED_RATIO and c["disturbance_share"] >= DISTURBANCE_SHARE]
    pool = qualifies or (candidates if force else [])
    if not pool:
        best = max(candidates, key=lambda c: c["speed_ratio"])
        return {**none, "candidates": candidates,
                "reason": (f"{best['cv']}: the inner channel {best['mv']} -> {best['secondary']} is {best['speed_ratio']:.3g}x "
                           f"faster and the disturbances move {best['secondary']} by {best['disturbance_share']:.3g} of "
                           f"their effect on {best['cv']}; a cascade needs >= {SPEED_RATIO:g}x and "
                           f">= {DISTURBANCE_SHARE:g}")}
    pick = max(pool, key=lambda c: c["speed_ratio"])
    designed = _cascade_gains(lin, pick, pairs, cv_names, mv_names, measurement_names, other_gains, dt, omega,
                              mv_room, float(step_n))
    if designed is None:
        return {**none, "candidates": candidates,
                "reason": f"{pick['cv']}: no Ms-constrained inner and outer PI on {pick['secondary']} gives a stable loop"}
    signs, gains = designed
    k = n_cv + pick["measurement_index"]
    G_u = _static(measured, "mv")
    secondary_gain = float(G_u[k, mv_names.index(pick["mv"])]) if G_u is not None else 0.0
    disturbance_gains = [float(g) for g in G_d[k]] if G_d is not None else []
    reason = (f"{pick['cv']}: an inner loop on {pick['secondary']} ({pick['mv']} -> {pick['secondary']} "
              f"{pick['speed_ratio']:.3g}x faster than {pick['mv']} -> {pick['cv']}; the disturbances move "
              f"{pick['secondary']} by {pick['disturbance_share']:.3g} of their effect on {pick['cv']}) corrects them "
              f"before {pick['cv']} sees them" + ("" if pick in qualifies else " (forced)"))
    return {"chosen": True, "reason": reason, "loop": pick["loop"], "secondary": pick["secondary"],
            "sign": signs[0], "inner_sign": signs[1], "secondary_gain": secondary_gain,
            "secondary_disturbance_gains": disturbance_gains, "gains": gains,
            "candidates": candidates}


def _ultimate_frequency(channel, omega: np.ndarray) -> float:
    """The first frequency at which ``channel`` lags 180 degrees behind its low-frequency phase (the
    grid's last, below Nyquist, where it never does)."""
    G = channel.frequency_response(omega)
    phase = np.unwrap(np.angle(G))
    below = np.nonzero(phase <= phase[0] - np.pi)[0]
    return float(omega[below[0]] if below.size else omega[-1])


def _static(lin: LinearModel, inputs: str) -> np.ndarray | None:
    """Steady-state gains of every output of ``lin`` from its MVs or disturbances (None for a singular ``A``)."""
    from .timescales import steady_state_gains

    return steady_state_gains(lin, inputs=inputs)


def _cascade_gains(lin, pick, pairs, cv_names, mv_names, measurement_names, other_gains, dt, omega, mv_room, step_n):
    """``((sign, inner_sign), gains)`` of the chosen cascade (inner first, Ms-constrained), halved until the
    sampled loop with every loop closed is stable; None where no design is found."""
    from ..controller.laws import PILaw, decentralized_feedback
    from .loop_design import SampledChannel, closed_channel, ms_constrained_pi
    from .loop_stability import sampled_loop
    from .pi_rules import MS_DESIGN_BOUNDS

    measured, n_cv = lin.measured(), lin.C.shape[0]
    i, j, k = cv_names.index(pick["cv"]), mv_names.index(pick["mv"]), n_cv + pick["measurement_index"]
    # The tighter bound: the margins at the MV read the inner and outer loops together (module docstring).
    inner = ms_constrained_pi(closed_channel(measured, dt, [], k, j), omega, ms_max=MS_DESIGN_BOUNDS[1])
    if inner is None:
        return None
    inner_sign, kp2, ki2, _ = inner
    # The outer channel: the inner loop's set-point (the measurement's reference) to the CV, inner loop closed.
    K = decentralized_feedback([(PILaw(inner_sign), {"kp": kp2, "ki": ki2}, k, j)], measured.C.shape[0],
                               lin.B.shape[1], dt)
    loop = sampled_loop(measured, K, dt)
    # Input usage: a set-point step moves the MV by about Kp_inner Kp at once; it stays inside the MV's room.
    kp_max = mv_room[j] / (kp2 * step_n) if mv_room is not None and step_n > 0 and mv_room[j] > 0 else None
    outer = ms_constrained_pi(SampledChannel(loop.M, loop.N[:, k], -loop.H[i], float(dt)), omega,
                              ms_max=MS_DESIGN_BOUNDS[0], kp_max=kp_max)
    if outer is None:
        return None
    outer_sign, kp, ki, _ = outer
    signs = (outer_sign * inner_sign, inner_sign)  # the law's sign is d(cv)/d(mv): outer x inner
    gains = {"kp": kp, "ki": ki, "kp_inner": kp2, "ki_inner": ki2}
    for _ in range(MAX_DETUNES + 1):
        if _stable(lin, pick, signs, gains, pairs, cv_names, mv_names, measurement_names, other_gains, dt):
            return signs, {key: float(v) for key, v in gains.items()}
        gains = {key: 0.5 * v for key, v in gains.items()}
    return None


def _stable(lin, pick, signs, gains, pairs, cv_names, mv_names, measurement_names, other_gains, dt) -> bool:
    """Whether every loop closed (the cascade with ``gains``, the others PI) is stable, sampled at ``dt``."""
    from ..controller.laws import CascadeLaw, PILaw, decentralized_feedback
    from .loop_stability import LoopStability, sampled_loop

    loops = []
    for index, (pair, other) in enumerate(zip(pairs, other_gains)):
        cv, mv = cv_names.index(pair["cv"]), mv_names.index(pair["mv"])
        if index == pick["loop"]:
            loops.append((CascadeLaw(signs[0], pick["secondary"], signs[1]), gains, cv, mv))
        else:
            loops.append((PILaw(int(other["sign"])), {"kp": other["kp"], "ki": other["ki"]}, cv, mv))
    K = decentralized_feedback(loops, len(cv_names), len(mv_names), dt, measurement_names=measurement_names)
    return LoopStability(np.linalg.eigvals(sampled_loop(lin.measured(), K, dt).M), float(dt)).stable
