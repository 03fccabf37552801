"""Sampled single-loop analysis and design on the linearization: channels with other loops closed,
peak sensitivity, and the Ms-constrained PI design used when the tuning rules fail.

Everything is in discrete time, exactly as the engine runs the loop (:mod:`.loop_stability`): the
plant discretized with a zero-order hold, the measurement from the previous interval's MVs, and the
PI law of :mod:`autoctl.controller.laws.pi` (``C(z) = Kp + Ki Δt / (z - 1)``).

* :func:`closed_channel`: the state space from one MV to one CV while other loops are closed.
* :func:`peak_sensitivity`: ``Ms = max_ω |1 / (1 + s C G)|`` on a frequency grid up to Nyquist, and
  whether that loop is stable (eigenvalues).
* :func:`ms_constrained_pi`: the PI that maximizes the integral gain subject to a stable loop and
  ``Ms ≤ Ms_max`` (the MIGO design of Åström, Panagopoulos & Hägglund, Automatica 34(5), 1998). It
  needs no low-order model, so it serves unstable, integrating, non-minimum-phase and dead-time
  channels alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..controller.laws import PILaw
from .linear import LinearModel
from .loop_stability import closed_loop_matrix


@dataclass(frozen=True)
class SampledChannel:
    """``ξ[k+1] = M ξ + b v``, ``y = c ξ``: one MV (``v`` added to it) to one CV, other loops closed."""

    M: np.ndarray
    b: np.ndarray
    c: np.ndarray
    dt: float

    def frequency_response(self, omega: np.ndarray) -> np.ndarray:
        z = np.exp(1j * omega * self.dt)
        lam, V = np.linalg.eig(self.M)
        if np.linalg.cond(V) < 1e8:
            cv, wb = self.c @ V, np.linalg.solve(V, self.b)
            return np.array([np.sum(cv * wb / (zk - lam)) for zk in z])
        n = self.M.shape[0]
        return np.array([self.c @ np.linalg.solve(zk * np.eye(n) - self.M, self.b) for zk in z])

    def close(self, sign: int, kp: float, ki: float) -> np.ndarray:
        """Closed-loop matrix with the PI on this channel (state ``[ξ; c]``).

        The law's error feedback (``v = Ck c + Dk e``, ``c+ = Ak c + Bk e``, ``e = -c ξ``) closed
        around the channel."""
        k = PILaw(sign).error_feedback({"kp": kp, "ki": ki}, self.dt)
        n, m = self.M.shape[0], k.A.shape[0]
        A = np.zeros((n + m, n + m))
        A[:n, :n] = self.M - k.D[0, 0] * np.outer(self.b, self.c)
        A[:n, n:] = np.outer(self.b, k.C[0])
        A[n:, :n] = np.outer(-k.B[:, 0], self.c)
        A[n:, n:] = k.A
        return A


def closed_channel(lin: LinearModel, dt: float, closed_loops, cv: int, mv: int) -> SampledChannel:
    """:class:`SampledChannel` from MV ``mv`` to CV ``cv`` with ``closed_loops`` = ``[(cv, mv, sign, kp, ki)]`` closed."""
    nx, nu = lin.B.shape
    nl = len(closed_loops)
    Phi, Gam = lin.discretize(dt)
    index = {i: i for i in range(max(lin.C.shape[0], nu))}
    M = closed_loop_matrix(lin, [(i, j, sign) for i, j, sign, _, _ in closed_loops],
                           [p for *_, p, _ in closed_loops], [q for *_, q in closed_loops], dt,
                           cv_index=index, mv_index=index)
    ej = np.zeros(nu)
    ej[mv] = 1.0
    b = np.concatenate([Gam @ ej, np.zeros(nl), ej])
    c = np.concatenate([lin.C[cv], np.zeros(nl), lin.D[cv]])
    return SampledChannel(M, b, c, float(dt))


def frequency_grid(dt: float, slow_time: float, n: int = 400) -> np.ndarray:
    """Log-spaced frequencies from ``1e-3 / slow_time`` (at most ``1e-4 / dt``) up to Nyquist ``π / Δt``."""
    w_lo = min(1e-3 / max(slow_time, dt), 1e-4 / dt)
    return np.logspace(np.log10(w_lo), np.log10(np.pi / dt * 0.999), n)


def peak_sensitivity(channel: SampledChannel, G: np.ndarray, omega: np.ndarray, sign: int, kp: float, ki: float):
    """(stable, Ms) of the loop ``sign (Kp + Ki Δt/(z-1))`` on ``channel`` (``G`` its response on ``omega``)."""
    stable = float(np.max(np.abs(np.linalg.eigvals(channel.close(sign, kp, ki))))) < 1.0 - 1e-9
    if not stable:
        return False, np.inf
    z = np.exp(1j * omega * channel.dt)
    L = PILaw(sign).sampled_response({"kp": kp, "ki": ki}, z, channel.dt) * G
    return True, float(np.max(np.abs(1.0 / (1.0 + L))))


def ms_constrained_pi(channel: SampledChannel, omega: np.ndarray, *, ms_max: float, signs=(1, -1),
                      kp_max: float | None = None):
    """The largest-Ki PI with a stable loop and ``Ms <= ms_max`` (see module doc); None if none is found.
    ``kp_max``: the largest proportional gain allowed (an input-usage limit: the MV's move on a set-point
    step is ``Kp`` times the step); None: the grid's.

    Returns ``(sign, kp, ki, ms)``.
    """
    G = channel.frequency_response(omega)
    kg = float(np.max(np.abs(G)))
    if not np.isfinite(kg) or kg <= 0:
        return None
    dt = channel.dt
    best = None
    for sign in signs:
        grid = np.logspace(-3, 2.5, 45) / kg
        if kp_max is not None:
            grid = np.append(grid[grid < kp_max], kp_max) if kp_max < grid[-1] else grid
        for kp in grid:
            def ok(ki):
                st, ms = peak_sensitivity(channel, G, omega, sign, kp, ki)
                return st and ms <= ms_max, ms

            lo, hi = np.log10(1e-7 / (kg * dt)), np.log10(1e2 / (kg * dt))
            feasible, _ = ok(10 ** lo)
            if not feasible:
                continue
            if ok(10 ** hi)[0]:
                lo = hi
            else:
                for _ in range(24):
                    mid = (lo + hi) / 2
                    if ok(10 ** mid)[0]:
                        lo = mid
                    else:
                        hi = mid
            ki = 10 ** lo
            if best is None or ki > best[2] * (1 + 1e-9):
                best = (sign, float(kp), float(ki), ok(ki)[1])
    return best
