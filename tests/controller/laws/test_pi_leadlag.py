"""The lead-lag feedforward law (controller/laws/pi_leadlag.py): its forms agree, a spec names it by
structure, the engine runs it, and on a disturbance faster than the MV it beats static feedforward."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from autoctl.controller import ControllerSpec
from autoctl.controller.laws import LoopSignals, law_class
from autoctl.errors import SpecError
from autoctl.plant import load_plant
from autoctl.simulation.engine import ClosedLoopEngine, EngineSettings
from autoctl.simulation.scenario import Scenario, ScenarioEvent
from support.plants import write_fast_disturbance

TAU_U, TAU_D = 5.0, 1.0  # the MV acts slowly, the disturbance fast: static feedforward arrives late
GAINS = {"kp": 1.0, "ki": 0.3, "kff": 1.0}


def law(lead=TAU_U, lag=TAU_D):
    return law_class("pi_leadlag")(1, "w", -1, lead, lag, cv="y", mv="u")


def test_the_casadi_step_is_the_sampled_state_space():
    import control

    dt, rng = 0.1, np.random.default_rng(5)
    r, y, d = rng.normal(size=(3, 30))
    states, ys, rs, ds = ca.SX.sym("z", 2), ca.SX.sym("y"), ca.SX.sym("r"), ca.SX.sym("d")
    step = law().casadi_step(GAINS, [states[0], states[1]], LoopSignals(ys, rs, 0.2, {"w": ds}, {"w": 0.4}), dt)
    f = ca.Function("f", [states, ys, rs, ds], [step.u, ca.vertcat(*step.next_state(step.integrand))])
    z, compiled = np.zeros(2), []
    for k in range(30):
        u, z = f(z, 0.2 + y[k], 0.2 + r[k], 0.4 + d[k])
        compiled.append(float(u))
        z = np.asarray(z).ravel()
    sys = law().state_space(dt, GAINS)
    assert sys.input_labels == ["y_sp", "y", "w"] and sys.state_labels == ["I_y", "X_y"]
    linear = np.asarray(control.forced_response(sys, U=np.vstack([r, y, d])).outputs).ravel()
    np.testing.assert_allclose(compiled, linear, rtol=1e-12, atol=1e-12)
    # Continuous: Kff (T_lead s + 1) / (T_lag s + 1) from the disturbance, the PI's on the error.
    m, s = law().matrices(GAINS, None), 0.3j
    ff = (m.C @ np.linalg.solve(s * np.eye(2) - m.A, m.B[:, [2]]) + m.D[:, [2]])[0, 0]
    assert ff == pytest.approx(-(TAU_U * s + 1) / (TAU_D * s + 1), rel=1e-12)
    assert law().error_feedback(GAINS, dt).A.shape == (1, 1)  # margins: the PI's


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    """``y = x_u + x_d``: ``x_u`` lags ``u`` with TAU_U, ``x_d`` lags the measured ``w`` with TAU_D."""
    return load_plant(write_fast_disturbance(tmp_path_factory.mktemp("leadlag"), TAU_U, TAU_D))


def spec(structure="pi_leadlag", lead=TAU_U, lag=TAU_D, **loop):
    loops = [{"cv": "y", "mv": "u", "sign": 1, "structure": structure}]
    params = [{"name": "Kp_y", "loop": 0, "kind": "kp", "initial": 1.0, "lower": 0.01, "upper": 100},
              {"name": "Ki_y", "loop": 0, "kind": "ki", "initial": 0.3, "lower": 1e-4, "upper": 10}]
    if structure == "pi_leadlag":
        loops[0].update(disturbance="w", feedforward_sign=-1, lead_time_s=lead, lag_time_s=lag)
        params.append({"name": "Kff_y", "loop": 0, "kind": "kff", "initial": 1.0, "lower": 0.01, "upper": 100})
    loops[0].update(loop)
    return ControllerSpec.model_validate({"loops": loops, "parameters": params})


def test_a_spec_names_the_law_and_the_plant_check_names_the_field(plant):
    s = spec()
    assert s.structures == ["pi_leadlag"] and s.controller_state_names == ["I_y", "X_y"]
    assert "lead-lag feedforward from w" in s.laws[0].describe("s")
    with pytest.raises(ValueError, match="missing \\['kff of loop 0'\\]"):
        ControllerSpec.model_validate({**s.model_dump(), "parameters": s.model_dump()["parameters"][:2]})
    with pytest.raises(SpecError, match="loops\\[0\\].disturbance"):
        spec(disturbance="nope").check_against(plant)


def test_lead_lag_beats_static_feedforward_on_a_fast_disturbance(plant):
    step = plant.disturbances[0].nominal_n + 0.25  # w from 0 to 0.5 (nominal-centered, span 1)
    scenario = Scenario(duration_s=20.0, events=[ScenarioEvent(time_s=1.0, signal="disturbance", channel="w",
                                                               value_n=step)])
    settings = EngineSettings(dt_control_s=0.1, rk4_substeps=2)

    def objective(s):
        return ClosedLoopEngine(plant, s, scenario, settings).evaluate(s.theta_initial).objective

    feedback_only = objective(spec(structure="pi"))
    static = objective(spec(lead=TAU_D, lag=TAU_D))  # T_lead = T_lag: the static inversion
    dynamic = objective(spec())
    assert dynamic < 0.05 * static and static < feedback_only
