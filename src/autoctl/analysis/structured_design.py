"""Initial decentralized PI/PID gains by structured optimization on the whole sampled linear model.

The tuning rules (:mod:`.pi_rules`, :mod:`.pid_rules`) design each loop on a low-order fit of its own
channel. Where the loops interact strongly (a distillation column: RGA 40, singular values 100 apart)
that premise fails: every loop meets its own target, yet the loop with all loops closed has a mode far
slower than any loop was designed for (column A in LV: integral times of 150 min, a closed-loop time
constant of 2,200 min). This module tunes the same structure (each loop's law, sign and fixed
settings kept; only its gains move) on the *whole* linearization, the way MATLAB's ``systune`` tunes
a fixed structure:

    minimize   J(θ) = Δt Σ_j Σ_k ||e_j[k]||²         (unit set-point step on each CV j, normalized error)
    subject to ρ(M(θ)) ≤ exp(-Δt / T_max)             (every judged closed-loop mode decays; T_max below)
               Ms_i(θ) ≤ ms_max for every loop i      (loop broken at its MV, the other loops closed)
               step_n max_k |Δu_m[k]| ≤ room_m        (no MV leaves its bounds on a scenario step)

on the sampled loop the engine runs (:func:`.loop_stability.sampled_loop`: the ZOH plant, the laws'
error feedback from :func:`autoctl.controller.laws.decentralized_feedback`, the one-interval
measurement delay of a feedthrough). For a stable linear loop ``J`` is exact and cheap: with ``ξ̃`` the
state's distance from its new steady state, ``e[k] = H ξ̃[k]`` and ``ξ̃[k+1] = M ξ̃[k]``, so
``J = Δt trace(X0ᵀ P X0)`` with ``P = Mᵀ P M + Hᵀ H`` (one discrete Lyapunov equation) and
``X0 = -(I - M)⁻¹ N``. The set-point enters as the error (the laws' error feedback): exact for PI;
for a PID it leaves out the set-point weights (they change the set-point response, not the loop).

``Ms_i`` is read from the same closed loop: with a signal ``v`` added at the plant inputs, the MVs are
``u = S_in(z) v`` with ``S_in = I + Cu (zI - M)⁻¹ Bv``, whose diagonal entry ``i`` is loop ``i``'s
sensitivity ``1 / (1 + L_i)`` with the other loops closed (:func:`loop_sensitivity_peaks`; the tests
check it against :mod:`.loop_design` and :mod:`.robustness`). The MV moves ``Δu[k] = Cu (I - Mᵏ)
(I - M)⁻¹ N + Dk`` of each unit step are read at log-spaced instants from the first interval (the
proportional kick) to four slowest closed-loop time constants (:func:`mv_peaks`); ``room_m`` is the
MV's normalized distance to its nearer bound, ``step_n`` the scenario's step. Without that bound the
linear cost buys speed with MV moves the plant clips (the column's optimum asks for a reflux kick
three times the reflux's room), which no linear figure then describes.

Search: Nelder-Mead (SciPy, with bounds) from the rules' gains (the explanation the report keeps), on
each loop's ``log Kp`` and its other gains' logarithms relative to ``Kp`` (``log Ki/Kp = -log Ti``,
``log Kd/Kp = log Td``: one coordinate scales a loop, the others shape it; on the raw logarithms the
search slid into integral-only loops, a far worse local minimum on the column), each within
:data:`GAIN_RANGE` of its start, restarted from the best point with a fresh simplex while that still
helps (:data:`MAX_RESTARTS`). The constraints are an exact penalty: a point that breaks one ranks
behind every point that does not, graded by how far it is out, so an unstable or fragile start is
walked back in. Deterministic (no random numbers, fixed simplices) and bounded: at most
:data:`MAX_EVALUATIONS_PER_GAIN` evaluations per free gain, at most :data:`MAX_EVALUATIONS` in all; one
evaluation is an eigen-decomposition and a Lyapunov solve of the ``n_x + n_loops + n_mv`` closed-loop
state (5-10 ms for the 43-state column with four loops on the loaded 2-core machine: 480 evaluations,
3-5 s; 240 and about 1.5 s for the 41-state LV column).

The result is the *candidate*; :func:`autoctl.strategies.context.StrategyContext.auto_pi` adopts it
only where the rules' design has not served (:func:`rules_underserve`) and the candidate is better,
checked by the existing tests (:func:`.loop_stability.loop_stability`, and the loop-at-a-time margins
of :func:`.robustness.analyze_robustness` against :class:`.robustness.MarginRequirements`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import solve_discrete_lyapunov

from .linear import LinearModel
from .loop_design import frequency_grid
from .loop_stability import sampled_loop
from .pi_rules import MS_DESIGN_BOUNDS

#: The design's bound on every loop's peak sensitivity: the Ms-constrained stage's first bound
#: (:data:`.pi_rules.MS_DESIGN_BOUNDS`, 1.6), inside the tuner's margin screen (Ms <= 2, PM >= 30 deg,
#: GM >= 2; Ms <= 1.6 guarantees PM >= 36 deg and GM >= 2.67), so the tuner starts with room.
MS_MAX = MS_DESIGN_BOUNDS[0]
#: Pole bound: no judged closed-loop mode slower than this many times the plant's slowest stable
#: open-loop mode (``1 / |Re λ|`` of ``A``): feedback is there to speed the plant up, and a mode the
#: cost barely sees (a level loop's integral action, which no set-point error needs) must not drift
#: to the stability boundary, where it would set every settling window of the design.
MAX_SLOW_FACTOR = 2.0
#: Evaluation budget per free gain, and overall (the bound on the time the search takes).
MAX_EVALUATIONS_PER_GAIN = 60
MAX_EVALUATIONS = 600
#: Initial simplex: each gain scaled by this factor in turn (log step).
SIMPLEX_FACTOR = 3.0
#: Each gain stays within this factor of the rules' value, either way (the search's box).
GAIN_RANGE = 1e4
#: Nelder-Mead restarts from the best point so far (a fresh simplex escapes a collapsed one), while a
#: restart still lowers log J by at least RESTART_GAIN and the budget lasts.
MAX_RESTARTS = 4
RESTART_GAIN = 1e-3
#: The rules' design has not served (:func:`rules_underserve`) when its slowest judged closed-loop
#: mode is this many times slower than the slowest integral time the rules chose: interaction, not
#: the loops' own channels, then sets the pace, which the loop-by-loop rules cannot see.
UNDERSERVED_SLOW_FACTOR = 10.0


@dataclass(frozen=True)
class StructuredDesign:
    """The optimized gains of the loops and what the search found.

    ``loops``: the input loop dicts with ``kp``, ``ki`` (and ``kd`` where present) replaced;
    ``cost`` / ``cost_start``: ``J`` of the module docstring at the result and at the start (inf when
    unstable); ``ms`` / ``spectral_radius``: the result's loop peaks and judged spectral radius;
    ``feasible``: the result meets both constraints.
    """

    loops: list[dict]
    cost: float
    cost_start: float
    ms: list[float]
    spectral_radius: float
    feasible: bool
    evaluations: int
    max_evaluations: int
    ms_max: float
    slowest_time: float  # judged closed-loop slowest time constant, model time unit (inf: not stable)
    message: str = ""
    history: list = field(default_factory=list, repr=False)

    def as_dict(self) -> dict:
        def num(v):
            return float(v) if math.isfinite(v) else None

        return {"method": "structured (Nelder-Mead on the sampled linear loop, all loops closed)",
                "cost": num(self.cost), "cost_start": num(self.cost_start), "ms": [float(m) for m in self.ms],
                "ms_max": self.ms_max, "spectral_radius": self.spectral_radius, "feasible": self.feasible,
                "evaluations": self.evaluations, "max_evaluations": self.max_evaluations,
                "slowest_time": num(self.slowest_time), "message": self.message}


def _laws(loops):
    """``(law, free gain kinds)`` per loop dict: PID where it carries ``kd``, else PI."""
    from ..controller.laws import PIDLaw, PILaw

    out = []
    for lp in loops:
        if "kd" in lp:
            out.append((PIDLaw(int(lp["sign"]), float(lp["derivative_filter_s"])), ("kp", "ki", "kd")))
        else:
            out.append((PILaw(int(lp["sign"])), ("kp", "ki")))
    return out


def setpoint_cost(loop, dt: float, *, eigenvalues=None) -> float:
    """``J`` of the module docstring for a :class:`~.loop_stability.SampledLoop` (inf when not stable)."""
    lam = np.linalg.eigvals(loop.M) if eigenvalues is None else eigenvalues
    if np.max(np.abs(lam), initial=0.0) >= 1.0 - 1e-12:
        return math.inf
    n = loop.M.shape[0]
    X0 = -np.linalg.solve(np.eye(n) - loop.M, loop.N)
    P = solve_discrete_lyapunov(loop.M.T, loop.H.T @ loop.H)
    J = float(dt * np.trace(X0.T @ P @ X0))
    return J if math.isfinite(J) and J >= 0 else math.inf


def _flush(a: np.ndarray) -> np.ndarray:
    """``a`` with subnormal entries set to zero (a residue of 1e-310 or a decayed power ``λᵏ`` adds
    nothing, but makes every BLAS product it enters a hundred times slower)."""
    return np.where(np.abs(a) > 1e-250, a, 0.0)


def loop_sensitivity_peaks(loop, mv_columns, omega: np.ndarray, dt: float, *, eigen=None) -> list[float]:
    """Per loop (its MV column in ``mv_columns``), ``max_ω |S_in,ii(e^{jωΔt})|``: the loop's peak
    sensitivity broken at its MV with every other loop closed (module docstring); ``eigen``: ``(λ, V)``
    of ``loop.M`` where the caller has them."""
    lam, V = eigen if eigen is not None else np.linalg.eig(loop.M)
    z = np.exp(1j * omega * dt)
    cols = list(mv_columns)
    if np.linalg.cond(V) < 1e10:
        left = loop.Cu[cols, :] @ V  # loops x n
        right = np.linalg.solve(V, loop.Bv[:, cols])  # n x loops
        residues = _flush(left * right.T)  # residue of S_ii at each eigenvalue
        # einsum, not BLAS: a threaded zgemm this small costs 30x more on a loaded machine.
        S = 1.0 + np.einsum("li,iw->lw", residues, 1.0 / (z[None, :] - lam[:, None]))
    else:  # defective: one solve per frequency
        n = loop.M.shape[0]
        S = np.empty((len(cols), z.size), complex)
        for k, zk in enumerate(z):
            X = np.linalg.solve(zk * np.eye(n) - loop.M, loop.Bv[:, cols])
            S[:, k] = 1.0 + np.diag(loop.Cu[cols, :] @ X)
    return [float(v) for v in np.max(np.abs(S), axis=1)]


def mv_peaks(loop, eigen, slowest_steps: float) -> np.ndarray:
    """``max_k |Δu_m[k]|`` per MV (rows) and unit set-point step (columns) of the module docstring,
    read at log-spaced instants ``k`` up to ``4 x slowest_steps`` (at most 1e7); ``eigen`` = ``(λ, V)``."""
    lam, V = eigen
    n = loop.M.shape[0]
    X0 = -np.linalg.solve(np.eye(n) - loop.M, loop.N)
    u_ss = loop.Cu @ (-X0) + loop.Dk
    k_end = int(min(max(4.0 * slowest_steps, 10.0), 1e7))
    ks = np.unique(np.round(np.logspace(0, math.log10(k_end), 120)).astype(int))
    left, right = loop.Cu @ V, np.linalg.solve(V, X0)  # m x n, n x p
    powers = _flush(lam[None, :] ** ks[:, None])  # K x n
    du = u_ss[None] + np.real(np.einsum("mi,ki,ip->kmp", left, powers, right))
    return np.max(np.abs(np.concatenate([du, loop.Dk[None]], axis=0)), axis=0)


class _Problem:
    """The closed loop of one set of loops as a function of the free gains' logarithms."""

    def __init__(self, lin: LinearModel, loops, dt: float, cv_index, mv_index, slow_time: float,
                 census=None, ms_max: float = MS_MAX, mv_room=None, step_n: float = 0.1) -> None:
        self.census, self.ms_max = census, float(ms_max)
        # Per plant MV, the normalized move one scenario step may ask for (None: not bounded).
        self.move_limit = (None if mv_room is None else
                           np.array([r / step_n if r > 0 else np.inf for r in mv_room], float))
        self.lin = census.minimal if census is not None and census.judged_apart else lin
        self.loops, self.dt = [dict(lp) for lp in loops], float(dt)
        self.laws = _laws(self.loops)
        self.cv = [cv_index[lp["cv"]] for lp in self.loops]
        self.mv = [mv_index[lp["mv"]] for lp in self.loops]
        self.zoh = self.lin.discretize(dt)
        slow = slow_time if slow_time and math.isfinite(slow_time) else 1000.0 * dt
        self.omega = frequency_grid(dt, slow)
        lam = np.linalg.eigvals(self.lin.A) if self.lin.A.size else np.zeros(0)
        decay = -lam.real[lam.real < -1e-9 * max(float(np.max(np.abs(lam), initial=0.0)), 1e-12)]
        slowest_open = 1.0 / float(decay.min()) if decay.size else slow
        self.slowest_allowed = MAX_SLOW_FACTOR * max(slowest_open, 4.0 * dt)
        self.rho_max = math.exp(-dt / self.slowest_allowed)
        self.slots = [(i, kind) for i, (_, kinds) in enumerate(self.laws) for kind in kinds]

    # Coordinates: per loop log Kp, and every other gain's log relative to it (log Ki/Kp = -log Ti,
    # log Kd/Kp = log Td), so that one coordinate scales a loop's whole gain and the others its shape.
    def start(self) -> np.ndarray:
        logs = {(i, kind): math.log(max(float(self.loops[i][kind]), 1e-300)) for i, kind in self.slots}
        return np.array([v if kind == "kp" else v - logs[(i, "kp")] for (i, kind), v in logs.items()])

    def gains(self, x) -> list[dict]:
        out = [dict(lp) for lp in self.loops]
        x = np.asarray(x, float)
        log_kp = {i: v for (i, kind), v in zip(self.slots, x) if kind == "kp"}
        for (i, kind), v in zip(self.slots, x):
            out[i][kind] = float(math.exp(min(v if kind == "kp" else v + log_kp[i], 700.0)))  # no overflow
        return out

    def closed(self, x):
        from ..controller.laws import decentralized_feedback

        loops = self.gains(x)
        K = decentralized_feedback([(law, {k: lp[k] for k in kinds}, i, j)
                                    for (law, kinds), lp, i, j in zip(self.laws, loops, self.cv, self.mv)],
                                   self.lin.C.shape[0], self.lin.B.shape[1], self.dt)
        return sampled_loop(self.lin, K, self.dt, zoh=self.zoh)

    def judged(self, lam):
        if self.census is None or not self.census.judged_apart:
            return lam
        from .fixed_modes import judged_eigenvalues

        return judged_eigenvalues(lam, self.census, self.dt)

    def move_violation(self, loop, rho: float, eigen=None) -> float:
        """How far the largest MV move of a scenario step is beyond its room (0: within)."""
        if self.move_limit is None:
            return 0.0
        lam, V = eigen if eigen is not None else np.linalg.eig(loop.M)
        if np.linalg.cond(V) > 1e10:  # defective: the kick alone
            peaks = np.abs(loop.Dk)
        else:
            peaks = mv_peaks(loop, (lam, V), -1.0 / math.log(rho) if 0 < rho < 1 else 1.0)
        used = np.max(peaks, axis=1) / self.move_limit
        return float(max(0.0, np.max(used[np.isfinite(used)], initial=0.0) - 1.0))

    def evaluate(self, x) -> tuple[float, float, list[float], float]:
        """``(merit, J, Ms per loop, judged spectral radius)``; merit orders feasible points by log J,
        every infeasible one behind them (graded by how far out it is)."""
        if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > 700:
            return math.inf, math.inf, [math.inf] * len(self.loops), math.inf
        loop = self.closed(x)
        lam, V = np.linalg.eig(loop.M)
        rho = float(np.max(np.abs(self.judged(lam)), initial=0.0))
        if rho >= 1.0 - 1e-12:
            return 1e3 + 1e3 * (rho - 1.0), math.inf, [math.inf] * len(self.loops), rho
        J = setpoint_cost(loop, self.dt, eigenvalues=lam)
        ms = loop_sensitivity_peaks(loop, self.mv, self.omega, self.dt, eigen=(lam, V))
        if not math.isfinite(J):
            return 1e3, J, ms, rho
        violation = (max(0.0, max(ms) / self.ms_max - 1.0) + max(0.0, (rho - self.rho_max) / (1.0 - self.rho_max))
                     + self.move_violation(loop, rho, eigen=(lam, V)))
        merit = math.log(J) + (0.0 if violation == 0 else 50.0 + 50.0 * violation)
        return merit, J, ms, rho


def structured_design(lin: LinearModel, loops, *, dt: float, cv_names, mv_names, slow_time: float | None = None,
                      census=None, ms_max: float = MS_MAX, mv_room=None, step_n: float = 0.1,
                      max_evaluations: int | None = None) -> StructuredDesign:
    """Optimize the gains of ``loops`` (dicts ``{"cv", "mv", "sign", "kp", "ki"}``, plus ``"kd"`` and
    ``"derivative_filter_s"`` for a PID) on the sampled linearization ``lin`` (module docstring).

    ``census``: the loops' :class:`~.fixed_modes.ModeCensus` where modes are judged apart (the loop is
    then built on its minimal part, as :func:`.loop_stability.loop_stability` does); ``slow_time``: the
    plant's slowest relevant time constant (the pole bound and the frequency grid); ``mv_room``: per
    plant MV its normalized room to the nearer bound, with ``step_n`` the scenario's step size (None:
    MV moves not bounded).
    """
    from scipy.optimize import minimize

    cv_index = {n: i for i, n in enumerate(cv_names)}
    mv_index = {n: j for j, n in enumerate(mv_names)}
    problem = _Problem(lin, loops, dt, cv_index, mv_index, slow_time or math.inf, census=census,
                       ms_max=ms_max, mv_room=mv_room, step_n=step_n)
    x0 = problem.start()
    n = x0.size
    budget = int(max_evaluations if max_evaluations is not None
                 else min(MAX_EVALUATIONS, MAX_EVALUATIONS_PER_GAIN * n))
    history: list = []
    cache: dict[bytes, tuple] = {}

    def merit(x):
        key = np.asarray(x, float).tobytes()
        if key not in cache:
            cache[key] = problem.evaluate(x)
            history.append(cache[key][0])
        return cache[key][0]

    start = problem.evaluate(x0)
    # Each gain within GAIN_RANGE of the rules' value either way (log scale).
    bounds = [(v - math.log(GAIN_RANGE), v + math.log(GAIN_RANGE)) for v in x0]
    best, message = x0, ""
    for _ in range(MAX_RESTARTS + 1):  # restarts from the best point with a fresh simplex (standard for NM)
        left = budget - len(history)
        if left <= n + 1:
            break
        before = merit(best)
        simplex = np.vstack([best] + [best + math.log(SIMPLEX_FACTOR) * np.eye(n)[k] for k in range(n)])
        simplex = np.clip(simplex, [b[0] for b in bounds], [b[1] for b in bounds])
        res = minimize(merit, best, method="Nelder-Mead", bounds=bounds,
                       options={"maxfev": left, "initial_simplex": simplex, "xatol": 1e-3, "fatol": 1e-4,
                                "adaptive": n > 4})
        message = str(res.message)
        if merit(res.x) < before:
            best = res.x
        if before - merit(best) < RESTART_GAIN:
            break
    res_x = best
    x = res_x if merit(res_x) <= start[0] else x0
    final = problem.evaluate(x)
    _, J, ms, rho = final
    feasible = (math.isfinite(J) and max(ms) <= ms_max * (1 + 1e-9) and rho <= problem.rho_max
                and problem.move_violation(problem.closed(x), rho) == 0.0)
    slowest = -dt / math.log(rho) if 0 < rho < 1 else (0.0 if rho == 0 else math.inf)
    return StructuredDesign(loops=problem.gains(x), cost=J, cost_start=start[1], ms=list(ms), spectral_radius=rho,
                            feasible=bool(feasible), evaluations=len(history), max_evaluations=budget,
                            ms_max=float(ms_max), slowest_time=slowest, message=message, history=history)


def rules_underserve(closed_loop_eigenvalues_s, loops) -> bool:
    """Whether the rules' design has not served (:data:`UNDERSERVED_SLOW_FACTOR`): its slowest judged
    closed-loop mode (continuous eigenvalues ``[[re, im], ...]``) is that many times slower than the
    slowest integral time ``Kp / Ki`` the rules chose."""
    ev = np.asarray(closed_loop_eigenvalues_s, float).reshape(-1, 2)
    if ev.size == 0:
        return False
    re = float(np.max(ev[:, 0]))
    if re >= 0:
        return True
    integral_times = [lp["kp"] / lp["ki"] for lp in loops if lp.get("ki", 0) > 0 and lp.get("kp", 0) > 0]
    if not integral_times:
        return False
    return -1.0 / re > UNDERSERVED_SLOW_FACTOR * max(integral_times)


def improve_rules_design(linear: LinearModel, pairs, rules: dict, *, dt: float, cv_names, mv_names, state_names=None,
                         disturbance_names=None, slow_time: float | None = None, mv_room=None,
                         step_n: float = 0.1) -> dict:
    """The rules' design (``rules``: :func:`.pi_rules.auto_pi_gains` or :func:`.pid_rules.mixed_pid_gains`),
    or, where it has not served (:func:`rules_underserve`), the structured design started from it when that
    is better: stable on the sampled loop with every loop closed (:func:`.loop_stability.loop_stability`),
    every loop within :class:`.robustness.MarginRequirements` (:func:`.robustness.analyze_robustness`), and
    a lower linear set-point cost. Then ``"method": "structured"``, each loop's ``ms``, ``pm_deg``, ``gm``,
    the rules' loops under ``"rules"`` (the explanation) and the search under ``"structured"``; a
    candidate not adopted is recorded under ``"structured"`` with the reason, the rules' gains kept.
    """
    from .loop_stability import LoopStability, loop_census, loop_stability
    from .robustness import PILoop, analyze_robustness

    eigenvalues = (rules.get("closed_loop") or {}).get("eigenvalues_s")  # the PID placement reports a verdict only
    if eigenvalues is None or not rules_underserve(eigenvalues, rules["loops"]):
        return rules
    cvs, mvs = list(cv_names), list(mv_names)
    census = loop_census(linear, [(p["cv"], p["mv"]) for p in pairs], cv_names=cvs, mv_names=mvs,
                         state_names=state_names, disturbance_names=disturbance_names)
    design = structured_design(linear, rules["loops"], dt=dt, cv_names=cvs, mv_names=mvs, slow_time=slow_time,
                               census=census if census.judged_apart else None, mv_room=mv_room, step_n=step_n)
    summary = design.as_dict()
    check = None
    if design.feasible and design.cost < design.cost_start:
        loops = [PILoop(cv_index=cvs.index(lp["cv"]), mv_index=mvs.index(lp["mv"]), sign=int(lp["sign"]), kp=lp["kp"],
                        ki=lp["ki"], kd=lp.get("kd", 0.0), name=f"{lp['cv']}<-{lp['mv']}",
                        derivative_filter_s=lp.get("derivative_filter_s")) for lp in design.loops]
        check = analyze_robustness(linear, loops, sample_time_s=dt, mimo=False, census=census)
    adopted = check is not None and check.meets_requirements
    summary["adopted"] = adopted
    summary["why"] = (f"the rules' closed loop has a mode more than {UNDERSERVED_SLOW_FACTOR:g}x slower than their "
                      "slowest integral time (loop interaction)" + ("" if adopted else "; kept the rules: " + (
                          "the search found no better design within the constraints" if check is None
                          else check.verdict)))
    if not adopted:
        return rules | {"structured": summary}
    if any("kd" in lp for lp in design.loops):  # PID filters: the robustness check's (judged) eigenvalues
        stab = LoopStability(np.asarray(check.eigenvalues, complex), float(dt), census.fixed)
    else:
        stab = loop_stability(linear, [(lp["cv"], lp["mv"], lp["sign"]) for lp in design.loops],
                              [lp["kp"] for lp in design.loops], [lp["ki"] for lp in design.loops], dt,
                              cv_names=cvs, mv_names=mvs, census=census)

    def finite(v):  # no crossover: inf, which JSON has no word for
        return float(v) if math.isfinite(v) else None

    loops = [lp | {"ms": float(m.sensitivity_peak), "pm_deg": finite(m.phase_margin_deg), "gm": finite(m.gain_margin)}
             for lp, m in zip(design.loops, check.loops)]
    slowest_rate = float(np.asarray(eigenvalues, float).reshape(-1, 2)[:, 0].max())
    return rules | {"method": "structured", "loops": loops, "closed_loop": stab.as_dict(), "structured": summary,
                    "rules": {"method": rules["method"], "loops": rules["loops"],
                              "closed_loop_slowest_time": -1.0 / slowest_rate if slowest_rate < 0 else None}}
