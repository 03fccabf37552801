"""Interaction measures of a square gain matrix: relative gain array, Niederlinski index, pairing.

``G[i, j]`` is the gain from MV ``j`` to CV ``i``. A pairing is a permutation: ``pairing[i]`` is the
MV index that controls CV ``i``.
"""

from __future__ import annotations

import itertools

import numpy as np


def relative_gain_array(G: np.ndarray) -> np.ndarray:
    """Bristol's RGA ``Lambda = G ∘ (G^-1)^T`` (element-wise product). Raises on a singular G."""
    G = np.asarray(G, float)
    if G.ndim != 2 or G.shape[0] != G.shape[1]:
        raise ValueError(f"the RGA needs a square gain matrix, got shape {G.shape}")
    if np.linalg.cond(G) > 1e12:
        raise ValueError("the gain matrix is singular: the CVs cannot be controlled independently")
    return G * np.linalg.inv(G).T


def niederlinski_index(G: np.ndarray, pairing) -> float:
    """``det(G) / prod_i G[i, pairing[i]]``; negative means the pairing is structurally unstable
    under integral action (for stable plants, N <= 3)."""
    G = np.asarray(G, float)
    diag = np.prod([G[i, j] for i, j in enumerate(pairing)])
    if diag == 0:
        return float("-inf")
    # Reordering columns to put the paired MVs on the diagonal multiplies det by the permutation's sign.
    permuted = G[:, list(pairing)]
    return float(np.linalg.det(permuted) / diag)


def rga_pairing(G: np.ndarray) -> tuple[list[int], dict]:
    """The pairing whose relative gains are closest to 1, never on negative relative gains.

    For up to 8 loops every permutation is scored (sum of ``|ln lambda|``, non-positive elements
    excluded, ties broken by a positive Niederlinski index); beyond that the Hungarian assignment
    on the same cost is used. The logarithm makes a relative gain of 0.5 as bad as one of 2 and a
    relative gain near 0 (an MV with almost no steady-state effect on its CV) prohibitively bad;
    ``|lambda - 1|`` would rate lambda = 0 like lambda = 2.

    Returns:
        (pairing, evidence) where evidence holds the RGA, the score and the Niederlinski index.
    """
    L = relative_gain_array(G)
    n = L.shape[0]
    with np.errstate(divide="ignore"):
        cost = np.where(L > 1e-9, np.abs(np.log(np.where(L > 1e-9, L, 1.0))), np.inf)
    if n <= 8:
        best, best_key = None, None
        for perm in itertools.permutations(range(n)):
            c = sum(cost[i, j] for i, j in enumerate(perm))
            if not np.isfinite(c):
                continue
            ni = niederlinski_index(G, perm)
            key = (c, 0 if ni > 0 else 1)
            if best_key is None or key < best_key:
                best, best_key = list(perm), key
    else:
        from scipy.optimize import linear_sum_assignment

        finite_cost = np.where(np.isfinite(cost), cost, 1e9)
        rows, cols = linear_sum_assignment(finite_cost)
        best = [int(c) for _, c in sorted(zip(rows, cols))] if np.all(np.isfinite(cost[rows, cols])) else None
        best_key = (float(finite_cost[rows, cols].sum()), 0)
    if best is None:
        raise ValueError("every pairing uses a negative relative gain; decentralized control is not advisable")
    return best, {
        "rga": L.tolist(),
        "score": float(best_key[0]),
        "niederlinski_index": niederlinski_index(G, best),
    }
