"""Linearization of the normalized plant and its finite-horizon step gains.

Used to cross-check the probe-based gains: for a small step, the held-step gain read at horizon
``T`` must match the linear model's step response at ``T``,
``G(T) = C (∫_0^T e^{A s} ds) B + D``, computed exactly from the matrix exponential of the augmented
matrix ``[[A, B], [0, 0]]`` so that integrating (singular ``A``) plants need no special case.
python-control's ``StateSpace`` is returned for users who want the rest of its toolbox.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.linalg import expm

from ..plant.normalized import NormalizedPlant


@dataclass(frozen=True)
class SignalNames:
    """The names of a linearization's signals (the plant's, in its order) and the time unit of its rates."""

    states: tuple[str, ...]
    mvs: tuple[str, ...]
    cvs: tuple[str, ...]
    disturbances: tuple[str, ...]
    measurements: tuple[str, ...] = ()
    time_unit: str = "s"

    @classmethod
    def of(cls, plant) -> "SignalNames":
        return cls(tuple(s.name for s in plant.states), tuple(m.name for m in plant.mvs),
                   tuple(c.name for c in plant.cvs), tuple(d.name for d in plant.disturbances),
                   tuple(m.name for m in getattr(plant, "measurements", ())), plant.time_unit)


@dataclass(frozen=True)
class LinearModel:
    """``dx = A dx + B du_n + Bd dd_n``, ``dy_n = C dx + D du_n + Dd dd_n`` around the nominal point.

    A plant with secondary measurements (``PlantContract.measurements``, which inner cascade loops
    close on) also has their rows, ``dm_n = Cm dx + Dm du_n + Dmd dd_n`` (None without them);
    :meth:`measured` stacks them under the CVs'. ``names``: the signals' names and the time unit
    (:class:`SignalNames`; set by :func:`linearize`, None for a model built from bare matrices).
    """

    A: np.ndarray
    B: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Dd: np.ndarray
    Cm: np.ndarray | None = None
    Dm: np.ndarray | None = None
    Dmd: np.ndarray | None = None
    names: SignalNames | None = field(default=None, compare=False)

    @property
    def n_measurements(self) -> int:
        return 0 if self.Cm is None else self.Cm.shape[0]

    def measured(self) -> "LinearModel":
        """Every measured output: the CVs' rows, then the secondary measurements' (the outputs a cascade
        spec's controller reads, :func:`autoctl.analysis.spec_loops.spec_feedback`); itself without any."""
        if not self.n_measurements:
            return self
        return LinearModel(self.A, self.B, self.Bd, np.vstack([self.C, self.Cm]), np.vstack([self.D, self.Dm]),
                           np.vstack([self.Dd, self.Dmd]), names=self.names)

    @property
    def output_names(self) -> tuple[str, ...] | None:
        """The rows of ``C``: the CVs, or the CVs and the measurements for :meth:`measured` (None unnamed)."""
        if self.names is None:
            return None
        rows = self.names.cvs if self.C.shape[0] == len(self.names.cvs) else self.names.cvs + self.names.measurements
        return rows if len(rows) == self.C.shape[0] else None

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

    def with_input_mixing(self, M: np.ndarray | None) -> "LinearModel":
        """The plant seen through ``u = M v`` (``M``: MVs x MVs, e.g. a static decoupler,
        :func:`autoctl.controller.decoupler.input_mixing`): ``B M``, ``D M``; itself for ``M=None``."""
        if M is None:
            return self
        M = np.asarray(M, float)
        return LinearModel(self.A, self.B @ M, self.Bd, self.C, self.D @ M, self.Dd, self.Cm,
                           None if self.Dm is None else self.Dm @ M, self.Dmd)  # (inputs no longer the MVs: unnamed)

    def discretize(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Zero-order-hold ``(Φ, Γ)`` of ``dx = A x + B u`` over ``dt`` (model time unit), as the engine
        holds each MV over a control interval: ``Φ = e^{A dt}``, ``Γ = ∫_0^dt e^{A s} ds B``, from one
        matrix exponential of ``[[A, B], [0, 0]] dt`` (exact for a singular ``A``). The one home of
        the sampled plant: the loop analyses, the structured design and the margins all use it."""
        nx, nu = self.B.shape
        M = np.zeros((nx + nu, nx + nu))
        M[:nx, :nx], M[:nx, nx:] = self.A, self.B
        E = expm(M * dt)
        return E[:nx, :nx], E[:nx, nx:]

    def channel(self, cv_index: int, mv_index: int) -> "LinearModel":
        """The minimal realization of one MV-to-CV channel (:func:`channel_realization`)."""
        return channel_realization(self, cv_index, mv_index)

    def to_control(self):
        """The MV channels as a python-control ``StateSpace`` (with the signals' names where the model has them)."""
        import control

        names = {}
        if self.names is not None and self.output_names is not None and len(self.names.states) == self.A.shape[0]:
            names = dict(states=list(self.names.states), inputs=list(self.names.mvs), outputs=list(self.output_names))
        return control.ss(self.A, self.B, self.C, self.D, **names)


#: Where :func:`linearize` keeps a plant's linearization (in the frozen contract's ``__dict__``).
_CACHED = "_autoctl_linearization"


def linearize(plant) -> LinearModel:
    """Jacobians of the normalized plant at the nominal point (CasADi automatic differentiation).

    Computed once per plant object: the design's stages, the goals, the margins and the export all
    read the same model (its arrays are read-only). A plant is frozen, so a changed one (another
    operating point, the controlled part of a plant with monitored CVs) is another object.
    """
    p = plant.plant if isinstance(plant, NormalizedPlant) else plant
    cached = getattr(p, "__dict__", {}).get(_CACHED)
    if cached is not None:
        return cached
    linear = _jacobians(plant if isinstance(plant, NormalizedPlant) else NormalizedPlant(p))
    linear = dataclasses.replace(linear, names=SignalNames.of(p))
    for m in (linear.A, linear.B, linear.Bd, linear.C, linear.D, linear.Dd, linear.Cm, linear.Dm, linear.Dmd):
        if m is not None:
            m.setflags(write=False)
    if hasattr(p, "__dict__"):
        p.__dict__[_CACHED] = linear  # (a frozen dataclass forbids setattr, not its instance dict)
    return linear


def _jacobians(nplant: NormalizedPlant) -> LinearModel:
    p = nplant.plant
    t = ca.MX.sym("t")
    x, u, d = ca.MX.sym("x", p.n_states), ca.MX.sym("u", p.n_mvs), ca.MX.sym("d", p.n_disturbances)
    f = nplant.rhs_function(t, x, u, d)
    h = nplant.output_function(t, x, u, d)
    jac = ca.Function("normalized_jacobians", [t, x, u, d], [ca.jacobian(f, x), ca.jacobian(f, u), ca.jacobian(f, d),
                                            ca.jacobian(h, x), ca.jacobian(h, u), ca.jacobian(h, d)])
    args = (0.0, p.x_nominal, nplant.u_nominal_n, nplant.d_nominal_n)
    A, B, Bd, C, D, Dd = (np.asarray(m, float).reshape(m.shape) for m in jac(*args))
    if nplant.measurement_function is None:
        return LinearModel(A, B, Bd, C, D, Dd)
    mf = nplant.measurement_function(t, x, u, d)
    rows = ca.Function("normalized_measurement_jacobians", [t, x, u, d],
                       [ca.jacobian(mf, x), ca.jacobian(mf, u), ca.jacobian(mf, d)])
    Cm, Dm, Dmd = (np.asarray(m, float).reshape(m.shape) for m in rows(*args))
    return LinearModel(A, B, Bd, C, D, Dd, Cm, Dm, Dmd)


#: Rank decisions of the decomposition: a direction counts when it is above this fraction of the
#: (balanced) matrix's norm. Relative, and taken after balancing, so no basis or unit choice of the
#: model moves it (a companion-form realization and a modal one of the same plant decide alike).
RANK_RTOL = 1e-9


def _balance(A: np.ndarray) -> np.ndarray:
    """Diagonal scaling ``T`` (powers of 2) with ``T⁻¹ A T`` balanced (LAPACK ``gebal``, no permutation)."""
    from scipy.linalg import matrix_balance

    if A.size == 0:
        return np.ones(A.shape[0])
    _, (scale, _) = matrix_balance(A, permute=False, separate=True)
    return np.asarray(scale, float)


def _krylov_basis(A: np.ndarray, V: np.ndarray, rtol: float = RANK_RTOL) -> np.ndarray:
    """Orthonormal basis of ``span{V, A V, A^2 V, ...}`` (block Arnoldi with re-orthogonalization).

    A start column counts when its singular value is above ``rtol`` times the largest; a new
    direction ``A q`` (``q`` of unit length) counts when what is left of it after orthogonalization
    is above ``rtol ||A||``: both relative, so scaling the model does not change the decision.
    """
    n = A.shape[0]
    V = np.asarray(V, float).reshape(n, -1)
    if n == 0 or V.size == 0:
        return np.zeros((n, 0))
    U, sv, _ = np.linalg.svd(V, full_matrices=False)
    if sv.size == 0 or sv[0] <= 0:
        return np.zeros((n, 0))
    block = U[:, sv > rtol * sv[0]]
    basis = block
    norm_a = float(np.linalg.norm(A, 2)) if A.size else 0.0
    while basis.shape[1] < n and block.shape[1] and norm_a > 0:
        W = A @ block
        for _ in range(2):  # twice: one Gram-Schmidt pass loses orthogonality on stiff A
            W = W - basis @ (basis.T @ W)
        U, sv, _ = np.linalg.svd(W, full_matrices=False)
        block = U[:, sv > rtol * norm_a][:, : n - basis.shape[1]]
        block = block - basis @ (basis.T @ block)
        block, _ = np.linalg.qr(block) if block.shape[1] else (block, None)
        basis = np.hstack([basis, block])
    return basis


@dataclass(frozen=True)
class LoopDecomposition:
    """Kalman decomposition of a linearization with respect to a set of MVs and CVs.

    ``minimal`` is the part the chosen MVs move and the chosen CVs see, with *every* MV column and
    CV row (and the disturbance channels) projected onto it, so a closed loop built on it has the
    same transfer functions as on the full model. The rest: ``uncontrollable`` (eigenvalue, left
    eigenvector ``w`` in the model's state basis: ``w·x`` evolves on its own, whatever the loops do)
    and ``unobservable`` (eigenvalue, right eigenvector ``v``: a motion along ``v`` no chosen CV sees).
    """

    minimal: LinearModel
    uncontrollable: tuple[tuple[complex, np.ndarray], ...]
    unobservable: tuple[tuple[complex, np.ndarray], ...]

    @property
    def complete(self) -> bool:
        """Every mode is moved by the chosen MVs and seen by the chosen CVs."""
        return not self.uncontrollable and not self.unobservable


def _complement(Q: np.ndarray) -> np.ndarray:
    from scipy.linalg import null_space

    n = Q.shape[0]
    return np.eye(n) if Q.shape[1] == 0 else null_space(Q.T)


def _eigen(M: np.ndarray, left: bool) -> list[tuple[complex, np.ndarray]]:
    from scipy.linalg import eig

    if M.size == 0:
        return []
    if left:
        lam, vl = eig(M, left=True, right=False)
        return [(complex(lam[k]), vl[:, k]) for k in range(lam.size)]
    lam, vr = np.linalg.eig(M)
    return [(complex(lam[k]), vr[:, k]) for k in range(lam.size)]


def decompose_for_loops(lin: LinearModel, mv_indices, cv_indices) -> LoopDecomposition:
    """The :class:`LoopDecomposition` of ``lin`` for the MVs ``mv_indices`` and CVs ``cv_indices``.

    The state is balanced first (:func:`_balance`), then the controllable subspace of
    ``(A, B[:, mvs])`` and, inside it, the observable subspace of ``(A, C[cvs, :])`` are found as
    Krylov bases (:func:`_krylov_basis`); the complements' blocks of the (block-triangular) matrix give
    the uncontrollable and unobservable eigenvalues exactly.
    """
    A = np.asarray(lin.A, float)
    n = A.shape[0]
    T = _balance(A)
    Ab = A / T[:, None] * T[None, :]
    Bb, Bdb = lin.B / T[:, None], lin.Bd / T[:, None]
    Cb = lin.C * T[None, :]
    mv_indices, cv_indices = list(mv_indices), list(cv_indices)
    Q = _krylov_basis(Ab, Bb[:, mv_indices])
    Qp = _complement(Q)
    uncontrollable = [(lam, w_b @ Qp.T / T) for lam, w_b in _eigen(Qp.T @ Ab @ Qp, left=True)] if Qp.shape[1] else []
    A1 = Q.T @ Ab @ Q
    C1 = Cb @ Q
    W = _krylov_basis(A1.T, C1[cv_indices, :].T) if Q.shape[1] else np.zeros((0, 0))
    Wp = _complement(W) if Q.shape[1] else np.zeros((0, 0))
    unobservable = ([(lam, T * (Q @ Wp @ z)) for lam, z in _eigen(Wp.T @ A1 @ Wp, left=False)]
                    if Wp.shape[1] else [])
    P = Q @ W if Q.shape[1] else np.zeros((n, 0))  # balanced coordinates -> minimal coordinates
    minimal = LinearModel(A=P.T @ Ab @ P, B=P.T @ Bb, Bd=P.T @ Bdb, C=Cb @ P, D=np.array(lin.D, float),
                          Dd=np.array(lin.Dd, float))
    return LoopDecomposition(minimal, tuple(uncontrollable), tuple(unobservable))


def channel_realization(lin: LinearModel, cv_index: int, mv_index: int) -> LinearModel:
    """The minimal realization of one channel (MV ``mv_index`` to CV ``cv_index``): one MV, one CV.

    Modes the MV cannot move or the CV cannot see are removed (:func:`decompose_for_loops`), so a
    single loop closed on the channel is judged on what it acts on: an unstable mode another loop
    must stabilize does not make this loop "unstable". The numerics do not depend on the model's
    basis (the state is balanced and every rank decision is relative).
    """
    part = decompose_for_loops(lin, [mv_index], [cv_index]).minimal
    r = part.A.shape[0]
    return LinearModel(A=part.A, B=part.B[:, [mv_index]].reshape(r, 1), Bd=np.zeros((r, 0)),
                       C=part.C[[cv_index], :].reshape(1, r), D=np.asarray(lin.D, float)[[cv_index]][:, [mv_index]],
                       Dd=np.zeros((1, 0)))
