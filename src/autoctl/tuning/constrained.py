"""Bayesian optimization of ``J`` subject to goal constraints (constrained LogEI).

:func:`tune_constrained` runs the same schedule as :func:`autoctl.tuning.bo.tune` (initial point,
seed points, Sobol' mesh, then surrogate-guided steps; same seeds, same replay-based resume), but the
objective returns, for each row, ``J`` and ``m`` constraint *slacks* (``<= 0`` is met; see
:mod:`autoctl.goals.verdicts`). It is ``bo.py``'s loop itself: this module supplies only the
surrogate's targets and the acquisition (``_surrogate_targets``, ``_acquisition``).

The surrogate is one multi-output :class:`botorch.models.SingleTaskGP` (independent outputs fitted
together, which is far cheaper than a list of models) on ``[-log J, s_1 .. s_m]``, the slacks
squashed by ``sign(s) log(1 + |s|)`` so a capped violation does not dominate the length scales. The
acquisition is BoTorch's ``LogConstrainedExpectedImprovement``: expected improvement of ``-log J``
over the best *feasible* value so far, weighted by the modelled probability that every slack is
``<= 0`` (for ``q > 1``, qLogEI with the slacks as smoothed constraints). While nothing feasible has
been seen, the incumbent is the worst observed value, so the
acquisition is driven by the probability of feasibility.

The result is the lowest-``J`` feasible evaluation; when none is feasible, the one with the smallest
total violation (sum of positive slacks), together with the goals it misses and by how much.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any
from dataclasses import dataclass

import numpy as np

from ..errors import UserInputError
from ..evidence.record import EvaluationRecord
from .bo import _Run, _step_seed, _torch_threads
from .box import ParameterBox
from .result import TuningResult, parse_history, sanitized
from .schedule import TuningConfig
from .steps import TunerStep
from .trust_region import BoxMove, TrustRegionConfig, face_positions, trust_region_step

__all__ = ["ConstrainedTuningResult", "tune_constrained"]

ConstrainedObjective = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]

#: Slacks are clipped to this before modelling (a failed run reports the cap).
SLACK_LIMIT = 1000.0


def squash(slack: np.ndarray) -> np.ndarray:
    """``sign(s) log(1 + |s|)``: monotone, keeps the sign (so the feasibility threshold stays 0)."""
    s = np.clip(np.nan_to_num(np.asarray(slack, float), nan=SLACK_LIMIT), -SLACK_LIMIT, SLACK_LIMIT)
    return np.sign(s) * np.log1p(np.abs(s))


@dataclass(frozen=True)
class ConstrainedTuningResult:
    """A :class:`TuningResult` plus the constraint slacks of every evaluation.

    Attributes:
        tuning: the records and timings (``best_*`` there is the constrained choice).
        labels: the constraint names, one per slack column.
        slacks: ``n x m`` slacks as returned (``<= 0`` met).
        feasible: whether ``best`` meets every constraint.
        best_index: the lowest-J feasible evaluation, or the least-violating one.
        violations: for the chosen point, ``{label: slack}`` of every missed constraint.
    """

    tuning: TuningResult
    labels: tuple[str, ...]
    slacks: np.ndarray
    feasible: bool
    best_index: int
    violations: dict[str, float]

    @property
    def best_theta(self) -> np.ndarray:
        return self.tuning.best_theta

    @property
    def best_J(self) -> float:
        return self.tuning.best_J

    @property
    def n_feasible(self) -> int:
        return int(np.sum(np.all(self.slacks <= 0, axis=1))) if self.slacks.size else len(self.tuning.records)


def choose_best(J: np.ndarray, slacks: np.ndarray) -> tuple[int, bool]:
    """Lowest J among rows with every slack <= 0; else the least total violation (ties: lower J)."""
    J = sanitized(np.asarray(J, float))
    S = np.nan_to_num(np.asarray(slacks, float), nan=SLACK_LIMIT)
    ok = np.all(S <= 0, axis=1) if S.size else np.ones(len(J), bool)
    if ok.any():
        idx = np.flatnonzero(ok)
        return int(idx[np.argmin(J[idx])]), True
    total = np.sum(np.maximum(S, 0.0), axis=1)
    order = np.lexsort((J, total))
    return int(order[0]), False


def tune_constrained(
    objective: ConstrainedObjective,
    box: ParameterBox,
    config: TuningConfig = TuningConfig(),
    *,
    labels: Sequence[str],
    history: Iterable[Any] = (),
    on_evaluation: Callable[[EvaluationRecord], None] | None = None,
    trust_region: TrustRegionConfig | None = None,
    global_bounds: tuple[Sequence[float], Sequence[float]] | None = None,
    steps: Sequence[TunerStep] = (),
    on_step: Callable[[TunerStep], None] | None = None,
    verify: str | Iterable[int] = "log",
) -> ConstrainedTuningResult:
    """Minimize ``J`` over ``box`` subject to ``slack_i(theta) <= 0`` for every label.

    Args:
        objective: ``q x d`` physical parameters -> ``(J (q,), slacks (q x m))``.
        labels: the ``m`` constraint names (goal labels), for the result and the report.
        history: an interrupted run's evaluations (records or mappings) with their ``constraints``.
        on_evaluation: called with each new record, its ``constraints`` (the slacks) filled in.
        trust_region, global_bounds: as for :func:`~autoctl.tuning.bo.tune`; the box is re-centred on
            the constrained incumbent (lowest feasible J, else least violation), not on the lowest J.
        steps, on_step, verify: the recorded BO rounds of a resume, as for :func:`~autoctl.tuning.bo.tune`.
    """
    if not isinstance(box, ParameterBox):
        raise UserInputError("box", f"must be a ParameterBox, got {type(box).__name__}.")
    if not isinstance(config, TuningConfig):
        raise UserInputError("config", f"must be a TuningConfig, got {type(config).__name__}.")
    labels = tuple(labels)
    items = list(history)
    past = parse_history(items, box.dim)
    past_slacks = []
    for i, item in enumerate(items):
        raw = item.get("constraints") if isinstance(item, Mapping) else getattr(item, "constraints", None)
        row = np.asarray(raw if raw is not None else (), float).reshape(-1)
        if row.shape != (len(labels),):
            raise UserInputError(f"history[{i}].constraints", f"needs {len(labels)} slacks, got {row.size}.",
                                 "resume with the same goals, or start over.")
        past_slacks.append(row)
    if len(past) > config.total_evaluations(box.dim):
        raise UserInputError("history", "has more evaluations than this configuration runs.")
    if global_bounds is None:
        global_bounds = ((-np.inf,) * box.dim, (np.inf,) * box.dim)
    bounds = tuple(np.asarray(b, float).reshape(-1) for b in global_bounds)
    run = _ConstrainedRun(objective, box, config, past, past_slacks, labels, on_evaluation, trust_region, bounds)
    run.attach_steps(steps, on_step, verify)
    with _torch_threads(config.n_threads):
        run.execute()
    return run.constrained_result()


class _ConstrainedRun(_Run):
    """The unconstrained run's schedule and replay, with constraint outputs in the surrogate."""

    def __init__(self, objective, box, config, past, past_slacks, labels, on_evaluation, trust_region=None,
                 global_bounds=None) -> None:
        self.labels = labels
        self.slack_rows: list[np.ndarray] = list(past_slacks)
        self._stash: dict[bytes, np.ndarray] = {}
        self._user_callback = on_evaluation
        self._constrained = objective
        super().__init__(self._call, box, config, past, self._report if on_evaluation else None, trust_region,
                         global_bounds)

    def _call(self, thetas: np.ndarray) -> np.ndarray:
        out = self._constrained(thetas)
        J, S = out
        J = np.asarray(J, float).reshape(-1)
        S = np.asarray(S, float).reshape(len(J), len(self.labels))
        for theta, row in zip(thetas, S):
            self._stash[np.asarray(theta, float).tobytes()] = row
        return J

    def evaluate(self, z, phase, thetas=None) -> None:
        start = len(self.records)
        super().evaluate(z, phase, thetas)
        for k in range(start, len(self.records)):
            rec = self.records[k]
            if rec.index >= len(self.slack_rows):
                self.slack_rows.append(self._stash.pop(np.asarray(rec.theta, float).tobytes()))
            self.records[k] = self._with_slacks(rec, self.slack_rows[rec.index])

    @staticmethod
    def _with_slacks(record: EvaluationRecord, slacks) -> EvaluationRecord:
        return record.model_copy(update={"constraints": tuple(float(v) for v in slacks)})

    def _report(self, record: EvaluationRecord) -> None:
        self._user_callback(self._with_slacks(record, self._stash[np.asarray(record.theta, float).tobytes()]))

    def _slacks(self) -> np.ndarray:
        return np.array(self.slack_rows[: len(self.records)]).reshape(len(self.records), len(self.labels))

    def _move_box(self) -> None:
        """The trust-region check of the unconstrained run, centred on the constrained incumbent."""
        tr = self.trust_region
        if len(self.box_history) - 1 >= tr.max_moves:
            return
        best, _ = choose_best(np.array([r.J for r in self.records]), self._slacks())
        step = trust_region_step(self.box, np.asarray(self.records[best].theta), *self.global_bounds, tr)
        if step.any_moved:
            self.box = step.box
            self.box_history.append(BoxMove(len(self.records), step.box, step.faces, step.moved))
            self.hyperparameters, self.force_fit = None, True  # length scales belong to the old box

    # -- surrogate ---------------------------------------------------------------------------------

    def _surrogate_targets(self) -> tuple[np.ndarray, float]:
        """``[-log J, squashed slacks]`` per row; ``best_f`` is the best *feasible* target (else the worst)."""
        y = self._training_targets()
        S = squash(self._slacks())
        feasible = np.all(S <= 0, axis=1)
        best_f = float(y[feasible].max()) if feasible.any() else float(y.min())
        return np.column_stack([y, S]), best_f

    def _acquisition(self, model, best_f: float, q: int, step: int):
        """Constrained LogEI (``q = 1``), or qLogEI with the slacks as smoothed feasibility weights."""
        m = len(self.labels)
        if q == 1:
            from botorch.acquisition.analytic import LogConstrainedExpectedImprovement

            return LogConstrainedExpectedImprovement(model, best_f=best_f, objective_index=0,
                                                     constraints={i + 1: (None, 0.0) for i in range(m)})
        import torch
        from botorch.acquisition import qLogExpectedImprovement
        from botorch.acquisition.objective import GenericMCObjective
        from botorch.sampling import SobolQMCNormalSampler

        sampler = SobolQMCNormalSampler(torch.Size([self.config.mc_samples]), seed=_step_seed(self.config.seed, step))
        # BoTorch's constraint convention is the slacks' own: a sample is feasible where the value is <= 0.
        constraints = [lambda Z, i=i: Z[..., i + 1] for i in range(m)]
        return qLogExpectedImprovement(model, best_f=best_f, sampler=sampler,
                                       objective=GenericMCObjective(lambda Z, X=None: Z[..., 0]),
                                       constraints=constraints)

    # -- result --------------------------------------------------------------------------------------

    def constrained_result(self) -> ConstrainedTuningResult:
        base = self.result()
        J = np.array([r.J for r in self.records])
        S = self._slacks()
        best, feasible = choose_best(J, S)
        tolerance = self.trust_region.face_tolerance if self.trust_region else 0.02
        faces = face_positions(self.box, self.records[best].theta, tolerance)
        chosen = TuningResult(
            records=base.records, best_index=best, best_theta=np.array(self.records[best].theta),
            best_J=float(self.records[best].J), incumbent_trace=base.incumbent_trace,
            wall_time_s=base.wall_time_s, fit_time_s=base.fit_time_s,
            acquisition_time_s=base.acquisition_time_s, objective_time_s=base.objective_time_s,
            box_history=base.box_history, interior=tuple(f is None for f in faces),
        )
        violations = {lab: float(s) for lab, s in zip(self.labels, S[best]) if s > 0}
        return ConstrainedTuningResult(chosen, self.labels, S, feasible, best, violations)
