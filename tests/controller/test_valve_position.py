"""Valve-position (mid-ranging) control: the spec field, and the engine's VPC on the fast MV's command."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from autoctl.controller import ControllerSpec
from autoctl.controller.laws import Matrices, PILaw
from autoctl.controller.pi import build_controller_step, initial_controller_state
from autoctl.controller.valve_position import vpc_sign, with_valve_position
from autoctl.plant import load_plant
from autoctl.plant.normalized import NormalizedPlant
from support.plants import TRIM_HEATER, gas_preheater_spec_dict, mid_ranging_spec

MODEL = TRIM_HEATER
DT = 0.1


@pytest.fixture(scope="module")
def plant():
    return NormalizedPlant(load_plant(MODEL))


def step(spec: ControllerSpec, plant, c, y, r, theta=None):
    fn = build_controller_step(spec, plant, DT)
    out = fn(spec.theta_initial if theta is None else theta, c, [y], [r], [plant.d_nominal_n[0]], 0.0)
    return tuple(np.asarray(v, float).ravel() for v in out)


def test_the_spec_field_is_validated_and_absent_from_specs_without_it():
    spec = ControllerSpec.model_validate(mid_ranging_spec())
    assert spec.controller_state_names == ["I_T_tank", "I_vp_u_steam"] and spec.n_controller_states == 2
    assert spec.valve_position_gains(spec.theta_initial) == {"kp": 0.05, "ki": 0.01}
    assert ControllerSpec.model_validate(mid_ranging_spec(kp_v=None)).valve_position_gains([3.0, 3.0, 0.02]) == \
        {"kp": 0.0, "ki": 0.02}
    assert ControllerSpec.model_validate(spec.model_dump()) == spec  # round trip
    for bad, message in ((dict(fast_mv="u_steam", slow_mv="Q_trim"), "fast_mv: 'u_steam' is no loop's MV"),
                         (dict(slow_mv="Q_trim"), "already a loop's MV")):
        with pytest.raises(ValidationError, match=message):
            ControllerSpec.model_validate(mid_ranging_spec(**bad))
    no_ki = mid_ranging_spec()
    no_ki["parameters"] = [p for p in no_ki["parameters"] if p["name"] != "Ki_vp"]
    with pytest.raises(ValidationError, match="valve-position loop needs its integral gain"):
        ControllerSpec.model_validate(no_ki)
    without = {k: v for k, v in mid_ranging_spec().items() if k != "valve_position"}
    with pytest.raises(ValidationError, match="loop 1 does not exist"):
        ControllerSpec.model_validate(without)
    plain = ControllerSpec.model_validate(gas_preheater_spec_dict())
    assert plain.valve_position is None and "valve_position" not in plain.model_dump_json()


def test_the_vpc_is_the_pi_law_on_the_fast_mvs_position(plant):
    spec = ControllerSpec.model_validate(mid_ranging_spec(anti_windup="none", resting_value_n=0.45))
    c, y, r = np.array([0.02, 0.3]), 0.47, 0.5
    u, c_next, u_cmd = step(spec, plant, c, y, r)
    e = r - y
    fast = plant.u_nominal_n[0] + (3.0 * e + 3.0 * c[0])
    e_v = 0.45 - fast
    np.testing.assert_allclose(u_cmd, [fast, plant.u_nominal_n[1] - (0.05 * e_v + 0.01 * c[1])], rtol=0, atol=1e-15)
    np.testing.assert_allclose(c_next, [c[0] + DT * e, c[1] + DT * e_v], rtol=0, atol=1e-15)
    # Past its limit the fast MV's position, not its command, is what the VPC sees.
    _, c_sat, u_cmd_sat = step(spec, plant, np.array([0.5, 0.3]), y, r)
    assert u_cmd_sat[0] > 1.0
    np.testing.assert_allclose(c_sat[1], 0.3 + DT * (0.45 - 1.0), rtol=0, atol=1e-15)
    assert vpc_sign(1, 1) == -1 and vpc_sign(1, -1) == 1
    np.testing.assert_array_equal(initial_controller_state(spec, [0.5], ["T_tank"]), [0.0, 0.0])


@pytest.mark.parametrize("anti_windup", ["clamping", "back_calculation"])
def test_the_vpc_integrator_stops_winding_up_when_the_slow_mv_saturates(plant, anti_windup):
    spec = ControllerSpec.model_validate(mid_ranging_spec(anti_windup=anti_windup, kp_v=None, ki_v=0.5))
    # The fast MV far above rest (e_v < 0, sign -1: the VPC opens the steam valve) and the valve past open.
    c = np.array([0.3, -2.0])
    u, c_next, u_cmd = step(spec, plant, c, 0.5, 0.5)
    assert u_cmd[1] > 1.0 and u[1] == 1.0
    if anti_windup == "clamping":
        assert c_next[1] == c[1]  # frozen: it would push the valve further open
    else:
        assert c_next[1] > c[1]  # bled back towards the bound
        # Tt = max(Ti, dt) = dt for an integral-only VPC: the next command is at the bound.
        _, _, u_cmd_next = step(spec, plant, c_next, 0.5, 0.5)
        np.testing.assert_allclose(u_cmd_next[1], 1.0, atol=0.05)
    # Pulling back out of saturation, it integrates.
    _, c_back, _ = step(spec, plant, np.array([-0.3, -2.0]), 0.5, 0.5)
    assert c_back[1] != c[1]


def test_with_valve_position_puts_the_vpc_in_series_after_the_fast_row():
    law = PILaw(1)
    K = law.error_feedback({"kp": 2.0, "ki": 0.5}, DT)
    K2 = Matrices(K.A, K.B, np.vstack([K.C, [[0.0]]]), np.vstack([K.D, [[0.0]]]))
    vpc = PILaw(-1).error_feedback({"kp": 0.1, "ki": 0.02}, DT)
    M = with_valve_position(K2, vpc, 0, 1)
    rng = np.random.default_rng(0)
    z, zv, x = np.zeros(1), np.zeros(1), np.zeros(2)
    for e in rng.normal(size=20):
        v = K.C @ z + K.D[:, 0] * e
        u_slow = vpc.C @ zv + vpc.D[:, 0] * (-v)
        u = M.C @ x + M.D[:, 0] * e
        np.testing.assert_allclose(u, [v[0], u_slow[0]], atol=1e-14)
        z, zv, x = K.A @ z + K.B[:, 0] * e, vpc.A @ zv + vpc.B[:, 0] * (-v), M.A @ x + M.B[:, 0] * e
    with pytest.raises(ValueError, match="spare MV"):
        with_valve_position(K2, vpc, 1, 0)
