"""Linearization of the normalized plant and its finite-horizon step gains.

Used to cross-check the probe-based gains: for a small step, the held-step gain read at horizon
``T`` must match the linear model's step response at ``T``,
``G(T) = C (∫_0^T e^{A s} ds) B + D``, computed exactly from the matrix exponential of the augmented
matrix ``[[A, B], [0, 0]]`` so that integrating (singular ``A``) plants need no special case.
python-control's ``StateSpace`` is returned for users who want the rest of its toolbox.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.linalg import expm

from ..plant.normalized import NormalizedPlant


@dataclass(frozen=True)
class LinearModel:
    """``dx = A dx + B du_n + Bd dd_n``, ``dy_n = C dx + D du_n + Dd dd_n`` around the nominal point."""

    A: np.ndarray
    B: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Dd: np.ndarray

    def step_gain(self, horizon_s: float, *, inputs: str = "mv") -> np.ndarray:
        """Output change at ``horizon_s`` per unit held step of each input (``n_cvs x n_inputs``)."""
        B, D = (self.B, self.D) if inputs == "mv" else (self.Bd, self.Dd)
        nx, nu = B.shape
        if nu == 0:
            return np.zeros((self.C.shape[0], 0))
        M = np.zeros((nx + nu, nx + nu))
        M[:nx, :nx], M[:nx, nx:] = self.A, B
        E = expm(M * horizon_s)
        return self.C @ E[:nx, nx:] + D

    def to_control(self):
        """The MV channels as a python-control ``StateSpace``."""
        import control

        return control.ss(self.A, self.B, self.C, self.D)


def linearize(plant) -> LinearModel:
    """Jacobians of the normalized plant at the nominal point (CasADi automatic differentiation)."""
    nplant = plant if isinstance(plant, NormalizedPlant) else NormalizedPlant(plant)
    p = nplant.plant
    t = ca.MX.sym("t")
    x, u, d = ca.MX.sym("x", p.n_states), ca.MX.sym("u", p.n_mvs), ca.MX.sym("d", p.n_disturbances)
    f = nplant.rhs_function(t, x, u, d)
    h = nplant.output_function(t, x, u, d)
    jac = ca.Function("normalized_jacobians", [t, x, u, d], [ca.jacobian(f, x), ca.jacobian(f, u), ca.jacobian(f, d),
                                            ca.jacobian(h, x), ca.jacobian(h, u), ca.jacobian(h, d)])
    args = (0.0, p.x_nominal, nplant.u_nominal_n, nplant.d_nominal_n)
    A, B, Bd, C, D, Dd = (np.asarray(m, float).reshape(m.shape) for m in jac(*args))
    return LinearModel(A, B, Bd, C, D, Dd)


def _krylov_basis(A: np.ndarray, v: np.ndarray, tol: float) -> np.ndarray:
    """Orthonormal basis of ``span{v, A v, A^2 v, ...}`` (Arnoldi with re-orthogonalization)."""
    n = A.shape[0]
    norm = float(np.linalg.norm(v))
    if norm <= tol:
        return np.zeros((n, 0))
    basis = [v / norm]
    while len(basis) < n:
        w = A @ basis[-1]
        for _ in range(2):  # twice: one Gram-Schmidt pass loses orthogonality on stiff A
            for q in basis:
                w = w - (q @ w) * q
        size = float(np.linalg.norm(w))
        if size <= tol:
            break
        basis.append(w / size)
    return np.column_stack(basis)


def channel_realization(lin: LinearModel, cv_index: int, mv_index: int) -> LinearModel:
    """The minimal realization of one channel (MV ``mv_index`` to CV ``cv_index``): one MV, one CV.

    Modes the MV cannot move or the CV cannot see are removed (the controllable subspace, then its
    observable part, by Krylov bases), so a single loop closed on the channel is judged on what it
    acts on: an unstable mode another loop must stabilize does not make this loop "unstable".
    """
    A = np.asarray(lin.A, float)
    b = np.asarray(lin.B, float)[:, mv_index]
    c = np.asarray(lin.C, float)[cv_index, :]
    d = np.asarray(lin.D, float)[[cv_index]][:, [mv_index]]
    scale = max(1.0, float(np.max(np.abs(A), initial=0.0)))
    Q = _krylov_basis(A, b, 1e-10 * scale * max(1.0, float(np.linalg.norm(b))))
    A1, b1, c1 = Q.T @ A @ Q, Q.T @ b, c @ Q
    W = _krylov_basis(A1.T, c1, 1e-10 * scale * max(1.0, float(np.linalg.norm(c1)))) if Q.size else Q[:0, :0]
    A2, b2, c2 = W.T @ A1 @ W, W.T @ b1, c1 @ W
    r = A2.shape[0]
    return LinearModel(A=A2, B=b2.reshape(r, 1), Bd=np.zeros((r, 0)), C=c2.reshape(1, r), D=d, Dd=np.zeros((1, 0)))
