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
choice ``max(θ, 4Δt)``. The gains are then checked on the sampled, linearized loop with *all* loops
closed (:mod:`.loop_stability`); when that is not stable (interaction), every ``τc`` is scaled by
the next factor of :data:`DETUNE_FACTORS` (slower first, then faster, which unstable loops may need)
until it is. If no factor gives a stable loop, :class:`DesignError` says so with the linearization's
figures.

Loop sign: a channel's feedback sign is the sign of ``g(0)`` times ``(-1)`` per real unstable pole
(an odd number of them flips the phase at low frequency); for integrating channels, the sign of ``k'``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import DesignError
from .linear import LinearModel
from .loop_stability import loop_stability

#: Multipliers of every loop's τc tried in turn until the closed loop is stable.
DETUNE_FACTORS = (1.0, 1.5, 2.25, 3.4, 5.0, 7.5, 11.0, 17.0, 25.0, 0.67, 0.45, 0.3)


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

    Modes are kept when their residue ``(C_i v_k)(w_k B_j)`` is not negligible (modal form); a
    defective ``A`` (repeated, coupled eigenvalues) goes through python-control's ``minreal``.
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
    import control

    sys = control.ss(A, b[:, None], c[None, :], [[d]])
    tol = 1e-7 * max(float(np.max(np.abs(A))), 1e-12)
    try:
        sys = control.minreal(sys, tol=tol, verbose=False)
    except Exception:  # a degenerate realization: the full one is still correct, only larger
        pass
    zeros = np.asarray(sys.zeros(), complex) if sys.nstates else np.zeros(0, complex)
    return np.asarray(sys.poles(), complex), zeros, (lambda s: complex(np.squeeze(sys(s))))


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


def auto_pi_gains(lin: LinearModel, pairs, *, dt: float, cv_names, mv_names, describe=None) -> dict:
    """Initial gains for the paired loops, detuned until the linearized loop is stable.

    Returns ``{"loops": [{"cv", "mv", "sign", "kp", "ki", "tau_c", "model"}], "detune_factor",
    "closed_loop": LoopStability.as_dict(), "tried": [...]}``.

    Raises:
        DesignError: no factor of :data:`DETUNE_FACTORS` makes the linearized loop stable.
    """
    models, base_tc = [], []
    for pair in pairs:
        i, j = cv_names.index(pair["cv"]), mv_names.index(pair["mv"])
        m = fit_channel(lin, i, j, dt=dt)
        if m.gain == 0:
            raise DesignError(f"loop {pair['cv']}<->{pair['mv']}: the linearized channel has zero gain, so no rule "
                              f"can tune it ({describe or ''}). Check the pairing and the nominal point.")
        models.append(m)
        base_tc.append(initial_tau_c(m, dt))
    loops = [(p["cv"], p["mv"], m.sign) for p, m in zip(pairs, models)]
    tried = []
    for factor in DETUNE_FACTORS:
        gains = [rule_gains(m, tc * factor) for m, tc in zip(models, base_tc)]
        stab = loop_stability(lin, loops, [g[0] for g in gains], [g[1] for g in gains], dt,
                              cv_names=cv_names, mv_names=mv_names)
        tried.append({"factor": factor, "spectral_radius": stab.spectral_radius, "stable": stab.stable})
        if stab.stable:
            return {
                "loops": [{"cv": cv, "mv": mv, "sign": sign, "kp": g[0], "ki": g[1], "tau_c": tc * factor,
                           "model": m.as_dict()}
                          for (cv, mv, sign), g, m, tc in zip(loops, gains, models, base_tc)],
                "detune_factor": factor,
                "closed_loop": stab.as_dict(),
                "tried": tried,
            }
    fits = "; ".join(f"{p['cv']}<->{p['mv']}: {m.kind} k={m.gain:.4g}, tau={m.time_constant}, theta={m.dead_time:.4g}"
                     for p, m in zip(pairs, models))
    raise DesignError(
        "no decentralized PI from the tuning rules stabilizes the linearized plant with all loops closed "
        f"(closed-loop time constants scaled by {DETUNE_FACTORS[0]}..{max(DETUNE_FACTORS)}; smallest spectral radius "
        f"{min(t['spectral_radius'] for t in tried):.4g} > 1). Channel fits: {fits}. Linearization: {describe or ''}. "
        "Decentralized PI is not enough for this plant at this pairing: consider another pairing, "
        "a shorter control interval, or a multivariable controller."
    )
