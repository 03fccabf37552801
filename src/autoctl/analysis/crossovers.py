"""The margins of one loop transfer function ``L``: gain and phase crossovers and ``Ms``, exactly.

:func:`single_loop_margins` reads a broken loop (continuous or sampled, a python-control
``StateSpace``) on a frequency grid of its exact response (:func:`frequency_response`, one batched
solve) and refines every sign change with Brent's method; :mod:`autoctl.analysis.robustness` breaks
each loop of a multi-loop controller and calls it. :func:`disk_to_gain_phase` converts a balanced
disk margin into the gain and phase it guarantees.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

__all__ = ["CROSSOVER_GAIN_LIMIT", "LoopMargins", "disk_to_gain_phase", "frequency_response", "single_loop_margins",
           "unstable_poles"]

#: A "phase crossover" where ``|L|`` is beyond this factor from 1 is the numerical limit of an
#: integrating loop at w -> 0 (or of a roll-off at w -> inf), not a gain the loop could reach.
CROSSOVER_GAIN_LIMIT = 1e6


@dataclass(frozen=True)
class LoopMargins:
    """Margins of one loop broken at its MV, with every other loop closed.

    Attributes:
        name: the loop's label.
        gain_margin: the factor by which this loop's gain can be raised *or lowered* before the
            closed loop becomes unstable: the minimum of ``max(g, 1/g)`` over the phase crossovers
            (``g`` = python-control's gain margin there). ``inf``: no phase crossover.
        phase_margin_deg: smallest phase margin over the gain crossovers, degrees (``inf``: none).
        sensitivity_peak: ``Ms = 1 / min |1 + L(jw)|`` (python-control's stability margin, and the
            frequency grid for peaks at its ends), at least 1.
        phase_crossover_rad: frequency of the deciding phase crossover (rad / time unit), or None.
        gain_crossover_rad: frequency of the deciding gain crossover (rad / time unit), or None.
        open_loop_unstable_poles: poles of the broken loop ``L`` outside the stability region
            (from the plant or from the other loops); with any, the Nyquist figures need care and
            the closed-loop eigenvalues decide stability.
    """

    name: str
    gain_margin: float
    phase_margin_deg: float
    sensitivity_peak: float
    phase_crossover_rad: float | None
    gain_crossover_rad: float | None
    open_loop_unstable_poles: int


def unstable_poles(poles: np.ndarray, discrete: bool) -> np.ndarray:
    # A pole on the boundary (the PI integrator) counts as stable for the open loop's census.
    tol = 1e-9
    return np.abs(poles) > 1 + tol if discrete else poles.real > tol


def frequency_response(sys, omega: np.ndarray) -> np.ndarray:
    """``n_w x n_out x n_in`` response of a state-space ``sys`` at ``omega`` (rad / time unit).

    One batched solve instead of python-control's per-frequency loop (which dominates the cost
    of a margin check made for every tuning candidate).
    """
    points = np.exp(1j * omega * sys.dt) if sys.isdtime(strict=True) else 1j * omega
    n = sys.nstates
    D = np.broadcast_to(np.asarray(sys.D, complex), (omega.size, *np.shape(sys.D)))
    if n == 0:
        return np.array(D)
    M = points[:, None, None] * np.eye(n) - np.asarray(sys.A)
    X = np.linalg.solve(M, np.broadcast_to(np.asarray(sys.B, complex), (omega.size, *np.shape(sys.B))))
    return np.asarray(sys.C) @ X + D


def _refine_roots(f, omega: np.ndarray, values: np.ndarray) -> list[float]:
    """Frequencies where ``f`` changes sign between grid points, refined with Brent's method."""
    from scipy.optimize import brentq

    roots = []
    for k in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0):
        lo, hi = math.log(omega[k]), math.log(omega[k + 1])
        roots.append(math.exp(brentq(lambda lw: f(math.exp(lw)), lo, hi, xtol=1e-14, rtol=1e-12)))
    return roots


def single_loop_margins(L, name: str, discrete: bool, omega: np.ndarray) -> LoopMargins:
    """Crossovers of ``L`` found on the grid and refined to machine precision.

    python-control's ``stability_margins`` solves polynomial equations; on loops with two poles at
    (or within rounding of) the stability boundary -- an integrating plant under PI control -- it
    reports crossovers that are not there (a "phase margin" of -128 deg on a loop with 80 deg).
    Sign changes on a dense grid of the exact frequency response, refined with Brent's method,
    do not; the tests check the two agree wherever python-control is well conditioned.
    """
    def response(w: float) -> complex:
        return complex(frequency_response(L, np.array([w])).reshape(-1)[0])

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        H = frequency_response(L, omega).reshape(-1)
    finite = np.isfinite(H)
    omega, H = omega[finite], H[finite]

    crossings = []  # (python-control style gain margin 1 / |L|, frequency)
    for w in _refine_roots(lambda w: response(w).imag, omega, H.imag):
        value = response(w)
        if value.real < 0:
            crossings.append((1.0 / abs(value), w))
    if discrete:
        # A sampled loop's response at the Nyquist frequency (z = -1) is real: negative, it is a
        # phase crossover that no sign change of Im L shows.
        at_nyquist = complex(np.asarray(L(-1.0)).reshape(-1)[0])
        if np.isfinite(at_nyquist) and at_nyquist.real < 0 and abs(at_nyquist.imag) <= 1e-9 * abs(at_nyquist):
            crossings.append((1.0 / abs(at_nyquist), math.pi / L.dt))
    gm_factor, wpc_best = math.inf, None
    for g, w in crossings:
        factor = max(g, 1.0 / g)
        if factor < min(gm_factor, CROSSOVER_GAIN_LIMIT):
            gm_factor, wpc_best = factor, w

    pm_min, wgc_best = math.inf, None
    with np.errstate(divide="ignore"):
        log_mag = np.log(np.abs(H))
    for w in _refine_roots(lambda w: math.log(abs(response(w))), omega, log_mag):
        pm = 180.0 + math.degrees(np.angle(response(w)))
        pm = pm - 360.0 if pm > 180.0 else pm
        if pm < pm_min:
            pm_min, wgc_best = pm, w

    distance = np.abs(1.0 + H)
    k = int(np.argmin(distance))
    sm_min = float(distance[k])
    if 0 < k < omega.size - 1:
        from scipy.optimize import minimize_scalar

        best = minimize_scalar(lambda lw: abs(1.0 + response(math.exp(lw))), method="bounded",
                               bounds=(math.log(omega[k - 1]), math.log(omega[k + 1])), options={"xatol": 1e-10})
        sm_min = min(sm_min, float(best.fun))
    # A proper loop's |S| tends to 1 at high frequency, so Ms >= 1 whatever the grid's end.
    ms = max(1.0, 1.0 / sm_min) if sm_min > 0 else math.inf
    n_unstable = int(np.count_nonzero(unstable_poles(np.atleast_1d(L.poles()), discrete)))
    return LoopMargins(name=name, gain_margin=gm_factor, phase_margin_deg=pm_min, sensitivity_peak=ms,
                       phase_crossover_rad=wpc_best, gain_crossover_rad=wgc_best,
                       open_loop_unstable_poles=n_unstable)


def disk_to_gain_phase(alpha: float) -> tuple[float, float]:
    """Gain factor and phase (deg) guaranteed by a balanced disk margin ``alpha`` (Seiler et al.)."""
    if math.isnan(alpha):
        return math.nan, math.nan
    if not math.isfinite(alpha):
        return math.inf, 90.0
    if alpha >= 2.0:
        return math.inf, 90.0
    gain = (2 + alpha) / (2 - alpha)
    phase = math.degrees(2 * math.atan(alpha / 2))
    return gain, phase
