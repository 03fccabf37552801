"""Per-set-point-step quality: end offset, overshoot, settling time; worst offsets; failure groups."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from autoctl.report import control_quality as cq
from autoctl.report import tables
from autoctl.report.figures import _physical_map

DT, BLOCK, TAU = 0.5, 40.0, 4.0


def synthetic_run(overshoot: float = 0.0, offset: float = 0.0):
    """One CV: +0.1 step at t = 0, back to 0 at t = 40; first-order response with lag TAU.

    ``offset`` leaves a steady-state fraction of the step unreached; ``overshoot`` adds a
    decaying bump of that fraction of the step in the step's direction.
    """
    t = np.arange(0.0, 2 * BLOCK, DT)
    r = np.where(t < BLOCK, 0.1, 0.0)
    y = np.empty_like(t)
    for k, tk in enumerate(t):
        start, level, before = (0.0, 0.1, 0.0) if tk < BLOCK else (BLOCK, 0.0, 0.1)
        s = tk - start
        step = level - before
        target = level - offset * step
        y[k] = target + (before - target) * math.exp(-s / TAU) + overshoot * step * (s / TAU) * math.exp(1 - s / TAU)
    return {"t": t, "r_n": r[:, None], "y_n": y[:, None], "y": 1000 + 50 * y[:, None], "names": {"cv": ["A"]}}


SCENARIO = {"segments": [{"label": "A +0.1", "start_s": 0.0, "end_s": BLOCK, "channel": "A", "offset_n": 0.1},
                         {"label": "A nominal", "start_s": BLOCK, "end_s": 2 * BLOCK, "channel": "A", "offset_n": 0.0},
                         {"label": "d +0.1", "start_s": 2 * BLOCK, "end_s": 3 * BLOCK, "channel": "d", "offset_n": 0.1}]}


def test_a_first_order_step_settles_on_time_with_no_offset_or_overshoot():
    up, down = cq.setpoint_steps(SCENARIO, synthetic_run(), ["A"])
    assert (up.segment, up.label, down.segment) == (1, "A +0.1", 2)  # 1-based; the disturbance segment is skipped
    assert up.step_n == pytest.approx(0.1) and down.step_n == pytest.approx(-0.1)
    assert up.end_offset_percent == pytest.approx(100 * math.exp(-(BLOCK - DT) / TAU), abs=1e-9)
    assert up.overshoot_percent == 0.0 and down.overshoot_percent == 0.0
    # within 2 % of the step from tau * ln(50) = 15.6 s on, the first grid point after it
    assert up.settling_time_s == pytest.approx(math.ceil(TAU * math.log(50) / DT) * DT)


def test_the_table_judges_settling_with_the_runs_band():
    runs = {"baseline": synthetic_run(), "optimized": synthetic_run()}
    evidence = SimpleNamespace(configuration={"settling_band": 0.1})
    band = cq.run_settling_band(evidence)
    assert band == 0.1 and cq.run_settling_band(SimpleNamespace(configuration={})) == cq.SETTLING_BAND_FRACTION
    (_, wide), _ = cq.step_table(SCENARIO, runs, band_fraction=band)
    (_, narrow), _ = cq.step_table(SCENARIO, runs)
    # within 10 % from tau * ln(10) = 9.2 s on, within 2 % from 15.6 s
    assert wide.settling_time_s == pytest.approx(math.ceil(TAU * math.log(10) / DT) * DT)
    assert narrow.settling_time_s == pytest.approx(math.ceil(TAU * math.log(50) / DT) * DT)


def test_an_offset_is_measured_per_segment_and_blocks_settling():
    up, down = cq.setpoint_steps(SCENARIO, synthetic_run(offset=0.15), ["A"])
    assert up.end_offset_percent == pytest.approx(15.0, abs=0.01)
    assert down.end_offset_percent == pytest.approx(15.0, abs=0.01)
    assert up.settling_time_s is None


def test_overshoot_in_the_step_direction():
    up, down = cq.setpoint_steps(SCENARIO, synthetic_run(overshoot=0.3), ["A"])
    # (y - r) / step = e^-x (0.3 e x - 1), x = s / TAU, peaks at x = 1 + 1 / (0.3 e)
    x = 1 + 1 / (0.3 * math.e)
    assert up.overshoot_percent == pytest.approx(100 * math.exp(-x) * (0.3 * math.e * x - 1), rel=0.01)
    assert down.overshoot_percent == pytest.approx(up.overshoot_percent, rel=1e-6)


def test_worst_end_offsets_and_table_one_rows():
    base = cq.setpoint_steps(SCENARIO, synthetic_run(offset=0.2), ["A"])
    opt = cq.setpoint_steps(SCENARIO, synthetic_run(offset=0.05), ["A"])
    worst = cq.worst_end_offsets(list(zip(base, opt)))
    assert worst["A"] == pytest.approx((20.0, 5.0), abs=0.01)
    rows = [tables.MetricRow("error", "A", "mae", "MAE", 1.0, 0.5), tables.MetricRow("error", "A", "rmse", "RMSE", 1, 1),
            tables.MetricRow("actuation", "u", "total_variation", "Total variation", 1, 2)]
    out = tables.with_worst_end_offsets(rows, worst)
    assert [r.metric for r in out] == ["mae", "rmse", "worst_end_offset_percent", "total_variation"]
    assert out[2].change_percent == pytest.approx(-75.0, abs=0.1)


def test_failed_evaluations_are_grouped_by_reason_with_one_based_numbers():
    evaluations = [SimpleNamespace(index=i, failed=f, failure_reason=r) for i, f, r in [
        (0, False, None), (1, True, "T left its bounds at t = 12.5 s"), (2, True, "non-finite state"),
        (3, True, "T left its bounds at t = 30 s"), (4, True, None)]]
    assert cq.failure_groups(evaluations) == [("T left its bounds at t = … s", [2, 4]), ("non-finite state", [3]),
                                              ("no reason recorded", [5])]


def test_physical_axis_map_is_read_off_the_replay():
    run = synthetic_run()
    a, b = _physical_map(run, "cv", 0)
    assert (a, b) == pytest.approx((1000.0, 50.0))
    flat = {**run, "y_n": np.zeros_like(run["y_n"])}
    assert _physical_map(flat, "cv", 0) is None  # a channel that never moves stays normalized
