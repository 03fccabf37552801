"""Bayesian-optimization tuning of controller parameters over a box.

:func:`tune` minimizes a black-box objective ``J(theta)`` over a :class:`ParameterBox`,
following the schedule of :mod:`autoctl.tuning.schedule` (initial point, single-parameter seed
points, startup mesh, then expected-improvement steps). It sees nothing but the objective and
the box: the plant, the controller and the scenario live behind ``objective``.

The objective contract:
    ``objective(thetas)`` takes a ``q x d`` array of parameters in physical units and returns
    ``q`` values of ``J``. A failed simulation is a number (the penalty, ``1e3`` by default),
    never an exception. ``q`` is 1 except in batch mode (``TuningConfig.q > 1``).

The surrogate:
    a :class:`botorch.models.SingleTaskGP` in double precision on unit-cube inputs (``Normalize``
    with the unit bounds, so the transform is the identity but the model knows its domain), with a
    ``Standardize`` outcome transform, fitted on ``-log J``: a product of error norms varies over
    decades, and its logarithm is far closer to the smooth, stationary function a GP assumes.
    Penalized values (``J >= penalty_threshold``) would put a cliff of ~15 log units into the data
    and wreck the length scales, so in the *training targets only* they are replaced by the worst
    successful value less half the spread of the successful values; the record keeps them as
    returned. The acquisition is LogEI (qLogEI for ``q > 1``), maximized with ``optimize_acqf``
    over the unit cube.

Speed (why the defaults are what they are; numbers from ``bench/bench_tuning_speed.py``):
    a from-scratch ``fit_gpytorch_mll`` per step dominates a plain BoTorch loop. Here each fit
    starts from the previous step's hyperparameters (``warm_start``), so L-BFGS-B needs few
    iterations, capped by ``fit_maxiter``; the acquisition uses a few restarts from a few hundred
    raw samples, ample for ``d <= ~8``; and torch runs single-threaded, as 55 x 55 matrices only
    pay for thread hand-offs. Measured on the d = 4 stand-in (10 ms per evaluation, 2 shared
    cores, seeds 0-4): 55 evaluations in 5-9 s wall including all fits, against 27-210 s for the
    plain loop (its default fits sometimes run thousands of L-BFGS iterations and retries), with
    the same median final J. What is left is per-call GPyTorch overhead (~3 ms per posterior or
    MLL evaluation), so the cost scales with the number of optimizer iterations, not with ``n``.

Determinism and resuming:
    every random draw (fit restarts, raw samples, QMC base samples) happens inside
    ``torch.random.fork_rng`` under a seed derived from ``(config.seed, step)``, so the global RNG
    is neither read nor changed and a run is a pure function of ``(objective values, box,
    config)``. Passing the records of an interrupted run as ``history`` replays them: each step
    recomputes its proposal, checks that it equals the recorded ``theta`` and reuses the recorded
    ``J`` instead of calling the objective, so the resumed run ends with exactly the sequence the
    uninterrupted one would have produced.

Example:
    >>> import numpy as np
    >>> from autoctl.tuning import ParameterBox, TuningConfig, tune
    >>> box = ParameterBox(("Kp", "Ki"), (0.5, 2.5e-4), (1.5, 4e-3), (1.0, 1e-3), (False, True))
    >>> def objective(thetas):                       # q x 2 -> q
    ...     return (thetas[:, 0] - 1.2) ** 2 + np.log(thetas[:, 1] / 6e-4) ** 2 + 1e-3
    >>> result = tune(objective, box, TuningConfig(n_mesh=2, n_bo_evaluations=3))
    >>> len(result.records), result.best_J <= result.records[0].J
    (10, True)
"""

from __future__ import annotations

import contextlib
import math
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

import numpy as np

from ..errors import UserInputError
from ..evidence.record import EvaluationRecord
from .box import ParameterBox
from .result import Objective, TuningResult, evaluate_objective, parse_history, sanitized
from .schedule import PHASES, TuningConfig, design_points
from .steps import TunerStep, rounds_to_verify
from .trust_region import BoxMove, TrustRegionConfig, face_positions, trust_region_step

__all__ = ["EvaluationRecord", "TuningResult", "evaluate_objective", "tune"]

#: Relative tolerance when checking a replayed proposal against the recorded ``theta``.
HISTORY_RTOL = 1e-9

# Hyperparameters carried from one fit to the next; data-dependent buffers (the outcome
# transform's mean and scale, the training data) are rebuilt for each model.
_HYPERPARAMETER_PREFIXES = ("covar_module.", "likelihood.", "mean_module.")


def tune(
    objective: Objective,
    box: ParameterBox,
    config: TuningConfig = TuningConfig(),
    *,
    history: Iterable[Any] = (),
    on_evaluation: Callable[[EvaluationRecord], None] | None = None,
    trust_region: TrustRegionConfig | None = None,
    global_bounds: tuple[Sequence[float], Sequence[float]] | None = None,
    steps: Sequence[TunerStep] = (),
    on_step: Callable[[TunerStep], None] | None = None,
    verify: str | Iterable[int] = "log",
) -> TuningResult:
    """Minimize ``objective`` over ``box`` with the schedule and settings in ``config``.

    Args:
        objective: ``q x d`` physical parameters -> ``q`` values of ``J`` (see module docstring).
        box: the search box; the initial point is ``box.initial``.
        config: schedule, seed and optimizer settings.
        history: the evaluations of an interrupted run with the same box and config, in order:
            :class:`EvaluationRecord` objects, mappings with ``"theta"`` and ``"J"``, or
            ``(theta, J)`` pairs. They are replayed instead of re-evaluated.
        on_evaluation: called with each *new* :class:`EvaluationRecord` right after its objective
            call returns (replayed records are not reported again; they are on file already).
        trust_region: move the box when the incumbent lies on a face
            (:mod:`autoctl.tuning.trust_region`); None (the default, and the paper's schedule)
            keeps ``box`` fixed. The number of evaluations is the same either way.
        global_bounds: ``(lower, upper)`` the moved box must stay inside (the controller's
            admissible range), physical units; default unbounded.
        steps: the :class:`~autoctl.tuning.steps.TunerStep` records of the interrupted run's BO
            rounds, in order. A recorded round that the history covers is taken from its record
            instead of recomputed, except the rounds ``verify`` names (see
            :func:`~autoctl.tuning.steps.rounds_to_verify`), which must reproduce it exactly.
        on_step: called with the :class:`TunerStep` of each BO round not already in ``steps``.
        verify: which recorded rounds a resume recomputes: ``"log"`` (the last and a random
            ``log2`` sample), ``"all"``, or round numbers.

    Returns:
        a :class:`TuningResult` with ``config.total_evaluations(box.dim)`` records.

    Raises:
        UserInputError: a bad argument, a ``history`` that this box and config would not have
            produced, or an objective that returns the wrong number of values (or a negative
            ``J`` while ``config.log_objective`` is set).
    """
    if not isinstance(box, ParameterBox):
        raise UserInputError("box", f"must be a ParameterBox, got {type(box).__name__}.")
    if not isinstance(config, TuningConfig):
        raise UserInputError("config", f"must be a TuningConfig, got {type(config).__name__}.")
    if not callable(objective):
        raise UserInputError("objective", "must be callable: objective(thetas: q x d) -> q values.")
    if on_evaluation is not None and not callable(on_evaluation):
        raise UserInputError("on_evaluation", "must be callable or None.")
    past = parse_history(history, box.dim)
    total = config.total_evaluations(box.dim)
    if len(past) > total:
        raise UserInputError(
            "history", f"has {len(past)} evaluations but this configuration runs only {total}.",
            "pass the history of a run with the same box and TuningConfig.",
        )

    if trust_region is not None and not isinstance(trust_region, TrustRegionConfig):
        raise UserInputError("trust_region", f"must be a TrustRegionConfig or None, got {type(trust_region).__name__}.")
    if global_bounds is None:
        global_bounds = ((-math.inf,) * box.dim, (math.inf,) * box.dim)
    try:
        lower_g, upper_g = (np.asarray(b, float).reshape(-1) for b in global_bounds)
    except (TypeError, ValueError) as exc:
        raise UserInputError("global_bounds", "must be a pair (lower, upper) of number sequences.") from exc
    if lower_g.shape != (box.dim,) or upper_g.shape != (box.dim,) or np.any(lower_g > np.asarray(box.lower)) \
            or np.any(upper_g < np.asarray(box.upper)):
        raise UserInputError("global_bounds", f"must be two length-{box.dim} sequences that contain the box.")

    run = _Run(objective, box, config, past, on_evaluation, trust_region, (lower_g, upper_g))
    run.attach_steps(steps, on_step, verify)
    with _torch_threads(config.n_threads):
        run.execute()
    return run.result()


@contextlib.contextmanager
def _torch_threads(n_threads: int | None) -> Iterator[None]:
    """Run with ``n_threads`` torch intra-op threads, restoring the caller's setting afterwards."""
    import torch

    previous = torch.get_num_threads()
    if n_threads is not None:
        torch.set_num_threads(n_threads)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def _step_seed(seed: int, step: int) -> int:
    """A seed for BO step ``step`` that does not collide across steps or nearby run seeds."""
    return int(np.random.SeedSequence([seed, step]).generate_state(1)[0])


class _Run:
    """The state of one :func:`tune` call: data so far, replay cursor, timers."""

    def __init__(self, objective, box, config, past, on_evaluation, trust_region=None, global_bounds=None) -> None:
        self.objective = objective
        self.box = box
        self.trust_region = trust_region
        self.global_bounds = global_bounds
        self.box_history = [BoxMove(0, box, (None,) * box.dim, (False,) * box.dim)]
        self.config = config
        self.past = past
        self.on_evaluation = on_evaluation
        self.records: list[EvaluationRecord] = []
        self.fit_time_s = 0.0
        self.acquisition_time_s = 0.0
        self.objective_time_s = 0.0
        self.hyperparameters: dict | None = None  # warm start for the next fit
        self.force_fit = False
        self.steps: list[TunerStep] = []
        self.on_step: Callable[[TunerStep], None] | None = None
        self.verified_rounds: frozenset[int] = frozenset()
        self.started = time.perf_counter()

    def attach_steps(self, steps: Sequence[TunerStep], on_step, verify) -> None:
        """The recorded BO rounds of an interrupted run, and which of those the history covers to recompute."""
        self.steps = list(steps)
        if on_step is not None and not callable(on_step):
            raise UserInputError("on_step", "must be callable or None.")
        self.on_step = on_step
        covered = max(0, math.ceil((len(self.past) - self.config.n_design(self.box.dim)) / self.config.q))
        self.verified_rounds = rounds_to_verify(min(covered, len(self.steps)), verify)

    # -- evaluation -----------------------------------------------------------------------------

    def evaluate(self, z: np.ndarray, phase: str, thetas: np.ndarray | None = None) -> None:
        """Evaluate the ``m x d`` unit-cube points ``z``, replaying any that are in the history.

        ``thetas`` (``m x d``, physical units) overrides ``box.from_unit(z)`` for design points
        that are defined in physical units.
        """
        z = np.clip(z, 0.0, 1.0)
        thetas = self.box.from_unit(z) if thetas is None else thetas
        start = len(self.records)
        values = np.empty(len(z))
        walls = np.empty(len(z))
        fresh = []
        for row, theta in enumerate(thetas):
            index = start + row
            if index < len(self.past):
                recorded_theta, recorded_J, recorded_wall = self.past[index]
                self._check_replay(index, theta, recorded_theta)
                values[row], walls[row] = recorded_J, recorded_wall
            else:
                fresh.append(row)
        if fresh:
            t0 = time.perf_counter()
            out = evaluate_objective(self.objective, thetas[fresh])
            elapsed = time.perf_counter() - t0
            self.objective_time_s += elapsed
            values[fresh] = out
            walls[fresh] = elapsed / len(fresh)
        fresh_rows = set(fresh)
        for row in range(len(z)):
            J = float(values[row])
            if self.config.log_objective and J < 0:
                raise UserInputError(
                    "objective",
                    f"returned J = {J} < 0 at theta = {thetas[row].tolist()}; log_objective needs J >= 0.",
                    "return a nonnegative J or set TuningConfig(log_objective=False).",
                )
            previous = self.records[-1].incumbent_J if self.records else math.inf
            record = EvaluationRecord(
                index=start + row,
                phase=phase,
                theta=tuple(float(v) for v in thetas[row]),
                J=J,
                z=tuple(float(v) for v in z[row]),
                wall_time_s=float(walls[row]),
                incumbent_J=float(min(previous, sanitized(np.array([J]))[0])),
                replayed=row not in fresh_rows,
            )
            self.records.append(record)
            if row in fresh_rows and self.on_evaluation is not None:
                self.on_evaluation(record)

    def _check_replay(self, index: int, proposed: np.ndarray, recorded: np.ndarray) -> None:
        scale = np.maximum(np.maximum(np.abs(proposed), np.abs(recorded)), np.finfo(float).tiny)
        if np.any(np.abs(proposed - recorded) > HISTORY_RTOL * scale):
            raise UserInputError(
                f"history[{index}].theta",
                f"this box and configuration propose theta = {proposed.tolist()} at evaluation {index}, "
                f"but the history recorded {recorded.tolist()}: the history does not belong to this "
                "configuration.",
                "resume with the same box, TuningConfig (seed included) and objective as the interrupted run, "
                "or start over (design(..., resume=False) / autoctl design --fresh).",
            )

    # -- the schedule ---------------------------------------------------------------------------

    def execute(self) -> None:
        cfg = self.config
        design = design_points(self.box, cfg)
        for phase in PHASES[:3]:
            rows = np.flatnonzero(np.array(design.phases) == phase)
            for chunk in range(0, len(rows), cfg.q):  # batch mode evaluates the design q at a time
                take = rows[chunk:chunk + cfg.q]
                self.evaluate(design.z[take], phase, design.thetas[take])
        total = cfg.total_evaluations(self.box.dim)
        step = 0
        bo_evaluations, next_check = 0, (self.trust_region.check_every if self.trust_region else None)
        while len(self.records) < total:
            if next_check is not None and bo_evaluations >= next_check:
                next_check += self.trust_region.check_every
                self._move_box()
            q = min(cfg.q, total - len(self.records))
            self.evaluate(self._propose(q, step), "bo")
            bo_evaluations += q
            step += 1

    def _move_box(self) -> None:
        """One trust-region check: re-centre the box on the incumbent if it lies on a face."""
        tr = self.trust_region
        if len(self.box_history) - 1 >= tr.max_moves:
            return
        J = sanitized(np.array([r.J for r in self.records]))
        if not np.isfinite(J).any() or J.min() >= self.config.penalty_threshold:
            return  # nothing but failures: no evidence of where to go
        best = np.asarray(self.records[int(np.argmin(J))].theta)
        step = trust_region_step(self.box, best, *self.global_bounds, tr)
        if step.any_moved:
            self.box = step.box
            self.box_history.append(BoxMove(len(self.records), step.box, step.faces, step.moved))
            # Length scales were learnt in the old box's units: refit from the priors next step.
            self.hyperparameters, self.force_fit = None, True

    # -- the surrogate and the acquisition --------------------------------------------------------

    def _training_targets(self) -> np.ndarray:
        """``n`` targets to *maximize*: ``-log J`` (or ``-J``), with penalties filled in."""
        J = sanitized(np.array([r.J for r in self.records]))
        ok = np.isfinite(J) & (J < self.config.penalty_threshold)
        if self.config.log_objective:
            positive = J[ok & (J > 0)]
            # J = 0 exactly would be log 0; a decade below the smallest positive J ranks it best
            # without putting an infinite value into the GP.
            floor = positive.min() / 10.0 if positive.size else 1e-300
            y = -np.log(np.maximum(np.where(ok, J, self.config.penalty_threshold), floor))
        else:
            y = -np.where(ok, J, self.config.penalty_threshold)
        if ok.any() and not ok.all():
            worst, best = y[ok].min(), y[ok].max()
            margin = 0.5 * (best - worst) if best > worst else 1.0
            y = np.where(ok, y, worst - margin)
        return y

    def _propose(self, q: int, step: int) -> np.ndarray:
        """The next ``q x d`` unit-cube candidates of BO step ``step``."""
        import torch

        cfg = self.config
        recorded = self.steps[step] if step < len(self.steps) else None
        fit = step % cfg.refit_every == 0 or self.force_fit
        if recorded is not None and len(self.records) < len(self.past) and step not in self.verified_rounds:
            # A round the history covers, taken from its record: its proposal is checked against the
            # logged theta in evaluate(), its hyperparameters are the next round's warm start.
            self._check_step(recorded, recorded, step, fit, check_content=False)
            self.hyperparameters, self.force_fit = recorded.state(), False
            return np.asarray(recorded.proposal, dtype=float).reshape(q, self.box.dim)
        with torch.random.fork_rng():
            torch.manual_seed(_step_seed(cfg.seed, step))
            t0 = time.perf_counter()
            model, best_f = self._fit(fit=fit)
            self.force_fit = False
            t1 = time.perf_counter()
            candidates = self._maximize_acquisition(model, best_f, q, step)
            self.fit_time_s += t1 - t0
            self.acquisition_time_s += time.perf_counter() - t1
        if recorded is not None or self.on_step is not None:
            made = TunerStep.build(step, len(self.records), fit, self.hyperparameters, candidates)
            if recorded is not None:
                self._check_step(made, recorded, step, fit, check_content=True)
            elif self.on_step is not None:
                self.on_step(made)
        return candidates

    def _check_step(self, made: TunerStep, recorded: TunerStep, step: int, fit: bool, *, check_content: bool) -> None:
        """A recorded round must be the one this run makes at this point (and, recomputed, reproduce it)."""
        problem = None
        if recorded.index != step or recorded.evaluations_before != len(self.records) or recorded.refit != fit:
            problem = "was recorded at another point of the schedule"
        elif not recorded.intact():
            problem = "does not match its own hash (the record was edited)"
        elif check_content and made.sha256 != recorded.sha256:
            problem = "is not what this run recomputes from the evaluations before it"
        if problem is not None:
            raise UserInputError(
                f"steps[{step}]", f"the recorded BO round {step} {problem}: the history does not belong to this "
                "configuration.",
                "resume with the same box, TuningConfig (seed included) and objective as the interrupted run, "
                "or start over (design(..., resume=False) / autoctl design --fresh).",
            )

    def _surrogate_targets(self) -> tuple[np.ndarray, float]:
        """``n x m`` training targets (column 0 the objective, to maximize) and the incumbent ``best_f``.

        The unconstrained run models one output; :mod:`autoctl.tuning.constrained` adds the slacks.
        """
        y = self._training_targets()
        return y[:, None], float(y.max())

    def _fit(self, fit: bool):
        import torch
        from botorch.exceptions.errors import ModelFittingError
        from botorch.exceptions.warnings import InputDataWarning
        from botorch.fit import fit_gpytorch_mll
        from botorch.models import SingleTaskGP
        from botorch.models.transforms.input import Normalize
        from botorch.models.transforms.outcome import Standardize
        from gpytorch.mlls import ExactMarginalLogLikelihood

        d = self.box.dim
        if len(self.box_history) == 1:
            z = np.array([r.z for r in self.records])
        else:
            # The box moved: earlier points in the current box's coordinates (some outside [0, 1]).
            z = self.box.to_unit(np.array([r.theta for r in self.records]))
        X = torch.tensor(z, dtype=torch.double)
        targets, best_f = self._surrogate_targets()
        Y = torch.tensor(targets, dtype=torch.double)
        unit = torch.stack([torch.zeros(d, dtype=torch.double), torch.ones(d, dtype=torch.double)])
        with warnings.catch_warnings():
            # After a box move, old points lie outside the unit cube on purpose; a constraint met at
            # every point so far is a constant column, which Standardize copes with (BoTorch only warns).
            warnings.filterwarnings("ignore", message=".*not contained to the unit cube.*")
            warnings.simplefilter("ignore", InputDataWarning)
            model = SingleTaskGP(X, Y, input_transform=Normalize(d, bounds=unit),
                                 outcome_transform=Standardize(m=Y.shape[-1]))
        if self.config.warm_start and self.hyperparameters is not None:
            model.load_state_dict(self.hyperparameters, strict=False)
        if fit:
            mll = ExactMarginalLogLikelihood(model.likelihood, model)
            try:
                fit_gpytorch_mll(mll, optimizer_kwargs={"options": {"maxiter": self.config.fit_maxiter}})
            except ModelFittingError:
                # All attempts failed (rare, e.g. a degenerate data set): keep the start values,
                # which are the previous fit's or the priors' defaults. A stale surrogate costs one
                # less informed proposal; aborting would cost the run.
                pass
        model.eval()
        self.hyperparameters = {
            k: v.detach().clone() for k, v in model.state_dict().items() if k.startswith(_HYPERPARAMETER_PREFIXES)
        }
        return model, best_f

    def _acquisition(self, model, best_f: float, q: int, step: int):
        """LogEI (``q = 1``) or qLogEI of the objective; the constrained run weights it by feasibility."""
        import torch
        from botorch.acquisition import LogExpectedImprovement, qLogExpectedImprovement
        from botorch.sampling import SobolQMCNormalSampler

        if q == 1:
            return LogExpectedImprovement(model, best_f=best_f)
        sampler = SobolQMCNormalSampler(torch.Size([self.config.mc_samples]), seed=_step_seed(self.config.seed, step))
        return qLogExpectedImprovement(model, best_f=best_f, sampler=sampler)

    def _maximize_acquisition(self, model, best_f: float, q: int, step: int) -> np.ndarray:
        import torch
        from botorch.exceptions.warnings import OptimizationWarning
        from botorch.optim import optimize_acqf

        cfg = self.config
        d = self.box.dim
        acq = self._acquisition(model, best_f, q, step)
        unit = torch.stack([torch.zeros(d, dtype=torch.double), torch.ones(d, dtype=torch.double)])
        with warnings.catch_warnings():
            # L-BFGS-B sometimes ends a restart with an ABNORMAL line search on LogEI's flat
            # regions; the point it stops at is still a valid candidate, so BoTorch's default
            # (warn, then redo the whole optimization from new starts) only costs time.
            warnings.simplefilter("ignore", OptimizationWarning)
            warnings.filterwarnings("ignore", message="Optimization failed", category=RuntimeWarning)
            candidates, _ = optimize_acqf(
                acq, bounds=unit, q=q, num_restarts=cfg.num_restarts, raw_samples=cfg.raw_samples,
                options={"maxiter": cfg.acq_maxiter}, retry_on_optimization_warning=False,
            )
        return candidates.detach().numpy().reshape(q, d)

    # -- the result -----------------------------------------------------------------------------

    def result(self) -> TuningResult:
        J = sanitized(np.array([r.J for r in self.records]))
        best = int(np.argmin(J))
        tolerance = self.trust_region.face_tolerance if self.trust_region else 0.02
        faces = face_positions(self.box, self.records[best].theta, tolerance)
        return TuningResult(
            records=tuple(self.records),
            best_index=best,
            best_theta=np.array(self.records[best].theta),
            best_J=float(self.records[best].J),
            incumbent_trace=np.array([r.incumbent_J for r in self.records]),
            wall_time_s=time.perf_counter() - self.started,
            fit_time_s=self.fit_time_s,
            acquisition_time_s=self.acquisition_time_s,
            objective_time_s=self.objective_time_s,
            box_history=tuple(self.box_history),
            interior=tuple(f is None for f in faces),
        )
