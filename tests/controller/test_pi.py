"""The compiled PI step (autoctl.controller.pi.build_controller_step) on the gas preheater.

Loop 0: P <- m_out (sign -1), loop 1: T <- Q (sign +1). theta = [kp_P, ki_P, kp_T, ki_T].
Normalized nominal MVs: m_out_n = 100/300 = 1/3, Q_n = (8.12e7 + 2e8) / 4e8 = 0.703.
"""

from __future__ import annotations

import numpy as np
import pytest

from autoctl.controller import ControllerSpec
from autoctl.controller.pi import build_controller_step, build_open_loop_step, initial_controller_state
from autoctl.plant import load_plant
from autoctl.plant.normalized import NormalizedPlant
from support.plants import GAS_PREHEATER, gas_preheater_spec_dict

DT_S = 0.25
NOMINAL_U_N = [1 / 3, 0.703]


@pytest.fixture(scope="module")
def gas():
    return NormalizedPlant(load_plant(GAS_PREHEATER))


def controller(gas, *, feedforward: bool = True, anti_windup: str = "clamping", **anti_windup_options):
    raw = gas_preheater_spec_dict(anti_windup={"kind": anti_windup, **anti_windup_options})
    if not feedforward:
        raw["feedforward"] = []  # u_ff is the nominal MV vector
    return build_controller_step(ControllerSpec.model_validate(raw), gas, DT_S)


def step(fn, theta, c=(0.0, 0.0), y_n=(0.5, 0.5), r_n=(0.5, 0.5), d_n=(0.5, 0.5), t=0.0):
    u_n, c_next, u_cmd_n = fn(theta, c, y_n, r_n, d_n, t)
    return np.asarray(u_n, float).ravel(), np.asarray(c_next, float).ravel(), np.asarray(u_cmd_n, float).ravel()


def test_step_function_signature(gas):
    fn = controller(gas)
    assert fn.name_in() == ["theta", "c", "y_n", "r_n", "d_n", "t"]
    assert fn.name_out() == ["u_n", "c_next", "u_cmd_n"]
    assert initial_controller_state(ControllerSpec.model_validate(gas_preheater_spec_dict())).tolist() == [0.0, 0.0]


def test_zero_error_at_nominal_gives_the_nominal_mvs_through_consistent_feedforward(gas):
    u_n, c_next, u_cmd_n = step(controller(gas), [1.0, 0.001, 1.0, 0.001])
    assert u_n == pytest.approx(NOMINAL_U_N, rel=1e-12)
    assert u_cmd_n == pytest.approx(NOMINAL_U_N, rel=1e-12)
    assert c_next.tolist() == [0.0, 0.0]


def test_feedforward_follows_the_measured_disturbance(gas):
    # m_in: d_n = 0.6 is 120 kg/s, so m_out_ff = 120/300 = 0.4; Q_ff = 120 c_p 280 W.
    u_n, _, _ = step(controller(gas), [0.0, 0.0, 0.0, 0.0], d_n=(0.6, 0.5))
    q_ff = 120.0 * 2900.0 * 280.0
    assert u_n == pytest.approx([0.4, (q_ff + 2e8) / 4e8], rel=1e-12)


def test_feedforward_in_normalized_coordinates(gas):
    raw = gas_preheater_spec_dict()
    raw["feedforward"] = [{"mv": "m_out", "expression": "0.2 + 0.5*(m_in - m_in_nom)", "coordinates": "normalized"}]
    fn = build_controller_step(ControllerSpec.model_validate(raw), gas, DT_S)
    u_n, _, _ = step(fn, [0.0] * 4, d_n=(0.7, 0.5))
    assert u_n == pytest.approx([0.2 + 0.5 * 0.2, 0.703], rel=1e-12)


def test_proportional_action_uses_the_loop_sign(gas):
    fn = controller(gas, feedforward=False)
    # Pressure 0.1 below its set-point: the P loop (sign -1) closes the outlet.
    u_n, _, _ = step(fn, [2.0, 0.0, 3.0, 0.0], y_n=(0.4, 0.5))
    assert u_n == pytest.approx([1 / 3 - 2.0 * 0.1, 0.703], rel=1e-12)
    # Temperature 0.05 below its set-point: the T loop (sign +1) heats.
    u_n, _, _ = step(fn, [2.0, 0.0, 3.0, 0.0], r_n=(0.5, 0.55))
    assert u_n == pytest.approx([1 / 3, 0.703 + 3.0 * 0.05], rel=1e-12)


def test_integral_action_uses_the_loop_sign_and_integrates_the_error(gas):
    fn = controller(gas, feedforward=False)
    u_n, c_next, _ = step(fn, [0.0, 0.01, 0.0, 0.02], c=(4.0, -3.0), y_n=(0.45, 0.6))
    assert u_n == pytest.approx([1 / 3 - 0.01 * 4.0, 0.703 + 0.02 * -3.0], rel=1e-12)
    # e = r - y = (0.05, -0.1); I_next = I + dt * e.
    assert c_next == pytest.approx([4.0 + DT_S * 0.05, -3.0 - DT_S * 0.1], rel=1e-12)


def test_saturation_clips_to_the_normalized_actuator_bounds(gas):
    fn = controller(gas, feedforward=False)
    u_n, _, u_cmd_n = step(fn, [10.0, 0.0, 10.0, 0.0], y_n=(0.9, 0.3))
    # P far above set-point opens the outlet fully; T far below set-point heats fully.
    assert u_cmd_n == pytest.approx([1 / 3 + 4.0, 0.703 + 2.0], rel=1e-12)
    assert u_n.tolist() == [1.0, 1.0]
    u_n, _, _ = step(fn, [10.0, 0.0, 10.0, 0.0], y_n=(0.1, 0.7))
    assert u_n.tolist() == [0.0, 0.0]


def test_open_loop_step_clips_the_manual_signal(gas):
    fn = build_open_loop_step(gas)
    u_n, c_next, u_cmd = fn([], [], [0.5, 0.5], [0.5, 0.5], [0.5, 0.5], 0.0, [1.5, 0.25])
    assert np.asarray(u_n).ravel().tolist() == [1.0, 0.25]
    assert np.asarray(u_cmd).ravel().tolist() == [1.5, 0.25]


# ---------------------------------------------------------------------- anti-windup
def integrator_history(fn, theta, y_n, n_steps: int = 800) -> np.ndarray:
    """Drive the step function with a constant error; the integrator states after each step.

    Asserts that both MVs are saturated high at every step, so the history shows windup alone.
    """
    c = np.zeros(2)
    history = []
    for k in range(n_steps):
        u_n, c, u_cmd_n = step(fn, theta, c=c, y_n=y_n, t=k * DT_S)
        assert u_n.tolist() == [1.0, 1.0] and (u_cmd_n > 1.0).all(), f"not saturated at step {k}"
        history.append(c)
    return np.array(history)


# P 0.4 above its set-point (e_P = -0.4, sign -1) and T 0.4 below (e_T = +0.4, sign +1): with kp = 2 the
# P-part alone drives both MVs above their upper bound from the first step.
KP, KI = 2.0, 0.1
THETA = [KP, KI, KP, KI]
SATURATING_Y_N = (0.9, 0.1)
ERROR = np.array([-0.4, 0.4])


def test_without_anti_windup_the_integrator_grows_linearly(gas):
    history = integrator_history(controller(gas, feedforward=False, anti_windup="none"), THETA, SATURATING_Y_N)
    steps = np.arange(1, len(history) + 1)[:, None]
    assert history == pytest.approx(steps * DT_S * ERROR, rel=1e-9)


def test_clamping_freezes_the_integrator_in_saturation(gas):
    history = integrator_history(controller(gas, feedforward=False, anti_windup="clamping"), THETA, SATURATING_Y_N)
    assert np.abs(history).max() == 0.0


def test_clamping_also_freezes_the_integrator_in_low_saturation(gas):
    fn = controller(gas, feedforward=False, anti_windup="clamping")
    u_n, c_next, _ = step(fn, THETA, y_n=(0.1, 0.9))  # P below and T above their set-points: both MVs low
    assert u_n.tolist() == [0.0, 0.0]
    assert c_next.tolist() == [0.0, 0.0]


def test_clamping_integrates_when_the_error_pulls_out_of_saturation(gas):
    fn = controller(gas, feedforward=False, anti_windup="clamping")
    # T loop saturated high by a large integrator, but T now above its set-point: integrate down.
    u_n, c_next, _ = step(fn, THETA, c=(0.0, 10.0), y_n=(0.5, 0.6))
    assert u_n[1] == 1.0
    assert c_next[1] == pytest.approx(10.0 - DT_S * 0.1, rel=1e-12)


def test_back_calculation_bounds_the_integrator_at_the_saturation_level(gas):
    history = integrator_history(
        controller(gas, feedforward=False, anti_windup="back_calculation"), THETA, SATURATING_Y_N, n_steps=2000
    )
    # Fixed point of I += dt (e + sign (u_sat - u_cmd) / kp): u_ff + sign ki I = u_max, i.e. the integral
    # part alone holds the MV at its bound.
    fixed_point = np.array([-(1.0 - 1 / 3) / KI, (1.0 - 0.703) / KI])
    assert np.abs(history).max() <= np.abs(fixed_point).max() * (1 + 1e-9)
    assert history[-1] == pytest.approx(fixed_point, rel=1e-6)
    assert np.abs(np.diff(history[-10:], axis=0)).max() < 1e-6


def test_back_calculation_with_a_tracking_time(gas):
    fn = controller(gas, feedforward=False, anti_windup="back_calculation", tracking_time_s=5.0)
    history = integrator_history(fn, THETA, SATURATING_Y_N, n_steps=2000)
    # Fixed point of e + sign (u_sat - u_cmd) / (ki Tt) = 0 with u_cmd = u_ff + sign (kp e + ki I); for the
    # T loop (sign +1, e = 0.4): ki I = 1 + ki Tt e - u_ff - kp e.
    e = 0.4
    assert history[-1][1] == pytest.approx((1.0 + KI * 5.0 * e - 0.703 - KP * e) / KI, rel=1e-6)
    assert np.isfinite(history).all() and np.abs(history).max() < 10.0
