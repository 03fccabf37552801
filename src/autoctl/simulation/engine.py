"""The closed-loop engine: one compiled simulation path for probing, settling, tuning and replay.

The loop runs on a fixed control grid (``dt_control_s``, 0.25 s by default). At each control instant
the controller sees the measurement, the set-points and the measured disturbances and sets the MVs,
which are held while the plant is integrated to the next instant with ``rk4_substeps`` fixed RK4
substeps (4 by default). Set-point, disturbance and manual-MV events come from the scenario, on the
grid.

The whole scenario is compiled once: a single CasADi step function
``(z, w, theta) -> (z_next, out)`` (``z = [x; controller state; previous MVs]``, ``w`` the exogenous
signals of the step) is unrolled over the horizon with ``mapaccum``, with the parameter vector
``theta`` as an input. A new ``theta`` therefore costs no rebuild, and many ``theta`` are evaluated
in one call by mapping that function over columns (``simulate_batch``). With ``jit=True`` the
function is compiled to machine code by gcc from CasADi's generated C, and kept in the compile cache
(:mod:`.compile_cache`) under the function's serialization, so the same loop is compiled only once.

The measurement at instant ``k`` uses the MVs applied over the previous interval, which keeps
output maps that depend on ``u`` free of algebraic loops.
"""

from __future__ import annotations

import math
from pathlib import Path
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from ..controller.pi import build_controller_step, build_open_loop_step, initial_controller_state
from ..controller.spec import ControllerSpec
from ..errors import SpecError, UserInputError
from ..plant.contract import PlantContract
from ..plant.normalized import NormalizedPlant
from .compile_cache import compiled
from .metrics import FAILURE_PENALTY
from .result import SimulationResult
from .scenario import Scenario, exogenous_signals


@dataclass(frozen=True)
class EngineSettings:
    """Numerical settings of the closed loop (owned by the engine, not the plant)."""

    dt_control_s: float = 0.25
    rk4_substeps: int = 4
    jit: bool = False
    batch_threads: int = 2

    def __post_init__(self) -> None:
        if isinstance(self.dt_control_s, bool) or not isinstance(self.dt_control_s, (int, float)):
            raise UserInputError("dt_control_s", f"must be a number of seconds, got {self.dt_control_s!r}.")
        if not (math.isfinite(self.dt_control_s) and self.dt_control_s > 0):
            raise UserInputError("dt_control_s", f"must be a positive number of seconds, got {self.dt_control_s!r}.")
        if not (isinstance(self.rk4_substeps, int) and self.rk4_substeps >= 1):
            raise UserInputError("rk4_substeps", f"must be an integer >= 1, got {self.rk4_substeps!r}.")
        if not (isinstance(self.batch_threads, int) and self.batch_threads >= 1):
            raise UserInputError("batch_threads", f"must be an integer >= 1, got {self.batch_threads!r}.")


#: Trajectories :meth:`ClosedLoopEngine.iter_simulations` holds at once [bytes].
BATCH_TRAJECTORY_BYTES = 64 * 2**20

#: A state bound is violated only beyond this fraction of the state's scale (see :func:`bound_slack`).
BOUND_SLACK_FRACTION = 1e-4


def bound_slack(state) -> float:
    """Tolerance of a state's bounds: :data:`BOUND_SLACK_FRACTION` of its scale, ``max(|nominal|, |scale|,
    upper - lower)``. A fixed-step integrator undershoots a bound a state sits on (an empty tank, 0.0)
    by round-off-sized amounts (3e-6 cm); that is not a failure, while a real excursion is."""
    scale = max(abs(state.nominal), abs(state.scale))
    if state.lower is not None and state.upper is not None:
        scale = max(scale, state.upper - state.lower)
    return BOUND_SLACK_FRACTION * scale


def rk4_step(rhs: ca.Function, t, x, u_n, d_n, h: float, substeps: int):
    """Integrate ``dx/dt = rhs(t, x, u_n, d_n)`` over ``h`` with ``substeps`` classic RK4 steps."""
    dt = h / substeps
    for i in range(substeps):
        ti = t + i * dt
        k1 = rhs(ti, x, u_n, d_n)
        k2 = rhs(ti + dt / 2, x + dt / 2 * k1, u_n, d_n)
        k3 = rhs(ti + dt / 2, x + dt / 2 * k2, u_n, d_n)
        k4 = rhs(ti + dt, x + dt * k3, u_n, d_n)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@dataclass(frozen=True)
class Evaluation:
    """The objective of one run: ``objective = mae_n * max_abs_n`` (the penalty if ``failed``)."""

    objective: float
    mae_n: float
    max_abs_n: float
    failed: bool
    failure_reason: str | None = None
    failure_time_s: float | None = None


class ClosedLoopEngine:
    """Simulates one plant, one controller structure and one scenario for any parameter vector.

    Args:
        plant: the plant (a :class:`PlantContract` or its :class:`NormalizedPlant`).
        controller: the controller spec, or ``None`` for open loop (MVs follow the scenario's manual
            ``mv`` events, nominal otherwise).
        scenario: the events to apply.
        settings: control interval, RK4 substeps, JIT, batch threads.

    Example:
        >>> engine = ClosedLoopEngine(plant, spec, scenario)  # doctest: +SKIP
        >>> result = engine.simulate(spec.theta_initial)       # doctest: +SKIP
    """

    def __init__(
        self,
        plant: PlantContract | NormalizedPlant,
        controller: ControllerSpec | None,
        scenario: Scenario,
        settings: EngineSettings | None = None,
        **overrides,
    ) -> None:
        if settings is None:
            settings = EngineSettings(**overrides)
        elif overrides:
            raise UserInputError("settings", "pass either an EngineSettings object or keyword overrides, not both.")
        self.settings = settings
        self.nplant = plant if isinstance(plant, NormalizedPlant) else NormalizedPlant(plant)
        self.plant = self.nplant.plant
        self.controller = controller
        self.scenario = scenario
        scenario.check_against(self.plant, settings.dt_control_s)
        if controller is not None:
            manual = [i for i, ev in enumerate(scenario.events) if ev.signal == "mv"]
            if manual:
                raise SpecError(
                    f"scenario.events[{manual[0]}].signal",
                    "manual MV events have no effect while a controller sets the MVs.",
                    "remove them, or simulate open loop (controller=None).",
                )
        self.n_steps = scenario.n_steps(settings.dt_control_s)
        if self.n_steps < 1:
            raise SpecError("scenario.duration_s", "is shorter than one control interval.")
        self.signals = exogenous_signals(scenario, self.nplant, settings.dt_control_s)
        self.n_theta = 0 if controller is None else controller.n_parameters
        # Controller states: one integrator per loop (plus a filter state per PID loop).
        self.n_loops = 0 if controller is None else controller.n_controller_states
        if settings.jit and not self.plant.is_traceable:
            raise UserInputError("jit", "JIT needs a traceable model; this plant uses a NumPy callback.", "set jit=False.")
        self._batch_cache: dict[tuple[str, int], ca.Function] = {}

    def with_scenario(self, scenario: Scenario) -> "ClosedLoopEngine":
        """This loop (plant, controller, settings) on another scenario.

        The compiled functions take the exogenous signals as an input, so a scenario of the same
        length that starts from the same state runs on this engine's functions as they are (no
        second compilation); any other scenario gets its own.
        """
        other = ClosedLoopEngine(self.nplant, self.controller, scenario, self.settings)
        if other.n_steps == self.n_steps and np.array_equal(other._z0, self._z0):
            for name in ("step_function", "horizon_function", "summary_function"):
                if name in self.__dict__:
                    other.__dict__[name] = self.__dict__[name]
            other._batch_cache = self._batch_cache  # keyed by (function name, batch size): the same functions
        return other

    # ----------------------------------------------------------------- compilation
    @cached_property
    def step_function(self) -> ca.Function:
        """``(z, w, theta) -> (z_next, out)`` for one control interval."""
        p, nplant, s = self.plant, self.nplant, self.settings
        sym = ca.SX if p.is_traceable else ca.MX
        nx, nu, ny, nd = p.n_states, p.n_mvs, p.n_cvs, p.n_disturbances
        z = sym.sym("z", nx + self.n_loops + nu)
        w = sym.sym("w", 1 + ny + nd + nu)
        theta = sym.sym("theta", self.n_theta)
        x, c, u_prev = z[:nx], z[nx : nx + self.n_loops], z[nx + self.n_loops :]
        t, r_n, d_n, u_manual = w[0], w[1 : 1 + ny], w[1 + ny : 1 + ny + nd], w[1 + ny + nd :]
        y_n = nplant.output_function(t, x, u_prev, d_n)
        # The controller reads every measurement: the CVs, then any secondary ones (inner cascade loops').
        measured = (y_n if nplant.measurement_function is None
                    else ca.vertcat(y_n, nplant.measurement_function(t, x, u_prev, d_n)))
        if self.controller is None:
            u_n, c_next, u_cmd = build_open_loop_step(nplant)(theta, c, measured, r_n, d_n, t, u_manual)
        else:
            ctrl = build_controller_step(self.controller, nplant, s.dt_control_s)
            u_n, c_next, u_cmd = ctrl(theta, c, measured, r_n, d_n, t)
        x_next = rk4_step(nplant.rhs_function, t, x, u_n, d_n, s.dt_control_s, s.rk4_substeps)
        return ca.Function(
            "closed_loop_step",
            [z, w, theta],
            [ca.vertcat(x_next, c_next, u_n), ca.vertcat(y_n, u_n, u_cmd)],
            ["z", "w", "theta"],
            ["z_next", "out"],
        )

    def _compile(self, name: str, inputs, outputs, in_names, out_names) -> ca.Function:
        function = ca.Function(name, inputs, outputs, in_names, out_names)
        if not self.settings.jit:
            return function
        # Machine code as CasADi's shell JIT builds it (same C, same -O2), kept on disk so a rerun or
        # a campaign of the same loop does not recompile. The key is what determines the function --
        # this file's code, the step function's serialization, the horizon, the initial state and the
        # state bounds -- because serializing the whole horizon costs seconds for a long scenario.
        material = [Path(__file__).read_bytes(), self.step_function.serialize().encode(), str(self.n_steps).encode(),
                    np.asarray(self._z0, float).tobytes(),
                    repr([(s.scale, s.lower, s.upper, bound_slack(s)) for s in self.plant.states]).encode()]
        return compiled(function, key_material=b"\0".join(material))

    def _unrolled(self, z0, W, theta):
        """``(Z, OUT)`` of the step function applied over all ``n_steps`` columns of ``W``.

        CasADi's ``mapaccum(N)`` builds N call nodes, so one over a long scenario costs O(N) memory
        and build time (1 GiB and a minute for 200 000 steps). Here the steps are grouped in blocks of
        about sqrt(N): a block function (``mapaccum`` of the step) is itself accumulated over the
        blocks, then the remainder, so the graph holds O(sqrt N) nodes. The same step is evaluated in
        the same order on the same inputs, so every number is the one a single ``mapaccum`` gives.
        """
        step, n = self.step_function, self.n_steps
        block = max(1, math.isqrt(n))
        blocks, rest = divmod(n, block)
        Z_parts, OUT_parts = [], []
        if blocks:
            inner = step.mapaccum("closed_loop_block", block)
            zb, Wb, thb = ca.MX.sym("z", inner.size1_in(0)), ca.MX.sym("W", *inner.size_in(1)), \
                ca.MX.sym("theta", self.n_theta)
            Zb, OUTb = inner(zb, Wb, thb)
            chained = ca.Function("closed_loop_chained", [zb, Wb, thb], [Zb[:, -1], Zb, OUTb])
            outer = chained.mapaccum("closed_loop", blocks)
            _, Z1, OUT1 = outer(z0, W[:, : blocks * block], theta)
            Z_parts.append(Z1)
            OUT_parts.append(OUT1)
            z0 = Z1[:, -1]
        if rest:
            Z2, OUT2 = step.mapaccum("closed_loop_rest", rest)(z0, W[:, blocks * block:], theta)
            Z_parts.append(Z2)
            OUT_parts.append(OUT2)
        return ca.horzcat(*Z_parts), ca.horzcat(*OUT_parts)

    @cached_property
    def horizon_function(self) -> ca.Function:
        """``(z0, W, theta) -> (Z, OUT)`` over the whole scenario (``W``, ``Z``, ``OUT`` have a column per step)."""
        z0 = ca.MX.sym("z0", self.step_function.size1_in(0))
        W = ca.MX.sym("W", self.step_function.size1_in(1), self.n_steps)
        theta = ca.MX.sym("theta", self.n_theta)
        Z, OUT = self._unrolled(z0, W, theta)
        return self._compile("closed_loop_horizon", [z0, W, theta], [Z, OUT], ["z0", "W", "theta"], ["Z", "OUT"])

    @cached_property
    def summary_function(self) -> ca.Function:
        """``(W, theta) -> [MAE_n, max|e_n|, violations]`` for this scenario's signals ``W``, reduced inside CasADi.

        Tuning needs only the objective, so the reduction runs in compiled code and only three
        numbers cross into Python. ``violations`` counts non-finite values and out-of-domain states;
        any violation makes the run a failure (its reason is then found by :meth:`simulate`).
        """
        p = self.plant
        ny = p.n_cvs
        theta = ca.MX.sym("theta", self.n_theta)
        # The exogenous signals are an input, not a constant: a constant of n_steps columns would be
        # written into the generated C as one huge literal (minutes of gcc and GiBs of its memory for
        # a long goal scenario), and would make the compiled function specific to the signal values.
        W = ca.MX.sym("W", *self._W.shape)
        Z, OUT = self._unrolled(ca.DM(self._z0), W, theta)
        err = W[1 : 1 + ny, :] - OUT[:ny, :]
        abs_err = ca.fabs(err)
        mae = ca.sum2(ca.sum1(abs_err)) / (ny * self.n_steps)
        max_abs = ca.mmax(abs_err)
        # |v| < 1e300 is false for NaN and for +-inf alike; a comparison with a constant is not
        # simplified away by CasADi (x - x == 0 would be).
        everything = ca.vertcat(Z, OUT)
        nonfinite = ca.sum2(ca.sum1(ca.logic_not(ca.fabs(everything) < 1e300)))
        domain = 0
        for i, s in enumerate(p.states):
            xi = Z[i, :] * s.scale
            slack = bound_slack(s)
            if s.lower is not None:
                domain = domain + ca.sum2(xi < s.lower - slack)
            if s.upper is not None:
                domain = domain + ca.sum2(xi > s.upper + slack)
        stats = ca.vertcat(mae, max_abs, nonfinite + domain)
        return self._compile("closed_loop_summary", [W, theta], [stats], ["W", "theta"], ["stats"])

    def _batch_function(self, base: ca.Function, batch: int) -> ca.Function:
        key = (base.name(), batch)
        if key not in self._batch_cache:
            threads = min(self.settings.batch_threads, batch)
            if threads > 1:
                self._batch_cache[key] = base.map(batch, "thread", threads)
            else:
                self._batch_cache[key] = base.map(batch)
        return self._batch_cache[key]

    # ----------------------------------------------------------------- inputs
    @cached_property
    def _W(self) -> np.ndarray:
        sig = self.signals
        return np.vstack([sig["t"][None, :], sig["r_n"].T, sig["d_n"].T, sig["u_manual_n"].T])

    @cached_property
    def _z0(self) -> np.ndarray:
        if self.controller is not None and any(law.starts_from_measurement for law in self.controller.laws):
            # Laws that start from the measurement (a PID filter at y[0] - c r[0]), y[0] = h(x0, u_nominal, d[0]).
            sig = self.signals
            y0 = np.asarray(self.nplant.output_function(sig["t"][0], self.plant.x_nominal, self.nplant.u_nominal_n,
                                                        sig["d_n"][0]), float).ravel()
            c0 = initial_controller_state(self.controller, y0, [c.name for c in self.plant.cvs], sig["r_n"][0])
        else:
            c0 = initial_controller_state(self.controller)
        return np.concatenate([self.plant.x_nominal, c0, self.nplant.u_nominal_n])

    def _theta_matrix(self, thetas) -> np.ndarray:
        arr = np.asarray(thetas, dtype=float)
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != self.n_theta:
            raise UserInputError(
                "theta",
                f"expected {self.n_theta} parameters per vector ({self._theta_names()}), got shape {np.shape(thetas)}.",
            )
        if not np.all(np.isfinite(arr)):
            raise UserInputError("theta", "contains non-finite values.")
        return arr

    def _single_theta(self, theta) -> np.ndarray:
        arr = np.asarray(theta, dtype=float)
        if arr.ndim != 1:
            raise UserInputError(
                "theta", f"expected one parameter vector of shape ({self.n_theta},), got shape {arr.shape}.",
                "use simulate_batch/evaluate_batch for several vectors.",
            )
        return self._theta_matrix(arr)[0]

    def _theta_names(self) -> list[str]:
        return [] if self.controller is None else self.controller.parameter_names

    # ----------------------------------------------------------------- simulation
    def simulate(self, theta=None) -> SimulationResult:
        """One simulation for parameter vector ``theta`` (shape ``(n_theta,)``; default: the spec's initial)."""
        if theta is None:
            theta = np.zeros(0) if self.controller is None else self.controller.theta_initial
        th = self._single_theta(theta)
        with np.errstate(all="ignore"):
            Z, OUT = self.horizon_function(self._z0, self._W, th)
        return self._result(np.asarray(Z), np.asarray(OUT), th)

    def simulate_batch(self, thetas) -> list[SimulationResult]:
        """Simulations for many parameter vectors (rows of ``thetas``, shape ``(B, n_theta)``) in one call."""
        th = self._theta_matrix(thetas)
        batch = th.shape[0]
        if batch == 0:
            return []
        if batch == 1:
            return [self.simulate(th[0])]
        Z, OUT = self._batch_function(self.horizon_function, batch)(self._z0, self._W, th.T)
        Z, OUT = np.asarray(Z), np.asarray(OUT)
        n = self.n_steps
        return [self._result(Z[:, b * n : (b + 1) * n], OUT[:, b * n : (b + 1) * n], th[b]) for b in range(batch)]

    def iter_simulations(self, thetas, max_bytes: int = BATCH_TRAJECTORY_BYTES):
        """:meth:`simulate_batch` of the rows of ``thetas``, yielded in chunks that hold at most ``max_bytes``
        of trajectories at once (at least one run per chunk): a long scenario's runs are 100 MB each."""
        th = self._theta_matrix(thetas)
        nz, n_out = len(self._z0), self.plant.n_cvs + 2 * self.plant.n_mvs
        per_run = 8 * self.n_steps * (3 * nz + 3 * n_out + 2 * self._W.shape[0])  # raw, views and physical copies
        chunk = max(1, int(max_bytes // per_run))
        for start in range(0, th.shape[0], chunk):
            yield from self.simulate_batch(th[start:start + chunk])

    def evaluate(self, theta) -> "Evaluation":
        """The objective of one parameter vector (fast path: no trajectories leave CasADi)."""
        return self.evaluate_batch(self._single_theta(theta)[None, :])[0]

    def evaluate_batch(self, thetas) -> list["Evaluation"]:
        """Objectives of many parameter vectors (rows of ``thetas``) in one compiled call."""
        th = self._theta_matrix(thetas)
        if th.shape[0] == 0:
            return []
        fn = self.summary_function if th.shape[0] == 1 else self._batch_function(self.summary_function, th.shape[0])
        with np.errstate(all="ignore"):
            stats = np.asarray(fn(self._W, th.T), float).reshape(3, -1)  # W broadcast to every column
        out = []
        for b in range(th.shape[0]):
            mae, max_abs, violations = stats[:, b]
            if violations > 0 or not (np.isfinite(mae) and np.isfinite(max_abs)):
                sim = self.simulate(th[b])
                reason = sim.failure_reason or "non-finite tracking error"
                out.append(Evaluation(FAILURE_PENALTY, float("nan"), float("nan"), True, reason, sim.failure_time_s))
            else:
                out.append(Evaluation(float(mae * max_abs), float(mae), float(max_abs), False, None, None))
        return out

    def _result(self, Z: np.ndarray, OUT: np.ndarray, theta: np.ndarray) -> SimulationResult:
        p, nplant = self.plant, self.nplant
        nx, ny, nu = p.n_states, p.n_cvs, p.n_mvs
        x_all = np.hstack([self._z0[:nx, None], Z[:nx, :]]).T  # (n_steps + 1, nx)
        x, x_final = x_all[:-1], x_all[-1]
        y_n, u_n, u_cmd = OUT[:ny].T, OUT[ny : ny + nu].T, OUT[ny + nu :].T
        sig = self.signals
        scales = np.array([s.scale for s in p.states])
        x_phys = x * scales
        failed, reason, when = self._guard(x_all * scales, y_n, np.hstack([u_n, u_cmd]))
        lower_n, upper_n = nplant.u_bounds_n
        with np.errstate(all="ignore"):
            return SimulationResult(
                t=sig["t"],
                state_names=tuple(s.name for s in p.states),
                cv_names=tuple(c.name for c in p.cvs),
                mv_names=tuple(c.name for c in p.mvs),
                disturbance_names=tuple(c.name for c in p.disturbances),
                x=x,
                x_physical=x_phys,
                y_n=y_n,
                r_n=sig["r_n"],
                u_n=u_n,
                u_cmd_n=u_cmd,
                d_n=sig["d_n"],
                y=nplant.y_physical(y_n),
                r=nplant.y_physical(sig["r_n"]),
                u=nplant.u_physical(u_n),
                d=nplant.d_physical(sig["d_n"]),
                x_final=x_final,
                theta=theta.copy(),
                u_lower_n=lower_n,
                u_upper_n=upper_n,
                failed=failed,
                failure_reason=reason,
                failure_time_s=when,
                dt_control_s=self.settings.dt_control_s,
            )

    def _guard(self, x_phys_all: np.ndarray, y_n: np.ndarray, u_n: np.ndarray):
        """First violation: a non-finite value, or a state outside its declared physical domain."""
        dt = self.settings.dt_control_s
        candidates = []
        bad_x = ~np.all(np.isfinite(x_phys_all), axis=1)
        bad_out = ~(np.all(np.isfinite(y_n), axis=1) & np.all(np.isfinite(u_n), axis=1))
        if bad_x.any():
            k = int(np.argmax(bad_x))
            candidates.append((k, "non-finite state"))
        if bad_out.any():
            k = int(np.argmax(bad_out))
            candidates.append((k, "non-finite output or MV"))
        for i, s in enumerate(self.plant.states):
            col = x_phys_all[:, i]
            slack = bound_slack(s)
            with np.errstate(invalid="ignore"):
                below = col < s.lower - slack if s.lower is not None else np.zeros_like(col, bool)
                above = col > s.upper + slack if s.upper is not None else np.zeros_like(col, bool)
            if below.any():
                k = int(np.argmax(below))
                candidates.append((k, f"state {s.name} fell below its lower bound {s.lower} {s.unit} ({col[k]:.4g}, "
                                      f"beyond the slack {slack:.3g})"))
            if above.any():
                k = int(np.argmax(above))
                candidates.append((k, f"state {s.name} rose above its upper bound {s.upper} {s.unit} ({col[k]:.4g}, "
                                      f"beyond the slack {slack:.3g})"))
        if not candidates:
            return False, None, None
        k, reason = min(candidates, key=lambda c: c[0])
        return True, f"{reason} at t = {k * dt:g} {self.plant.time_unit}", k * dt
