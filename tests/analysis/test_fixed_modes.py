"""Modes the loops cannot act on: found, named, left out of the stability judgement, refused when unstable."""

from __future__ import annotations

import numpy as np
import pytest

from autoctl.analysis.fixed_modes import mode_census
from autoctl.analysis.linear import LinearModel
from autoctl.analysis.loop_stability import closed_loop_matrix, loop_stability
from autoctl.analysis.pi_rules import auto_pi_gains
from autoctl.analysis.robustness import PILoop, analyze_robustness
from autoctl.errors import DesignError


def _lin(A, B, C, Bd=None):
    A, B, C = (np.asarray(m, float) for m in (A, B, C))
    Bd = np.zeros((A.shape[0], 0)) if Bd is None else np.asarray(Bd, float)
    return LinearModel(A=A, B=B, Bd=Bd, C=C, D=np.zeros((C.shape[0], B.shape[1])), Dd=np.zeros((C.shape[0], Bd.shape[1])))


def conserved_tanks(scale: float = 1.0):
    """Two tanks (areas 1, 2) joined by a pipe (k = 0.5) and a return pump: A1 h1 + A2 h2 is conserved."""
    k, a1, a2 = 0.5, 1.0, 2.0
    A = np.array([[-k / a1, k / a1], [k / a2, -k / a2]])
    B = np.array([[1 / a1], [-1 / a2]])
    C = np.array([[1.0, 0.0]])
    T = np.diag([1.0, scale])  # the same plant with h2 in other units: the census must not change
    return _lin(np.linalg.solve(T, A @ T), np.linalg.solve(T, B), C @ T)


@pytest.mark.parametrize("scale", [1.0, 1e-6, 1e5])
def test_a_conserved_total_is_found_named_and_left_as_it_is(scale):
    lin = conserved_tanks(scale)
    census = mode_census(lin, [(0, 0)], state_names=["h1", "h2"])
    assert [m.kind for m in census.fixed] == ["uncontrollable"]
    mode = census.fixed[0]
    assert abs(mode.eigenvalue) < 1e-9 and mode.stability == "marginal"
    if scale == 1.0:
        assert mode.combination == "h1 + 2 h2"
    assert "eigenvalue 0" in mode.describe() and "left as it is" in mode.describe()
    assert census.refusal() is None
    assert census.minimal.A.shape == (1, 1) and census.minimal.A[0, 0] == pytest.approx(-0.75)


def test_a_pi_on_the_reachable_mode_is_stable_though_the_conserved_mode_sits_at_z_1():
    lin, dt = conserved_tanks(), 0.1
    loops, kp, ki = [("L1", "u", 1)], [1.0], [0.5]
    full = np.linalg.eigvals(closed_loop_matrix(lin, loops, kp, ki, dt, cv_index={"L1": 0}, mv_index={"u": 0}))
    assert np.max(np.abs(full)) == pytest.approx(1.0)  # what the old every-eigenvalue test refused
    stab = loop_stability(lin, loops, kp, ki, dt, cv_names=["L1"], mv_names=["u"])
    assert stab.stable and stab.spectral_radius < 1.0
    assert stab.as_dict()["fixed_modes"][0]["kind"] == "uncontrollable"
    rob = analyze_robustness(lin, [PILoop(cv_index=0, mv_index=0, sign=1, kp=1.0, ki=0.5)], sample_time_s=dt)
    assert rob.stable and "stable" in rob.verdict
    gains = auto_pi_gains(lin, [{"cv": "L1", "mv": "u"}], dt=dt, cv_names=["L1"], mv_names=["u"],
                          state_names=["h1", "h2"])
    assert gains["closed_loop"]["stable"] and gains["fixed_modes"][0]["combination"] == "h1 + 2 h2"


def test_a_plant_without_fixed_modes_is_judged_exactly_as_before():
    lin = _lin([[-1.0, 0.2], [0.0, -0.5]], [[1.0, 0.0], [0.0, 1.0]], np.eye(2))
    loops, kp, ki, dt = [("y1", "u1", 1), ("y2", "u2", 1)], [1.0, 2.0], [0.3, 0.4], 0.1
    stab = loop_stability(lin, loops, kp, ki, dt, cv_names=["y1", "y2"], mv_names=["u1", "u2"])
    M = closed_loop_matrix(lin, loops, kp, ki, dt, cv_index={"y1": 0, "y2": 1}, mv_index={"u1": 0, "u2": 1})
    assert np.array_equal(stab.eigenvalues_z, np.linalg.eigvals(M)) and "fixed_modes" not in stab.as_dict()


def test_an_unstable_mode_no_mv_moves_is_refused_by_name():
    # x1: the loop's lag; x2: grows at 0.1 per time unit, seen by the CV, moved by no MV.
    lin = _lin([[-1.0, 0.0], [0.0, 0.1]], [[1.0], [0.0]], [[1.0, 0.3]])
    with pytest.raises(DesignError) as info:
        auto_pi_gains(lin, [{"cv": "y", "mv": "u"}], dt=0.1, cv_names=["y"], mv_names=["u"],
                      state_names=["T_jacket", "runaway"])
    text = str(info.value)
    assert "runaway" in text and "uncontrollable" in text and "eigenvalue 0.1" in text and "UNSTABLE" in text
    rob = analyze_robustness(lin, [PILoop(cv_index=0, mv_index=0, sign=1, kp=1.0, ki=0.5)], sample_time_s=0.1)
    assert not rob.stable and "x1: uncontrollable" in rob.verdict and "eigenvalue 0.1" in rob.verdict


def test_a_decentralized_fixed_mode_is_named_and_an_unstable_one_refused():
    # x3 (unstable, 0.5) is moved only by u1 and seen only by y2: central control could reach it,
    # the pairing y1-u1, y2-u2 cannot.
    A = np.diag([-1.0, -2.0, 0.5])
    B = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]])
    lin = _lin(A, B, C)
    census = mode_census(lin, [(0, 0), (1, 1)], state_names=["x1", "x2", "x3"])
    assert [(m.kind, m.stability) for m in census.fixed] == [("decentralized fixed", "unstable")]
    assert census.fixed[0].eigenvalue.real == pytest.approx(0.5)
    with pytest.raises(DesignError, match="decentralized fixed"):
        auto_pi_gains(lin, [{"cv": "y1", "mv": "u1"}, {"cv": "y2", "mv": "u2"}], dt=0.05, cv_names=["y1", "y2"],
                      mv_names=["u1", "u2"])
    # The other pairing reaches it: no fixed mode.
    assert mode_census(lin, [(0, 1), (1, 0)]).fixed == ()
