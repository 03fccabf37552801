"""The PID-with-filter loop law against python-control: the engine's closed-loop step response on a
linear plant, and the robustness analysis's margins of a continuous PID loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autoctl.analysis.linear import linearize
from autoctl.analysis.robustness import PILoop, analyze_robustness, pi_loops_from_spec
from autoctl.controller import ControllerSpec
from autoctl.plant import load_plant
from autoctl.simulation import ClosedLoopEngine, Scenario, ScenarioEvent
from autoctl.simulation.engine import EngineSettings
from tests.support.plants import write_state_space

control = pytest.importorskip("control")

KP, KI, KD, TF = 0.5, 0.2, 0.4, 0.2
DT = 0.05


def pid_spec(sign: int = 1, **loop) -> ControllerSpec:
    return ControllerSpec(
        loops=[{"cv": "y0", "mv": "u0", "sign": sign, "derivative_filter_s": TF, **loop}],
        parameters=[
            {"name": "Kp_y0", "loop": 0, "kind": "kp", "initial": KP, "lower": 0.0, "upper": 100.0},
            {"name": "Ki_y0", "loop": 0, "kind": "ki", "initial": KI, "lower": 0.0, "upper": 100.0},
            {"name": "Kd_y0", "loop": 0, "kind": "kd", "initial": KD, "lower": 0.0, "upper": 100.0},
        ],
        anti_windup={"kind": "none"},
    )


@pytest.fixture()
def lightly_damped_plant(tmp_path):
    # 1 / (s^2 + 0.4 s + 1), actuator range wide enough that the step never saturates.
    return load_plant(write_state_space(tmp_path, [[0.0, 1.0], [-1.0, -0.4]], [[0.0], [1.0]], [[1.0, 0.0]],
                                        u_half_range=2.0, span=1.0))


def test_engine_pid_step_response_matches_python_control(lightly_damped_plant):
    plant = lightly_damped_plant
    spec = pid_spec()
    step_time, duration, r_step = 1.0, 25.0, 0.05
    scenario = Scenario(duration_s=duration, events=[ScenarioEvent(time_s=step_time, signal="setpoint",
                                                                   channel="y0",
                                                                   value_n=plant.cvs[0].nominal_n + r_step)])
    engine = ClosedLoopEngine(plant, spec, scenario, EngineSettings(dt_control_s=DT, rk4_substeps=20, jit=False))
    result = engine.simulate(spec.theta_initial)
    assert not result.failed

    # python-control: ZOH plant, I[k+1] = I[k] + dt e[k], and the ZOH equivalent of Kd s / (Tf s + 1) on -y.
    lin = linearize(plant)
    P = control.c2d(control.ss(lin.A, lin.B, lin.C, np.zeros((1, 1))), DT, method="zoh")
    K_e = control.ss([[1.0]], [[DT]], [[KI]], [[KP]], DT)
    D_y = control.c2d(control.tf([KD, 0.0], [TF, 1.0]), DT, method="zoh")
    T = control.feedback(P, K_e + D_y) * K_e  # y from r: u = K_e (r - y) - D_y y
    r = result.r_n[:, 0] - result.r_n[0, 0]
    reference = control.forced_response(T, T=result.t - result.t[0], U=r).outputs
    y = result.y_n[:, 0] - result.y_n[0, 0]
    assert np.ptp(y) > 0.02, "the set-point step must move the CV"
    assert np.max(np.abs(y - reference)) < 1e-6 * np.ptp(y)
    # Derivative on the measurement: no kick, the MV's first move after the step is Kp * dr only.
    k = int(round(step_time / DT))
    du = (result.u_n[k, 0] - result.u_n[k - 1, 0])
    assert du == pytest.approx(KP * r_step, rel=1e-6)


@pytest.mark.parametrize("b, c", [(0.5, 0.0), (1.0, 1.0), (0.7, 0.3)])
def test_setpoint_weights_match_python_controls_two_degree_of_freedom_pid(lightly_damped_plant, b, c):
    # ISA form: u = Kp (b r - y) + Ki/s (r - y) + Kd s / (Tf s + 1) (c r - y), sampled as the engine runs it.
    plant = lightly_damped_plant
    spec = pid_spec(setpoint_weight_b=b, setpoint_weight_c=c)
    step_time, r_step = 1.0, 0.05
    scenario = Scenario(duration_s=20.0, events=[ScenarioEvent(time_s=step_time, signal="setpoint", channel="y0",
                                                               value_n=plant.cvs[0].nominal_n + r_step)])
    engine = ClosedLoopEngine(plant, spec, scenario, EngineSettings(dt_control_s=DT, rk4_substeps=20, jit=False))
    result = engine.simulate(spec.theta_initial)
    lin = linearize(plant)
    P = control.c2d(control.ss(lin.A, lin.B, lin.C, np.zeros((1, 1))), DT, method="zoh")
    integral = control.ss([[1.0]], [[DT]], [[KI]], [[0.0]], DT)
    derivative = control.c2d(control.tf([KD, 0.0], [TF, 1.0]), DT, method="zoh")
    feedback_part = integral + KP + derivative              # acts on -y
    reference_part = integral + b * KP + c * derivative     # acts on r
    T = control.feedback(P, feedback_part) * reference_part
    r = result.r_n[:, 0] - result.r_n[0, 0]
    reference = control.forced_response(T, T=result.t - result.t[0], U=r).outputs
    y = result.y_n[:, 0] - result.y_n[0, 0]
    assert np.ptp(y) > 0.02
    assert np.max(np.abs(y - reference)) < 1e-6 * np.ptp(y)
    # The MV's first move after the step: b Kp dr plus the derivative kick c Kd (1 - exp(-dt/Tf)) / Tf dr.
    k = int(round(step_time / DT))
    kick = c * KD / TF * r_step
    assert result.u_n[k, 0] - result.u_n[k - 1, 0] == pytest.approx(b * KP * r_step + kick, rel=1e-6)


def test_setpoint_weights_belong_to_pid_loops():
    with pytest.raises(ValueError, match="setpoint_weight"):
        ControllerSpec(loops=[{"cv": "y0", "mv": "u0", "sign": 1, "setpoint_weight_b": 0.5}],
                       parameters=pid_spec().model_dump()["parameters"][:2])
    with pytest.raises(ValueError, match="setpoint_weight_c"):
        pid_spec(setpoint_weight_c=1.5)


def test_pid_spec_needs_its_filter_and_a_pi_spec_refuses_one():
    with pytest.raises(ValueError, match="derivative_filter_s"):
        ControllerSpec(loops=[{"cv": "y0", "mv": "u0", "sign": 1}],
                       parameters=pid_spec().model_dump()["parameters"])
    with pytest.raises(ValueError, match="derivative_filter_s"):
        ControllerSpec(loops=[{"cv": "y0", "mv": "u0", "sign": 1, "derivative_filter_s": 0.1}],
                       parameters=pid_spec().model_dump()["parameters"][:2])
    assert pid_spec().controller_state_names == ["I_y0", "F_y0"]


def test_continuous_pid_margins_match_python_control(lightly_damped_plant):
    lin = linearize(lightly_damped_plant)
    loops = pi_loops_from_spec(pid_spec(), lightly_damped_plant)
    assert loops[0].kd == KD and loops[0].derivative_filter_s == TF
    res = analyze_robustness(lin, loops)
    s = control.tf("s")
    C = KP + KI / s + KD * s / (TF * s + 1)
    L = C * control.ss2tf(control.ss(lin.A, lin.B, lin.C, lin.D))
    gm, pm, _, _, wgc, _ = control.stability_margins(L, returnall=False)
    assert res.stable
    assert res.loops[0].phase_margin_deg == pytest.approx(pm, abs=1e-3)
    assert res.loops[0].gain_crossover_rad == pytest.approx(wgc, rel=1e-4)
    closed = control.feedback(L, 1)
    assert max(np.real(closed.poles())) < 0
    assert res.slowest_rate == pytest.approx(max(np.real(closed.poles())), rel=1e-5)


def test_sampled_pid_margins_match_python_control_on_the_engine_loop(lightly_damped_plant):
    # Sampled, the analysis's controller must be the engine's: ZOH plant, forward-sum integrator and
    # the ZOH equivalent of the filtered derivative, built here independently.
    lin = linearize(lightly_damped_plant)
    loop = PILoop(cv_index=0, mv_index=0, sign=1, kp=KP, ki=KI, kd=KD, derivative_filter_s=TF)
    sampled = analyze_robustness(lin, [loop], sample_time_s=DT)
    P = control.c2d(control.ss(lin.A, lin.B, lin.C, np.zeros((1, 1))), DT, method="zoh")
    K = control.ss([[1.0]], [[DT]], [[KI]], [[KP]], DT) + control.c2d(control.tf([KD, 0.0], [TF, 1.0]), DT, "zoh")
    L = K * P
    gm, pm, _, _, wgc, _ = control.stability_margins(L, returnall=False)
    assert sampled.stable
    assert sampled.loops[0].phase_margin_deg == pytest.approx(pm, abs=1e-3)
    assert sampled.loops[0].gain_crossover_rad == pytest.approx(wgc, rel=1e-4)
    poles = control.feedback(L, 1).poles()
    assert max(abs(poles)) == pytest.approx(max(abs(np.asarray(sampled.eigenvalues))), rel=1e-8)
    with pytest.raises(Exception, match="derivative_filter_s"):
        PILoop(cv_index=0, mv_index=0, sign=1, kp=1.0, ki=0.0, kd=1.0)
