"""Relative gain array, Niederlinski index and RGA pairing on matrices with known answers."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.linalg import block_diag

from autoctl.analysis.interaction import niederlinski_index, relative_gain_array, rga_pairing
from autoctl.strategies.context import StrategyContext

#: A 3x3 gain matrix on which *every* pairing uses at least one negative relative gain.
NO_POSITIVE_PAIRING = np.array([[0.602, 0.072, 0.153], [0.488, 0.937, 0.219], [0.34, 1.392, 0.318]])


def lambda_11(G) -> float:
    """Bristol's 2x2 closed form."""
    (g11, g12), (g21, g22) = G
    return 1.0 / (1.0 - g12 * g21 / (g11 * g22))


@pytest.mark.parametrize(
    "G",
    [[[2.0, 1.0], [1.0, 3.0]], [[-19.9, 5.7], [-2.9, 13.1]], [[1.0, 2.0], [3.0, 1.0]], [[12.8, -18.9], [6.6, -19.4]]],
)
def test_rga_of_a_2x2_matches_the_closed_form(G):
    lam = lambda_11(G)
    np.testing.assert_allclose(relative_gain_array(G), [[lam, 1 - lam], [1 - lam, lam]], rtol=1e-12)


def test_rga_rows_and_columns_sum_to_one_and_it_ignores_scaling():
    rng = np.random.default_rng(1)
    G = rng.normal(size=(4, 4))
    L = relative_gain_array(G)
    np.testing.assert_allclose(L.sum(axis=0), 1.0, atol=1e-12)
    np.testing.assert_allclose(L.sum(axis=1), 1.0, atol=1e-12)
    # Channel scaling (units, normalization) does not change it; reordering channels reorders it.
    D1, D2 = np.diag([1e-3, 2.0, 50.0, -1.0]), np.diag([7.0, 0.1, 1.0, 3.0])
    np.testing.assert_allclose(relative_gain_array(D1 @ G @ D2), L, atol=1e-10)
    P, Q = np.eye(4)[[2, 0, 3, 1]], np.eye(4)[[1, 3, 0, 2]]
    np.testing.assert_allclose(relative_gain_array(P @ G @ Q), P @ L @ Q, atol=1e-12)


def test_rga_of_a_decoupled_plant_is_the_identity():
    np.testing.assert_array_equal(relative_gain_array(np.diag([3.0, -2.0, 0.5])), np.eye(3))


def test_rga_refuses_singular_and_non_square_matrices():
    with pytest.raises(ValueError, match="singular"):
        relative_gain_array([[1.0, 2.0], [2.0, 4.0]])
    with pytest.raises(ValueError, match="square"):
        relative_gain_array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])


def test_niederlinski_index_of_a_2x2():
    G = np.array([[2.0, 1.0], [1.0, 3.0]])
    # Diagonal pairing: N = 1 - g12 g21 / (g11 g22) = 1 / lambda_11.
    assert niederlinski_index(G, [0, 1]) == pytest.approx(1 - 1 / 6)
    assert niederlinski_index(G, [0, 1]) == pytest.approx(1 / lambda_11(G))
    # Off-diagonal pairing: the permuted system has g12, g21 on its diagonal, N = 1 / lambda_12.
    assert niederlinski_index(G, [1, 0]) == pytest.approx(1 - 6 / 1)
    assert niederlinski_index(G, [1, 0]) == pytest.approx(1 / (1 - lambda_11(G)))


def test_niederlinski_index_of_a_3x3_and_of_a_zero_paired_gain():
    G = np.array([[1.0, 0.2, 0.1], [0.3, 2.0, 0.4], [0.1, 0.5, 1.5]])
    assert niederlinski_index(G, [0, 1, 2]) == pytest.approx(np.linalg.det(G) / 3.0)
    assert niederlinski_index(np.diag([1.0, 2.0, 3.0]), [0, 1, 2]) == pytest.approx(1.0)
    assert niederlinski_index([[0.0, 1.0], [1.0, 1.0]], [0, 1]) == float("-inf")


def test_rga_pairing_avoids_a_negative_diagonal():
    G = np.array([[1.0, 2.0], [3.0, 1.0]])  # lambda_11 = -0.2
    pairing, evidence = rga_pairing(G)
    assert pairing == [1, 0]
    assert evidence["score"] == pytest.approx(2 * abs(np.log(1.2)))
    assert evidence["niederlinski_index"] == pytest.approx(niederlinski_index(G, [1, 0]))
    np.testing.assert_allclose(evidence["rga"], relative_gain_array(G))


def test_rga_pairing_never_picks_negative_relative_gains_and_is_optimal():
    rng = np.random.default_rng(7)
    refused = 0
    for _ in range(300):
        n = int(rng.integers(2, 5))
        G = rng.normal(size=(n, n))
        L = relative_gain_array(G)
        admissible = {p: sum(abs(np.log(L[i, j])) for i, j in enumerate(p))
                      for p in itertools.permutations(range(n)) if all(L[i, j] > 0 for i, j in enumerate(p))}
        if not admissible:
            with pytest.raises(ValueError, match="negative relative gain"):
                rga_pairing(G)
            refused += 1
            continue
        pairing, evidence = rga_pairing(G)
        assert all(L[i, j] > 0 for i, j in enumerate(pairing))
        assert evidence["score"] == pytest.approx(min(admissible.values()))
    assert refused > 0  # the sample did include plants with no admissible pairing


def test_rga_pairing_avoids_a_near_zero_relative_gain():
    # The 3x3 tank network: |lambda - 1| would pair L3 with q1 (lambda = 0) over the diagonal (1.5, 3.1, 2.7).
    G = np.array([[1.7748, 0.822, 0.6933], [0.822, 1.1964, 1.0091], [0.6933, 1.0091, 1.3625]])
    pairing, _ = rga_pairing(G)
    assert pairing == [0, 1, 2]


def test_rga_pairing_refuses_when_every_pairing_is_negative():
    with pytest.raises(ValueError, match="every pairing uses a negative relative gain"):
        rga_pairing(NO_POSITIVE_PAIRING)


def test_rga_pairing_beyond_eight_loops_uses_the_assignment_solver():
    rng = np.random.default_rng(3)
    G = np.eye(10) * 5 + 0.1 * rng.normal(size=(10, 10))
    P = np.eye(10)[rng.permutation(10)]
    pairing, evidence = rga_pairing(G @ P)  # columns shuffled: the diagonal pairs follow them
    assert [int(np.argmax(P[:, j])) for j in pairing] == list(range(10))
    assert evidence["score"] < 0.1


def test_rga_pairing_beyond_eight_loops_never_picks_negative_relative_gains():
    G = block_diag(NO_POSITIVE_PAIRING, 2 * np.eye(6) + 0.01)
    with pytest.raises(ValueError, match="negative relative gain"):
        rga_pairing(G)


def test_strategy_api_returns_plain_data():
    ctx = StrategyContext(plant=None)
    choice = ctx.rga_pairing([[1.0, 2.0], [3.0, 1.0]])
    assert choice["pairing"] == [1, 0] and all(type(j) is int for j in choice["pairing"])
    assert type(choice["rga"][0][0]) is float and type(choice["niederlinski_index"]) is float
    assert ctx.relative_gain_array([[2.0, 0.0], [0.0, 1.0]]) == [[1.0, 0.0], [0.0, 1.0]]
    assert ctx.niederlinski_index([[2.0, 1.0], [1.0, 3.0]], [0, 1]) == pytest.approx(5 / 6)
