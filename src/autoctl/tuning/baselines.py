"""Reference optimizers for benchmarks, under the same objective/box interface as :func:`tune`.

Each baseline gets ``objective(thetas: q x d) -> q`` values, a :class:`ParameterBox`, an exact
evaluation budget and a seed, works in the unit cube, and returns a :class:`SearchResult` with
every evaluation. All are deterministic for a given seed. Every baseline evaluates the initial
parameters first, as the BO schedule does, so incumbent traces start from the same point.

* :func:`random_search` -- uniform draws in the unit cube (so log-uniform on log-scaled dims);
* :func:`nelder_mead` -- SciPy's bounded Nelder-Mead from the initial point;
* :func:`differential_evolution_reference` -- SciPy's differential evolution with a large budget,
  a stand-in for "the best J this box admits" when judging how close a tuner gets.

Example:
    >>> import numpy as np
    >>> from autoctl.tuning import ParameterBox
    >>> box = ParameterBox(("a", "b"), (0.0, 0.0), (1.0, 1.0), (0.5, 0.5), (False, False))
    >>> res = random_search(lambda t: ((t - 0.2) ** 2).sum(axis=1), box, n_evaluations=20, seed=0)
    >>> res.J.shape, bool(res.best_J <= res.J[0])
    ((20,), True)
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..errors import UserInputError
from .result import Objective, evaluate_objective
from .box import ParameterBox

__all__ = ["SearchResult", "differential_evolution_reference", "nelder_mead", "random_search"]


@dataclass(frozen=True)
class SearchResult:
    """All evaluations of a baseline run.

    Attributes:
        method: ``"random_search"``, ``"nelder_mead"`` or ``"differential_evolution"``.
        thetas: ``n x d`` evaluated parameters, physical units, in evaluation order.
        J: ``n`` objective values, as returned.
        best_index, best_theta (``d``), best_J: the lowest ``J`` (first on ties, NaN never wins).
        incumbent_trace: ``n`` best-so-far values.
        wall_time_s: wall time of the whole run.
    """

    method: str
    thetas: np.ndarray
    J: np.ndarray
    best_index: int
    best_theta: np.ndarray
    best_J: float
    incumbent_trace: np.ndarray
    wall_time_s: float


class _BudgetExhausted(Exception):
    """Raised inside a SciPy callback to stop it exactly at the evaluation budget."""


class _Recorder:
    """Evaluates unit-cube points through the box, keeps every result, enforces the budget."""

    def __init__(self, objective: Objective, box: ParameterBox, budget: int) -> None:
        self.objective, self.box, self.budget = objective, box, budget
        self.thetas: list[np.ndarray] = []
        self.J: list[float] = []
        self.started = time.perf_counter()

    @property
    def remaining(self) -> int:
        return self.budget - len(self.J)

    def __call__(self, z: np.ndarray) -> np.ndarray:
        """Evaluate ``m x d`` unit-cube points (at most the remaining budget of them)."""
        z = np.atleast_2d(np.clip(z, 0.0, 1.0))
        if self.remaining <= 0:
            raise _BudgetExhausted
        take = z[: self.remaining]
        thetas = self.box.from_unit(take)
        values = evaluate_objective(self.objective, thetas)
        self.thetas.extend(thetas)
        self.J.extend(float(v) for v in values)
        if len(take) < len(z):
            raise _BudgetExhausted
        return values

    def result(self, method: str) -> SearchResult:
        J = np.array(self.J, dtype=float)
        ranked = np.where(np.isnan(J), np.inf, J)
        best = int(np.argmin(ranked))
        thetas = np.array(self.thetas, dtype=float).reshape(len(J), self.box.dim)
        return SearchResult(
            method=method, thetas=thetas, J=J, best_index=best, best_theta=thetas[best].copy(),
            best_J=float(J[best]), incumbent_trace=np.minimum.accumulate(ranked),
            wall_time_s=time.perf_counter() - self.started,
        )


def _check(box: ParameterBox, n_evaluations: int, seed: int) -> None:
    if not isinstance(box, ParameterBox):
        raise UserInputError("box", f"must be a ParameterBox, got {type(box).__name__}.")
    if isinstance(n_evaluations, bool) or not isinstance(n_evaluations, (int, np.integer)) or n_evaluations < 1:
        raise UserInputError("n_evaluations", f"must be a positive integer, got {n_evaluations!r}.")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise UserInputError("seed", f"must be a nonnegative integer, got {seed!r}.")


def _initial_z(box: ParameterBox) -> np.ndarray:
    return np.clip(box.to_unit(np.asarray(box.initial)), 0.0, 1.0)


def random_search(objective: Objective, box: ParameterBox, n_evaluations: int, seed: int = 0) -> SearchResult:
    """The initial point, then ``n_evaluations - 1`` uniform unit-cube draws, one per call."""
    _check(box, n_evaluations, seed)
    rec = _Recorder(objective, box, n_evaluations)
    rng = np.random.default_rng(seed)
    rec(_initial_z(box))
    for _ in range(n_evaluations - 1):
        rec(rng.random(box.dim))
    return rec.result("random_search")


def nelder_mead(
    objective: Objective, box: ParameterBox, n_evaluations: int, seed: int = 0, *, initial_step: float = 0.1
) -> SearchResult:
    """Bounded Nelder-Mead in the unit cube from the initial point, exactly ``n_evaluations`` calls.

    The initial simplex steps ``initial_step`` (unit-cube units) along each axis, inward where the
    initial point sits near a face. Convergence tolerances are zero, so the budget is the only
    stop; should the simplex collapse first, the search restarts from the incumbent. Nelder-Mead
    is deterministic: ``seed`` is accepted for a uniform baseline interface and not used.
    """
    from scipy.optimize import minimize

    _check(box, n_evaluations, seed)
    if not 0.0 < initial_step <= 0.5:
        raise UserInputError("initial_step", f"must lie in (0, 0.5], got {initial_step}.")
    rec = _Recorder(objective, box, n_evaluations)
    d = box.dim

    def f(z: np.ndarray) -> float:
        return float(rec(z)[0])

    start = _initial_z(box)
    try:
        while rec.remaining > 0:
            simplex = np.tile(start, (d + 1, 1))
            for i in range(d):
                simplex[i + 1, i] += initial_step if start[i] + initial_step <= 1.0 else -initial_step
            minimize(
                f, start, method="Nelder-Mead", bounds=[(0.0, 1.0)] * d,
                options={"initial_simplex": simplex, "maxfev": rec.remaining, "xatol": 0.0, "fatol": 0.0},
            )
            J = np.where(np.isnan(rec.J), np.inf, rec.J)
            start = box.to_unit(rec.thetas[int(np.argmin(J))])
    except _BudgetExhausted:
        pass
    return rec.result("nelder_mead")


def differential_evolution_reference(
    objective: Objective, box: ParameterBox, n_evaluations: int = 3000, seed: int = 0, *, popsize: int = 15
) -> SearchResult:
    """SciPy's differential evolution in the unit cube, at most ``n_evaluations`` evaluations.

    The population (``popsize x d`` members, seeded with the initial point) is evaluated one
    generation per objective call (``vectorized=True``, ``updating="deferred"``), so a vectorized
    objective can simulate a whole generation at once. Tolerances are zero and polishing is off,
    so the run spends its budget on the global search, stopping exactly at it. The initial point
    is the first member of the first generation, hence the first record.
    """
    from scipy.optimize import differential_evolution

    _check(box, n_evaluations, seed)
    rec = _Recorder(objective, box, n_evaluations)

    def f(z_columns: np.ndarray) -> np.ndarray:
        return rec(np.asarray(z_columns).T)  # SciPy passes d x S

    try:
        differential_evolution(
            f, bounds=[(0.0, 1.0)] * box.dim, popsize=popsize, maxiter=n_evaluations, tol=0.0, atol=0.0,
            rng=np.random.default_rng(seed), polish=False, vectorized=True, updating="deferred",
            x0=_initial_z(box),
        )
    except _BudgetExhausted:
        pass
    return rec.result("differential_evolution")
