"""The static decoupler: its matrix, the spec field, and the engine's u = u_ff + D v with anti-windup through D."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from autoctl.controller import ControllerSpec
from autoctl.controller.decoupler import StaticDecoupler, input_mixing, inverse_decoupler
from autoctl.controller.pi import build_controller_step
from autoctl.plant import load_plant
from autoctl.plant.normalized import NormalizedPlant
from support.plants import INTERACTING_B, gas_preheater_spec_dict, two_loop_pi_spec, write_interacting_2x2

DT = 0.1
D = inverse_decoupler(np.array(INTERACTING_B))


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    return NormalizedPlant(load_plant(write_interacting_2x2(tmp_path_factory.mktemp("ia"))))


def step(spec: dict, plant, theta=None, c=(0.0, 0.0), y=(0.5, 0.5), r=(0.5, 0.5)):
    s = ControllerSpec.model_validate(spec)
    fn = build_controller_step(s, plant, DT)
    u, c_next, u_cmd = fn(s.theta_initial if theta is None else theta, c, y, r, [], 0.0)
    return tuple(np.asarray(v, float).ravel() for v in (u, c_next, u_cmd))


def test_inverse_decoupler_diagonalizes_the_gains_with_each_loops_own_gain():
    rng = np.random.default_rng(3)
    G = rng.normal(size=(3, 3)) + 3 * np.eye(3)
    D3 = inverse_decoupler(G)
    np.testing.assert_allclose(G @ D3, np.diag(np.diag(G)), atol=1e-12)
    with pytest.raises(ValueError, match="singular"):
        inverse_decoupler([[1.0, 2.0], [2.0, 4.0]])
    with pytest.raises(ValueError, match="no .*steady-state gain"):
        inverse_decoupler([[0.0, 1.0], [1.0, 1.0]])


def test_the_spec_field_is_validated():
    assert ControllerSpec.model_validate(two_loop_pi_spec(decoupler=D)).decoupler.array.shape == (2, 2)
    for bad, message in (([[1.0, 2.0], [2.0, 4.0]], "singular"), ([[1.0, 0.0]], "square"),
                         ([[1.0, float("nan")], [0.0, 1.0]], "finite")):
        with pytest.raises(ValidationError, match=message):
            ControllerSpec.model_validate(two_loop_pi_spec(decoupler=bad))
    with pytest.raises(ValidationError, match="loops x loops"):
        ControllerSpec.model_validate(two_loop_pi_spec(decoupler=np.eye(3)))


def test_a_spec_without_decoupler_reads_and_writes_as_before():
    # A stored schema-1 spec and the gas preheater's schema-2 spec: no decoupler, and none written back.
    stored = json.loads((Path(__file__).parent / "data" / "controller_spec_schema1_pid_pi.json").read_text())
    assert ControllerSpec.model_validate(stored).decoupler is None
    raw = gas_preheater_spec_dict()
    spec = ControllerSpec.model_validate(raw)
    assert spec.decoupler is None and "decoupler" not in spec.model_dump() and "decoupler" not in spec.model_dump_json()
    assert spec.input_mixing(["m_out", "Q"]) is None


def test_input_mixing_puts_d_on_the_paired_mvs_in_plant_order():
    dec = StaticDecoupler(matrix=[[1.0, 0.5], [0.25, 1.0]])
    M = input_mixing(dec, ["c", "a"], ["a", "b", "c"])  # loop 0 moves c, loop 1 moves a; b has no loop
    np.testing.assert_array_equal(M, [[1.0, 0.0, 0.25], [0.0, 1.0, 0.0], [0.5, 0.0, 1.0]])


def test_engine_u_is_the_feedforward_plus_d_times_the_loops_outputs(plant):
    y, r, c = (0.47, 0.52), (0.5, 0.5), (0.3, -0.2)
    _, c_plain, u_plain = step(two_loop_pi_spec(anti_windup="none"), plant, c=c, y=y, r=r)
    _, c_dec, u_dec = step(two_loop_pi_spec(decoupler=D, anti_windup="none"), plant, c=c, y=y, r=r)
    u_ff = np.asarray(plant.u_nominal_n)
    v = u_plain - u_ff  # each loop's own output
    np.testing.assert_allclose(u_dec, u_ff + D @ v, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(c_dec, c_plain)  # the loops' states do not depend on D
    # D = I is the decentralized controller, number for number.
    for aw in ("none", "clamping", "back_calculation"):
        plain = step(two_loop_pi_spec(anti_windup=aw), plant, c=c, y=y, r=r)
        identity = step(two_loop_pi_spec(decoupler=np.eye(2), anti_windup=aw), plant, c=c, y=y, r=r)
        for a, b in zip(plain, identity):
            np.testing.assert_array_equal(a, b)


def test_clamping_freezes_only_the_loops_that_push_a_saturated_mv_further(plant):
    # Large errors in both loops: u0 far above its upper bound, u1 below its lower bound.
    # D = [[1, -0.9], [-0.9, 1]]: loop 0 pushes u0 up (+1 * e0 > 0) and u1 down (-0.9 * e0 < 0);
    # loop 1 has a negative error, so it pushes u0 up (-0.9 * e1 > 0) and u1 down (e1 < 0).
    Dm = np.array([[1.0, -0.9], [-0.9, 1.0]])
    spec = two_loop_pi_spec(kp=(20.0, 20.0), decoupler=Dm)
    y, r = (0.2, 0.8), (0.5, 0.5)  # e0 = +0.3, e1 = -0.3
    u, c_next, u_cmd = step(spec, plant, y=y, r=r)
    lower, upper = plant.u_bounds_n
    assert u_cmd[0] > upper[0] and u_cmd[1] < lower[1]
    np.testing.assert_array_equal(c_next, [0.0, 0.0])  # both push their saturated MVs further: both frozen
    # Errors of the other sign for loop 1 only (e1 > 0): it now pulls u0 down and u1 up, out of saturation.
    u, c_next, u_cmd = step(spec, plant, y=(0.2, 0.49), r=r)
    assert u_cmd[0] > upper[0]
    assert c_next[0] == 0.0 and c_next[1] == pytest.approx(DT * 0.01)
    # Loop 1's own MV is not saturated but its column reaches the saturated u0 and pushes it further:
    # the decentralized rule (own MV only) would integrate, the rule with D freezes it.
    upper_only = np.array([[1.0, 0.9], [0.0, 1.0]])
    u, c_next, u_cmd = step(two_loop_pi_spec(kp=(20.0, 20.0), decoupler=upper_only), plant, y=(0.2, 0.49), r=r)
    assert u_cmd[0] > upper[0] and lower[1] < u_cmd[1] < upper[1]
    assert c_next[1] == 0.0
    _, c_plain, _ = step(two_loop_pi_spec(kp=(20.0, 20.0)), plant, y=(0.2, 0.49), r=r)
    assert c_plain[1] == pytest.approx(DT * 0.01)


def test_back_calculation_feeds_the_excess_back_through_d_inverse(plant):
    spec = two_loop_pi_spec(kp=(20.0, 20.0), decoupler=D, anti_windup="back_calculation")
    y, r = (0.2, 0.5), (0.5, 0.5)
    u, c_next, u_cmd = step(spec, plant, y=y, r=r)
    assert np.any(u != u_cmd), "the case must saturate an MV"
    e = np.array(r) - np.array(y)
    expected = DT * (e + 1.0 / 20.0 * np.linalg.solve(D, u - u_cmd))
    np.testing.assert_allclose(c_next, expected, rtol=1e-13, atol=1e-15)
