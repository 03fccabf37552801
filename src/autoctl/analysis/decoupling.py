"""When a static decoupler is worth it, from the linearization's steady-state gains; and which one.

The controller-spec strategy (template rules and prompt) asks :func:`choose_decoupler` for the
pairing it was given. A static decoupler ``D = G0^-1 diag(G0)``
(:func:`autoctl.controller.decoupler.inverse_decoupler`) is chosen when both hold:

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
   residual coupling relative to the diagonal is at most ``κ ε`` for a relative gain error
   ``ε = |δ| / |G0|``. For two loops with residual couplings ``c1, c2 <= κ ε`` the decoupled plant's
   relative gain is ``1 / (1 - c1 c2) <= 1 / (1 - (κ ε)^2)``, inside the band of rule 1 (``<= 2``)
   while ``κ ε <= 1 / sqrt(2)``: with ``κ <= 10`` the decoupler keeps the loops inside the band for
   gain errors up to 7 % (:data:`ASSUMED_GAIN_ERROR`). An ill-conditioned plant (the LV distillation column, ``κ = 145``,
   ``λ = 36``) keeps decentralized control: its inverse would amplify model error, the textbook
   warning against inverse-based control of such plants (Skogestad & Postlethwaite,
   *Multivariable Feedback Control*, 2nd ed., section 3.7.2).

A plant without a steady-state gain (an integrating mode: ``G0`` is infinite) or with one loop keeps
decentralized control, as does a paired gain matrix that is singular. :func:`choose_decoupler`
returns the decision, the figures and the reason either way (the report and the evidence carry it).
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


@dataclass(frozen=True)
class DecouplerChoice:
    """The decision for one pairing: ``matrix`` (loops x loops, loop order) when chosen, else None."""

    chosen: bool
    reason: str
    relative_gains: tuple[float, ...] = ()   # the paired λ, in loop order
    condition_number: float | None = None    # κ(G0) of the paired subsystem, normalized
    matrix: tuple[tuple[float, ...], ...] | None = None
    gain_matrix: tuple[tuple[float, ...], ...] = field(default=(), repr=False)  # the paired G0

    def as_dict(self) -> dict:
        return {"chosen": self.chosen, "reason": self.reason, "relative_gains": list(self.relative_gains),
                "condition_number": self.condition_number,
                "matrix": None if self.matrix is None else [list(row) for row in self.matrix],
                "gain_matrix": [list(row) for row in self.gain_matrix]}

    def spec_entry(self) -> dict | None:
        """The spec's ``decoupler`` field (:class:`~autoctl.controller.decoupler.StaticDecoupler` data), or None."""
        if not self.chosen:
            return None
        return {"kind": "static", "matrix": [list(row) for row in self.matrix],
                "description": "D = G0^-1 diag(G0) of the linearization's steady-state gains; " + self.reason}


def choose_decoupler(G0, cv_names, mv_names, pairs, *, steady_state: bool = True) -> DecouplerChoice:
    """Static decoupler or decentralized for the pairing ``pairs`` (``[{"cv", "mv"}]``, loop order).

    Args:
        G0: the linearization's steady-state gains (CVs x MVs, normalized).
        cv_names, mv_names: the plant's channel order (rows, columns of ``G0``).
        pairs: the loops.
        steady_state: False where ``G0`` is not a steady-state gain (an integrating plant's
            finite-horizon gains): then decentralized.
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
    if not strong:
        return DecouplerChoice(False, f"paired relative gains {listed} inside ({1 / band:g}, {band:g}): the loops "
                               "interact weakly, decentralized", **figures)
    if kappa > MAX_CONDITION_NUMBER:
        return DecouplerChoice(False, f"paired relative gains {listed} outside ({1 / band:g}, {band:g}) but G(0) "
                               f"is ill-conditioned (condition number {kappa:.3g} > {MAX_CONDITION_NUMBER:g}): its "
                               "inverse would amplify model error, decentralized", **figures)
    try:
        D = inverse_decoupler(G)
    except ValueError as exc:
        return DecouplerChoice(False, f"{exc}: decentralized", **figures)
    return DecouplerChoice(True, f"paired relative gains {listed} outside ({1 / band:g}, {band:g}) and G(0) well "
                           f"conditioned (condition number {kappa:.3g} <= {MAX_CONDITION_NUMBER:g})",
                           matrix=tuple(tuple(float(v) for v in row) for row in D), **figures)
