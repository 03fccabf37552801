"""The decoupler rule (analysis/decoupling.py) and the loop analyses with a decoupler (analysis/robustness.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autoctl.analysis.decoupling import ASSUMED_GAIN_ERROR, MAX_CONDITION_NUMBER, choose_decoupler
from autoctl.analysis.linear import LinearModel, linearize
from autoctl.analysis.loop_stability import spec_stability
from autoctl.analysis.robustness import PILoop, analyze_robustness, loop_systems, pi_loops_from_spec
from autoctl.controller import ControllerSpec
from autoctl.controller.decoupler import inverse_decoupler
from autoctl.plant import load_plant
from support.plants import INTERACTING_B, two_loop_pi_spec, write_interacting_2x2

PAIRS = [{"cv": "y0", "mv": "u0"}, {"cv": "y1", "mv": "u1"}]
NAMES = (["y0", "y1"], ["u0", "u1"])


def test_strong_well_conditioned_interaction_gets_the_inverse_decoupler():
    choice = choose_decoupler(INTERACTING_B, *NAMES, PAIRS)
    assert choice.chosen and choice.relative_gains[0] == pytest.approx(4 / 1.75)
    assert choice.condition_number == pytest.approx(7.0)
    np.testing.assert_allclose(np.array(INTERACTING_B) @ np.array(choice.matrix), np.diag([2.0, 2.0]), atol=1e-12)
    assert choice.spec_entry()["matrix"] == [list(r) for r in choice.matrix]
    assert "outside (0.5, 2)" in choice.reason


@pytest.mark.parametrize("G, pairs, steady, why", [
    ([[2.0, 0.5], [0.5, 2.0]], PAIRS, True, "interact weakly"),                    # λ = 1.07
    ([[87.8, -86.4], [108.2, -109.6]], PAIRS, True, "ill-conditioned"),             # the LV column: λ 35, κ 141
    (INTERACTING_B, PAIRS, False, "integrating"),                                   # no G(0)
    ([[2.0, 1.5]], PAIRS[:1], True, "one loop"),
    ([[1.0, 2.0], [2.0, 4.0]], PAIRS, True, "singular"),
])
def test_otherwise_decentralized_with_the_reason(G, pairs, steady, why):
    cvs = ["y0", "y1"][:len(G)]
    choice = choose_decoupler(G, cvs, ["u0", "u1"], pairs, steady_state=steady)
    assert not choice.chosen and choice.matrix is None and choice.spec_entry() is None
    assert why in choice.reason


def test_the_band_edges_and_the_condition_bound_follow_their_derivation():
    assert MAX_CONDITION_NUMBER * ASSUMED_GAIN_ERROR == pytest.approx(1 / math.sqrt(2))
    # λ = 2 exactly (g12 g21 = g11 g22 / 2) is outside the open band: closing the other loop halves the gain.
    G = [[2.0, 1.0], [1.0, 1.0]]
    assert choose_decoupler(G, *NAMES, PAIRS).chosen
    # The pairing picks the rows and columns: paired on the anti-diagonal, λ = -1.
    swapped = [{"cv": "y0", "mv": "u1"}, {"cv": "y1", "mv": "u0"}]
    assert choose_decoupler(G, *NAMES, swapped).relative_gains == pytest.approx((-1.0, -1.0))


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    return load_plant(write_interacting_2x2(tmp_path_factory.mktemp("ia")))


def _lag_model(cross_lag: float) -> LinearModel:
    """``G(s) = [[2, 1.5 / (T s + 1)], [1.5 / (T s + 1), 2]] / (s + 1)``: the cross channels pass one more
    lag ``T`` (T = 0: :data:`INTERACTING_B`'s plant, whose rows share one lag)."""
    if cross_lag == 0:
        return LinearModel(-np.eye(2), np.array(INTERACTING_B), np.zeros((2, 0)), np.eye(2), np.zeros((2, 2)),
                           np.zeros((2, 0)))
    # states: direct lags x0 (u0), x1 (u1); cross paths: w0 = u1 -> y0 and w1 = u0 -> y1, each through
    # the lag T, then the common 1 / (s + 1) (written as two lags in series, the second shared).
    A = np.zeros((6, 6))
    A[0, 0] = A[1, 1] = -1.0
    A[2, 2] = A[3, 3] = -1.0 / cross_lag
    A[4, 4] = A[5, 5] = -1.0
    A[4, 2] = A[5, 3] = 1.0 / cross_lag
    B = np.zeros((6, 2))
    B[0, 0], B[1, 1], B[2, 1], B[3, 0] = 2.0, 2.0, 1.5, 1.5
    C = np.zeros((2, 6))
    C[0, 0] = C[0, 4] = C[1, 1] = C[1, 5] = 1.0
    return LinearModel(A, B, np.zeros((6, 0)), C, np.zeros((2, 2)), np.zeros((2, 0)))


def test_rule_three_keeps_decentralized_where_the_cross_channels_are_slower():
    G0 = np.array(INTERACTING_B)
    same = choose_decoupler(G0, *NAMES, PAIRS, linear=_lag_model(0.0), dt=0.1)
    assert same.chosen and same.dynamic_relative_gain == pytest.approx(1.0, abs=1e-9)
    slow_cross = _lag_model(2.0)
    np.testing.assert_allclose(slow_cross.step_gain(200.0), G0, rtol=1e-9)  # the same G(0)
    choice = choose_decoupler(G0, *NAMES, PAIRS, linear=slow_cross, dt=0.1)
    assert not choice.chosen and "strongly interacting at" in choice.reason
    assert not 0.5 < choice.dynamic_relative_gain < 2.0
    forced = choose_decoupler(G0, *NAMES, PAIRS, linear=slow_cross, dt=0.1, force=True)
    assert forced.chosen and forced.matrix == same.matrix and "forced" in forced.reason
    # Forcing needs a decoupler to exist.
    assert not choose_decoupler(G0, *NAMES, PAIRS, steady_state=False, force=True).chosen


def test_the_analysis_sees_the_decoupled_loops_each_alone(plant):
    # G(s) = B / (s + 1): with D = B^-1 diag(B) each loop is 2 / (s + 1) under PI, alone, at every frequency.
    linear = linearize(plant)
    G_n = linear.step_gain(1e3)
    spec = ControllerSpec.model_validate(two_loop_pi_spec(kp=(0.8, 0.8), ki=(0.6, 0.6),
                                                          decoupler=inverse_decoupler(G_n)))
    M = spec.input_mixing(["u0", "u1"])
    loops = pi_loops_from_spec(spec, plant)
    together = analyze_robustness(linear, loops, sample_time_s=0.1, decoupler=M)
    g = float(G_n[0, 0])
    alone = analyze_robustness(LinearModel(np.array([[-1.0]]), np.array([[g]]), np.zeros((1, 0)), np.eye(1),
                                           np.zeros((1, 1)), np.zeros((1, 0))),
                               [PILoop(cv_index=0, mv_index=0, sign=1, kp=0.8, ki=0.6)], sample_time_s=0.1)
    for lm in together.loops:
        assert lm.phase_margin_deg == pytest.approx(alone.loops[0].phase_margin_deg, rel=1e-7)
        assert lm.sensitivity_peak == pytest.approx(alone.loops[0].sensitivity_peak, rel=1e-7)
    assert together.mimo_sensitivity_peak == pytest.approx(alone.mimo_sensitivity_peak, rel=1e-6)
    # Without the decoupler the same gains see the interaction: other margins.
    plain = analyze_robustness(linear, loops, sample_time_s=0.1)
    assert abs(plain.loops[0].phase_margin_deg - alone.loops[0].phase_margin_deg) > 1.0
    # The closed loop is P (M K): eigenvalues from loop_systems' controller, and spec_stability's.
    import control

    P, K = loop_systems(linear, loops, sample_time_s=0.1, decoupler=M)
    eig = np.sort_complex(np.linalg.eigvals(control.feedback(P * K, np.eye(2)).A))
    np.testing.assert_allclose(np.sort_complex(np.asarray(together.eigenvalues)), eig, atol=1e-10)
    stab = spec_stability(plant, spec, spec.theta_initial, 0.1, lin=linear)
    rates = np.abs(stab.eigenvalues_s)
    # (its matrix also carries the engine's held MVs: eigenvalues at z = 0, rates ~ 1e4 here)
    np.testing.assert_allclose(np.sort(rates[rates < 1e3]), np.sort(np.abs(np.log(eig) / 0.1)), rtol=1e-9)


def test_the_input_disk_margin_is_read_at_the_plant_input(plant):
    # A diagonal decoupler only rescales the MVs: the input disk margin of M K P is that of K P M
    # (similar matrices), while the loop figures move with the rescaled gains.
    linear = linearize(plant)
    spec = ControllerSpec.model_validate(two_loop_pi_spec(decoupler=[[2.0, 0.0], [0.0, 0.5]]))
    res = analyze_robustness(linear, pi_loops_from_spec(spec, plant), sample_time_s=0.1,
                             decoupler=spec.input_mixing(["u0", "u1"]))
    import control

    P, K = loop_systems(linear, pi_loops_from_spec(spec, plant), sample_time_s=0.1, decoupler=spec.input_mixing(["u0", "u1"]))
    omega = np.logspace(-3, math.log10(math.pi / 0.1 * 0.999), 600)
    S_in = [np.linalg.inv(np.eye(2) + K(np.exp(1j * w * 0.1)) @ P(np.exp(1j * w * 0.1))) for w in omega]
    alpha = 1 / max(np.linalg.svd(S - 0.5 * np.eye(2), compute_uv=False)[0] for S in S_in)
    assert res.disk_margin == pytest.approx(alpha, rel=1e-3)
