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
