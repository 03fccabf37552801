"""SIMC fits and rules: synthetic first-order and integrating responses with known parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autoctl.analysis.simc import FirstOrderFit, fit_step_response, simc_pi
from autoctl.plant.adapter import load_plant
from autoctl.strategies.context import StrategyContext
from support.modules import example_plant, template_design
from support.plants import FIRST_ORDER_TAU_S, write_first_order

DT = 0.25
STEP = 0.01


def grid(horizon_s: float) -> np.ndarray:
    return np.arange(0.0, horizon_s + DT / 2, DT)


def first_order_response(t, k, tau, theta, y0=0.5):
    return y0 + STEP * k * np.where(t >= theta, 1 - np.exp(-(t - theta) / tau), 0.0)


# ---------------------------------------------------------------------- fits
@pytest.mark.parametrize(("k", "tau", "theta"), [(2.5, 20.0, 3.0), (-1.5, 8.0, 0.0), (0.3, 120.0, 10.0)])
def test_first_order_fit_recovers_gain_time_constant_and_dead_time(k, tau, theta):
    t = grid(15 * tau + theta)
    fit = fit_step_response(t, first_order_response(t, k, tau, theta), STEP, integrating=False, dt_s=DT)

    assert fit.kind == "first_order"
    assert fit.gain == pytest.approx(k, rel=1e-5)
    # theta is read where the response leaves 2 % of its final change (0.02 tau late), tau at 63 %.
    lag = -tau * math.log(0.98)
    assert fit.dead_time_s == pytest.approx(max(theta + lag, DT / 2), abs=DT)
    assert fit.time_constant_s == pytest.approx(tau - lag, abs=DT)
    assert fit.time_constant_s == pytest.approx(tau, rel=0.03, abs=2 * DT)  # within 3 % or a grid step or two


@pytest.mark.parametrize(("slope", "theta"), [(0.02, 2.0), (-0.5, 0.0), (1e-3, 15.0)])
def test_integrating_fit_recovers_slope_and_dead_time(slope, theta):
    t = grid(200.0)
    y = 0.5 + STEP * slope * np.maximum(t - theta, 0.0)
    fit = fit_step_response(t, y, STEP, integrating=True, dt_s=DT)

    assert fit.kind == "integrating" and fit.time_constant_s is None
    assert fit.gain == pytest.approx(slope, rel=1e-9)
    assert fit.dead_time_s == pytest.approx(max(theta, DT / 2), abs=1e-9)


def test_integrating_fit_with_a_lag_puts_the_lag_into_the_dead_time():
    """k' e^{-theta s} / (s (tau s + 1)): the ramp asymptote crosses zero at theta + tau."""
    slope, tau, theta = 0.05, 6.0, 1.0
    t = grid(300.0)
    s = np.maximum(t - theta, 0.0)
    y = 0.5 + STEP * slope * (s - tau * (1 - np.exp(-s / tau)))
    fit = fit_step_response(t, y, STEP, integrating=True, dt_s=DT)
    assert fit.gain == pytest.approx(slope, rel=1e-6)
    assert fit.dead_time_s == pytest.approx(theta + tau, rel=1e-6)


# ---------------------------------------------------------------------- rules
def test_simc_rules_for_an_integrating_process():
    fit = FirstOrderFit("integrating", gain=0.02, time_constant_s=None, dead_time_s=2.0)
    gains = simc_pi(fit, dt_control_s=DT)
    # tau_c = max(theta, 4 dt) = 2; Kc = 1 / (k' (tau_c + theta)); tau_I = 4 (tau_c + theta).
    assert gains["tau_c_s"] == 2.0
    assert gains["kp"] == pytest.approx(1 / (0.02 * 4.0))
    assert gains["tau_i_s"] == pytest.approx(16.0)
    assert gains["ki"] == pytest.approx(gains["kp"] / 16.0)
    # Without dead time the control interval bounds tau_c.
    assert simc_pi(FirstOrderFit("integrating", 0.02, None, 0.1), dt_control_s=DT)["tau_c_s"] == 4 * DT


def test_simc_rules_for_a_first_order_process():
    fit = FirstOrderFit("first_order", gain=-2.5, time_constant_s=20.0, dead_time_s=3.0)
    gains = simc_pi(fit, dt_control_s=DT)
    tc = 20.0 / 3  # max(theta, 4 dt, tau / 3)
    assert gains["tau_c_s"] == pytest.approx(tc)
    assert gains["kp"] == pytest.approx(20.0 / (2.5 * (tc + 3.0)))  # a magnitude: the loop sign has the direction
    assert gains["tau_i_s"] == pytest.approx(min(20.0, 4 * (tc + 3.0)))
    assert gains["ki"] == pytest.approx(gains["kp"] / gains["tau_i_s"])
    # A slow process is integrated over 4 (tau_c + theta), not tau.
    slow = simc_pi(FirstOrderFit("first_order", 1.0, 600.0, 1.0), dt_control_s=DT, tau_c_s=5.0)
    assert slow["tau_c_s"] == 5.0 and slow["tau_i_s"] == pytest.approx(24.0)


# ---------------------------------------------------------------------- through the strategy API
def test_simc_from_the_probe_of_a_known_first_order_plant(tmp_path):
    """dx/dt = (2 u + d - x) / 5: normalized gain 2 * 10 / 4 = 5, time constant 5 s, no dead time."""
    ctx = StrategyContext.from_plant(load_plant(write_first_order(tmp_path)))
    gains = ctx.simc_pi("y", "u")
    model = gains["model"]
    assert model["kind"] == "first_order"
    assert model["gain"] == pytest.approx(5.0, rel=2e-3)  # read at a finite horizon (~8 tau)
    assert model["time_constant_s"] == pytest.approx(FIRST_ORDER_TAU_S, rel=0.05)
    assert model["dead_time_s"] <= 0.15 * FIRST_ORDER_TAU_S
    expected = simc_pi(FirstOrderFit("first_order", model["gain"], model["time_constant_s"], model["dead_time_s"]),
                       dt_control_s=DT)
    assert {k: gains[k] for k in expected} == pytest.approx(expected)


def test_simc_preset_gains_of_the_template_design_are_reproduced_in_process():
    spec = template_design("quadruple_tank", "simc").outcome.controller_spec
    ctx = StrategyContext.from_plant(example_plant("quadruple_tank"))
    for i, loop in enumerate(spec.loops):
        gains = ctx.simc_pi(loop.cv, loop.mv)
        assert spec.parameters[spec.parameter_index(i, "kp")].initial == gains["kp"]
        assert spec.parameters[spec.parameter_index(i, "ki")].initial == gains["ki"]
