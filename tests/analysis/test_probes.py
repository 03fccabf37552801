"""Held-step probes and finite-horizon gains: analytic on a toy lag, linearization on the examples."""

from __future__ import annotations

import numpy as np
import pytest

from autoctl.analysis.interaction import relative_gain_array
from autoctl.analysis.linear import linearize
from autoctl.analysis.probes import ProbeSettings, closed_loop_step_probe, held_step_response, step_gain_matrix
from autoctl.plant.adapter import load_plant
from autoctl.strategies.context import StrategyContext
from support.modules import example_plant, template_design
from support.plants import FIRST_ORDER_TAU_S, write_first_order

# The toy lag dx/dt = (2 u + w - x) / 5 in normalized coordinates: u in [0, 10] (min-max, du = 10 du_n),
# w and y nominal-centred with spans 1 and 2 (dw = 2 dw_n, dy_n = dy / 4).
GAIN_U_N = 2.0 * 10.0 / 4.0
GAIN_D_N = 1.0 * 2.0 / 4.0


@pytest.fixture(scope="module")
def lag(tmp_path_factory):
    return load_plant(write_first_order(tmp_path_factory.mktemp("lag")))


@pytest.fixture(scope="module", params=["gas_preheater", "quadruple_tank"])
def example(request):
    plant = example_plant(request.param)
    return plant, step_gain_matrix(plant, ProbeSettings())


def lag_step(t, gain):
    return gain * (1 - np.exp(-np.asarray(t) / FIRST_ORDER_TAU_S))


# ---------------------------------------------------------------------- the toy lag
def test_held_step_response_of_a_first_order_lag(lag):
    r = held_step_response(lag, "u", 0.01, 30.0)
    assert r.t[0] == 0.0 and r.t[-1] == pytest.approx(30.0, abs=0.25)
    np.testing.assert_allclose(r.y_n[:, 0] - 0.5, 0.01 * lag_step(r.t, GAIN_U_N), atol=1e-9)
    d = held_step_response(lag, "w", -0.02, 30.0)
    np.testing.assert_allclose(d.y_n[:, 0] - 0.5, -0.02 * lag_step(d.t, GAIN_D_N), atol=1e-9)


def test_held_step_needs_an_input_channel(lag):
    with pytest.raises(ValueError, match="'y' is a cv; a held step needs an MV or a measured disturbance"):
        held_step_response(lag, "y", 0.01, 10.0)


def test_gain_matrix_of_a_first_order_lag(lag):
    probe = step_gain_matrix(lag, ProbeSettings())
    # Read at twice the 2 % settling time, tau ln 50.
    assert probe.horizon_s == pytest.approx(2 * FIRST_ORDER_TAU_S * np.log(50), abs=0.5)
    np.testing.assert_allclose(probe.G_u, [[lag_step(probe.horizon_s, GAIN_U_N)]], rtol=1e-8)
    np.testing.assert_allclose(probe.G_d, [[lag_step(probe.horizon_s, GAIN_D_N)]], rtol=1e-8)
    assert probe.G_u[0, 0] == pytest.approx(GAIN_U_N, rel=1e-3)  # effectively the steady-state gain
    assert not probe.integrating_u.any()
    assert (probe.cv_names, probe.mv_names, probe.disturbance_names) == (("y",), ("u",), ("w",))
    assert set(probe.responses) == {"u", "w"}


def test_a_shorter_maximum_horizon_caps_the_reading(lag):
    probe = step_gain_matrix(lag, ProbeSettings(max_horizon_s=10.0))
    assert probe.horizon_s <= 10.0
    np.testing.assert_allclose(probe.G_u, [[lag_step(probe.horizon_s, GAIN_U_N)]], rtol=1e-8)


# ---------------------------------------------------------------------- the example plants
def test_probed_gains_match_the_linearization_at_the_probe_horizon(example):
    plant, probe = example
    model = linearize(plant)
    np.testing.assert_allclose(probe.G_u, model.step_gain(probe.horizon_s), rtol=1e-3)
    np.testing.assert_allclose(probe.G_d, model.step_gain(probe.horizon_s, inputs="disturbance"), rtol=1e-3)
    np.testing.assert_allclose(relative_gain_array(probe.G_u), relative_gain_array(model.step_gain(probe.horizon_s)),
                               atol=1e-3)


def test_probe_horizon_is_cut_by_excursion_or_capped(example):
    plant, probe = example
    if plant.name == "gas_preheater":
        # The mass inventory integrates: the reading stops before any output leaves the excursion band.
        assert probe.integrating_u.tolist() == [[True, False], [False, False]]
        assert probe.horizon_s < 600.0
        k = int(round(probe.horizon_s / 0.25))
        for up, down in probe.responses.values():
            for r in (up, down):
                assert np.abs(r.y_n[: k + 1] - r.y_n[0]).max() <= 0.2
    else:
        # Slow, self-regulating tanks: read at the end of the window.
        assert not probe.integrating_u.any()
        assert probe.horizon_s == pytest.approx(600.0, abs=0.25)


def test_probe_of_the_template_pairing_is_the_same_probe(example):
    plant, probe = example
    pairing = template_design(plant.name).outcome.pairing
    assert pairing.probe_horizon_s == probe.horizon_s
    np.testing.assert_array_equal(pairing.gain_matrix, probe.G_u)


def test_probe_settings_round_trip():
    s = ProbeSettings(step_n=0.02, max_horizon_s=100.0)
    assert ProbeSettings(**s.as_dict()) == s
    assert s.as_dict() == {"step_n": 0.02, "max_horizon_s": 100.0, "max_excursion_n": 0.2,
                           "settle_fraction": 0.02, "dt_control_s": 0.25}


def test_strategy_api_probe_returns_plain_data(lag):
    ctx = StrategyContext.from_plant(lag)
    probe = ctx.probe_gains()
    assert type(probe["G_u"][0][0]) is float and type(probe["integrating"][0][0]) is bool
    assert probe["settings"] == ProbeSettings().as_dict()
    assert probe == ctx.probe_gains()
    response = ctx.held_step_response("u", 0.01, 5.0)
    assert set(response) == {"t", "y_n"} and list(response["y_n"]) == ["y"]


# ---------------------------------------------------------------------- closed loop
def test_closed_loop_step_probe_follows_the_set_point():
    plant = example_plant("gas_preheater")
    spec = template_design("gas_preheater").outcome.controller_spec
    r = closed_loop_step_probe(plant, spec, "T", step_n=0.1, horizon_s=60.0)
    assert not r.failed
    i = list(r.cv_names).index("T")
    assert r.y_n[0, i] == pytest.approx(0.5, abs=1e-9)
    # Kp = 1 on a gain of ~13 leaves a proportional offset of ~0.1 / 14 that Ki = 0.001 removes only slowly.
    assert 0.6 - 0.1 / 10 < r.y_n[-1, i] < 0.6
