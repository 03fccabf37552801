"""Stability of the linearized closed loop with every decentralized PI loop closed, as the engine runs it.

The engine samples on a fixed grid ``Δt``: at instant ``k`` it measures ``y[k] = C x[k] + D u[k-1]``,
sets ``u[k] = u_ff + S (Kp e[k] + Ki c[k])`` with ``e = r - y`` and ``c[k+1] = c[k] + Δt e[k]``, and
holds ``u[k]`` over the interval (zero-order hold). The plant is the CasADi linearization discretized
exactly (``expm`` of ``[[A, B], [0, 0]] Δt``). With the closed-loop state ``ξ = [x; c; u_prev]`` the
loop is ``ξ[k+1] = M ξ[k]``; it is stable when every eigenvalue of ``M`` lies inside the unit circle.
Saturation and anti-windup are nonlinear and not part of this check.

Only the modes the loops can act on are judged (:mod:`.fixed_modes`): a mode no chosen MV moves or no
chosen CV sees, or a decentralized fixed mode, is an eigenvalue of ``M`` whatever the gains. ``M`` is
then built on the loops' minimal part of the plant, the fixed modes are listed by name in
:attr:`LoopStability.fixed_modes`, and the loop counts as stable when the judged eigenvalues are inside
the unit circle and no fixed mode is unstable (a marginal one, a conserved total, is left as it is).
A loop set whose fixed modes are all stable (or that has none) is judged on the full ``M`` exactly as
before.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fixed_modes import ModeCensus, judged_eigenvalues, mode_census
from .linear import LinearModel


@dataclass(frozen=True)
class LoopStability:
    """Eigenvalues of the sampled closed loop and their continuous-time equivalents ``log(z)/Δt``."""

    eigenvalues_z: np.ndarray  # the judged ones: fixed modes are not among them
    dt: float
    fixed_modes: tuple = ()  # FixedMode of the loop set (analysis.fixed_modes), named

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.eigenvalues_z), initial=0.0))

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0 - 1e-9 and not any(m.stability == "unstable" for m in self.fixed_modes)

    @property
    def eigenvalues_s(self) -> np.ndarray:
        z = self.eigenvalues_z.astype(complex)
        with np.errstate(divide="ignore"):
            return np.log(np.where(np.abs(z) > 0, z, 1e-300)) / self.dt

    @property
    def slowest_decay_time(self) -> float:
        """``-1 / max Re(s)``: the closed loop's slowest time constant (inf when not stable)."""
        if not self.stable:
            return float("inf")
        re = float(np.max(self.eigenvalues_s.real))
        return float("inf") if re >= 0 else -1.0 / re

    def as_dict(self) -> dict:
        out = {"stable": self.stable, "spectral_radius": self.spectral_radius, "dt": self.dt,
               "eigenvalues_s": [[float(v.real), float(v.imag)] for v in self.eigenvalues_s]}
        if self.fixed_modes:  # only where there are any: evidence of other plants stays as it was
            out["fixed_modes"] = [m.as_dict() for m in self.fixed_modes]
        return out


@dataclass(frozen=True)
class SampledLoop:
    """The sampled loop of the module docstring with its signals, state ``ξ = [x; c; u_prev]``::

        ξ[k+1] = M ξ[k] + N r[k] + Bv v[k]      e[k] = H ξ[k] + r[k]      u_c[k] = Cu ξ[k] + Dk r[k]

    ``r``: the set-points (one per CV, deviations, normalized); ``v``: a signal added to every MV at the
    plant input (where a loop is broken for its margins); ``u_c``: the controller's MV outputs, so the
    plant's MVs are ``u = u_c + v``. ``Dk`` is the controller's feedthrough (MVs x CVs).
    """

    M: np.ndarray
    N: np.ndarray
    H: np.ndarray
    Bv: np.ndarray
    Cu: np.ndarray
    Dk: np.ndarray


def sampled_loop(lin: LinearModel, feedback, dt: float, *, zoh: tuple[np.ndarray, np.ndarray] | None = None) -> SampledLoop:
    """:class:`SampledLoop` of ``lin`` under the decentralized controller ``feedback`` (the
    :class:`~autoctl.controller.laws.Matrices` of ``decentralized_feedback``, error in, sampled at ``dt``);
    ``zoh``: ``lin.discretize(dt)`` where the caller has it already."""
    nx, nu = lin.B.shape
    ny = lin.C.shape[0]
    Phi, Gam = zoh if zoh is not None else lin.discretize(dt)
    K = feedback
    # The laws as the engine runs them: u = Ck c + Dk e, c+ = Ak c + Bk e, e = r - (C x + D u_prev).
    nl = K.A.shape[0]
    C, D = lin.C, lin.D
    Ux, Uc, Uu = -K.D @ C, K.C, -K.D @ D
    n = nx + nl + nu
    M = np.zeros((n, n))
    M[:nx, :nx] = Phi + Gam @ Ux
    M[:nx, nx:nx + nl] = Gam @ Uc
    M[:nx, nx + nl:] = Gam @ Uu
    M[nx:nx + nl, :nx] = -K.B @ C
    M[nx:nx + nl, nx:nx + nl] = K.A
    M[nx:nx + nl, nx + nl:] = -K.B @ D
    M[nx + nl:, :nx] = Ux
    M[nx + nl:, nx:nx + nl] = Uc
    M[nx + nl:, nx + nl:] = Uu
    N = np.vstack([Gam @ K.D, K.B, K.D])
    H = np.hstack([-C, np.zeros((ny, nl)), -D])
    Bv = np.vstack([Gam, np.zeros((nl, nu)), np.eye(nu)])
    Cu = np.hstack([Ux, Uc, Uu])
    return SampledLoop(M, N, H, Bv, Cu, np.array(K.D, float))


def setpoint_step_error(loop: SampledLoop, cv: int, n_steps: int, *, stride: int = 1) -> np.ndarray:
    """The errors ``e[k]`` (every CV) at ``k = 0, stride, 2 stride, ... <= n_steps`` after a unit step in CV
    ``cv``'s set-point at ``k = 0``, from the loop's steady state: ``e[k] = H Mᵏ ξ̃0``, ``ξ̃0 = -(I - M)⁻¹ N[:, cv]``
    (the state's distance from its new steady state; needs a stable ``M``). One matrix-vector product
    per sample (``M^stride`` once), so a long response can be read coarsely at a bounded cost."""
    n = loop.M.shape[0]
    xi = -np.linalg.solve(np.eye(n) - loop.M, loop.N[:, cv])
    step = np.linalg.matrix_power(loop.M, int(stride)) if stride > 1 else loop.M
    count = n_steps // int(stride) + 1
    X = np.empty((n, count))
    X[:, 0] = xi
    for j in range(1, count):
        X[:, j] = step @ X[:, j - 1]
    return (loop.H @ X).T


def closed_loop_matrix(lin: LinearModel, loops, kp, ki, dt: float, *, cv_index, mv_index) -> np.ndarray:
    """``M`` of the module docstring; ``loops`` are ``(cv, mv, sign)`` triples, gains one per loop."""
    from ..controller.laws import PILaw, decentralized_feedback

    nu = lin.B.shape[1]
    ny = lin.C.shape[0]
    K = decentralized_feedback([(PILaw(int(sign)), {"kp": float(p), "ki": float(q)}, cv_index[cv], mv_index[mv])
                                for (cv, mv, sign), p, q in zip(loops, kp, ki)], ny, nu, dt)
    return sampled_loop(lin, K, dt).M


def loop_census(lin: LinearModel, loops, *, cv_names, mv_names, state_names=None,
                disturbance_names=None) -> ModeCensus:
    """:func:`~.fixed_modes.mode_census` for ``(cv, mv, sign)`` loops given by name."""
    pairs = [(list(cv_names).index(cv), list(mv_names).index(mv)) for cv, mv, *_ in loops]
    return mode_census(lin, pairs, state_names=state_names, disturbance_names=disturbance_names)


def loop_stability(lin: LinearModel, loops, kp, ki, dt: float, *, cv_names, mv_names,
                   census: ModeCensus | None = None) -> LoopStability:
    """Stability of the sampled loop (see module docstring); ``census`` (of these loops) saves its recomputation."""
    census = census if census is not None else loop_census(lin, loops, cv_names=cv_names, mv_names=mv_names)
    index = {"cv_index": {n: i for i, n in enumerate(cv_names)}, "mv_index": {n: j for j, n in enumerate(mv_names)}}
    if not census.judged_apart:
        return LoopStability(np.linalg.eigvals(closed_loop_matrix(lin, loops, kp, ki, dt, **index)), float(dt))
    M = closed_loop_matrix(census.minimal, loops, kp, ki, dt, **index)
    return LoopStability(judged_eigenvalues(np.linalg.eigvals(M), census, dt), float(dt), census.fixed)


def spec_stability(plant, spec, theta, dt: float, lin: LinearModel | None = None) -> LoopStability:
    """:func:`loop_stability` for a :class:`ControllerSpec` and parameter vector ``theta``."""
    from .linear import linearize

    lin = lin if lin is not None else linearize(plant)
    theta = np.asarray(theta, float)
    cv_names, mv_names = [c.name for c in plant.cvs], [c.name for c in plant.mvs]
    from .spec_loops import eigenvalues_of_whole_controller, spec_feedback, spec_plant_outputs

    if eigenvalues_of_whole_controller(spec):
        # Mid-ranging or cascade: the loops, the VPC and the inner loops (one more state each) closed on the
        # whole linearization, as the engine runs them. Judged on every mode: the fixed-mode census is one
        # of loops, one MV per CV, and the VPC's spare MV or an inner loop's measurement would leave their
        # modes out of the loops' minimal part.
        closed = sampled_loop(spec_plant_outputs(spec, lin), spec_feedback(spec, plant, theta, dt), dt)
        return LoopStability(np.linalg.eigvals(closed.M), float(dt))
    # A decoupled spec's loops are decentralized on the decoupled plant P D: same closed loop as D K on P.
    lin = lin.with_input_mixing(spec.input_mixing(mv_names) if hasattr(spec, "input_mixing") else None)
    census = loop_census(lin, [(lp.cv, lp.mv) for lp in spec.loops], cv_names=cv_names, mv_names=mv_names,
                         state_names=[s.name for s in plant.states],
                         disturbance_names=[d.name for d in plant.disturbances])
    if getattr(spec, "pid_loops", None):
        # PID loops carry filter states this PI matrix has no place for: the sampled closed loop of
        # analysis.robustness (the same ZOH plant and controller as the engine) gives the eigenvalues.
        import control

        from .robustness import loop_systems, pi_loops_from_spec

        apart = census.judged_apart
        P, K = loop_systems(census.minimal if apart else lin, pi_loops_from_spec(spec, plant, theta), sample_time_s=dt)
        closed = control.feedback(P * K, np.eye(P.noutputs))
        eig = np.linalg.eigvals(np.asarray(closed.A))
        return (LoopStability(judged_eigenvalues(eig, census, dt), float(dt), census.fixed) if apart
                else LoopStability(eig, float(dt)))
    loops = [(lp.cv, lp.mv, lp.sign) for lp in spec.loops]
    kp = [theta[spec.parameter_index(i, "kp")] for i in range(len(loops))]
    ki = [theta[spec.parameter_index(i, "ki")] for i in range(len(loops))]
    return loop_stability(lin, loops, kp, ki, dt, cv_names=cv_names, mv_names=mv_names, census=census)


class StabilityScreen:
    """Screens tuning candidates of a spec the margins do not analyse yet (valve-position control,
    :func:`~autoctl.analysis.spec_loops.whole_controller_only`) by the closed-loop eigenvalues alone:
    ``failure_reason(theta)`` is None for a candidate whose sampled, linearized closed loop
    (:func:`spec_stability`) is stable, else a sentence an evaluation record can carry."""

    def __init__(self, linear: LinearModel, spec, plant, *, sample_time_s: float) -> None:
        self.linear, self.spec, self.plant, self.sample_time_s = linear, spec, plant, float(sample_time_s)

    def failure_reason(self, theta) -> str | None:
        stab = spec_stability(self.plant, self.spec, theta, self.sample_time_s, lin=self.linear)
        if stab.stable:
            return None
        return f"fragile: the linearized closed loop is unstable (spectral radius {stab.spectral_radius:.4g})"
