"""What a tuning run returns, and the checks on what goes into one (the objective's values, a history).

:class:`TuningResult` is every tuner's result (:func:`autoctl.tuning.bo.tune` and
:func:`autoctl.tuning.constrained.tune_constrained`); :func:`evaluate_objective` is the one place an
objective is called and its answer checked; :func:`parse_history` reads the past evaluations a
resumed run replays.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import UserInputError
from ..evidence.record import EvaluationRecord
from .box import ParameterBox
from .trust_region import BoxMove

__all__ = ["Objective", "TuningResult", "evaluate_objective", "parse_history", "sanitized"]

Objective = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class TuningResult:
    """Everything a tuning run produced.

    Attributes:
        records: every evaluation in order (replayed ones included).
        best_index: index of the lowest ``J`` (first one on ties; non-finite values never win).
        best_theta: its parameters, shape ``d``, physical units.
        best_J: its objective value.
        incumbent_trace: best-so-far ``J`` after each evaluation, shape ``n``.
        wall_time_s: wall time of this ``tune`` call.
        fit_time_s: of which spent building and fitting surrogates.
        acquisition_time_s: of which spent maximizing the acquisition function.
        objective_time_s: of which spent inside objective calls.
        box_history: the boxes the run searched, in order (one entry without a trust region).
        interior: per dimension, whether the best value lies strictly inside the final box
            (farther than the trust region's face tolerance, 0.02 without one, from both faces).
    """

    records: tuple[EvaluationRecord, ...]
    best_index: int
    best_theta: np.ndarray
    best_J: float
    incumbent_trace: np.ndarray
    wall_time_s: float
    fit_time_s: float
    acquisition_time_s: float
    objective_time_s: float
    box_history: tuple[BoxMove, ...] = ()
    interior: tuple[bool, ...] = ()

    @property
    def final_box(self) -> ParameterBox | None:
        """The box the run ended in."""
        return self.box_history[-1].box if self.box_history else None

    @property
    def thetas(self) -> np.ndarray:
        """``n x d`` array of all evaluated parameters."""
        return np.array([r.theta for r in self.records], dtype=float)

    @property
    def J_values(self) -> np.ndarray:
        """``n`` objective values, as returned."""
        return np.array([r.J for r in self.records], dtype=float)


def evaluate_objective(objective: Objective, thetas: np.ndarray) -> np.ndarray:
    """Call ``objective`` on a ``q x d`` array and check that ``q`` numbers came back.

    The objective gets a copy, so it cannot disturb the tuner's state by writing into it.
    """
    thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
    out = np.asarray(objective(thetas.copy()), dtype=float)
    if out.size != thetas.shape[0] or out.ndim > 2:
        raise UserInputError(
            "objective",
            f"was called with {thetas.shape[0]} row(s) and returned shape {out.shape}.",
            "return one J value per row, as an array of shape (q,).",
        )
    return out.reshape(-1)


def sanitized(J: np.ndarray) -> np.ndarray:
    """``J`` with NaN replaced by +inf, so that minima never pick a NaN."""
    return np.where(np.isnan(J), np.inf, J)


def parse_history(history: Iterable[Any], dim: int) -> list[tuple[np.ndarray, float, float]]:
    """Normalize history items to ``(theta, J, wall_time_s)``."""
    if history is None:
        return []
    parsed = []
    for i, item in enumerate(history):
        wall = 0.0
        if isinstance(item, EvaluationRecord):
            theta, J, wall = item.theta, item.J, item.wall_time_s
        elif isinstance(item, Mapping):
            if "theta" not in item or "J" not in item:
                raise UserInputError(f"history[{i}]", "a mapping needs 'theta' and 'J' keys.")
            theta, J = item["theta"], item["J"]
            wall = float(item.get("wall_time_s", 0.0))
        elif isinstance(item, Sequence) and len(item) == 2:
            theta, J = item
        else:
            raise UserInputError(
                f"history[{i}]", f"must be an EvaluationRecord, a mapping or a (theta, J) pair, got {item!r}."
            )
        try:
            theta_arr = np.asarray(theta, dtype=float).reshape(-1)
            J_val = float(J)
        except (TypeError, ValueError) as exc:
            raise UserInputError(f"history[{i}]", f"theta and J must be numeric, got {item!r}.") from exc
        if theta_arr.shape != (dim,):
            raise UserInputError(f"history[{i}].theta", f"has {theta_arr.size} entries, the box has {dim}.")
        parsed.append((theta_arr, J_val, wall))
    return parsed
