"""The closed-loop engine against independent references: SciPy's integrators, a NumPy PI law,
known closed-loop behaviour of the paper's controller, and its own batch and fast paths."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from autoctl.controller import ControllerSpec
from autoctl.errors import SpecError, UserInputError
from autoctl.simulation import (
    FAILURE_PENALTY,
    ClosedLoopEngine,
    Scenario,
    ScenarioEvent,
    compute_metrics,
    step_test_scenario,
)


def event(time_s, signal, channel, value_n):
    return ScenarioEvent(time_s=time_s, signal=signal, channel=channel, value_n=value_n)


def reference_states(engine: ClosedLoopEngine, result) -> np.ndarray:
    """States at every control instant from ``solve_ivp`` (DOP853, rtol 1e-10) on the user's own ``rhs``.

    The engine's applied MVs ``u_n[k]`` and disturbances ``d_n[k]`` are held over ``[t_k, t_{k+1})``.
    Each interval starts from the reference's *own* state, so it is an independent trajectory
    driven by the same inputs. Returns ``(n_steps + 1, n_states)`` in the model basis.
    """
    nplant, plant = engine.nplant, engine.plant
    dt = engine.settings.dt_control_s
    x = plant.x_nominal.copy()
    states = [x]
    for k, t_k in enumerate(result.t):
        u, d = nplant.u_physical(result.u_n[k]), nplant.d_source(result.d_n[k])
        sol = solve_ivp(lambda t, xx: plant.evaluate_rhs(xx, u, d, t), (t_k, t_k + dt), x,
                        method="DOP853", rtol=1e-10, atol=1e-12)
        assert sol.success, sol.message
        x = sol.y[:, -1]
        states.append(x)
    return np.array(states)


def relative_state_error(x_engine: np.ndarray, x_reference: np.ndarray) -> float:
    """Largest ``|x_engine - x_reference|``, per state relative to that state's largest magnitude."""
    return float(np.max(np.abs(x_engine - x_reference) / np.max(np.abs(x_reference), axis=0)))


def settling_time(t: np.ndarray, error: np.ndarray, band: float) -> float:
    """The first time from which ``|error|`` stays within ``band`` to the end (inf if it never does)."""
    outside = np.flatnonzero(np.abs(error) > band)
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return math.inf
    return float(t[outside[-1] + 1])


# --------------------------------------------------------------------------- integration accuracy

OPEN_LOOP_CASES = {
    "gas_preheater": (30.0, [event(5.0, "mv", "m_out", 0.34), event(10.0, "mv", "Q", 0.72)]),
    "quadruple_tank": (60.0, [event(5.0, "mv", "v1", 0.35), event(20.0, "mv", "v2", 0.25)]),
}
CLOSED_LOOP_CASES = {
    "gas_preheater": (40.0, [event(5.0, "setpoint", "P", 0.6), event(15.0, "disturbance", "m_in", 0.6),
                             event(25.0, "setpoint", "T", 0.45)]),
    "quadruple_tank": (60.0, [event(5.0, "setpoint", "y1", 0.6), event(30.0, "setpoint", "y2", 0.45)]),
}


@pytest.fixture(params=["gas_preheater", "quadruple_tank"])
def plant_and_spec(request, gas_plant, tank_plant, gas_spec, tank_spec):
    if request.param == "gas_preheater":
        return request.param, gas_plant, gas_spec
    return request.param, tank_plant, tank_spec


def test_open_loop_rk4_matches_solve_ivp(plant_and_spec):
    name, plant, _ = plant_and_spec
    duration, events = OPEN_LOOP_CASES[name]
    engine = ClosedLoopEngine(plant, None, Scenario(duration_s=duration, events=events))
    result = engine.simulate()
    assert not result.failed

    # The manual MVs are applied as written: nominal, then each step from its event time on.
    expected_u = np.tile(engine.nplant.u_nominal_n, (len(result.t), 1))
    for e in events:
        expected_u[result.t >= e.time_s, engine.plant.mvs.index(engine.plant.channel(e.channel))] = e.value_n
    np.testing.assert_array_equal(result.u_n, expected_u)

    x_ref = reference_states(engine, result)
    x_engine = np.vstack([result.x, result.x_final])
    assert not np.allclose(x_ref[-1], x_ref[0], rtol=1e-4), "the MV steps must move the state"
    assert relative_state_error(x_engine, x_ref) < 1e-6


def test_closed_loop_rk4_matches_solve_ivp_replaying_the_applied_mvs(plant_and_spec):
    name, plant, spec = plant_and_spec
    duration, events = CLOSED_LOOP_CASES[name]
    engine = ClosedLoopEngine(plant, spec, Scenario(duration_s=duration, events=events))
    result = engine.simulate()
    assert not result.failed
    assert np.ptp(result.u_n, axis=0).min() > 1e-3, "both loops must act"

    x_ref = reference_states(engine, result)
    assert relative_state_error(np.vstack([result.x, result.x_final]), x_ref) < 1e-6
    # The measurement at t_k is the output map at the state at t_k (MVs of the previous interval).
    u_prev = np.vstack([engine.nplant.u_nominal_n, result.u_n[:-1]])
    y_ref = np.array([
        engine.nplant.normalize_y(plant.evaluate_outputs(x, engine.nplant.u_physical(u), engine.nplant.d_source(d), t))
        for x, u, d, t in zip(x_ref[:-1], u_prev, result.d_n, result.t)
    ])
    np.testing.assert_allclose(result.y_n, y_ref, rtol=0, atol=1e-7)


def test_pi_law_matches_a_numpy_reimplementation(gas_plant, gas_spec):
    """u_n[k] = clip(u_ff + sign (Kp e + Ki I_k)), I_{k+1} = I_k + dt e_k, from the logged y_n."""
    duration, events = CLOSED_LOOP_CASES["gas_preheater"]
    engine = ClosedLoopEngine(gas_plant, gas_spec, Scenario(duration_s=duration, events=events))
    theta = np.array([1.3, 0.004, 0.7, 0.002])
    r = engine.simulate(theta)
    nplant, c = engine.nplant, gas_plant.constants
    lower, upper = nplant.u_bounds_n
    assert np.all((r.u_cmd_n > lower) & (r.u_cmd_n < upper)), "no saturation here: clamping must not act"

    m_in, T_in = r.d[:, 0], r.d[:, 1]
    m_in_nom, T_in_nom = gas_plant.d_nominal
    q_nom, T_nom = gas_plant.u_nominal[1], gas_plant.y_nominal[1]
    q_ff = q_nom + m_in * c["c_p"] * (T_nom - T_in) - m_in_nom * c["c_p"] * (T_nom - T_in_nom)
    u_ff_phys = np.column_stack([m_in, q_ff])
    u_ff = nplant.normalize_u(u_ff_phys)
    e = r.r_n - r.y_n
    integral = np.vstack([np.zeros(2), np.cumsum(e * engine.settings.dt_control_s, axis=0)[:-1]])
    kp, ki, sign = theta[[0, 2]], theta[[1, 3]], np.array([-1.0, 1.0])
    u_cmd = u_ff + sign * (kp * e + ki * integral)
    np.testing.assert_allclose(r.u_cmd_n, u_cmd, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(r.u_n, np.clip(r.u_cmd_n, lower, upper))


def test_rk4_step_is_classic_rk4_with_the_right_substep_times():
    import casadi as ca

    from autoctl.simulation.engine import rk4_step

    t, x, u, d = ca.SX.sym("t"), ca.SX.sym("x"), ca.SX.sym("u", 0), ca.SX.sym("d", 0)
    none = ca.DM(0, 1)
    # dx/dt = -x: each classic RK4 step multiplies by R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24, z = -h.
    decay = ca.Function("decay", [t, x, u, d], [-x])
    z = -2.0 / 8
    assert float(rk4_step(decay, 0.0, 1.0, none, none, 2.0, 8)) == pytest.approx(
        (1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24) ** 8, rel=1e-14)
    # dx/dt = t^3 is integrated exactly (Simpson's rule), but only if each substep uses its own time.
    cubic = ca.Function("cubic", [t, x, u, d], [t**3])
    assert float(rk4_step(cubic, 1.0, 0.0, none, none, 2.0, 3)) == pytest.approx((3.0**4 - 1.0) / 4, rel=1e-14)


# --------------------------------------------------------------------------- closed-loop behaviour


@pytest.mark.parametrize("which", ["gas_preheater", "quadruple_tank"])
def test_nominal_point_stays_put_under_zero_error(which, gas_plant, tank_plant, gas_spec, tank_spec):
    plant, spec = (gas_plant, gas_spec) if which == "gas_preheater" else (tank_plant, tank_spec)
    engine = ClosedLoopEngine(plant, spec, Scenario(duration_s=60.0))
    r = engine.simulate()
    assert not r.failed
    np.testing.assert_allclose(r.y_n, np.tile(engine.nplant.y_nominal_n, (len(r.t), 1)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.u_n, np.tile(engine.nplant.u_nominal_n, (len(r.t), 1)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.x_final, plant.x_nominal, rtol=1e-12, atol=0)


@pytest.mark.parametrize(
    ("cv", "duration_s", "settles_by_s"),
    # Measured with the paper's initial PI: P settles to 2 % in 2.5 s, T in 1301 s (Ki = 1e-3 is slow).
    [("P", 100.0, 10.0), ("T", 2000.0, 1500.0)],
)
def test_setpoint_step_settles_under_the_papers_initial_pi(cv, duration_s, settles_by_s, gas_plant, gas_spec):
    step = 0.1
    scenario = Scenario(duration_s=duration_s, events=[event(0.0, "setpoint", cv, 0.5 + step)])
    engine = ClosedLoopEngine(gas_plant, gas_spec, scenario)
    r = engine.simulate()
    assert not r.failed
    i = r.cv_names.index(cv)
    error = r.e_n[:, i]
    assert error[0] == pytest.approx(step)  # the step departs from nominal ...
    t_settle = settling_time(r.t, error, 0.02 * step)
    assert t_settle <= settles_by_s  # ... and enters the 2 % band, staying there to the end
    assert np.max(np.abs(r.e_n[:, 1 - i])) < step  # the other loop is disturbed, not lost


SATURATED_S = 300.0  # the T set-point is out of the capped heater's reach until then


def _anti_windup_run(plant, spec):
    scenario = Scenario(duration_s=2 * SATURATED_S, events=[
        event(0.0, "setpoint", "T", 0.9), event(SATURATED_S, "setpoint", "T", 0.5)])
    engine = ClosedLoopEngine(plant, spec, scenario)
    theta = spec.theta_initial
    result = engine.simulate(theta)
    Z, _ = engine.horizon_function(engine._z0, engine._W, theta)
    # Z[:, k] is z after step k: rows [x; controller state; u_prev]. The integrator of loop 1 (T) at t_k:
    integrator = np.concatenate([[0.0], np.asarray(Z)[plant.n_states + 1, :-1]])
    return result, integrator


@pytest.fixture(scope="module")
def runs_by_kind(narrow_q_plant, make_gas_spec):
    return {kind: _anti_windup_run(narrow_q_plant, make_gas_spec(anti_windup=kind))
            for kind in ("none", "clamping", "back_calculation")}


class TestAntiWindup:
    """T set-point far above what the capped heater can reach for 300 s, then back to nominal."""

    def test_mv_saturates_and_metrics_show_it(self, runs_by_kind):
        for kind, (r, _) in runs_by_kind.items():
            saturated = (r.t >= 5.0) & (r.t < SATURATED_S)
            assert not r.failed, kind
            np.testing.assert_array_equal(r.u_n[saturated, 1], r.u_upper_n[1])
            assert np.all(r.u_cmd_n[saturated, 1] > r.u_upper_n[1])
            sat = compute_metrics(r).per_mv["Q"].saturation_fraction
            assert 0.45 < sat <= 0.55, kind  # about the saturated half of the run

    def test_without_anti_windup_the_integrator_grows_with_time(self, runs_by_kind):
        r, integrator = runs_by_kind["none"]
        k = [int(t / r.dt_control_s) for t in (100.0, 200.0, 299.75)]
        # It integrates the (roughly constant) unreachable error: it grows linearly, without bound.
        expected = np.cumsum(r.e_n[:, 1]) * r.dt_control_s
        np.testing.assert_allclose(integrator[k], np.concatenate([[0.0], expected])[k], rtol=1e-12)
        assert integrator[k[2]] > 75
        assert integrator[k[1]] - integrator[k[0]] > 0.9 * (integrator[k[0]] - integrator[0])

    def test_clamping_freezes_the_integrator(self, runs_by_kind):
        r, integrator = runs_by_kind["clamping"]
        # Saturated from the first step with the error pushing further up: never integrates.
        np.testing.assert_array_equal(integrator[r.t < SATURATED_S], 0.0)

    def test_back_calculation_keeps_the_integrator_bounded(self, runs_by_kind, narrow_q_plant):
        r, integrator = runs_by_kind["back_calculation"]
        # Saturated at the upper bound, I_{k+1} = I_k + dt (e + (upper - u_cmd)/Kp) with
        # u_cmd = u_ff + Kp e + Ki I: the error cancels and I relaxes geometrically to
        # I* = (upper - u_ff)/Ki (Tt = Kp/Ki), never beyond it.
        kp, ki, dt = 1.0, 1e-3, r.dt_control_s
        u_ff = narrow_q_plant.mvs[1].nominal_n
        i_star = (r.u_upper_n[1] - u_ff) / ki
        saturated = r.t < SATURATED_S
        k = np.arange(saturated.sum())
        np.testing.assert_allclose(integrator[saturated], i_star * (1 - (1 - dt * ki / kp) ** k), rtol=1e-9, atol=1e-9)
        assert np.all(integrator <= i_star)
        assert integrator[saturated][-1] < 0.25 * runs_by_kind["none"][1][saturated][-1]

    def test_recovery_after_saturation(self, runs_by_kind):
        def recovery_error(kind):
            r, _ = runs_by_kind[kind]
            after = r.t >= SATURATED_S + 60.0
            return float(np.mean(np.abs(r.e_n[after, 1])))

        none, clamping, back = (recovery_error(k) for k in ("none", "clamping", "back_calculation"))
        # Measured: none 0.055, back-calculation 0.0082, clamping 0.00067 (normalized MAE from 60 s
        # after the set-point returns): the wound-up integrator holds T high long after it is needed.
        assert clamping < 0.05 * none
        assert back < 0.5 * none


TRAJECTORIES = ("x", "x_final", "y_n", "u_n", "u_cmd_n")


def assert_same_result(a, b, rtol=1e-13):
    for name in TRAJECTORIES:
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=rtol, atol=1e-15, err_msg=name)
    assert (a.failed, a.failure_reason) == (b.failed, b.failure_reason)


def assert_same_evaluation(a, b, rtol=1e-13):
    assert (a.failed, a.failure_reason, a.failure_time_s) == (b.failed, b.failure_reason, b.failure_time_s)
    for name in ("objective", "mae_n", "max_abs_n"):
        assert getattr(a, name) == pytest.approx(getattr(b, name), rel=rtol, abs=0, nan_ok=True), name


# --------------------------------------------------------------------------- failures are results

WRONG_SIGN_SCENARIO = Scenario(duration_s=60.0, events=[event(5.0, "setpoint", "P", 0.6)])


def _wrong_sign_engine(gas_plant, make_gas_spec):
    """Pressure loop with the wrong sign: a step up opens the outlet further and drains the header."""
    return ClosedLoopEngine(gas_plant, make_gas_spec(pressure_sign=1), WRONG_SIGN_SCENARIO)


def test_wrong_loop_sign_is_a_failed_result_not_an_exception(gas_plant, make_gas_spec):
    engine = _wrong_sign_engine(gas_plant, make_gas_spec)
    r = engine.simulate()
    assert r.failed
    assert r.failure_reason.startswith("state m fell below its lower bound 0.0 kg")
    assert 5.0 < r.failure_time_s < 60.0
    assert r.failure_reason.endswith(f"at t = {r.failure_time_s:g} s")
    k = int(round(r.failure_time_s / r.dt_control_s))
    states = np.vstack([r.x_physical, r.x_final * [s.scale for s in gas_plant.states]])
    assert states[k, 0] < 0 <= states[k - 1, 0]  # the time is the first sample outside the domain

    ev = engine.evaluate(engine.controller.theta_initial)
    assert (ev.objective, ev.failed) == (FAILURE_PENALTY, True) == (1e3, True)
    assert (ev.failure_reason, ev.failure_time_s) == (r.failure_reason, r.failure_time_s)
    assert math.isnan(ev.mae_n) and math.isnan(ev.max_abs_n)

    m = compute_metrics(r)
    assert m.objective == FAILURE_PENALTY and m.failed and m.failure_reason == r.failure_reason
    assert math.isnan(m.aggregate.mae)


def test_failed_rows_of_a_batch_match_one_at_a_time(gas_plant, make_gas_spec):
    engine = _wrong_sign_engine(gas_plant, make_gas_spec)
    thetas = np.array([[1.0, 1e-3, 1.0, 1e-3], [2.0, 1e-3, 1.0, 1e-3], [0.5, 2e-3, 1.2, 1e-3]])
    for a, b in zip(engine.evaluate_batch(thetas), [engine.evaluate(th) for th in thetas]):
        assert_same_evaluation(a, b)
        assert a.failed and a.objective == FAILURE_PENALTY and a.failure_time_s == b.failure_time_s


def test_nan_mv_command_is_a_failure(gas_plant, make_gas_spec):
    """A feedforward that is NaN at the operating point must fail the run, not pin the MV at a bound."""
    spec = ControllerSpec(**{**make_gas_spec().model_dump(), "feedforward": [
        {"mv": "m_out", "expression": "sqrt(m_in - 150)"}]})
    engine = ClosedLoopEngine(gas_plant, spec, Scenario(duration_s=20.0))
    r = engine.simulate()
    assert np.isnan(r.u_cmd_n[:, 0]).all()  # today u_n[:, 0] is silently 0: clip(NaN) gives the lower bound
    assert r.failed and "non-finite" in r.failure_reason
    ev = engine.evaluate(spec.theta_initial)
    assert ev.failed and ev.objective == FAILURE_PENALTY
    assert ev.failure_reason == r.failure_reason


# --------------------------------------------------------------------------- batch, JIT and fast paths

THETAS = np.array([
    [1.0, 1e-3, 1.0, 1e-3],
    [1.5, 4e-3, 1.0, 1e-3],
    [0.5, 2.5e-4, 1.2, 2e-3],
    [1.2, 1e-3, 0.6, 3e-3],
    [0.8, 2e-3, 1.4, 5e-4],
])
BATCH_SCENARIO = Scenario(duration_s=40.0, events=[
    event(0.0, "setpoint", "P", 0.6), event(10.0, "setpoint", "T", 0.4), event(20.0, "disturbance", "m_in", 0.6),
    event(30.0, "disturbance", "T_in", 0.4)])
@pytest.mark.parametrize("jit", [False, True], ids=["vm", "jit"])
@pytest.mark.parametrize("batch_threads", [1, 2])
def test_batch_equals_one_at_a_time(jit, batch_threads, gas_plant, gas_spec):
    engine = ClosedLoopEngine(gas_plant, gas_spec, BATCH_SCENARIO, jit=jit, batch_threads=batch_threads)
    singles = [engine.simulate(th) for th in THETAS]
    assert len({round(compute_metrics(r).objective, 12) for r in singles}) == len(THETAS), "thetas must differ"
    for a, b in zip(engine.simulate_batch(THETAS), singles):
        assert_same_result(a, b)
        np.testing.assert_array_equal(a.theta, b.theta)
    for a, b in zip(engine.evaluate_batch(THETAS), [engine.evaluate(th) for th in THETAS]):
        assert_same_evaluation(a, b)


def test_jit_equals_the_virtual_machine(gas_plant, gas_spec):
    vm = ClosedLoopEngine(gas_plant, gas_spec, BATCH_SCENARIO)
    jit = ClosedLoopEngine(gas_plant, gas_spec, BATCH_SCENARIO, jit=True)
    for th in THETAS[:2]:
        assert_same_result(jit.simulate(th), vm.simulate(th), rtol=1e-12)
    for a, b in zip(jit.evaluate_batch(THETAS), vm.evaluate_batch(THETAS)):
        assert_same_evaluation(a, b, rtol=1e-12)


def test_evaluate_equals_metrics_of_simulate_on_the_full_scenario(gas_plant, gas_spec):
    engine = ClosedLoopEngine(gas_plant, gas_spec, step_test_scenario(gas_plant, 100.0))
    for th in THETAS[:3]:
        ev, m = engine.evaluate(th), compute_metrics(engine.simulate(th))
        assert not ev.failed and not m.failed
        assert ev.objective == pytest.approx(m.objective, rel=1e-12, abs=0)
        assert ev.mae_n == pytest.approx(m.aggregate.mae, rel=1e-12, abs=0)
        assert ev.max_abs_n == pytest.approx(m.aggregate.max_abs, rel=1e-12, abs=0)
        assert ev.objective == pytest.approx(ev.mae_n * ev.max_abs_n, rel=1e-15)


def test_default_theta_is_the_specs_initial(gas_plant, gas_spec):
    engine = ClosedLoopEngine(gas_plant, gas_spec, BATCH_SCENARIO)
    assert_same_result(engine.simulate(), engine.simulate(gas_spec.theta_initial), rtol=0)


# --------------------------------------------------------------------------- bad settings and inputs


@pytest.mark.parametrize(("overrides", "field"), [
    ({"dt_control_s": 0.0}, "dt_control_s"),
    ({"dt_control_s": -0.25}, "dt_control_s"),
    ({"dt_control_s": float("nan")}, "dt_control_s"),
    ({"dt_control_s": "0.25"}, "dt_control_s"),
    ({"rk4_substeps": 0}, "rk4_substeps"),
    ({"rk4_substeps": 2.5}, "rk4_substeps"),
    ({"batch_threads": 0}, "batch_threads"),
])
def test_bad_engine_settings_name_the_field(overrides, field, gas_plant, gas_spec):
    with pytest.raises(UserInputError) as info:
        ClosedLoopEngine(gas_plant, gas_spec, BATCH_SCENARIO, **overrides)
    assert info.value.field == field and field in str(info.value)


@pytest.mark.parametrize("theta", [np.ones(3), np.ones(5), np.ones((2, 3)), np.array([1.0, np.nan, 1.0, 1e-3])])
def test_bad_theta_names_the_field(theta, gas_plant, gas_spec):
    engine = ClosedLoopEngine(gas_plant, gas_spec, BATCH_SCENARIO)
    for call in (engine.simulate, engine.evaluate, engine.simulate_batch, engine.evaluate_batch):
        with pytest.raises(UserInputError) as info:
            call(theta)
        assert info.value.field == "theta"


def test_scenario_is_checked_against_the_engine_grid(gas_plant, gas_spec):
    off_grid = Scenario(duration_s=10.0, events=[event(1.1, "setpoint", "P", 0.6)])
    with pytest.raises(SpecError) as info:
        ClosedLoopEngine(gas_plant, gas_spec, off_grid)
    assert info.value.field == "events[0].time_s"
    ClosedLoopEngine(gas_plant, gas_spec, off_grid, dt_control_s=0.1)  # on the 0.1 s grid it is fine


def test_single_run_refuses_a_matrix_of_thetas(gas_plant, gas_spec):
    engine = ClosedLoopEngine(gas_plant, gas_spec, BATCH_SCENARIO)
    for call in (engine.simulate, engine.evaluate):
        with pytest.raises(UserInputError) as info:
            call(THETAS[:2])
        assert info.value.field == "theta"


def test_empty_batch_gives_empty_results(gas_plant, gas_spec):
    engine = ClosedLoopEngine(gas_plant, gas_spec, BATCH_SCENARIO)
    assert engine.evaluate_batch(np.zeros((0, 4))) == []
    assert engine.simulate_batch(np.zeros((0, 4))) == []


def test_manual_mv_events_are_refused_in_closed_loop(gas_plant, gas_spec):
    scenario = Scenario(duration_s=5.0, events=[ScenarioEvent(time_s=0.0, signal="mv", channel="Q", value_n=0.8)])
    with pytest.raises(SpecError) as info:
        ClosedLoopEngine(gas_plant, gas_spec, scenario)
    assert info.value.field == "scenario.events[0].signal"
    ClosedLoopEngine(gas_plant, None, scenario).simulate()  # open loop: the event is what drives the MV


def _drain_tank(tmp_path, rhs):
    from autoctl import load_plant
    from tests.support.plants import write_model

    meta = {
        "name": "drain", "functions": {"rhs": "rhs", "outputs": "outputs"},
        "states": [{"name": "h", "unit": "cm", "nominal": 4.0, "lower": 0.0, "upper": 10.0}],
        "mvs": [{"name": "q", "unit": "cm/s", "nominal": 2.0, "bounds": [0.0, 4.0]}],
        "cvs": [{"name": "L", "unit": "cm", "nominal": 4.0, "normalization": {"kind": "nominal_centered", "span": 2.0}}],
        "disturbances": [],
    }
    return load_plant(write_model(tmp_path, meta, rhs=rhs, outputs="return [x[0]]"))


def test_an_empty_tank_is_not_a_bound_violation(tmp_path):
    # Torricelli drain: with the pump off the level reaches 0 in finite time; RK4 undershoots 0 by a hair.
    from autoctl.analysis.probes import held_step_response
    from autoctl.simulation.engine import bound_slack

    plant = _drain_tank(tmp_path, "return [u[0] - sm.sqrt(sm.fmax(x[0], 0.0))]")
    r = held_step_response(plant, "q", -0.5, 20.0, dt_control_s=0.25)
    assert not r.failed, r.failure_reason
    assert r.x_physical[:, 0].min() >= -bound_slack(plant.states[0])
    assert r.x_physical[-1, 0] == pytest.approx(0.0, abs=1e-3)


def test_a_real_excursion_below_a_bound_still_fails(tmp_path):
    from autoctl.analysis.probes import held_step_response

    plant = _drain_tank(tmp_path, "return [u[0] - 2.0]")  # no self-regulation: the level runs through 0
    r = held_step_response(plant, "q", -0.5, 20.0, dt_control_s=0.25)
    assert r.failed and "fell below its lower bound 0.0 cm" in r.failure_reason and "beyond the slack" in r.failure_reason
