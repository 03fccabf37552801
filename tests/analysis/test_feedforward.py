"""When a measured disturbance gets a lead-lag feedforward: the channels' time constants from the linearization."""

from __future__ import annotations

import numpy as np
import pytest

from autoctl.analysis.feedforward import LEADLAG_TIME_RATIO, leadlag_feedforward
from autoctl.analysis.linear import LinearModel


def _plant(tau_u: float, tau_d: float, k_u: float = 2.0, k_d: float = -0.5, integrating: bool = False) -> LinearModel:
    """``y = x_u + x_d``, ``x_u = k_u / (tau_u s + 1) u`` (or ``k_u / s``), ``x_d = k_d / (tau_d s + 1) d``."""
    A = np.diag([0.0 if integrating else -1.0 / tau_u, -1.0 / tau_d])
    B = np.array([[k_u if integrating else k_u / tau_u], [0.0]])
    Bd = np.array([[0.0], [k_d / tau_d]])
    return LinearModel(A, B, Bd, np.array([[1.0, 1.0]]), np.zeros((1, 1)), np.zeros((1, 1)))


def test_a_disturbance_five_times_faster_than_the_mv_gets_the_ideal_lead_lag():
    out = leadlag_feedforward(_plant(5.0, 1.0), 0, 0, 0, dt=0.05)
    assert out["chosen"] and out["lead_time_s"] == pytest.approx(5.0) and out["lag_time_s"] == pytest.approx(1.0)
    # -G_d / G_u = -(k_d / k_u) (...) = +0.25 (...): the feedforward adds where the disturbance takes away.
    assert out["kff"] == pytest.approx(0.25) and out["feedforward_sign"] == 1
    assert "faster than the MV" in out["reason"]
    assert leadlag_feedforward(_plant(1.0, 5.0, k_d=0.5), 0, 0, 0, dt=0.05)["feedforward_sign"] == -1


def test_one_time_scale_or_an_integrating_mv_channel_keeps_the_static_rule():
    near = 5.0 / (0.9 * LEADLAG_TIME_RATIO)
    out = leadlag_feedforward(_plant(5.0, near), 0, 0, 0, dt=0.05)
    assert not out["chosen"] and "one time scale" in out["reason"]
    out = leadlag_feedforward(_plant(5.0, 1.0, integrating=True), 0, 0, 0, dt=0.05)
    assert not out["chosen"] and "integrating" in out["reason"]
