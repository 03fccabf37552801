"""Initial PI gains from the plant (the ``auto`` preset): model fits, tuning rules, multi-loop detuning.

For each paired loop the single channel ``g(s) = C_i (sI - A)⁻¹ B_j + D_ij`` of the linearization is
reduced to its minimal realization (python-control ``minreal``) and classified from its poles:

* **unstable** (a pole with ``Re p > 0``): ``k e^{-θs} / (τ s - 1)`` with ``τ = 1/p`` of the fastest
  unstable pole and ``k = -g(0)``; tuned by pole placement, a double closed-loop pole at ``-1/τc``:
  ``Kc = (1 + 2τ/τc)/k``, ``τI = (1 + 2τ/τc) τc²/τ`` (Åström & Hägglund, *Advanced PID Control*,
  2006, §6.3; the loop needs ``Kc k > 1``);
* **integrating** (a pole at 0): ``k' e^{-θs} / s`` with ``k' = lim s g(s)``; SIMC
  (Skogestad, J. Process Control 13, 2003): ``Kc = 1/(k'(τc + θ))``, ``τI = 4 (τc + θ)``;
* **stable**: first order plus dead time by Skogestad's *half rule* from the poles and zeros
  (largest time constant ``τ1`` plus half the second, the rest and every right-half-plane zero's
  inverse-response time into ``θ``); SIMC: ``Kc = τ/(k(τc + θ))``, ``τI = min(τ, 4(τc + θ))``.

``θ`` also holds half a control interval (the zero-order hold). ``τc`` starts at SIMC's tight
choice ``max(θ, 4Δt)``, or, where the loop's CV has a settling goal, at the ``τc`` whose closed loop
settles at the goal's target (:func:`goal_tau_c`: the window's geometric middle, or two thirds of a
maximum alone), never below the tight choice. The gains are then checked on the sampled, linearized loop with *all* loops
closed (:mod:`.loop_stability`); when that is not stable (interaction), every ``τc`` is scaled by
the next factor of :data:`DETUNE_FACTORS` (slower first, then faster, which unstable loops may need)
until it is. If no factor gives a stable loop, :class:`DesignError` says so with the linearization's
figures.

Loop sign: a channel's feedback sign is the sign of ``g(0)`` times ``(-1)`` per real unstable pole
(an odd number of them flips the phase at low frequency); for integrating channels, the sign of ``k'``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from ..errors import DesignError
from .linear import LinearModel
from .loop_design import closed_channel, frequency_grid, ms_constrained_pi, peak_sensitivity
from .loop_stability import loop_census, loop_stability
from .robustness import MarginRequirements

#: Multipliers of every loop's τc tried in turn until the closed loop is stable.
DETUNE_FACTORS = (1.0, 1.5, 2.25, 3.4, 5.0, 7.5, 11.0, 0.67, 0.45)
#: 2 % settling time of the rule's closed loop per ``τc`` (after the dead time): ``e^{-θs}/(τc s + 1)``
#: for a first-order channel (3.9), slower for the integrating rule's and the unstable rule's
#: overshooting loops (python-control ``step_info`` on the rules' closed loops without dead time:
#: 10.8 for the integrating rule, 5.5-7.3 for the unstable rule over tau / tau_c = 10 ... 0.3).
SETTLING_PER_TAU_C = {"first_order": 3.9, "integrating": 10.8, "unstable_first_order": 6.4}
#: With only a settling maximum, the target settling time is this fraction of it (room for the
#: tuner and for what the low-order model leaves out).
SETTLING_TARGET_FRACTION = 2.0 / 3.0
#: Largest loop-at-a-time peak sensitivity (others closed) an initial design may have: the margin
#: requirement's own (:class:`.robustness.MarginRequirements`, default 2: GM >= 2, PM >= 29 deg).
MS_ACCEPT = MarginRequirements().max_sensitivity_peak
#: The sequential Ms-constrained design's bounds on each loop's peak sensitivity, tried in turn
#: (1.6 guarantees PM >= 36 deg and GM >= 2.67: inside MS_ACCEPT, so the tuner starts with room).
MS_DESIGN_BOUNDS = (1.6, 1.4)


@dataclass(frozen=True)
class ChannelModel:
    """Low-order model of one channel (normalized units per the model's time unit)."""

    kind: str  # "first_order" | "integrating" | "unstable_first_order"
    gain: float  # k, k' or k (signed)
    time_constant: float | None
    dead_time: float
    sign: int  # feedback sign of the loop (see module doc)

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def channel_poles_zeros(lin: LinearModel, i: int, j: int):
    """Poles, zeros and the transfer function ``g(s)`` of the minimal realization of channel (CV ``i``, MV ``j``).

    Modes are kept when their residue ``(C_i v_k)(w_k B_j)`` is not negligible (modal form); for a
    defective ``A`` (repeated, coupled eigenvalues) coincident poles and zeros cancel instead.
    """
    A, b, c, d = lin.A, lin.B[:, j], lin.C[i, :], float(lin.D[i, j])
    if A.size == 0:
        return np.zeros(0, complex), np.zeros(0, complex), (lambda s: complex(d))
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e8:
        W = np.linalg.inv(V)
        r = (c @ V) * (W @ b)
        scale = max(float(np.max(np.abs(r / np.where(np.abs(lam) > 0, lam, 1.0)))), abs(d), 1e-300)
        share = np.abs(r) / np.maximum(np.abs(lam), 1e-12 * max(np.max(np.abs(lam)), 1.0))
        keep = share > 1e-8 * scale
        keep &= ~_negligible_integrators(lam, r, keep)
        lam_k, r_k = lam[keep], r[keep]
        # Numerator of sum_k r_k / (s - lam_k) + d over prod_k (s - lam_k).
        num = d * np.poly(lam_k) if lam_k.size else np.array([d], complex)
        for k in range(lam_k.size):
            term = r_k[k] * np.poly(np.delete(lam_k, k))
            num = np.polyadd(num, term)
        num = np.real_if_close(num, tol=1e6)
        nz = np.trim_zeros(np.where(np.abs(num) > 1e-12 * np.max(np.abs(num), initial=1e-300), num, 0), "f")
        zeros = np.roots(nz) if nz.size > 1 else np.zeros(0, complex)
        return lam_k.astype(complex), np.asarray(zeros, complex), (lambda s: complex(np.sum(r_k / (s - lam_k)) + d))
    # Defective A: poles and zeros of the full channel (scipy), cancelling coincident pole-zero pairs
    # (modes the MV does not reach or the CV does not see). python-control is not used here: it
    # imports matplotlib, which cannot write its cache inside the sandbox.
    import warnings

    from scipy.signal import BadCoefficients, ss2zpk

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BadCoefficients)  # near-zero numerator terms of repeated poles
        zeros, poles, _ = ss2zpk(A, b[:, None], c[None, :], np.array([[d]]))
    poles, zeros = list(np.asarray(poles, complex)), list(np.asarray(zeros, complex)[np.isfinite(zeros)])
    tol = 1e-6 * max(float(np.max(np.abs(A))), 1e-12)
    for z in list(zeros):
        near = [k for k, p in enumerate(poles) if abs(p - z) <= tol]
        if near:
            poles.pop(near[0])
            zeros.remove(z)
    n = A.shape[0]
    return (np.asarray(poles, complex), np.asarray(zeros, complex),
            lambda s: complex(c @ np.linalg.solve(s * np.eye(n) - A, b) + d))


#: An integrating mode of a channel that also has stable modes is dropped from the channel when its
#: ramp over INTEGRATOR_HORIZON_FACTOR x the slowest stable time constant stays below this share of
#: the stable part's static gain: a level that a composition sees only through the rounding of the
#: nominal steady state (a coupling of 1e-9) is not an integrator of that loop.
INTEGRATOR_RELEVANCE = 1e-3
INTEGRATOR_HORIZON_FACTOR = 4.0


def _negligible_integrators(lam: np.ndarray, r: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Which kept modes are integrators (``lambda ~ 0``) too weak to matter against the stable ones."""
    tol = 1e-9 * max(float(np.max(np.abs(lam), initial=0.0)), 1.0)
    integ = keep & (np.abs(lam) <= tol)
    stable = keep & ~integ & (lam.real < -tol)
    if not integ.any() or not stable.any():
        return np.zeros(lam.shape, bool)
    static = abs(complex(np.sum(r[stable] / -lam[stable])))
    horizon = INTEGRATOR_HORIZON_FACTOR / float(np.min(np.abs(lam[stable])))
    return integ & (np.abs(r) * horizon < INTEGRATOR_RELEVANCE * static)


def fit_channel(lin: LinearModel, i: int, j: int, *, dt: float) -> ChannelModel:
    """The low-order model of channel (CV ``i``, MV ``j``) described in the module docstring."""
    poles, zeros, g = channel_poles_zeros(lin, i, j)
    scale = max(float(np.max(np.abs(poles), initial=0.0)), 1e-12)
    tol = 1e-7 * scale
    integ = np.abs(poles) <= tol
    unstable = (poles.real > tol) & ~integ
    stable = ~integ & ~unstable
    rhp_zero_time = float(sum(1.0 / abs(z) for z in zeros if z.real > 1e-9 * scale and np.isfinite(z) and abs(z) > 0))
    hold = dt / 2
    finite_poles = np.abs(poles[~integ])
    s_low = 1e-6 * (float(finite_poles.min()) if finite_poles.size else 1.0)

    def lag_times(mask):
        return sorted((1.0 / abs(p) for p in poles[mask]), reverse=True)

    if unstable.any():
        p = float(np.max(poles[unstable].real))
        tau = 1.0 / p
        g0 = g(0.0).real if not integ.any() else 0.0
        n_real_unstable = int(np.sum(unstable & (np.abs(poles.imag) <= tol)))
        theta = sum(lag_times(stable)) + rhp_zero_time + hold
        sign = int(np.sign(g0)) * (-1) ** n_real_unstable if g0 != 0 else 1
        return ChannelModel("unstable_first_order", -g0, tau, theta, sign or 1)
    if integ.any():
        # k' = lim_{s->0} s g(s): evaluated far below every other pole.
        kprime = float(np.real(s_low * g(s_low)))
        theta = sum(lag_times(stable)) + rhp_zero_time + hold
        return ChannelModel("integrating", kprime, None, theta, 1 if kprime >= 0 else -1)
    g0 = g(0.0).real
    taus = lag_times(stable)
    if not taus:
        return ChannelModel("first_order", g0, dt, hold + rhp_zero_time, 1 if g0 >= 0 else -1)
    tau = taus[0] + (taus[1] / 2 if len(taus) > 1 else 0.0)
    theta = (taus[1] / 2 if len(taus) > 1 else 0.0) + sum(taus[2:]) + rhp_zero_time + hold
    return ChannelModel("first_order", g0, tau, theta, 1 if g0 >= 0 else -1)


def rule_gains(model: ChannelModel, tau_c: float) -> tuple[float, float]:
    """(Kp, Ki) magnitudes for ``model`` at closed-loop time constant ``tau_c`` (module doc rules)."""
    k, theta = abs(model.gain), model.dead_time
    if k == 0 or not math.isfinite(k):
        raise ValueError("zero channel gain")
    if model.kind == "unstable_first_order":
        tau = model.time_constant
        a = 1.0 + 2.0 * tau / tau_c
        kc = a / k
        ti = a * tau_c ** 2 / tau
    elif model.kind == "integrating":
        kc = 1.0 / (k * (tau_c + theta))
        ti = 4.0 * (tau_c + theta)
    else:
        tau = model.time_constant
        kc = tau / (k * (tau_c + theta))
        ti = min(tau, 4.0 * (tau_c + theta))
    return float(kc), float(kc / ti)


def initial_tau_c(model: ChannelModel, dt: float) -> float:
    """SIMC's tight choice ``max(θ, 4Δt)``; ``max(2θ, 4Δt)`` for an unstable loop (dead time hurts more there)."""
    if model.kind == "unstable_first_order":
        return max(2.0 * model.dead_time, 4.0 * dt)
    return max(model.dead_time, 4.0 * dt)


def goal_tau_c(model: ChannelModel, dt: float, window: tuple[float | None, float | None] | None) -> float:
    """``τc`` for the settling ``window`` ``(min, max)`` (model time unit) of the loop, else :func:`initial_tau_c`.

    The target settling time is ``sqrt(min * max)`` for a window, ``SETTLING_TARGET_FRACTION * max``
    for a maximum alone, ``1.5 * min`` for a minimum alone; ``τc = (target - θ) /
    SETTLING_PER_TAU_C[kind]``, at least the tight choice (a faster loop than that has no margins left,
    and the goal is then reported as unmet rather than bought with an unstable design).
    """
    tight = initial_tau_c(model, dt)
    lo, hi = window if window else (None, None)
    if lo is None and hi is None:
        return tight
    target = math.sqrt(lo * hi) if lo and hi else (SETTLING_TARGET_FRACTION * hi if hi else 1.5 * lo)
    return max(tight, (target - model.dead_time) / SETTLING_PER_TAU_C[model.kind])


def _loop_peaks(lin, dt, loops, omega) -> list[float]:
    """Loop-at-a-time Ms of each loop with all the other loops closed (inf where not stable)."""
    out = []
    for k, (i, j, sign, kp, ki) in enumerate(loops):
        ch = closed_channel(lin, dt, [lp for m, lp in enumerate(loops) if m != k], i, j)
        out.append(peak_sensitivity(ch, ch.frequency_response(omega), omega, sign, kp, ki)[1])
    return out


def _sequential_ms_design(lin, dt, idx, order, omega, ms_max):
    """Close the loops one at a time in ``order``, each designed by :func:`ms_constrained_pi` on its
    channel with the earlier loops closed; None when a loop has no admissible PI."""
    designed = {}
    for k in order:
        i, j = idx[k]
        closed = [(idx[m][0], idx[m][1], *designed[m]) for m in designed]
        ch = closed_channel(lin, dt, closed, i, j)
        res = ms_constrained_pi(ch, omega, ms_max=ms_max)
        if res is None:
            return None
        designed[k] = res[:3]
    return [(idx[k][0], idx[k][1], *designed[k]) for k in range(len(idx))]


def auto_pi_gains(lin: LinearModel, pairs, *, dt: float, cv_names, mv_names, describe=None,
                  slow_time: float | None = None, settling_windows: dict | None = None, state_names=None,
                  disturbance_names=None) -> dict:
    """Initial gains for the paired loops: the rules first, the Ms-constrained design if they fail.

    1. SIMC / unstable-process rules on each channel's low-order model, ``τc`` scaled by
       :data:`DETUNE_FACTORS` until the sampled, linearized loop with *all* loops closed is stable and
       every loop's peak sensitivity (others closed) is at most :data:`MS_ACCEPT`;
    2. otherwise loops are closed one at a time (every order for up to 3 loops), each with the
       largest-Ki PI of Ms ≤ 1.6 on its channel with the earlier loops closed (:mod:`.loop_design`),
       accepted under the same test.

    ``settling_windows`` (``{cv: (min, max)}``, model time unit) sets a loop's starting ``τc`` from
    its settling goal (:func:`goal_tau_c`).

    Returns ``{"method", "loops": [{"cv", "mv", "sign", "kp", "ki", "tau_c", "tau_c_from", "model", "ms"}],
    "detune_factor", "closed_loop": LoopStability.as_dict(), "tried": [...]}``.

    Modes the loops cannot act on (:mod:`.fixed_modes`) are left out of every check and listed under
    ``"fixed_modes"`` (only when there are any); an unstable one is refused by name before any rule runs.

    Raises:
        DesignError: a mode the loops cannot reach is unstable (named), or neither stage gives a
            stable loop (with the linearization's figures).
    """
    idx = [(cv_names.index(p["cv"]), mv_names.index(p["mv"])) for p in pairs]
    census = loop_census(lin, [(p["cv"], p["mv"]) for p in pairs], cv_names=cv_names, mv_names=mv_names,
                         state_names=state_names, disturbance_names=disturbance_names)
    if census.refusal():
        raise DesignError(f"{census.refusal()} Linearization: {describe or ''}.")
    if census.judged_apart and census.reduced:  # judge and fit on what the loops act on (same transfer functions)
        lin = census.minimal
    slow = slow_time if slow_time and np.isfinite(slow_time) else 1000.0 * dt
    omega = frequency_grid(dt, slow)
    tried: list[dict] = []
    models = [fit_channel(lin, i, j, dt=dt) for i, j in idx]
    windows = [(settling_windows or {}).get(p["cv"]) for p in pairs]
    base_tc = [goal_tau_c(m, dt, w) for m, w in zip(models, windows)]
    tc_from = ["settling goal" if w else "SIMC tight choice" for w in windows]

    def accept(loops):
        stab = loop_stability(lin, [(cv_names[i], mv_names[j], sg) for i, j, sg, _, _ in loops],
                              [lp[3] for lp in loops], [lp[4] for lp in loops], dt, cv_names=cv_names,
                              mv_names=mv_names, census=None if census.judged_apart and census.reduced else census)
        peaks = _loop_peaks(lin, dt, loops, omega) if stab.stable else [math.inf] * len(loops)
        return stab, peaks, stab.stable and max(peaks) <= MS_ACCEPT

    def result(method, loops, stab, peaks, factor, tcs):
        extra = {"fixed_modes": census.as_list()} if census.judged_apart else {}
        return extra | {
            "method": method,
            "loops": [{"cv": cv_names[i], "mv": mv_names[j], "sign": int(sg), "kp": float(kp), "ki": float(ki),
                       "tau_c": None if tc is None else float(tc), "tau_c_from": None if tc is None else src,
                       "model": m.as_dict(), "ms": float(ms)}
                      for (i, j, sg, kp, ki), m, tc, ms, src in zip(loops, models, tcs, peaks, tc_from)],
            "detune_factor": factor, "closed_loop": stab.as_dict(), "tried": tried,
        }

    if all(m.gain != 0 and math.isfinite(m.gain) for m in models):
        for factor in DETUNE_FACTORS:
            gains = [rule_gains(m, tc * factor) for m, tc in zip(models, base_tc)]
            loops = [(i, j, m.sign, g[0], g[1]) for (i, j), m, g in zip(idx, models, gains)]
            stab, peaks, ok = accept(loops)
            tried.append({"method": "rules", "factor": factor, "spectral_radius": stab.spectral_radius,
                          "max_ms": float(max(peaks))})
            if ok:
                return result("rules", loops, stab, peaks, factor, [tc * factor for tc in base_tc])
    n = len(idx)
    orders = list(itertools.permutations(range(n))) if n <= 3 else [tuple(range(n)), tuple(reversed(range(n)))]
    for ms_max in MS_DESIGN_BOUNDS:
        for order in orders:
            loops = _sequential_ms_design(lin, dt, idx, order, omega, ms_max)
            if loops is None:
                tried.append({"method": "ms_constrained", "ms_max": ms_max, "order": list(order), "admissible": False})
                continue
            stab, peaks, ok = accept(loops)
            tried.append({"method": "ms_constrained", "ms_max": ms_max, "order": list(order),
                          "spectral_radius": stab.spectral_radius, "max_ms": float(max(peaks))})
            if ok:
                return result("ms_constrained", loops, stab, peaks, None, [None] * n)
    fits = "; ".join(f"{p['cv']}<->{p['mv']}: {m.kind} k={m.gain:.4g}, tau={m.time_constant}, theta={m.dead_time:.4g}"
                     for p, m in zip(pairs, models))
    raise DesignError(
        "no decentralized PI stabilizes the linearized plant with all loops closed: neither the tuning rules "
        f"(closed-loop time constants scaled by {min(DETUNE_FACTORS)}..{max(DETUNE_FACTORS)}) nor the Ms-constrained "
        f"sequential design (every loop order) gives a stable loop with Ms <= {MS_ACCEPT}. Channel fits: {fits}. "
        f"Linearization: {describe or ''}. Decentralized PI is not enough for this plant at this pairing: consider "
        "another pairing, a shorter control interval, or a multivariable controller."
    )
