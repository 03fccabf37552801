"""The cascade law (controller/laws/cascade.py): its forms agree, its anti-windup holds both
integrators, a spec names its secondary measurement, and on the jacketed reactor its inner loop rejects
the unmeasured coolant disturbance that a single PI loop lets through."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from autoctl.controller import ControllerSpec
from autoctl.controller.laws import CascadeLaw, LoopSignals, decentralized_feedback
from autoctl.errors import SpecError
from autoctl.plant import load_plant
from autoctl.simulation.engine import ClosedLoopEngine, EngineSettings
from autoctl.simulation.scenario import Scenario, ScenarioEvent

REACTOR = Path(__file__).parents[3] / "examples" / "jacketed_reactor" / "jacketed_reactor_model.py"
GAINS = {"kp": 1.5, "ki": 0.4, "kp_inner": 2.0, "ki_inner": 3.0}
DT = 0.1


def law(**kw):
    return CascadeLaw(-1, "m", -1, cv="y", mv="u", **kw)


def _compiled(law_, r, y, m, m_nominal=0.3):
    states, ys, rs, ms = ca.SX.sym("z", 2), ca.SX.sym("y"), ca.SX.sym("r"), ca.SX.sym("m")
    step = law_.casadi_step(GAINS, [states[0], states[1]],
                            LoopSignals(ys, rs, 0.5, measurements={"m": ms}, measurement_nominals={"m": m_nominal}), DT)
    f = ca.Function("f", [states, ys, rs, ms], [step.u, ca.vertcat(*step.next_state(step.integrand))])
    z, out = np.zeros(2), []
    for k in range(len(r)):
        u, z = f(z, 0.5 + y[k], 0.5 + r[k], m_nominal + m[k])
        out.append(float(u))
        z = np.asarray(z).ravel()
    return np.array(out)


def test_the_casadi_step_is_the_sampled_state_space_and_the_error_feedback_reads_minus_m():
    import control

    r, y, m = np.random.default_rng(3).normal(size=(3, 40))
    sys = law().state_space(DT, GAINS)
    assert sys.input_labels == ["y_sp", "y", "m"] and sys.state_labels == ["I_y", "I_inner_y"]
    linear = np.asarray(control.forced_response(sys, U=np.vstack([r, y, m])).outputs).ravel()
    np.testing.assert_allclose(_compiled(law(), r, y, m), linear, rtol=1e-12, atol=1e-12)
    # The error feedback: inputs e = r - y and -m give the same u.
    fb = law().error_feedback(GAINS, DT)
    errors = control.ss(fb.A, fb.B, fb.C, fb.D, DT)
    out = np.asarray(control.forced_response(errors, U=np.vstack([r - y, -m])).outputs).ravel()
    np.testing.assert_allclose(out, linear, rtol=1e-12, atol=1e-12)
    # Idle integrators drop out of the minimal form; K places the -m column after the CVs'.
    idle = law().error_feedback({**GAINS, "ki": 0.0}, DT, minimal=True)
    assert idle.A.shape == (1, 1) and idle.state_slots == (1,)
    K = decentralized_feedback([(law(), GAINS, 0, 0)], 1, 1, DT, measurement_names=["other", "m"])
    assert K.B.shape == (2, 3) and not K.B[:, 1].any() and K.B[1, 2] == DT and K.D[0, 2] == fb.D[0, 1]
    with pytest.raises(ValueError, match="secondary measurement 'm'"):
        decentralized_feedback([(law(), GAINS, 0, 0)], 1, 1, DT)


def test_the_anti_windup_holds_the_outer_integrator_with_the_inner_one():
    states, e2 = ca.SX.sym("z", 2), ca.SX.sym("e2")
    step = law().casadi_step(GAINS, [states[0], states[1]],
                             LoopSignals(ca.SX(0.4), ca.SX(0.5), 0.5, measurements={"m": ca.SX(0.3)},
                                         measurement_nominals={"m": 0.3}), DT)
    next_state = ca.Function("n", [states, e2], [ca.vertcat(*step.next_state(e2))])
    integrand = float(ca.Function("i", [states], [step.integrand])(np.zeros(2)))
    free = np.asarray(next_state(np.zeros(2), integrand)).ravel()
    held = np.asarray(next_state(np.zeros(2), 0.0)).ravel()
    assert free[0] == pytest.approx(DT * 0.1) and free[1] == pytest.approx(DT * integrand)
    assert held.tolist() == [0.0, 0.0]
    assert step.integrand_sign == -1 and step.integrand_gains == {"kp": 2.0, "ki": 3.0}


def test_the_feedforward_moves_the_inner_set_point_where_it_holds_the_secondary():
    states, ff, d = ca.SX.sym("z", 2), ca.SX.sym("ff"), ca.SX.sym("d")
    signals = LoopSignals(ca.SX(0.5), ca.SX(0.5), 0.5, {"w": d}, {"w": 0.2}, {"m": ca.SX(0.3)}, {"m": 0.3}, feedforward=ff)
    step = law(secondary_gain=-2.0, secondary_disturbance_gains={"w": 0.5}).casadi_step(GAINS, [states[0], states[1]],
                                                                                      signals, DT)
    u = float(ca.Function("u", [states, ff, d], [step.u])(np.zeros(2), 0.1, 0.4))
    # r2 - m = -2 * 0.1 + 0.5 * 0.2 = -0.1; u = inner_sign * Kp_inner * (-0.1)
    assert u == pytest.approx(-1 * 2.0 * -0.1)


@pytest.fixture(scope="module")
def reactor():
    return load_plant(REACTOR).controlled_part()


def _spec(structure, sign=-1, gains=None, **loop):
    gains = gains or {"kp": 1.0, "ki": 0.5}
    loops = [{"cv": "T_reactor", "mv": "F_j", "sign": sign, "structure": structure, **loop}]
    params = [{"name": f"{kind}_T", "loop": 0, "kind": kind, "initial": value, "lower": value / 100,
               "upper": value * 100} for kind, value in gains.items()]
    return ControllerSpec.model_validate({"loops": loops, "parameters": params})


def test_a_spec_names_its_secondary_and_the_plant_check_names_the_field(reactor):
    spec = _spec("cascade", secondary="T_jacket", inner_sign=-1, gains=GAINS)
    spec.check_against(reactor)
    assert spec.controller_state_names == ["I_T_reactor", "I_inner_T_reactor"]
    assert "inner PI on T_jacket" in spec.laws[0].describe()
    with pytest.raises(SpecError, match="loops\\[0\\].secondary.*monitored_cvs"):
        _spec("cascade", secondary="T_out", inner_sign=-1, gains=GAINS).check_against(reactor)
    with pytest.raises(SpecError, match="secondary_disturbance_gains.T_j0"):  # unmeasured: no signal to use
        _spec("cascade", secondary="T_jacket", inner_sign=-1, gains=GAINS,
              secondary_disturbance_gains={"T_j0": 1.0}).check_against(reactor)


def test_the_inner_loop_rejects_the_unmeasured_coolant_disturbance_a_single_loop_lets_through(reactor):
    from autoctl.strategies.context import StrategyContext

    ctx = StrategyContext.from_plant(reactor, dt_control_s=0.05)
    pairs = [{"cv": "T_reactor", "mv": "F_j"}]
    auto = ctx.auto_pi(pairs)
    choice = ctx.cascade(pairs, auto)
    assert choice["chosen"] and choice["secondary"] == "T_jacket"
    d = reactor.disturbances[0]
    scenario = Scenario(duration_s=40.0, events=[ScenarioEvent(time_s=1.0, signal="disturbance", channel="T_j0",
                                                               value_n=d.nominal_n + 0.1)])
    settings = EngineSettings(dt_control_s=0.05, rk4_substeps=2)
    pi = _spec("pi", sign=auto["loops"][0]["sign"], gains={"kp": auto["loops"][0]["kp"], "ki": auto["loops"][0]["ki"]})
    cascade = _spec("cascade", sign=choice["sign"], gains=choice["gains"], secondary="T_jacket",
                    inner_sign=choice["inner_sign"])

    def peak(spec):
        sim = ClosedLoopEngine(reactor, spec, scenario, settings).simulate(spec.theta_initial)
        assert not sim.failed
        return float(np.max(np.abs(sim.r_n - sim.y_n)))

    assert peak(cascade) < 0.1 * peak(pi)
