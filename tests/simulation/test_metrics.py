"""Metrics and the objective on small hand-computed trajectories."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autoctl.simulation import FAILURE_PENALTY, SimulationResult, compute_metrics, objective_value


def make_result(e, u, u_cmd, *, failed=False, reason=None):
    """A result with tracking error ``e`` (``r_n = 0.5``, ``y_n = 0.5 - e``), MVs bounded to [0, 1]."""
    e, u, u_cmd = (np.asarray(a, float) for a in (e, u, u_cmd))
    n = len(e)
    r_n = np.full_like(e, 0.5)
    zeros = np.zeros((n, 0))
    return SimulationResult(
        t=np.arange(n) * 0.25, state_names=(), cv_names=("a", "b"), mv_names=("u1", "u2"), disturbance_names=(),
        x=zeros, x_physical=zeros, y_n=r_n - e, r_n=r_n, u_n=u, u_cmd_n=u_cmd, d_n=zeros,
        y=r_n - e, r=r_n, u=u, d=zeros, x_final=np.zeros(0),
        u_lower_n=np.zeros(2), u_upper_n=np.ones(2), failed=failed, failure_reason=reason,
        failure_time_s=0.5 if failed else None,
    )


E = [[0.1, -0.2], [0.0, 0.4], [-0.3, 0.0], [0.2, -0.1]]
U = [[0.5, 0.0], [0.7, 0.0], [0.4, 1.0], [0.4, 1.0]]
U_CMD = [[0.5, 0.0], [1.2, 0.0], [0.4, 1.0], [-0.1, 1.0]]  # u1 out of bounds twice; u2 only touches 1.0


@pytest.fixture
def metrics():
    return compute_metrics(make_result(E, U, U_CMD), tail_fraction=0.5)


def test_aggregate_error_metrics(metrics):
    m = metrics.aggregate
    assert m.mae == pytest.approx(1.3 / 8, rel=1e-14)  # |e| sums to 1.3 over 8 samples
    assert m.rmse == pytest.approx(math.sqrt(0.35 / 8), rel=1e-14)  # e^2 sums to 0.35
    assert m.final_abs == pytest.approx(0.2)  # the larger |e| at the last sample
    assert m.max_abs == pytest.approx(0.4)
    assert m.tail_mae == pytest.approx(0.6 / 4)  # last 2 samples: 0.3, 0, 0.2, 0.1
    assert m.tail_rmse == pytest.approx(math.sqrt(0.14 / 4))


def test_per_cv_error_metrics(metrics):
    a, b = metrics.per_cv["a"], metrics.per_cv["b"]
    assert (a.mae, a.max_abs, a.final_abs) == pytest.approx((0.6 / 4, 0.3, 0.2))
    assert a.rmse == pytest.approx(math.sqrt(0.14 / 4))
    assert (b.mae, b.max_abs, b.final_abs) == pytest.approx((0.7 / 4, 0.4, 0.1))
    assert (b.tail_mae, b.tail_rmse) == pytest.approx((0.05, math.sqrt(0.01 / 2)))


def test_objective_is_mae_times_max(metrics):
    assert metrics.objective == pytest.approx(1.3 / 8 * 0.4, rel=1e-14)
    assert objective_value(make_result(E, U, U_CMD)) == metrics.objective
    assert not metrics.failed and metrics.failure_reason is None


def test_actuation_metrics(metrics):
    assert metrics.per_mv["u1"].total_variation == pytest.approx(0.2 + 0.3 + 0.0)
    assert metrics.per_mv["u2"].total_variation == pytest.approx(1.0)
    assert metrics.actuation_aggregate.total_variation == pytest.approx(1.5)
    assert metrics.per_mv["u1"].saturation_fraction == 0.5  # commands 1.2 and -0.1
    assert metrics.per_mv["u2"].saturation_fraction == 0.0  # 1.0 is on the bound, not beyond it
    assert metrics.actuation_aggregate.saturation_fraction == 0.25  # mean over MVs


def test_default_tail_is_the_last_five_percent():
    e = np.zeros((40, 2))
    e[-2:, 0] = [0.2, 0.4]  # only the last 2 of 40 samples are non-zero
    m = compute_metrics(make_result(e, np.zeros((40, 2)), np.zeros((40, 2))))
    assert m.tail_fraction == 0.05
    assert m.aggregate.tail_mae == pytest.approx(0.6 / 4)
    assert m.aggregate.mae == pytest.approx(0.6 / 80)
    # A tail shorter than one sample still covers the last sample.
    short = compute_metrics(make_result(E, U, U_CMD))
    assert short.aggregate.tail_mae == pytest.approx(0.15)


def test_failed_run_gets_the_penalty_and_nan_errors():
    r = make_result(E, U, U_CMD, failed=True, reason="state m fell below its lower bound at t = 0.5 s")
    m = compute_metrics(r)
    assert m.objective == objective_value(r) == FAILURE_PENALTY == 1e3
    assert m.failed and m.failure_reason == r.failure_reason
    assert all(math.isnan(v) for v in m.aggregate.as_dict().values())
    assert all(math.isnan(v) for v in m.per_cv["a"].as_dict().values())
    assert m.per_mv["u1"].total_variation == pytest.approx(0.5)  # actuation is still reported


def test_non_finite_error_is_a_failure_even_if_not_flagged():
    e = np.array(E)
    e[2, 1] = np.nan
    m = compute_metrics(make_result(e, U, U_CMD))
    assert m.objective == FAILURE_PENALTY and m.failed and m.failure_reason == "non-finite error"


def test_as_dict_is_plain_data(metrics):
    d = metrics.as_dict()
    assert d["objective"] == metrics.objective
    assert d["aggregate"]["mae"] == metrics.aggregate.mae
    assert set(d["per_cv"]) == {"a", "b"} and set(d["per_mv"]) == {"u1", "u2"}
