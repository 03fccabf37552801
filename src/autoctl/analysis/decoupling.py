"""When a static decoupler is worth it, from the linearization; and which one.

The controller-spec strategy (template rules and prompt) asks :func:`choose_decoupler` for the
pairing it was given. A static decoupler ``D = G0^-1 diag(G0)``
(:func:`autoctl.controller.decoupler.inverse_decoupler`) is chosen when all three hold:

1. **The interaction is strong**: some paired relative gain ``λ`` (Bristol's RGA of ``G0``, the
   paired square subsystem's steady-state gain matrix) is outside the open band
   ``(1 / GM, GM)``, ``GM = MarginRequirements().min_gain_margin`` (2): ``λ`` is the ratio of a loop's
   gain with the other loops open to its gain with them closed, so when the other loops close the
   loop's gain changes by ``1 / λ``. Outside the band that change is at least the whole gain margin
   the loop is required to have (``λ <= 1/2``: the gain doubles) or halves its speed (``λ >= 2``,
   Wood-Berry's ``λ = 2.01``); decentralized tuning must then detune every loop for the others.
2. **The inverse is trustworthy**: ``κ(G0) <=`` :data:`MAX_CONDITION_NUMBER` (10), the 2-norm
   condition number in the normalized coordinates the controller works in. The decoupled plant
   built from a gain matrix in error ``δ`` is ``(G0 + δ) D = diag(G0) + δ G0^-1 diag(G0)``; its
   residual coupling relative to the diagonal is at most about ``κ ε`` for a relative gain error
   ``ε = |δ| / |G0|`` (``|δ| |G0^-1|``, with diagonal gains of the size of ``|G0|``). For two loops with residual couplings ``c1, c2 <= κ ε`` the decoupled plant's
   relative gain is ``1 / (1 - c1 c2) <= 1 / (1 - (κ ε)^2)``, inside the band of rule 1 (``<= 2``)
   while ``κ ε <= 1 / sqrt(2)``: with ``κ <= 10`` the decoupler keeps the loops inside the band for
   gain errors up to 7 % (:data:`ASSUMED_GAIN_ERROR`). An ill-conditioned plant (the LV distillation
   column, ``κ = 145``, ``λ = 36``) keeps decentralized control: its inverse would amplify model error, the textbook
   warning against inverse-based control of such plants (Skogestad & Postlethwaite,
   *Multivariable Feedback Control*, 2nd ed., section 3.7.2).
3. **It decouples where the loops act**: ``D`` is exact at ``ω = 0`` only. The decoupled plant's
   relative gains ``λ(G(jω) D)`` (the dynamic RGA, Witcher & McAvoy 1977) must stay inside the band
   of rule 1 at every frequency the sampled loops can act on, up to the control interval's Nyquist
   frequency ``π / dt`` (the tuner may put the loops' bandwidth anywhere there): a decoupled plant
   that interacts strongly somewhere is not what rule 1 asked for. Where each CV's response to
   every MV shares one lag (a blending tank: ``G(s) = diag(lags) G0``), ``G D`` is diagonal at every
   frequency and rule 3 holds; where an MV reaches a CV more slowly through the other channel than
   the compensating MV acts (interacting tanks in series; the Wood-Berry column, where R reaches x_B
   after 7 min and S, which compensates it, after 3 min), the compensation arrives first and the decoupled plant interacts strongly at high frequency (both
   example plants: ``|λ|`` 2.25 and 2.05 below Nyquist): decentralized.

A plant without a steady-state gain (an integrating mode: ``G0`` is infinite) or with one loop keeps
decentralized control, as does a paired gain matrix that is singular. :func:`choose_decoupler`
returns the decision, the figures and the reason either way (the report and the evidence carry it).
``force=True`` gives the decoupler wherever ``D`` exists, whatever rules 1 to 3 say (for comparisons).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..controller.decoupler import inverse_decoupler
from .interaction import relative_gain_array
from .robustness import MarginRequirements

#: Relative-gain band outside which the loops count as strongly interacting: ``(1/GM, GM)``.
INTERACTION_GAIN_FACTOR = MarginRequirements().min_gain_margin
#: The largest condition number of the paired ``G0`` whose inverse is trusted (module docstring).
MAX_CONDITION_NUMBER = 10.0
#: The relative gain error the condition bound is sized for: ``MAX_CONDITION_NUMBER * this <= 1/sqrt(2)``.
ASSUMED_GAIN_ERROR = 1.0 / (math.sqrt(2.0) * MAX_CONDITION_NUMBER)
#: Rule 3's frequency grid: points, and how far below the plant's slowest mode it starts.
N_FREQUENCIES = 300
LOW_FREQUENCY_FACTOR = 1e-3


@dataclass(frozen=True)
class DecouplerChoice:
    """The decision for one pairing: ``matrix`` (loops x loops, loop order) when chosen, else None."""

    chosen: bool
    reason: str
    relative_gains: tuple[float, ...] = ()   # the paired λ, in loop order
    condition_number: float | None = None    # κ(G0) of the paired subsystem, normalized
    dynamic_relative_gain: float | None = None  # rule 3: the |λ(G(jω) D)| farthest from 1 up to π / dt
    dynamic_frequency: float | None = None      # where (rad per time unit)
    matrix: tuple[tuple[float, ...], ...] | None = None
    gain_matrix: tuple[tuple[float, ...], ...] = field(default=(), repr=False)  # the paired G0

    def as_dict(self) -> dict:
        return {"chosen": self.chosen, "reason": self.reason, "relative_gains": list(self.relative_gains),
                "condition_number": self.condition_number, "dynamic_relative_gain": self.dynamic_relative_gain,
                "dynamic_frequency": self.dynamic_frequency,
                "matrix": None if self.matrix is None else [list(row) for row in self.matrix],
                "gain_matrix": [list(row) for row in self.gain_matrix]}

    def spec_entry(self) -> dict | None:
        """The spec's ``decoupler`` field (:class:`~autoctl.controller.decoupler.StaticDecoupler` data), or None."""
        if not self.chosen:
            return None
        return {"kind": "static", "matrix": [list(row) for row in self.matrix],
                "description": "D = G0^-1 diag(G0) of the linearization's steady-state gains; " + self.reason}


def decoupled_relative_gains(linear, rows, cols, D, dt: float | None) -> tuple[float, float]:
    """Rule 3: ``(|λ|, ω)`` of the diagonal relative gain of ``G(jω) D`` farthest from 1 (as a gain
    factor, ``max(|λ|, 1/|λ|)``) on a log grid from :data:`LOW_FREQUENCY_FACTOR` times the slowest
    mode to ``π / dt`` (100 times the fastest mode when ``dt`` is None); ``linear`` the linearization
    (:class:`~autoctl.analysis.linear.LinearModel`), ``rows``/``cols`` the paired CVs and MVs."""
    A = np.asarray(linear.A, float)
    B = np.asarray(linear.B, float)[:, cols]
    C, Dl = np.asarray(linear.C, float)[rows, :], np.asarray(linear.D, float)[np.ix_(rows, cols)]
    rates = np.abs(np.linalg.eigvals(A)) if A.size else np.zeros(0)
    rates = rates[rates > 1e-12 * max(1.0, float(rates.max(initial=0.0)))]
    low = LOW_FREQUENCY_FACTOR * float(rates.min()) if rates.size else 1e-6
    high = math.pi / dt if dt else 100.0 * float(rates.max(initial=1.0))
    omega = np.logspace(math.log10(low), math.log10(max(high, 10 * low)), N_FREQUENCIES)
    n = A.shape[0]
    H = C @ np.linalg.solve(1j * omega[:, None, None] * np.eye(n) - A, np.broadcast_to(B, (omega.size, *B.shape))) + Dl
    GD = H @ np.asarray(D, float)
    with np.errstate(all="ignore"):
        lam = np.abs(np.diagonal(GD * np.transpose(np.linalg.inv(GD), (0, 2, 1)), axis1=1, axis2=2))
        factor = np.maximum(lam, 1.0 / lam)
    factor = np.where(np.isfinite(factor), factor, np.inf)
    k = np.unravel_index(int(np.argmax(factor)), factor.shape)
    worst = float(factor[k])
    return (float(lam[k]) if math.isfinite(worst) else math.inf), float(omega[k[0]])


def choose_decoupler(G0, cv_names, mv_names, pairs, *, steady_state: bool = True, linear=None,
                     dt: float | None = None, force: bool = False) -> DecouplerChoice:
    """Static decoupler or decentralized for the pairing ``pairs`` (``[{"cv", "mv"}]``, loop order).

    Args:
        G0: the linearization's steady-state gains (CVs x MVs, normalized).
        cv_names, mv_names: the plant's channel order (rows, columns of ``G0``).
        pairs: the loops.
        steady_state: False where ``G0`` is not a steady-state gain (an integrating plant's
            finite-horizon gains): then decentralized.
        linear, dt: the linearization and the control interval, for rule 3 (not checked without
            ``linear``).
        force: the decoupler wherever ``D`` exists (rules 1 to 3 reported, not applied).
    """
    if len(pairs) < 2:
        return DecouplerChoice(False, "one loop: nothing to decouple")
    if not steady_state:
        return DecouplerChoice(False, "the plant has an integrating mode, so no steady-state gain matrix G(0) "
                               "exists to invert: decentralized")
    rows = [list(cv_names).index(p["cv"]) for p in pairs]
    cols = [list(mv_names).index(p["mv"]) for p in pairs]
    G = np.asarray(G0, float)[np.ix_(rows, cols)]
    gains = tuple(tuple(float(v) for v in row) for row in G)
    try:
        rga = relative_gain_array(G)
    except ValueError as exc:
        return DecouplerChoice(False, f"{exc}: decentralized", gain_matrix=gains)
    lam = tuple(float(rga[k, k]) for k in range(len(pairs)))
    kappa = float(np.linalg.cond(G))
    band = INTERACTION_GAIN_FACTOR
    strong = [(p["cv"], p["mv"], v) for p, v in zip(pairs, lam) if not (1.0 / band < v < band)]
    listed = ", ".join(f"{p['cv']}<-{p['mv']} {v:.3g}" for p, v in zip(pairs, lam))
    figures = dict(relative_gains=lam, condition_number=kappa, gain_matrix=gains)
    try:
        D = inverse_decoupler(G)
    except ValueError as exc:
        return DecouplerChoice(False, f"{exc}: decentralized", **figures)
    matrix = tuple(tuple(float(v) for v in row) for row in D)
    if linear is not None:
        worst, where = decoupled_relative_gains(linear, rows, cols, D, dt)
        figures.update(dynamic_relative_gain=worst, dynamic_frequency=where)
    dynamic = figures.get("dynamic_relative_gain")
    decouples = dynamic is None or 1.0 / band < dynamic < band
    if force:
        return DecouplerChoice(True, f"static decoupler forced (paired relative gains {listed}, condition number "
                               f"{kappa:.3g}" + ("" if dynamic is None else f", decoupled |λ| up to {dynamic:.3g}")
                               + ")", matrix=matrix, **figures)
    if not strong:
        return DecouplerChoice(False, f"paired relative gains {listed} inside ({1 / band:g}, {band:g}): the loops "
                               "interact weakly, decentralized", **figures)
    if kappa > MAX_CONDITION_NUMBER:
        return DecouplerChoice(False, f"paired relative gains {listed} outside ({1 / band:g}, {band:g}) but G(0) "
                               f"is ill-conditioned (condition number {kappa:.3g} > {MAX_CONDITION_NUMBER:g}): its "
                               "inverse would amplify model error, decentralized", **figures)
    if not decouples:
        return DecouplerChoice(False, f"paired relative gains {listed} outside ({1 / band:g}, {band:g}), G(0) well "
                               f"conditioned (condition number {kappa:.3g}), but the static decoupler leaves the "
                               f"plant strongly interacting at {figures['dynamic_frequency']:.3g} rad per time unit "
                               f"(|λ(G(jω) D)| {dynamic:.3g}, below the Nyquist frequency of the control interval): "
                               "the cross channels' dynamics differ from the direct ones, decentralized", **figures)
    return DecouplerChoice(True, f"paired relative gains {listed} outside ({1 / band:g}, {band:g}), G(0) well "
                           f"conditioned (condition number {kappa:.3g} <= {MAX_CONDITION_NUMBER:g})"
                           + ("" if dynamic is None else f" and the decoupled plant's |λ(G(jω) D)| within "
                              f"({1 / band:g}, {band:g}) up to the Nyquist frequency"), matrix=matrix, **figures)
