"""Error and actuation metrics of a simulation, and the paper's objective.

All error metrics are on the normalized tracking error ``e_n = r_n - y_n``:

* ``mae``, ``rmse``: mean absolute / root-mean-square error over the scenario;
* ``final_abs``: ``|e_n|`` at the last sample; ``max_abs``: the largest ``|e_n|``;
* ``tail_mae``, ``tail_rmse``: the same over the tail window (the last ``tail_fraction`` of the run);
* ``total_variation``: ``sum_k |u_n[k+1] - u_n[k]|`` per MV (actuation smoothness, normalized);
* ``saturation_fraction``: the fraction of steps where the MV command lay outside its actuator bounds.

The aggregate row pools every CV (and every MV for actuation metrics). The objective is the paper's
``J = MAE_n * max_t |e_n|`` over all CVs, with the penalty ``FAILURE_PENALTY`` for a failed run, so a
tuner can treat J as a total function.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .result import SimulationResult

FAILURE_PENALTY = 1.0e3


@dataclass(frozen=True)
class ErrorMetrics:
    mae: float
    rmse: float
    final_abs: float
    max_abs: float
    tail_mae: float
    tail_rmse: float

    def as_dict(self) -> dict[str, float]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class ActuationMetrics:
    total_variation: float
    saturation_fraction: float

    def as_dict(self) -> dict[str, float]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class Metrics:
    """Per-channel and aggregate metrics of one run, plus the objective ``J``."""

    objective: float
    failed: bool
    failure_reason: str | None
    aggregate: ErrorMetrics
    per_cv: dict[str, ErrorMetrics]
    actuation_aggregate: ActuationMetrics
    per_mv: dict[str, ActuationMetrics]
    tail_fraction: float = 0.05
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "objective": self.objective,
            "failed": self.failed,
            "failure_reason": self.failure_reason,
            "tail_fraction": self.tail_fraction,
            "aggregate": self.aggregate.as_dict(),
            "per_cv": {k: v.as_dict() for k, v in self.per_cv.items()},
            "actuation_aggregate": self.actuation_aggregate.as_dict(),
            "per_mv": {k: v.as_dict() for k, v in self.per_mv.items()},
        }


def _error_metrics(e: np.ndarray, tail: slice) -> ErrorMetrics:
    a = np.abs(e)
    return ErrorMetrics(
        mae=float(np.mean(a)),
        rmse=float(np.sqrt(np.mean(e**2))),
        final_abs=float(np.max(a[-1])) if a.ndim > 1 else float(a[-1]),
        max_abs=float(np.max(a)),
        tail_mae=float(np.mean(a[tail])),
        tail_rmse=float(np.sqrt(np.mean(e[tail] ** 2))),
    )


def _nan_errors() -> ErrorMetrics:
    nan = float("nan")
    return ErrorMetrics(nan, nan, nan, nan, nan, nan)


def objective_value(result: SimulationResult) -> float:
    """The paper's ``J = MAE_n * max|e_n|`` (penalty 1e3 for a failed or non-finite run)."""
    if result.failed:
        return FAILURE_PENALTY
    a = np.abs(result.e_n)
    j = float(np.mean(a) * np.max(a))
    return j if np.isfinite(j) else FAILURE_PENALTY


def compute_metrics(result: SimulationResult, *, tail_fraction: float = 0.05) -> Metrics:
    """All metrics of ``result``; the tail window is the last ``tail_fraction`` of the samples."""
    n = len(result.t)
    tail = slice(n - max(1, int(round(tail_fraction * n))), n)
    e = result.e_n
    finite = not result.failed and np.all(np.isfinite(e))
    if finite:
        per_cv = {name: _error_metrics(e[:, i], tail) for i, name in enumerate(result.cv_names)}
        aggregate = _error_metrics(e, tail)
    else:
        per_cv = {name: _nan_errors() for name in result.cv_names}
        aggregate = _nan_errors()
    per_mv = {}
    with np.errstate(invalid="ignore"):
        for j, name in enumerate(result.mv_names):
            u, cmd = result.u_n[:, j], result.u_cmd_n[:, j]
            tv = float(np.sum(np.abs(np.diff(u))))
            sat = float(np.mean((cmd > result.u_upper_n[j] + 1e-12) | (cmd < result.u_lower_n[j] - 1e-12)))
            per_mv[name] = ActuationMetrics(tv, sat)
    actuation = ActuationMetrics(
        total_variation=float(sum(m.total_variation for m in per_mv.values())),
        saturation_fraction=float(np.mean([m.saturation_fraction for m in per_mv.values()])) if per_mv else 0.0,
    )
    return Metrics(
        objective=objective_value(result),
        failed=not finite,
        failure_reason=result.failure_reason if result.failed else (None if finite else "non-finite error"),
        aggregate=aggregate,
        per_cv=per_cv,
        actuation_aggregate=actuation,
        per_mv=per_mv,
        tail_fraction=tail_fraction,
    )


@dataclass(frozen=True)
class CVChange:
    """How one CV's tracking changed from the baseline to the tuned controller (same scenario).

    ``mae_change_percent`` and ``max_abs_change_percent`` are ``(best - baseline) / baseline * 100``
    (None where the baseline is 0 or a run failed); ``worse`` flags a CV whose MAE grew, the
    thing J, a product pooled over all CVs, can hide.
    """

    cv: str
    mae_baseline: float
    mae_best: float
    mae_change_percent: float | None
    max_abs_baseline: float
    max_abs_best: float
    max_abs_change_percent: float | None
    worse: bool

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def _change(before: float, after: float) -> float | None:
    if not (np.isfinite(before) and np.isfinite(after)) or before == 0:
        return None
    return float((after - before) / abs(before) * 100.0)


def per_cv_changes(baseline: Metrics, best: Metrics) -> dict[str, CVChange]:
    """Per-CV MAE and peak-error change, baseline to best, with CVs that got worse flagged."""
    out = {}
    for cv, before in baseline.per_cv.items():
        after = best.per_cv.get(cv)
        if after is None:
            continue
        mae_change = _change(before.mae, after.mae)
        out[cv] = CVChange(cv=cv, mae_baseline=before.mae, mae_best=after.mae, mae_change_percent=mae_change,
                           max_abs_baseline=before.max_abs, max_abs_best=after.max_abs,
                           max_abs_change_percent=_change(before.max_abs, after.max_abs),
                           worse=bool(mae_change is not None and mae_change > 0.0))
    return out
