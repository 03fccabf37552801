"""The sampled, linearized closed loop: checked against python-control and the engine itself."""

import control
import numpy as np
import pytest

from autoctl import load_plant
from autoctl.analysis.linear import linearize
from autoctl.analysis.loop_design import closed_channel, frequency_grid
from autoctl.analysis.loop_stability import loop_stability
from tests.support.plants import write_state_space


def test_sampled_pi_loop_matches_python_control(tmp_path):
    # dx = -x + u, y = 1 + x; PI u = Kp e + Ki c with c[k+1] = c[k] + dt e[k], dt = 0.1.
    plant = load_plant(write_state_space(tmp_path, [[-1.0]], [[1.0]], [[1.0]]))
    lin = linearize(plant)
    dt, kp, ki = 0.1, 2.0, 3.0
    ours = loop_stability(lin, [("y0", "u0", 1)], [kp], [ki], dt, cv_names=["y0"], mv_names=["u0"])
    g = control.c2d(control.ss(lin.A, lin.B, lin.C, lin.D), dt, method="zoh")
    z = control.tf("z")
    pi = kp + ki * dt / (z - 1)
    cl = control.feedback(pi * control.tf(g), 1)
    expected = np.sort_complex(np.asarray(cl.poles(), complex))
    got = np.sort_complex(ours.eigenvalues_z[np.abs(ours.eigenvalues_z) > 1e-12])
    np.testing.assert_allclose(got, expected, atol=1e-9)
    assert ours.stable


def test_a_gain_beyond_the_sampling_limit_is_unstable(tmp_path):
    plant = load_plant(write_state_space(tmp_path, [[-1.0]], [[1.0]], [[1.0]]))
    lin = linearize(plant)
    # Nearly P-only (a small Ki keeps the integrator pole inside): pole at exp(-dt) - Kp (1 - exp(-dt)); |.| > 1 for Kp > (1 + e^-dt) / (1 - e^-dt) = 20.0 at dt = 0.1.
    assert loop_stability(lin, [("y0", "u0", 1)], [19.0], [0.01], 0.1, cv_names=["y0"], mv_names=["u0"]).stable
    assert not loop_stability(lin, [("y0", "u0", 1)], [21.0], [0.01], 0.1, cv_names=["y0"], mv_names=["u0"]).stable


def test_margins_of_a_sampled_loop_match_python_control(tmp_path):
    # One home for margins: analysis.robustness (the tuner's screen, the report, the benches); the
    # rules' own Ms (loop_design.peak_sensitivity) must agree with it and with python-control.
    from autoctl.analysis.loop_design import peak_sensitivity
    from autoctl.analysis.robustness import PILoop, analyze_robustness

    plant = load_plant(write_state_space(tmp_path, [[-1.0, 0.0], [1.0, -1.0]], [[1.0], [0.0]], [[0.0, 1.0]]))
    lin = linearize(plant)
    dt, kp, ki = 0.05, 1.5, 0.8
    omega = frequency_grid(dt, 1.0, n=4000)
    ours = analyze_robustness(lin, [PILoop(cv_index=0, mv_index=0, sign=1, kp=kp, ki=ki)], sample_time_s=dt,
                              mimo=False)
    g = control.c2d(control.ss(lin.A, lin.B, lin.C, lin.D), dt, method="zoh")
    z = control.tf("z")
    L = (kp + ki * dt / (z - 1)) * control.tf(g)
    gm, pm, *_ = control.stability_margins(L)
    assert ours.stable and gm > 1  # one phase crossover, above: both definitions of GM agree here
    assert ours.loops[0].gain_margin == pytest.approx(gm, rel=1e-3)
    assert ours.loops[0].phase_margin_deg == pytest.approx(pm, rel=1e-3)
    S = 1 / (1 + L)
    ms = max(abs(complex(S(np.exp(1j * w * dt)))) for w in omega)
    assert ours.loops[0].sensitivity_peak == pytest.approx(ms, rel=1e-6)
    ch = closed_channel(lin, dt, [], 0, 0)
    stable, rules_ms = peak_sensitivity(ch, ch.frequency_response(omega), omega, 1, kp, ki)
    assert stable and rules_ms == pytest.approx(ms, rel=1e-6)


def test_closed_channel_with_no_loops_is_the_zoh_plant(tmp_path):
    plant = load_plant(write_state_space(tmp_path, [[-2.0]], [[1.0]], [[3.0]]))
    lin = linearize(plant)
    ch = closed_channel(lin, 0.1, [], 0, 0)
    omega = np.array([0.5, 2.0])
    g = control.c2d(control.ss(lin.A, lin.B, lin.C, lin.D), 0.1, method="zoh")
    # The engine measures with last interval's MV, so its channel is the ZOH plant (D = 0 here).
    expected = [complex(control.tf(g)(np.exp(1j * w * 0.1))) for w in omega]
    np.testing.assert_allclose(ch.frequency_response(omega), expected, rtol=1e-9)


def test_mid_ranging_eigenvalues_are_those_of_the_engines_closed_loop():
    # The trim heater (examples/): T <- trim heater, a VPC returning it to mid-range with the steam valve.
    # The linear sampled loop with the VPC closed predicts the engine's small set-point step response.
    from autoctl.analysis.loop_stability import sampled_loop, setpoint_step_error, spec_stability
    from autoctl.analysis.spec_loops import spec_feedback
    from autoctl.controller import ControllerSpec
    from autoctl.simulation.engine import ClosedLoopEngine, EngineSettings
    from autoctl.simulation.scenario import Scenario, ScenarioEvent
    from tests.support.plants import TRIM_HEATER, mid_ranging_spec

    plant = load_plant(TRIM_HEATER)
    spec = ControllerSpec.model_validate(mid_ranging_spec(kp_v=0.02, ki_v=0.004))
    dt, lin = 0.1, linearize(plant)
    stab = spec_stability(plant, spec, spec.theta_initial, dt, lin=lin)
    assert stab.stable and len(stab.eigenvalues_z) == lin.A.shape[0] + 2 + plant.n_mvs  # x, both integrators, u_prev
    loop = sampled_loop(lin, spec_feedback(spec, plant, None, dt), dt)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(loop.M)), np.sort_complex(stab.eigenvalues_z))
    step_n, n = 0.02, 600
    scenario = Scenario(duration_s=n * dt, events=[ScenarioEvent(time_s=0.0, signal="setpoint", channel="T_tank",
                                                                 value_n=0.5 + step_n)])
    sim = ClosedLoopEngine(plant, spec, scenario, EngineSettings(dt_control_s=dt, rk4_substeps=8)).simulate()
    predicted = step_n * setpoint_step_error(loop, 0, n - 1)[:, 0]
    np.testing.assert_allclose(sim.e_n[:, 0], predicted, atol=1e-6 * step_n / 0.02)
    # Without the VPC the slow MV would stay put; with it, the fast MV returns towards mid-range.
    assert abs(sim.u_n[-1, 0] - 0.5) < 0.5 * abs(sim.u_n[:, 0] - 0.5).max()


def test_a_mid_ranging_candidate_is_screened_by_its_eigenvalues():
    from autoctl.analysis.loop_stability import StabilityScreen
    from autoctl.controller import ControllerSpec
    from tests.support.plants import TRIM_HEATER, mid_ranging_spec

    plant = load_plant(TRIM_HEATER)
    spec = ControllerSpec.model_validate(mid_ranging_spec(kp_v=0.02, ki_v=0.004))
    screen = StabilityScreen(linearize(plant), spec, plant, sample_time_s=0.1)
    assert screen.failure_reason(spec.theta_initial) is None
    # A VPC 50x more aggressive (Kp_v 1, Ki_v 0.2) destabilizes the loop the fast heater holds.
    theta = spec.theta_initial.copy()
    theta[spec.parameter_names.index("Kp_vp")], theta[spec.parameter_names.index("Ki_vp")] = 1.0, 0.2
    assert screen.failure_reason(theta).startswith("fragile: the linearized closed loop is unstable")
