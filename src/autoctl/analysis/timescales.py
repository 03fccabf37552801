"""What the linearization says about a plant's dynamics, and the time scales derived from it.

:func:`analyze_dynamics` reads the linearization at the nominal point (:mod:`.linear`):

* the eigenvalues of ``A``: open-loop stability, integrating modes (``λ ≈ 0``), unstable modes;
* steady-state gains ``G0 = -C A⁻¹ B + D`` (and ``G0_d`` for the measured disturbances), defined
  whenever ``A`` is non-singular, also for unstable plants, where no open-loop probe settles;
* which modes *matter*: mode ``k`` contributes ``R_k / (s - λ_k)`` to the transfer matrix
  (``R_k = C v_k w_kᵀ [B Bd]``); it matters when its share of the step response ``|R_k / λ_k|`` is at
  least ``relevance`` (0.1 %) of the largest one. A stiff mode that no input excites or no CV sees
  is thus ignored for the control interval, but not for the integrator's stability.

:func:`choose_time_scales` turns that into the control interval, the RK4 substeps, the probe
horizon and the settling windows, all in the model's own ``time_unit``:

* ``dt = t_fast / 10`` rounded down to 1, 2, 2.5 or 5 × 10ᵏ, where ``t_fast`` is the time scale of
  the fastest mode that matters (``1/|λ|``; for a plant with integrators only, the time a full
  normalized step needs to move a CV by its normalized span);
* substeps so that every mode, relevant or not, sits inside RK4's stability region with margin
  (``h |λ| ≤ 2``) and every relevant mode is resolved (``h |λ| ≤ 0.5``); a plant that would need more
  than :data:`MAX_RK4_SUBSTEPS` is refused as stiff, with the figures;
* probe horizon ``20 t_slow``, settling windows from ``2 t_slow`` up to ``200 t_slow`` (``t_slow``:
  the slowest relevant time scale), never fewer than 40 / 400 control intervals.

Every choice can be overridden (a ``control`` section in ``MODEL_METADATA``, ``design()``
arguments, CLI flags); :class:`TimeScales` records where each value came from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import UserInputError
from .linear import LinearModel, linearize

#: Above this many RK4 substeps per control interval a plant is refused as stiff.
MAX_RK4_SUBSTEPS = 200
#: RK4 stability margin: every mode keeps ``h |λ| <= RK4_STABLE_HLAMBDA`` (the region reaches 2.78).
RK4_STABLE_HLAMBDA = 2.0
#: Accuracy target for the modes that matter.
RK4_ACCURATE_HLAMBDA = 0.5
#: Control intervals per fastest relevant time scale.
INTERVALS_PER_FAST_TIME = 10.0
#: Bounded work: a plant-derived probe or settling window holds at most this many state-steps
#: (control intervals x states). Beyond it a fast control interval and a slow open-loop mode would
#: ask for millions of steps of a large model (a 41-state column at 0.02 min over 200 x 194 min:
#: 1.9 million intervals, 80 million state-steps, more memory than a sandboxed simulation has);
#: the window is cut to this bound and the evidence says so. 10 million keeps every window of a
#: 15-state plant up to 670,000 intervals.
MAX_STATE_STEPS_PER_WINDOW = 10_000_000


@dataclass(frozen=True)
class LinearDynamics:
    """Eigen-structure and steady-state gains of the linearization (normalized coordinates)."""

    linear: LinearModel = field(repr=False)
    eigenvalues: np.ndarray
    relevant: np.ndarray  # bool per eigenvalue: the mode matters to some CV
    integrating: np.ndarray  # bool per eigenvalue: λ ≈ 0
    G0_u: np.ndarray | None  # -C A^-1 B + D, None when A is singular (integrating plant)
    G0_d: np.ndarray | None
    integrator_gain_u: np.ndarray  # slope per unit step of the integrating modes (CV x MV)
    time_unit: str = "s"

    @property
    def unstable_eigenvalues(self) -> np.ndarray:
        lam = self.eigenvalues
        return lam[(lam.real > _zero_tol(lam)) & ~self.integrating]

    @property
    def open_loop_unstable(self) -> bool:
        return self.unstable_eigenvalues.size > 0

    @property
    def has_integrator(self) -> bool:
        return bool(np.any(self.integrating & self.relevant))

    def _times(self, mask) -> np.ndarray:
        lam = self.eigenvalues[mask & ~self.integrating]
        return 1.0 / np.abs(lam) if lam.size else np.zeros(0)

    @property
    def fastest_time(self) -> float:
        """``1/|λ|`` of the fastest mode of all (what RK4 must keep stable)."""
        t = self._times(np.ones_like(self.relevant))
        return float(t.min()) if t.size else math.inf

    def _relevant_times(self) -> list[float]:
        t = list(self._times(self.relevant))
        # A plant of pure integrators has no time constant: its time scale is how fast it integrates.
        return t if t else ([self.integrating_time] if self.has_integrator else [])

    @property
    def fast_time(self) -> float:
        """``1/|λ|`` of the fastest mode that matters (for integrators only: the integrating time)."""
        t = self._relevant_times()
        return float(min(t)) if t else math.inf

    @property
    def slow_time(self) -> float:
        """``1/|λ|`` of the slowest mode that matters (for integrators only: the integrating time)."""
        t = self._relevant_times()
        return float(max(t)) if t else math.inf

    @property
    def integrating_time(self) -> float:
        """Time for a unit normalized MV step to move a CV by one normalized unit through the integrators."""
        k = float(np.max(np.abs(self.integrator_gain_u))) if self.integrator_gain_u.size else 0.0
        return 1.0 / k if k > 0 else math.inf

    def as_dict(self) -> dict:
        """JSON-ready summary (evidence record)."""
        def matrix(m):
            return None if m is None else np.asarray(m, float).tolist()

        return {
            "eigenvalues": [[float(v.real), float(v.imag)] for v in self.eigenvalues],
            "relevant": self.relevant.tolist(),
            "open_loop_unstable": self.open_loop_unstable,
            "unstable_eigenvalues": [[float(v.real), float(v.imag)] for v in self.unstable_eigenvalues],
            "integrating_modes": int(np.sum(self.integrating & self.relevant)),
            "steady_state_gain_u": matrix(self.G0_u),
            "steady_state_gain_d": matrix(self.G0_d),
            "fastest_time": _finite(self.fastest_time),
            "fast_time": _finite(self.fast_time),
            "slow_time": _finite(self.slow_time),
            "time_unit": self.time_unit,
        }

    def describe(self) -> str:
        """One line for error messages: eigenvalues, stability and gains."""
        lam = ", ".join(_fmt_complex(v) for v in self.eigenvalues)
        parts = [f"eigenvalues [{lam}] 1/{self.time_unit}"]
        if self.open_loop_unstable:
            parts.append("open-loop unstable (" + ", ".join(_fmt_complex(v) for v in self.unstable_eigenvalues) + ")")
        if self.G0_u is not None:
            parts.append(f"steady-state gains G0 = {np.array2string(self.G0_u, precision=4)}")
        return "; ".join(parts)


def _finite(v: float):
    return float(v) if math.isfinite(v) else None


def _fmt_complex(v: complex) -> str:
    return f"{v.real:.4g}" if abs(v.imag) < 1e-12 else f"{v.real:.4g}{v.imag:+.4g}j"


def _zero_tol(lam: np.ndarray) -> float:
    scale = float(np.max(np.abs(lam))) if lam.size else 1.0
    return max(1e-9 * scale, 1e-12)


def steady_state_gains(lin: LinearModel, *, inputs: str = "mv") -> np.ndarray | None:
    """``-C A⁻¹ B + D`` (``Bd``, ``Dd`` for ``inputs="disturbance"``); None when ``A`` is singular."""
    B, D = (lin.B, lin.D) if inputs == "mv" else (lin.Bd, lin.Dd)
    if B.shape[1] == 0:
        return np.zeros((lin.C.shape[0], 0))
    if lin.A.size == 0:
        return D.copy()
    if np.linalg.cond(lin.A) > 1e12:
        return None
    return -lin.C @ np.linalg.solve(lin.A, B) + D


def analyze_dynamics(plant, *, relevance: float = 1e-3, lin: LinearModel | None = None) -> LinearDynamics:
    """Eigenvalues, relevant modes, integrators and steady-state gains of ``plant`` (see module doc)."""
    lin = lin if lin is not None else linearize(plant)
    time_unit = getattr(getattr(plant, "plant", plant), "time_unit", "s")
    A = lin.A
    lam, V = np.linalg.eig(A)
    integrating = np.abs(lam) <= _zero_tol(lam)
    Bfull = np.hstack([lin.B, lin.Bd])
    nu = lin.B.shape[1]
    if np.linalg.cond(V) > 1e10:
        # Defective (repeated, coupled) modes: residues are not meaningful, so every mode matters.
        relevant = np.ones(lam.shape, bool)
        integ_gain = _integrator_gain_fallback(lin)
    else:
        W = np.linalg.inv(V)
        shares = np.zeros(lam.shape)
        integ_gain = np.zeros((lin.C.shape[0], nu))
        for k in range(lam.size):
            R = np.outer(lin.C @ V[:, k], W[k, :] @ Bfull)
            if integrating[k]:
                shares[k] = np.inf if np.max(np.abs(R), initial=0.0) > 1e-12 else 0.0
                integ_gain = integ_gain + np.abs(R[:, :nu])
            else:
                shares[k] = float(np.max(np.abs(R / lam[k]), initial=0.0))
        finite = shares[np.isfinite(shares)]
        top = float(finite.max()) if finite.size else 0.0
        relevant = (shares >= relevance * top) & (shares > 0) if top > 0 else shares > 0
    return LinearDynamics(
        linear=lin, eigenvalues=lam, relevant=np.asarray(relevant, bool), integrating=integrating,
        G0_u=steady_state_gains(lin, inputs="mv"), G0_d=steady_state_gains(lin, inputs="disturbance"),
        integrator_gain_u=integ_gain, time_unit=time_unit,
    )


def _integrator_gain_fallback(lin: LinearModel) -> np.ndarray:
    """Ramp slope per unit step, read from the linear step response far out (defective ``A``)."""
    lam = np.linalg.eigvals(lin.A)
    nonzero = np.abs(lam[np.abs(lam) > _zero_tol(lam)])
    if nonzero.size == 0 or np.all(np.abs(lam) <= _zero_tol(lam)):
        T = 1.0
    else:
        T = 20.0 / float(nonzero.min())
    g1, g2 = lin.step_gain(T), lin.step_gain(2 * T)
    return np.abs(g2 - g1) / T


def _nice_floor(value: float) -> float:
    """Largest 1, 2, 2.5 or 5 × 10^k not above ``value``."""
    exponent = math.floor(math.log10(value))
    for mantissa in (5.0, 2.5, 2.0, 1.0):
        candidate = mantissa * 10.0 ** exponent
        if candidate <= value * (1 + 1e-12):
            return candidate
    return 10.0 ** exponent


@dataclass(frozen=True)
class TimeScales:
    """Control interval, integrator substeps, probe horizon and settling windows, in ``time_unit``."""

    dt_control: float
    rk4_substeps: int
    probe_horizon: float
    settling_initial_horizon: float
    settling_max_horizon: float
    time_unit: str = "s"
    sources: dict = field(default_factory=dict)  # field -> "plant" | "paper" | "MODEL_METADATA.control" | "design()"
    fast_time: float | None = None
    slow_time: float | None = None
    fastest_time: float | None = None
    work_bound: str | None = None  # set when a plant-derived window was cut to MAX_STATE_STEPS_PER_WINDOW

    def as_dict(self) -> dict:
        out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.__dict__.items()}
        if out["work_bound"] is None:  # only where it applies: other plants' evidence stays as it was
            out.pop("work_bound")
        return out


#: The paper's fixed settings (``--preset paper``), in the model's unit.
PAPER_TIME_SCALES = {"dt_control": 0.25, "rk4_substeps": 4, "probe_horizon": 600.0,
                     "settling_initial_horizon": 50.0, "settling_max_horizon": 2000.0}

#: How an override is named where the user sets it (for "raise X" messages).
OVERRIDE_NAMES = {
    "dt_control": ("dt_control_s", "--dt", "control.dt"),
    "rk4_substeps": ("rk4_substeps", None, "control.rk4_substeps"),
    "probe_horizon": ("probe_horizon", None, "control.probe_horizon"),
    "settling_max_horizon": ("max_horizon", "--max-horizon", "control.max_horizon"),
}


def override_hint(name: str) -> str:
    """``"design(max_horizon=...), --max-horizon or MODEL_METADATA.control.max_horizon"``."""
    arg, flag, meta = OVERRIDE_NAMES[name]
    parts = [f"design({arg}=...)"] + ([flag] if flag else []) + [f"MODEL_METADATA.{meta}"]
    return ", ".join(parts[:-1]) + " or " + parts[-1]


def choose_time_scales(
    dynamics: LinearDynamics | None,
    *,
    mode: str = "plant",
    overrides: dict | None = None,
    metadata_control: dict | None = None,
    time_unit: str = "s",
) -> TimeScales:
    """Time scales from the plant (``mode="plant"``) or the paper's constants (``mode="paper"``).

    ``overrides`` (design() arguments) win over ``metadata_control`` (the model's ``control``
    section), which wins over the derived values; both use the field names of :class:`TimeScales`.

    Raises:
        UserInputError: the plant is too stiff for RK4 at the chosen control interval (names the
            fastest mode, the interval and what to set).
    """
    overrides = {k: v for k, v in (overrides or {}).items() if v is not None}
    metadata_control = {k: v for k, v in (metadata_control or {}).items() if v is not None}
    sources: dict[str, str] = {}
    values: dict[str, float] = {}

    def pick(name, derived, derived_source):
        if name in overrides:
            values[name], sources[name] = overrides[name], "design()"
        elif name in metadata_control:
            values[name], sources[name] = metadata_control[name], "MODEL_METADATA.control"
        else:
            values[name], sources[name] = derived, derived_source
        return values[name]

    if mode == "paper" or dynamics is None:
        for name, v in PAPER_TIME_SCALES.items():
            pick(name, v, "paper")
        return TimeScales(**values, time_unit=time_unit, sources=sources)

    t_fast, t_slow, t_all = dynamics.fast_time, dynamics.slow_time, dynamics.fastest_time
    if not math.isfinite(t_fast):
        raise UserInputError(
            "plant", "the linearization at the nominal point shows no dynamics from any MV to any CV "
            f"({dynamics.describe()}), so no control interval can be derived from it.",
            f"check the model, or set the control interval: {override_hint('dt_control')}.")
    dt = pick("dt_control", _nice_floor(t_fast / INTERVALS_PER_FAST_TIME), "plant")
    lam_all = np.abs(dynamics.eigenvalues)
    need_stable = math.ceil(dt * float(lam_all.max(initial=0.0)) / RK4_STABLE_HLAMBDA)
    substeps = pick("rk4_substeps", rk4_substeps_for(dynamics, dt), "plant")
    if sources["rk4_substeps"] == "plant" and substeps > MAX_RK4_SUBSTEPS:
        raise UserInputError(
            "plant",
            f"stiff: fastest mode tau = {t_all:.3g} {time_unit}, control interval {dt:.3g} {time_unit}: fixed-step "
            f"RK4 would need {substeps} substeps per interval (more than {MAX_RK4_SUBSTEPS}) to stay stable "
            f"(slowest relevant mode {t_slow:.3g} {time_unit}).",
            "remove the fast mode from the model (quasi-steady state), or set rk4_substeps explicitly "
            f"(design(rk4_substeps=...) or MODEL_METADATA.control.rk4_substeps), or lower the control interval: "
            f"{override_hint('dt_control')}.")
    if sources["rk4_substeps"] != "plant" and dt * float(lam_all.max(initial=0.0)) / substeps > 2.78:
        raise UserInputError(
            "rk4_substeps",
            f"stiff: fastest mode tau = {t_all:.3g} {time_unit}, control interval {dt:.3g} {time_unit}: "
            f"{substeps} RK4 substeps leave it outside RK4's stability region.",
            f"use at least {need_stable} substeps or a shorter control interval.")
    slow = t_slow if math.isfinite(t_slow) else t_fast
    pick("probe_horizon", max(20.0 * slow, 40 * dt), "plant")
    pick("settling_initial_horizon", max(2.0 * slow, 40 * dt), "plant")
    pick("settling_max_horizon", max(200.0 * slow, 400 * dt), "plant")
    bound = _bound_work(values, sources, dt, dynamics.eigenvalues.size, time_unit)
    # Keep windows on the control grid.
    for name in ("probe_horizon", "settling_initial_horizon", "settling_max_horizon"):
        values[name] = round(math.ceil(values[name] / dt - 1e-9) * dt, 12)
    return TimeScales(**values, time_unit=time_unit, sources=sources, fast_time=_finite(t_fast),
                      slow_time=_finite(t_slow), fastest_time=_finite(t_all), work_bound=bound)


def rk4_substeps_for(dynamics: LinearDynamics, dt: float) -> int:
    """RK4 substeps per control interval ``dt``: every mode inside RK4's stability region with margin
    (``h |λ| <= RK4_STABLE_HLAMBDA``), every relevant mode resolved (``h |λ| <= RK4_ACCURATE_HLAMBDA``), at least 2."""
    lam_all = np.abs(dynamics.eigenvalues)
    lam_rel = np.abs(dynamics.eigenvalues[dynamics.relevant & ~dynamics.integrating])
    need_stable = math.ceil(dt * float(lam_all.max(initial=0.0)) / RK4_STABLE_HLAMBDA)
    need_accurate = math.ceil(dt * float(lam_rel.max(initial=0.0)) / RK4_ACCURATE_HLAMBDA)
    return max(2, need_stable, need_accurate)


def _bound_work(values: dict, sources: dict, dt: float, n_states: int, time_unit: str) -> str | None:
    """Cut plant-derived windows to :data:`MAX_STATE_STEPS_PER_WINDOW` state-steps; what was cut, or None."""
    limit = max(400, MAX_STATE_STEPS_PER_WINDOW // max(n_states, 1)) * dt
    cut = []
    for name in ("probe_horizon", "settling_max_horizon", "settling_initial_horizon"):
        if sources.get(name) == "plant" and values[name] > limit:
            cut.append(f"{name} {values[name]:.4g} -> {limit:.4g} {time_unit}")
            values[name] = limit
            sources[name] = "plant, bounded"
    if not cut:
        return None
    return (f"at most {MAX_STATE_STEPS_PER_WINDOW:,} state-steps per window ({n_states} states, control interval "
            f"{dt:.4g} {time_unit}: {int(round(limit / dt)):,} intervals): {'; '.join(cut)}. A longer window needs a "
            f"longer control interval ({override_hint('dt_control')}) or an explicit "
            f"{override_hint('settling_max_horizon')}.")


def linear_gain_matrices(dynamics: LinearDynamics) -> dict:
    """Gains for pairing and feedforward from the linearization (see ``StrategyContext.linear_gains``).

    Steady-state gains when ``A`` is non-singular; for integrating plants the exact step gains at
    ``horizon = 4 ×`` the slowest self-regulating relevant time constant (their responses have
    settled to 2 % there while the integrators keep ramping), or ``1 ×`` the integrating time for
    a plant of integrators only.
    """
    lin = dynamics.linear
    if dynamics.G0_u is not None and dynamics.G0_d is not None:
        G_u, G_d, method, horizon = dynamics.G0_u, dynamics.G0_d, "steady_state", None
    else:
        stable_times = dynamics._times(dynamics.relevant)
        horizon = 4.0 * float(stable_times.max()) if stable_times.size else dynamics.integrating_time
        G_u, G_d, method = lin.step_gain(horizon, inputs="mv"), lin.step_gain(horizon, inputs="disturbance"), "finite_horizon"
    return {"G_u": np.asarray(G_u, float), "G_d": np.asarray(G_d, float), "method": method, "horizon_s": horizon,
            "open_loop_unstable": dynamics.open_loop_unstable,
            "eigenvalues": [[float(v.real), float(v.imag)] for v in dynamics.eigenvalues]}

