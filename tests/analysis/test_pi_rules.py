"""Initial gains from the plant: channel fits, tuning rules, multi-loop detuning, the refusal."""

import numpy as np
import pytest

from autoctl import load_plant
from autoctl.analysis.linear import linearize
from autoctl.analysis.loop_stability import loop_stability
from autoctl.analysis.pi_rules import auto_pi_gains, fit_channel, rule_gains
from autoctl.errors import DesignError
from tests.support.plants import write_state_space


def test_fopdt_half_rule_from_poles_and_a_pade_zero(tmp_path):
    # 1/((10 s + 1)(2 s + 1)) * first-order Pade of e^{-s}: (1 - s/2)/(1 + s/2).
    import control

    g = control.tf([1.0], [10.0, 1.0]) * control.tf([1.0], [2.0, 1.0]) * control.tf([-0.5, 1.0], [0.5, 1.0])
    ss = control.tf2ss(g)
    plant = load_plant(write_state_space(tmp_path, ss.A, ss.B, ss.C, u_half_range=1.0, span=1.0))
    m = fit_channel(linearize(plant), 0, 0, dt=0.1)
    assert m.kind == "first_order" and m.gain == pytest.approx(1.0)
    # tau = 10 + 2/2; theta = 2/2 + 0.5 (Pade pole) + 0.5 (Pade zero) + dt/2.
    assert m.time_constant == pytest.approx(11.0, rel=1e-6)
    assert m.dead_time == pytest.approx(1.0 + 0.5 + 0.5 + 0.05, rel=1e-6)


def test_repeated_poles_use_the_half_rule_without_python_control(tmp_path):
    # 1/(s + 1)^3 in companion form: a defective A (one eigenvalue, one eigenvector). Inside the sandbox
    # python-control cannot even be imported (matplotlib's cache), so the fit must not need it.
    import control

    ss = control.tf2ss(control.tf([1.0], np.poly([-1.0, -1.0, -1.0])))
    plant = load_plant(write_state_space(tmp_path, ss.A, ss.B, ss.C))
    m = fit_channel(linearize(plant), 0, 0, dt=0.1)
    assert m.kind == "first_order" and m.gain == pytest.approx(1.0)
    assert m.time_constant == pytest.approx(1.5, rel=1e-4)  # 1 + 1/2
    assert m.dead_time == pytest.approx(0.5 + 1.0 + 0.05, rel=1e-4)  # 1/2 + 1 + dt/2


def test_unstable_first_order_channel_gets_the_stabilizing_sign(tmp_path):
    # dx = 0.2 x + u: G0 = -5 (negative), but only positive feedback gain Kc > 1/k stabilizes it.
    plant = load_plant(write_state_space(tmp_path, [[0.2]], [[1.0]], [[1.0]]))
    lin = linearize(plant)
    m = fit_channel(lin, 0, 0, dt=0.05)
    assert m.kind == "unstable_first_order" and m.time_constant == pytest.approx(5.0)
    assert m.sign == 1 and m.gain == pytest.approx(5.0)
    kp, ki = rule_gains(m, 1.0)
    assert kp * m.gain > 1  # the rule's gain clears the stabilizability limit
    stab = loop_stability(lin, [("y0", "u0", m.sign)], [kp], [ki], 0.05, cv_names=["y0"], mv_names=["u0"])
    assert stab.stable


def test_auto_gains_stabilize_an_unstable_2x2_with_all_loops_closed(tmp_path):
    A = np.array([[0.5, 0.2], [0.1, -1.0]])
    plant = load_plant(write_state_space(tmp_path, A, np.eye(2), np.eye(2)))
    lin = linearize(plant)
    out = auto_pi_gains(lin, [{"cv": "y0", "mv": "u0"}, {"cv": "y1", "mv": "u1"}], dt=0.05, cv_names=["y0", "y1"],
                        mv_names=["u0", "u1"], slow_time=2.0)
    assert out["closed_loop"]["stable"]
    assert all(lp["ms"] <= 2.0 for lp in out["loops"])
    stab = loop_stability(lin, [(lp["cv"], lp["mv"], lp["sign"]) for lp in out["loops"]],
                          [lp["kp"] for lp in out["loops"]], [lp["ki"] for lp in out["loops"]], 0.05,
                          cv_names=["y0", "y1"], mv_names=["u0", "u1"])
    assert stab.stable


def test_no_decentralized_pi_for_an_unstable_mode_no_mv_reaches(tmp_path):
    # x0 is unstable and driven by nothing; it shows in y0. No controller can stabilize it.
    A = [[0.3, 0.0], [0.0, -1.0]]
    B = [[0.0], [1.0]]
    C = [[1.0, 1.0]]
    plant = load_plant(write_state_space(tmp_path, A, B, C))
    # Refused by name before any tuning rule runs (analysis/fixed_modes.py), with the linearization's figures.
    with pytest.raises(DesignError, match=r"cannot reach: x0: uncontrollable .*eigenvalue 0\.3, UNSTABLE.*"
                                          r"eigenvalues \[0\.3, -1\]"):
        from autoctl.analysis.timescales import analyze_dynamics

        dyn = analyze_dynamics(plant)
        auto_pi_gains(dyn.linear, [{"cv": "y0", "mv": "u0"}], dt=0.05, cv_names=["y0"], mv_names=["u0"],
                      describe=dyn.describe(), slow_time=dyn.slow_time)


@pytest.mark.parametrize("coupling, kind", [(1e-9, "first_order"), (1e-2, "integrating")])
def test_an_integrator_the_cv_sees_only_at_noise_level_is_not_part_of_the_channel(coupling, kind):
    """A level (x1, integrating the MV) that the composition (x0, a 200-minute lag) sees only through
    a ``coupling`` from the rounding of the nominal steady state: a noise-level coupling leaves the
    channel first order (the 4x4 column's composition loops), a real one makes it integrating."""
    import numpy as np

    from autoctl.analysis.linear import LinearModel
    from autoctl.analysis.pi_rules import fit_channel

    A = np.array([[-1 / 200.0, coupling], [0.0, 0.0]])
    lin = LinearModel(A=A, B=np.array([[0.3], [-1.0]]), Bd=np.zeros((2, 0)), C=np.array([[1.0, 0.0]]),
                      D=np.zeros((1, 1)), Dd=np.zeros((1, 0)))
    assert fit_channel(lin, 0, 0, dt=0.1).kind == kind
