"""Each law's forms agree: the CasADi step the engine compiles, its sampled state space, its error
feedback and its continuous transfer function (controller/laws/pi.py, pid.py)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from autoctl.controller.laws import LAWS, LoopSignals, PIDLaw, PILaw, decentralized_feedback, law_class, state_layout

DT = 0.1
CASES = [
    (PILaw(1, cv="T", mv="Q"), {"kp": 0.8, "ki": 0.3}),
    (PILaw(-1, cv="T", mv="Q"), {"kp": 2.0, "ki": 0.05}),
    (PIDLaw(1, 0.05, cv="T", mv="Q"), {"kp": 1.2, "ki": 0.4, "kd": 0.3}),
    (PIDLaw(-1, 0.2, setpoint_weight_b=0.4, setpoint_weight_c=0.7, cv="T", mv="Q"), {"kp": 0.5, "ki": 0.2, "kd": 0.1}),
]


def _casadi_run(law, gains, r, y, r_nominal):
    """The law's compiled step over the sequences ``r``, ``y`` (deviations added to ``r_nominal``)."""
    states = ca.SX.sym("z", law.n_states)
    ys, rs = ca.SX.sym("y"), ca.SX.sym("r")
    step = law.casadi_step(gains, [states[k] for k in range(law.n_states)], LoopSignals(ys, rs, r_nominal), DT)
    f = ca.Function("f", [states, ys, rs], [step.u, ca.vertcat(*step.next_state(step.integrand))])
    z = np.array(law.initial_state(r_nominal + y[0], r_nominal + r[0]), float)
    out = []
    for rk, yk in zip(r, y):
        u, z = f(z, r_nominal + yk, r_nominal + rk)
        out.append(float(u))
        z = np.asarray(z).ravel()
    return np.array(out)


@pytest.mark.parametrize("law, gains", CASES)
def test_the_casadi_step_is_the_sampled_state_space(law, gains):
    import control

    rng = np.random.default_rng(3)
    r, y = rng.normal(size=40), rng.normal(size=40)
    r[0] = y[0] = 0.0  # start at the nominal: the filter state starts at v = y - c r = 0
    compiled = _casadi_run(law, gains, r, y, r_nominal=0.3)
    sys = law.state_space(DT, gains)
    assert sys.input_labels == ["T_sp", "T"] and sys.output_labels == ["Q"] and sys.dt == DT
    assert sys.state_labels == law.state_names
    linear = np.asarray(control.forced_response(sys, U=np.vstack([r, y])).outputs).ravel()
    np.testing.assert_allclose(compiled, linear, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("law, gains", CASES)
def test_error_feedback_is_the_law_on_the_error(law, gains):
    """u(e) of error_feedback equals -u(y) of the two-input form (margins act on the error)."""
    for dt in (DT, None):
        full, err = law.matrices(gains, dt), law.error_feedback(gains, dt)
        point = np.exp(0.7j * DT) if dt else 0.7j

        def response(m, column):
            n = m.A.shape[0]
            return (m.C @ np.linalg.solve(point * np.eye(n) - m.A, m.B[:, [column]]) + m.D[:, [column]])[0, 0]

        assert response(err, 0) == pytest.approx(-response(full, 1), rel=1e-12)


@pytest.mark.parametrize("law, gains", CASES)
def test_the_continuous_form_is_the_textbook_transfer_function(law, gains):
    s = 0.37j
    m = law.error_feedback(gains, None)
    value = (m.C @ np.linalg.solve(s * np.eye(m.A.shape[0]) - m.A, m.B) + m.D)[0, 0]
    expected = gains["kp"] + gains["ki"] / s
    if "kd" in gains:
        expected += gains["kd"] * s / (law.derivative_filter_s * s + 1)
    assert value == pytest.approx(law.sign * expected, rel=1e-12)


def test_minimal_error_feedback_drops_an_idle_integrator():
    assert PILaw(1).error_feedback({"kp": 1.0, "ki": 0.0}, DT, minimal=True).A.shape == (0, 0)
    m = PIDLaw(1, 0.1).error_feedback({"kp": 1.0, "ki": 0.0, "kd": 0.2}, DT, minimal=True)
    assert m.A.shape == (1, 1) and m.state_slots == (1,)


def test_decentralized_feedback_places_each_law_by_slot_and_channel():
    loops = [(PIDLaw(1, 0.1, cv="a"), {"kp": 1.0, "ki": 0.5, "kd": 0.2}, 1, 0), (PILaw(-1, cv="b"), {"kp": 2.0, "ki": 0.1}, 0, 1)]
    k = decentralized_feedback(loops, n_cv=2, n_mv=2, dt=DT)
    # States: I_a, I_b (slot 0), then F_a (slot 1).
    assert state_layout([law for law, *_ in loops]) == [(0, 0), (1, 0), (0, 1)]
    assert k.A.shape == (3, 3) and k.B[1, 0] == DT and k.B[0, 1] == DT and k.B[2, 1] > 0
    assert k.C[0, 0] == 0.5 and k.C[1, 1] == -0.1 and k.D[1, 0] == -2.0 and k.D[0, 1] == 1.0 + 0.2 / 0.1


def test_the_registry_names_its_laws():
    assert LAWS["pi"] is PILaw and law_class("pid") is PIDLaw
    with pytest.raises(KeyError, match="no control law 'mpc'; known: \\[.*'pid'"):
        law_class("mpc")
    with pytest.raises(ValueError, match="derivative_filter_s"):
        PIDLaw(1, 0.0)
    assert PIDLaw(1, 0.5).describe("s") == "PID (Tf 0.5 s, b 1, c 0)"
