"""The evaluation schedule of a tuning run and the settings that shape it.

The paper's schedule, the default here, for ``d`` parameters:

=========  ===========================================================  ==================
phase      points                                                       count (d = 4)
=========  ===========================================================  ==================
initial    the controller's initial parameters                          1
seed       each parameter in turn at its lower, then upper bound,       2 d = 8
           all others at their initial values
mesh       a scrambled Sobol' startup mesh in the unit cube             6
bo         expected-improvement iterations                              40
=========  ===========================================================  ==================

for 55 evaluations. The first three phases are fixed by the box and the seed alone
(:func:`design_points`); only the ``bo`` phase depends on the values observed so far.

Example:
    >>> from autoctl.tuning.box import ParameterBox
    >>> box = ParameterBox(("a", "b"), (0.0, 1.0), (1.0, 2.0), (0.5, 1.5), (False, False))
    >>> cfg = TuningConfig()
    >>> cfg.total_evaluations(box.dim)
    51
    >>> design = design_points(box, cfg)
    >>> design.z.shape, design.phases[:3]
    ((11, 2), ('initial', 'seed', 'seed'))
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from ..errors import UserInputError
from .box import ParameterBox

__all__ = ["PHASES", "Design", "TuningConfig", "batch_settings", "design_points"]

#: The phases of a run, in the order they happen.
PHASES = ("initial", "seed", "mesh", "bo")


@dataclass(frozen=True)
class TuningConfig:
    """Settings of one Bayesian-optimization tuning run (vary them with ``dataclasses.replace``).

    Schedule:
        include_initial: evaluate the initial parameters first (the paper does).
        seed_points: evaluate the ``2 d`` single-parameter bound points.
        n_mesh: size of the scrambled Sobol' startup mesh.
        n_bo_evaluations: number of surrogate-guided evaluations (the paper's 40 EI iterations
            with ``q = 1``; with ``q > 1`` they come in ``ceil(n_bo_evaluations / q)`` batches,
            the last one possibly smaller, so the budget in evaluations does not depend on ``q``).
        q: batch size: how many rows each objective call gets. ``q = 1`` uses analytic
            LogEI; ``q > 1`` uses qLogEI and also evaluates the fixed design ``q`` rows at a time.
        seed: the one seed every random choice of the run derives from.

    Objective handling:
        penalty_threshold: ``J >= penalty_threshold`` (or a non-finite ``J``) marks a failed
            simulation; such values stay in the record but are replaced in the surrogate's
            training targets (see :mod:`autoctl.tuning.bo`).
        log_objective: fit the surrogate on ``log J`` (right for a product of error norms, which
            varies over decades); ``False`` fits ``J`` itself.

    Surrogate fit (speed choices, measured on the ``d = 4`` preheater-like stand-in; see
    ``bench/bench_tuning_speed.py``):
        warm_start: start each hyperparameter fit from the previous fit's optimum instead of the
            prior defaults; consecutive data sets differ by one point, so L-BFGS-B converges in a
            handful of iterations.
        fit_maxiter: cap on L-BFGS-B iterations per fit.
        refit_every: fit hyperparameters only on every ``refit_every``-th BO step and reuse them
            (conditioning on the new data) in between; 1 refits every step.
        n_threads: torch intra-op threads during the run (restored afterwards). Matrices of at
            most ~55 x 55 gain nothing from threads, so 1 avoids their overhead; ``None`` leaves
            torch's setting alone.

    Acquisition optimization (``optimize_acqf`` over the unit cube):
        num_restarts, raw_samples, acq_maxiter: multi-start L-BFGS-B settings. For ``d <= ~8``
            a few restarts from the best of a few hundred quasi-random samples find the same
            maximizer as BoTorch's tutorial defaults (10 / 512) at a fraction of the cost.
        mc_samples: quasi-MC samples for qLogEI (``q > 1`` only).
    """

    include_initial: bool = True
    seed_points: bool = True
    n_mesh: int = 6
    n_bo_evaluations: int = 40
    q: int = 1
    seed: int = 0
    penalty_threshold: float = 1e3
    log_objective: bool = True
    warm_start: bool = True
    fit_maxiter: int = 20
    refit_every: int = 2
    n_threads: int | None = 1
    num_restarts: int = 4
    raw_samples: int = 256
    acq_maxiter: int = 20
    mc_samples: int = 256

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type in ("bool",) and not isinstance(value, bool):
                raise UserInputError(f"TuningConfig.{f.name}", f"must be True or False, got {value!r}.")
            if f.type in ("int", "int | None") and value is not None:
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                    raise UserInputError(f"TuningConfig.{f.name}", f"must be an integer, got {value!r}.")
        minimum = {"n_mesh": 0, "n_bo_evaluations": 0, "q": 1, "seed": 0, "fit_maxiter": 1,
                   "refit_every": 1, "num_restarts": 1, "raw_samples": 1, "acq_maxiter": 1,
                   "mc_samples": 1, "n_threads": 1}
        for name, low in minimum.items():
            value = getattr(self, name)
            if value is not None and value < low:
                raise UserInputError(f"TuningConfig.{name}", f"must be at least {low}, got {value}.")
        if self.raw_samples < self.num_restarts:
            raise UserInputError(
                "TuningConfig.raw_samples",
                f"must be at least num_restarts ({self.num_restarts}), got {self.raw_samples}.",
            )
        t = self.penalty_threshold
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) or t <= 0:
            raise UserInputError("TuningConfig.penalty_threshold", f"must be a positive finite number, got {t!r}.")
        if not (self.include_initial or self.seed_points or self.n_mesh > 0):
            raise UserInputError(
                "TuningConfig.n_mesh",
                "the schedule has no fixed design points, so the surrogate would have no data to start from.",
                "keep include_initial or seed_points, or set n_mesh >= 1.",
            )

    def n_design(self, dim: int) -> int:
        """Number of fixed (initial + seed + mesh) evaluations for ``dim`` parameters."""
        return int(self.include_initial) + (2 * dim if self.seed_points else 0) + self.n_mesh

    def total_evaluations(self, dim: int) -> int:
        """Total number of objective evaluations of a run for ``dim`` parameters."""
        return self.n_design(dim) + self.n_bo_evaluations


class Design(NamedTuple):
    """The fixed part of a schedule: ``n_design`` rows in evaluation order."""

    z: np.ndarray  #: ``n_design x d`` unit-cube points (the surrogate's inputs)
    thetas: np.ndarray  #: ``n_design x d`` the same points in physical units (what is evaluated)
    phases: tuple[str, ...]  #: ``"initial"``, ``"seed"`` or ``"mesh"`` per row


def design_points(box: ParameterBox, config: TuningConfig) -> Design:
    """The fixed part of the schedule, in evaluation order (see :class:`Design`).

    The initial and seed points are built in physical units, so they are exactly
    ``box.initial`` with one coordinate replaced by its bound -- no unit-cube round trip that
    could turn ``0.001`` into ``0.0010000000000000002``. The mesh is the first ``n_mesh`` points
    of an Owen-scrambled Sobol' sequence drawn with ``config.seed``: deterministic, and better
    spread than uniform draws for so few points.
    """
    d = box.dim
    initial = np.asarray(box.initial, dtype=float)
    thetas: list[np.ndarray] = []
    phases: list[str] = []
    if config.include_initial:
        thetas.append(initial.copy())
        phases.append("initial")
    if config.seed_points:
        for i in range(d):
            for bound in (box.lower[i], box.upper[i]):
                theta = initial.copy()
                theta[i] = bound
                thetas.append(theta)
                phases.append("seed")
    if config.n_mesh:
        from scipy.stats import qmc

        sobol = qmc.Sobol(d, scramble=True, rng=np.random.default_rng(config.seed))
        with warnings.catch_warnings():
            # The balance warning concerns integration error for n not a power of 2; a startup
            # mesh only needs spread, which the first n points of the sequence have.
            warnings.simplefilter("ignore", UserWarning)
            mesh = sobol.random(config.n_mesh)
        thetas.extend(box.from_unit(mesh))
        phases.extend(["mesh"] * config.n_mesh)
    theta_arr = np.array(thetas, dtype=float).reshape(len(thetas), d)
    z = np.clip(box.to_unit(theta_arr), 0.0, 1.0)
    return Design(z, theta_arr, tuple(phases))


#: The auto preset's batch: BO candidates per round, rounds between two hyperparameter fits, and the
#: L-BFGS-B iterations of a fit and of an acquisition optimization. Chosen by ``bench/bench_tuner_batch.py``
#: on the example plants (see docs/benchmarks.md): with a fit every second round and 10 iterations
#: each, J after the budget stays within the seed-to-seed spread of every fit each round with 20,
#: at about half the tuner's own time.
AUTO_BATCH_SIZE = 4
AUTO_REFIT_EVERY = 2
AUTO_FIT_MAXITER = 10
AUTO_ACQ_MAXITER = 10


def batch_settings(dim: int) -> dict:
    """:class:`TuningConfig` overrides of the ``auto`` preset for ``dim`` parameters: a batch per round.

    An evaluation of these closed loops costs milliseconds, a BO round (a surrogate fit and an
    acquisition optimization) hundreds; so each round proposes ``AUTO_BATCH_SIZE`` candidates
    together (qLogEI), which cuts the rounds -- and the fits -- by that factor for the same number of
    evaluations, and the hyperparameters are refitted every ``AUTO_REFIT_EVERY`` rounds (warm-started,
    ``AUTO_FIT_MAXITER`` iterations; the rounds between condition the previous fit on the new data).
    The acquisition optimizer grows with the dimension: a restart per parameter (4 to 8) from 64 raw
    samples per parameter (256 to 1024), ``AUTO_ACQ_MAXITER`` iterations each; for ``d = 4`` that is
    the default 4 / 256.
    """
    return {"q": AUTO_BATCH_SIZE, "refit_every": AUTO_REFIT_EVERY, "fit_maxiter": AUTO_FIT_MAXITER,
            "acq_maxiter": AUTO_ACQ_MAXITER, "num_restarts": int(min(8, max(4, dim))),
            "raw_samples": int(min(1024, max(256, 64 * dim)))}
