"""The linear model's python-control view agrees with its own finite-horizon gains."""

from __future__ import annotations

import control
import numpy as np
import pytest

from autoctl.analysis.linear import linearize
from support.modules import example_plant


def test_python_control_state_space_matches_the_linear_model():
    plant = example_plant("quadruple_tank")  # self-regulating: the DC gain is finite
    lin = linearize(plant)
    dc = np.asarray(control.dcgain(lin.to_control()))
    assert np.allclose(dc, -lin.C @ np.linalg.solve(lin.A, lin.B) + lin.D, rtol=1e-9)
    # A long horizon's step gain approaches the DC gain.
    assert np.allclose(lin.step_gain(5000.0), dc, rtol=1e-3)


def test_channel_realization_keeps_only_what_the_loop_moves_and_sees():
    from autoctl.analysis.linear import LinearModel, channel_realization

    # x0, x1: an unstable pair driven by u0; x2: a lag driven by u1 that also sees x0 (y1 = x2).
    A = np.array([[0.0, 1.0, 0.0], [-2.0, 3.0, 0.0], [0.2, 0.0, -1.0]])
    B = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    lin = LinearModel(A=A, B=B, Bd=np.zeros((3, 0)), C=C, D=np.zeros((2, 2)), Dd=np.zeros((2, 0)))
    lag = channel_realization(lin, 1, 1)
    assert lag.A.shape == (1, 1) and lag.A[0, 0] == pytest.approx(-1.0)
    pair = channel_realization(lin, 0, 0)
    assert np.sort(np.linalg.eigvals(pair.A).real) == pytest.approx([1.0, 2.0])
    # The transfer function is kept: g(s) = c (sI - A)^-1 b at s = 0.7j.
    s = 0.7j
    full = C[0] @ np.linalg.solve(s * np.eye(3) - A, B[:, 0])
    small = (pair.C @ np.linalg.solve(s * np.eye(2) - pair.A, pair.B))[0, 0]
    assert small == pytest.approx(full)


@pytest.mark.parametrize("tau, theta", [(1.0, 0.2), (10.0, 0.05), (0.01, 0.001)])
def test_channel_realization_does_not_depend_on_the_basis(tau, theta):
    """A lag times a 5th-order Padé delay in controllable canonical form (max |A| up to 1e21) keeps
    all six states, as the same plant in a diagonally rescaled basis does."""
    from scipy.signal import tf2ss

    from autoctl.analysis.linear import LinearModel, channel_realization

    num, den = control.pade(theta, 5)
    g = control.tf([2.0], [tau, 1.0]) * control.tf(num, den)
    A, B, C, D = tf2ss(np.asarray(g.num[0][0]), np.asarray(g.den[0][0]))
    T = np.diag(np.logspace(0, 8, 6))  # a badly scaled basis of the same plant
    for A_, B_, C_ in ((A, B, C), (np.linalg.solve(T, A @ T), np.linalg.solve(T, B), C @ T)):
        lin = LinearModel(A=A_, B=B_, Bd=np.zeros((6, 0)), C=C_, D=D, Dd=np.zeros((1, 0)))
        ch = channel_realization(lin, 0, 0)
        assert ch.A.shape == (6, 6)
        s = 0.3j / tau
        full = (C_ @ np.linalg.solve(s * np.eye(6) - A_, B_))[0, 0]
        small = (ch.C @ np.linalg.solve(s * np.eye(6) - ch.A, ch.B))[0, 0]
        assert small == pytest.approx(full, rel=1e-8)


def test_a_plant_is_linearized_once_and_its_model_cannot_be_changed_in_place():
    from autoctl.plant.normalized import NormalizedPlant

    plant = example_plant("quadruple_tank")
    first = linearize(plant)
    assert linearize(plant) is first and linearize(NormalizedPlant(plant)) is first
    with pytest.raises(ValueError, match="read-only"):
        first.A[0, 0] = 0.0
    # Another plant object (here a copy of the same contract) gets its own, equal, model.
    import dataclasses

    again = linearize(dataclasses.replace(plant))
    assert again is not first and np.array_equal(again.A, first.A) and np.array_equal(again.B, first.B)


def test_the_zero_order_hold_is_python_controls_and_exact_for_an_integrator():
    lin = linearize(example_plant("quadruple_tank"))
    Phi, Gam = lin.discretize(0.5)
    reference = control.c2d(control.ss(lin.A, lin.B, lin.C, lin.D), 0.5, method="zoh")
    assert np.allclose(Phi, reference.A, rtol=1e-12, atol=1e-14) and np.allclose(Gam, reference.B, rtol=1e-12,
                                                                                   atol=1e-14)
    from autoctl.analysis.linear import LinearModel

    integrator = LinearModel(np.zeros((1, 1)), np.array([[2.0]]), np.zeros((1, 0)), np.eye(1), np.zeros((1, 1)),
                             np.zeros((1, 0)))
    Phi, Gam = integrator.discretize(0.25)
    assert Phi[0, 0] == 1.0 and Gam[0, 0] == pytest.approx(0.5, rel=1e-15)
