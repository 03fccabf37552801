"""Stability and robustness of a decentralized PI (or PID) controller on the linearized plant.

Given the linearization of the normalized plant at its nominal point (:class:`LinearModel`, from
:func:`autoctl.analysis.linear.linearize`) and the PI gains of each loop, this module computes
(python-control builds the systems, the interconnections and the discretization; crossovers come
from the exact frequency response, see :func:`autoctl.analysis.crossovers.single_loop_margins` for why):

* the closed-loop eigenvalues with every loop closed (plant states plus one integrator per loop);
* loop-at-a-time gain and phase margins: loop ``i`` broken at its MV with all other loops closed;
* the peak sensitivity ``Ms = max |1 / (1 + L_i)|`` of each such loop, the MIMO output-sensitivity
  peak ``max sigma_max((I + P K)^-1)`` and the MIMO (balanced) disk margin at the plant input;
* a plain verdict against :class:`MarginRequirements` (defaults PM >= 30 deg, GM >= 2, Ms <= 2).

The controller is the one the engine runs: each loop's law from :mod:`autoctl.controller.laws`
(its ``error_feedback``, assembled by ``decentralized_feedback``), in normalized units::

    e = r_n[cv] - y_n[cv],   u_n[mv] = u_ff + sign * (Kp * e + Ki * I),   dI/dt = e

A PID loop (``kd > 0``) adds the filtered derivative on the measurement,
``- sign * Kd s / (Tf s + 1) y`` (discrete: its zero-order-hold equivalent, as the engine runs it).
With ``r = 0`` that is ``+ sign * Kd s / (Tf s + 1) e``, so for eigenvalues and margins (which do
not depend on where the set-point enters) the derivative acts on ``e`` here.

With a static decoupler ``D`` (:mod:`autoctl.controller.decoupler`; ``decoupler=``, the plant-input
map ``M`` of :meth:`~autoctl.controller.spec.ControllerSpec.input_mixing`) the MIMO controller is
``M K``: the eigenvalues are those of ``P M K``; loop ``i``'s margins are read with the loop broken
at its own output ``v_i`` (the decoupler's input), the other loops closed, i.e. on the decoupled
plant ``P M``; the output-sensitivity peak is that of ``P M K`` and the disk margin is read at the
plant input, of ``M K P``.

Feedforward acts on set-points and measured disturbances only, so it does not move a closed-loop
eigenvalue and is left out; so are actuator limits and anti-windup (small-signal analysis).

Two domains:
    ``sample_time_s=None`` analyses the continuous-time loop (textbook figures). With a sample
    time it analyses the loop the engine actually runs: the plant discretized with a zero-order
    hold, the integrator ``I[k+1] = I[k] + dt e[k]`` and, for a plant with direct feedthrough,
    the one-interval measurement delay of the engine (``y[k] = h(x[k], u[k-1])``). A loop that is
    stable in continuous time can lose its margins to the sample-and-hold; the discrete figures
    show that. Frequencies are in rad per model time unit either way.

Public API (also used by design goals that need margins; everything returns typed results):
    :class:`MarginRequirements`, :class:`RobustnessResult`, :func:`analyze_robustness`,
    :func:`loop_systems`, and :class:`MarginCheck` (screen tuning candidates of a spec); re-exported
    from their homes: :class:`PILoop` and :func:`pi_loops_from_spec` (:mod:`.spec_loops`, a spec's
    loops as analysis inputs) and :class:`LoopMargins` (:mod:`.crossovers`, one loop's crossovers).

Example (a first-order-plus-integrator plant ``1 / (s (s + 1))`` under P control, whose phase
margin is the textbook 51.8 deg at ``Kp = 1``):

    >>> import numpy as np
    >>> from autoctl.analysis.linear import LinearModel
    >>> lin = LinearModel(A=np.array([[0.0, 1.0], [0.0, -1.0]]), B=np.array([[0.0], [1.0]]),
    ...                   Bd=np.zeros((2, 0)), C=np.array([[1.0, 0.0]]), D=np.zeros((1, 1)),
    ...                   Dd=np.zeros((1, 0)))
    >>> res = analyze_robustness(lin, [PILoop(cv_index=0, mv_index=0, sign=1, kp=1.0, ki=0.0)])
    >>> res.stable, round(res.loops[0].phase_margin_deg, 1)
    (True, 51.8)
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np

from ..controller.laws import decentralized_feedback
from ..errors import UserInputError
from .fixed_modes import judged_eigenvalues, mode_census
from .crossovers import LoopMargins, disk_to_gain_phase, frequency_response, single_loop_margins
from .linear import LinearModel
from .spec_loops import PILoop, pi_loops_from_spec, spec_input_mixing

__all__ = [
    "LoopMargins", "MarginCheck", "MarginRequirements", "PILoop", "RobustnessResult", "analyze_robustness", "loop_systems",
    "pi_loops_from_spec", "pid_loop_score", "spec_input_mixing",
]

#: Points of the frequency grid used for sensitivity peaks and disk margins.
N_FREQUENCIES = 600

@dataclass(frozen=True)
class MarginRequirements:
    """Minimum robustness a design must keep (each settable).

    Attributes:
        min_phase_margin_deg: every loop's phase margin, with the other loops closed, at least this.
        min_gain_margin: every loop's gain-margin factor at least this (see :class:`LoopMargins`).
        max_sensitivity_peak: every loop's peak sensitivity ``Ms`` at most this.
    """

    min_phase_margin_deg: float = 30.0
    min_gain_margin: float = 2.0
    max_sensitivity_peak: float = 2.0

    def __post_init__(self) -> None:
        # A phase margin above 90 deg or a gain margin / Ms below 1 cannot be asked of any loop.
        checks = (("min_phase_margin_deg", 0.0, 90.0), ("min_gain_margin", 1.0, math.inf),
                  ("max_sensitivity_peak", 1.0, math.inf))
        for name, low, high in checks:
            value = getattr(self, name)
            number = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
            if not number or not low <= value <= high:
                raise UserInputError(f"MarginRequirements.{name}", f"must be a finite number in [{low}, {high}], "
                                     f"got {value!r}.")


@dataclass(frozen=True)
class RobustnessResult:
    """Stability and margins of one controller on the linearized plant (see module docstring).

    Attributes:
        domain: ``"continuous"`` or ``"discrete"``.
        sample_time_s: the control interval of the discrete analysis (model time unit), or None.
        eigenvalues: closed-loop eigenvalues (discrete: in the z-plane).
        stable: all eigenvalues strictly inside the stability region.
        slowest_rate: largest real part of the eigenvalues as continuous rates (discrete:
            ``log|z| / dt``), 1 / time unit; negative when stable.
        loops: one :class:`LoopMargins` per loop, in the order given.
        mimo_sensitivity_peak: ``max_w sigma_max((I + P K)^-1)`` at the plant output (NaN: not computed).
        disk_margin: balanced MIMO disk margin at the plant input (python-control ``disk_margins``).
        disk_gain_margin: the gain factor (not dB) that disk margin guarantees in all loops at once.
        disk_phase_margin_deg: the phase that disk margin guarantees in all loops at once.
        requirements: what the verdict checks.
        violations: one sentence per unmet requirement (empty when all are met).
        verdict: a plain one-line summary.
    """

    domain: Literal["continuous", "discrete"]
    sample_time_s: float | None
    eigenvalues: tuple[complex, ...]
    stable: bool
    slowest_rate: float
    loops: tuple[LoopMargins, ...]
    mimo_sensitivity_peak: float
    disk_margin: float
    disk_gain_margin: float
    disk_phase_margin_deg: float
    requirements: MarginRequirements = field(default_factory=MarginRequirements)
    violations: tuple[str, ...] = ()
    verdict: str = ""

    @property
    def meets_requirements(self) -> bool:
        """Closed-loop stable and every loop within the requirements."""
        return self.stable and not self.violations

    @property
    def min_phase_margin_deg(self) -> float:
        return min((lm.phase_margin_deg for lm in self.loops), default=math.inf)

    @property
    def min_gain_margin(self) -> float:
        return min((lm.gain_margin for lm in self.loops), default=math.inf)

    @property
    def max_sensitivity_peak(self) -> float:
        return max((lm.sensitivity_peak for lm in self.loops), default=1.0)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: complex eigenvalues as ``[re, im]``, infinities as None (= no crossover)."""
        out = asdict(self)
        out["eigenvalues"] = [[float(e.real), float(e.imag)] for e in self.eigenvalues]
        out["meets_requirements"] = self.meets_requirements
        out["min_phase_margin_deg"] = self.min_phase_margin_deg
        out["min_gain_margin"] = self.min_gain_margin
        out["max_sensitivity_peak"] = self.max_sensitivity_peak
        return _finite_or_none(out)


def _finite_or_none(value):
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def pid_loop_score(linear: LinearModel, cv_index: int, mv_index: int, sample_time_s: float | None):
    """``score(sign, kp, ki, kd, tf) -> (stable, phase margin deg)`` of one PID loop alone on the plant.

    What :func:`autoctl.controller.structure.pid_loop_gains` ranks its candidates by (the other
    loops open; the design's own margin check sees them all closed).
    """
    def score(sign: int, kp: float, ki: float, kd: float, tf: float) -> tuple[bool, float]:
        loop = PILoop(cv_index=cv_index, mv_index=mv_index, sign=sign, kp=kp, ki=ki, kd=kd, derivative_filter_s=tf)
        result = analyze_robustness(linear, [loop], sample_time_s=sample_time_s, mimo=False)
        return result.stable, float(result.loops[0].phase_margin_deg)

    return score


def _check_loops(linear: LinearModel, loops: Sequence[PILoop]) -> None:
    n_cv, n_mv = linear.C.shape[0], linear.B.shape[1]
    if not loops:
        raise UserInputError("loops", "need at least one PILoop.")
    for i, lp in enumerate(loops):
        if not isinstance(lp, PILoop):
            raise UserInputError(f"loops[{i}]", f"must be a PILoop, got {type(lp).__name__}.")
        if not 0 <= lp.cv_index < n_cv:
            raise UserInputError(f"loops[{i}].cv_index", f"{lp.cv_index} is not a CV row (0..{n_cv - 1}).")
        if not 0 <= lp.mv_index < n_mv:
            raise UserInputError(f"loops[{i}].mv_index", f"{lp.mv_index} is not an MV column (0..{n_mv - 1}).")
    for attr in ("cv_index", "mv_index"):
        used = [getattr(lp, attr) for lp in loops]
        if len(set(used)) != len(used):
            raise UserInputError("loops", f"two loops share a {attr.split('_')[0].upper()}; pairing must be one-to-one.")


def loop_systems(linear: LinearModel, loops: Sequence[PILoop], *, sample_time_s: float | None = None,
                 decoupler: np.ndarray | None = None, plant=None):
    """The plant ``P`` (CVs x MVs) and the controller ``K`` (MVs x CVs, error in): decentralized, or
    ``M K`` with a decoupler's plant-input map ``M`` (``decoupler``, MVs x MVs). ``plant``: ``P`` for
    ``linear`` and ``sample_time_s`` when the caller keeps it (built here when None). Where a loop reads
    a secondary measurement (a cascade, :func:`measured_outputs`), ``P`` has the measurements' rows after
    the CVs' and ``K`` their columns (error ``-m``).

    Both are python-control ``StateSpace`` objects, continuous or (with ``sample_time_s``)
    discrete. ``K`` maps the error ``e = r - y`` to MV moves, loop signs included, so the loop
    is closed by negative feedback: ``control.feedback(P * K, I)`` is the set-point response.
    ``K`` is each loop's law (:mod:`autoctl.controller.laws`, ``error_feedback``) in its MV's row
    and its CV's column; integrator states only for loops with integral action (a P-only loop's
    integrator would be an unobservable pole at the stability boundary and spoil the eigenvalue
    census). ``plant``: ``P`` already built from ``linear`` and ``sample_time_s`` (:class:`MarginCheck`
    screens many gains on one plant; the discretization is about half the cost of a check).
    """
    import control

    _check_loops(linear, loops)
    n_cv, n_mv = linear.C.shape[0], linear.B.shape[1]
    if sample_time_s is not None:
        dt = float(sample_time_s)
        if not (math.isfinite(dt) and dt > 0):
            raise UserInputError("sample_time_s", f"must be a positive number, got {sample_time_s!r}.")
    names = measured_outputs(loops)
    k = decentralized_feedback([(lp.law, lp.gains, lp.cv_index, lp.mv_index) for lp in loops], n_cv, n_mv,
                               sample_time_s, minimal=True, measurement_names=names)
    linear = linear.measured() if names else linear
    C, D = (k.C, k.D) if decoupler is None else (np.asarray(decoupler, float) @ k.C, np.asarray(decoupler, float) @ k.D)
    K = control.ss(k.A, k.B, C, D) if sample_time_s is None else control.ss(k.A, k.B, C, D, float(sample_time_s))
    return (_plant_system(linear, sample_time_s) if plant is None else plant), K


def _no_census(linear: LinearModel):
    """A census with no fixed mode: every mode judged (the plant as it is)."""
    from .fixed_modes import ModeCensus

    return ModeCensus(fixed=(), minimal=linear)


def measured_outputs(loops: Sequence[PILoop]) -> tuple[str, ...]:
    """The secondary measurements ``loops`` read (the plant's, in order), or () where none does."""
    return next((lp.measurement_names for lp in loops if lp.measurement_names), ())


def _plant_system(linear: LinearModel, sample_time_s: float | None):
    """``P`` as :func:`loop_systems` builds it (ZOH and the feedthrough delay when sampled)."""
    import control

    if sample_time_s is None:
        return control.ss(linear.A, linear.B, linear.C, linear.D)
    dt = float(sample_time_s)
    n_cv, n_mv = linear.C.shape[0], linear.B.shape[1]
    Phi, Gam = linear.discretize(dt)
    P = control.ss(Phi, Gam, linear.C, np.zeros_like(linear.D), dt)
    if np.any(linear.D):
        # The engine measures y[k] = h(x[k], u[k-1]): feedthrough arrives one interval late.
        P = P + control.ss(np.zeros((n_mv, n_mv)), np.eye(n_mv), linear.D, np.zeros((n_cv, n_mv)), dt)
    return P


def _single_loop_controller(lp: PILoop, dt: float | None):
    """One loop's controller (1 x 1, error in): its law's minimal error feedback."""
    import control

    m = lp.law.error_feedback(lp.gains, dt, minimal=True)
    return control.ss(m.A, m.B, m.C, m.D) if dt is None else control.ss(m.A, m.B, m.C, m.D, dt)


def _continuous_rates(eig: np.ndarray, dt: float | None) -> np.ndarray:
    if dt is None:
        return eig.real
    with np.errstate(divide="ignore"):
        return np.log(np.abs(eig)) / dt


def _frequency_grid(P, K, loops: Sequence[PILoop], dt: float | None) -> np.ndarray:
    """Log-spaced frequencies (rad / time unit) wide enough to hold every crossover.

    The span covers the plant's modes, each PI zero ``Ki / Kp`` and each loop's high-frequency
    crossover estimate ``Kp |c_i B_j|`` (which is where an integrating loop crosses), four decades
    beyond either end; a sampled loop stops at its Nyquist frequency.
    """
    poles = np.atleast_1d(P.poles())
    rates = np.abs(_continuous_rates(poles, dt) + 1j * (np.angle(poles) / dt if dt else poles.imag))
    corners = list(rates[np.isfinite(rates) & (rates > 1e-12)])
    high_frequency_gain = np.asarray(P.C) @ np.asarray(P.B) if P.nstates else np.zeros((P.noutputs, P.ninputs))
    for lp in loops:
        if lp.kp > 0 and lp.ki > 0:
            corners.append(lp.ki / lp.kp)
        if dt is None:
            corners.append(lp.kp * abs(float(high_frequency_gain[lp.cv_index, lp.mv_index])))
        if lp.has_derivative:
            # The filter's corner, and where the filtered derivative's high-frequency gain crosses.
            tf = float(lp.derivative_filter_s)
            corners += [1.0 / tf, lp.kd / tf * abs(float(high_frequency_gain[lp.cv_index, lp.mv_index]))]
    corners = np.array([c for c in corners if np.isfinite(c) and c > 0] or [1.0])
    low, high = corners.min() / 1e4, corners.max() * 1e4
    if dt is not None:
        high = math.pi / dt * (1 - 1e-9)  # up to the Nyquist frequency
        low = min(low, high / 1e6)
    decades = math.log10(high / low)
    return np.logspace(math.log10(low), math.log10(high), int(min(max(N_FREQUENCIES, 150 * decades), 4000)))


def _violations(result_loops: Sequence[LoopMargins], stable: bool, slowest: float,
                req: MarginRequirements, dt: float | None) -> list[str]:
    out = []
    if not stable:
        out.append(f"closed loop unstable: eigenvalue with growth rate {slowest:+.3g} per time unit"
                   + (f" (sampled at {dt:g})" if dt else ""))
        return out
    for lm in result_loops:
        if lm.phase_margin_deg < req.min_phase_margin_deg:
            out.append(f"loop {lm.name}: phase margin {lm.phase_margin_deg:.1f} deg < {req.min_phase_margin_deg:g} deg")
        if lm.gain_margin < req.min_gain_margin:
            out.append(f"loop {lm.name}: gain margin {lm.gain_margin:.2f} < {req.min_gain_margin:g}")
        if lm.sensitivity_peak > req.max_sensitivity_peak:
            out.append(f"loop {lm.name}: Ms {lm.sensitivity_peak:.2f} > {req.max_sensitivity_peak:g}")
    return out


def analyze_robustness(
    linear: LinearModel,
    loops: Sequence[PILoop],
    *,
    sample_time_s: float | None = None,
    requirements: MarginRequirements = MarginRequirements(),
    mimo: bool = True,
    census=None,
    decoupler: np.ndarray | None = None,
    plant=None,
) -> RobustnessResult:
    """Closed-loop eigenvalues, loop-at-a-time margins, Ms, disk margin and a verdict.

    Args:
        linear: the normalized plant's linearization (``A, B, C, D``; disturbances are not used).
        loops: the PI loops; each CV and MV at most once. MVs without a loop stay at nominal.
        sample_time_s: analyse the sampled loop the engine runs (control interval, model time
            unit); None analyses the continuous-time loop.
        requirements: the minimum margins the verdict checks.
        mimo: also compute the MIMO sensitivity peak and disk margin (NaN when False); the
            verdict does not use them, so a screening check can skip them.
        census: the loops' :class:`~.fixed_modes.ModeCensus` (computed when None); modes the loops
            cannot act on are left out of the eigenvalues and the stability verdict, an unstable one
            makes the loop unstable. With a decoupler, the census of the decoupled plant.
        decoupler: a static decoupler's plant-input map ``M`` (MVs x MVs; module docstring), or None
            for a decentralized controller.
        plant: the plant system of :func:`loop_systems` for ``linear`` (the decoupled plant with a
            decoupler, reduced by ``census``) and ``sample_time_s``, when the caller keeps it
            (:class:`MarginCheck`); built here when None.

    Returns:
        a :class:`RobustnessResult`.
    """
    import control

    if not isinstance(requirements, MarginRequirements):
        raise UserInputError("requirements", f"must be a MarginRequirements, got {type(requirements).__name__}.")
    # Modes the loops cannot act on are eigenvalues of every closed loop: judged apart (analysis.fixed_modes).
    _check_loops(linear, loops)  # bad loops are refused before anything indexes with them
    # With a decoupler the loops are decentralized on the decoupled plant P M: everything below but the
    # input disk margin is read there.
    linear = linear.with_input_mixing(decoupler)
    if measured_outputs(loops):
        # A cascade reads a secondary measurement: judged on every mode (the census is one of CVs and MVs,
        # and its minimal part would drop the measurements' rows).
        census = _no_census(linear)
    census = census if census is not None else mode_census(linear, [(lp.cv_index, lp.mv_index) for lp in loops])
    linear = census.minimal if census.judged_apart else linear
    P, K = loop_systems(linear, loops, sample_time_s=sample_time_s, plant=plant)
    discrete = sample_time_s is not None
    n_cv, n_mv = P.noutputs, P.ninputs  # (n_cv: every output the loops read, a cascade's measurements too)

    closed = control.feedback(P * K, np.eye(n_cv))
    eig = np.atleast_1d(np.linalg.eigvals(closed.A)) if closed.nstates else np.zeros(0, complex)
    if census.judged_apart:
        eig = judged_eigenvalues(eig, census, sample_time_s)
    rates = _continuous_rates(eig, sample_time_s)
    slowest = float(rates.max()) if eig.size else -math.inf
    # Asymptotic stability; a mode on the boundary (an unpaired integrating state) is not stable.
    tolerance = 1e-10 * max(1.0, float(np.max(np.abs(rates[np.isfinite(rates)]), initial=0.0)))
    stable = bool(slowest < -tolerance) and not census.unstable
    omega = _frequency_grid(P, K, loops, sample_time_s)
    margins = []
    for i, lp in enumerate(loops):
        K_others = control.ss(K.A, K.B, K.C.copy(), K.D.copy(), K.dt)
        # Zero loop i's row of the controller: the other loops stay closed around the plant.
        K_others.C[lp.mv_index, :] = 0.0
        K_others.D[lp.mv_index, :] = 0.0
        P_others = control.feedback(P, K_others)  # y from u with the other loops closed
        # The loop's own outputs: its CV and, for a cascade, its secondary measurement (broken at the MV).
        rows = [lp.cv_index] + [linear.C.shape[0] + lp.measurement_names.index(m) for m in lp.law.measurement_inputs]
        Pii = P_others[rows, lp.mv_index] if len(rows) > 1 else P_others[lp.cv_index, lp.mv_index]
        L = _single_loop_controller(lp, sample_time_s) * Pii
        margins.append(single_loop_margins(L, lp.name or f"loop {i}", discrete, omega))

    S_peak, dm = math.nan, math.nan
    if mimo:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            P_w, K_w = frequency_response(P, omega), frequency_response(K, omega)
        L_out, L_in = P_w @ K_w, K_w @ P_w
        S_out = np.linalg.inv(np.eye(n_cv) + L_out)  # n_w x n_cv x n_cv
        S_peak = max(1.0, float(np.linalg.svd(S_out, compute_uv=False)[:, 0].max()))
        # Balanced disk margin (skew 0, Seiler et al. 2020): alpha = 1 / max_w sigma_max(S_in - I / 2).
        S_in = np.linalg.inv(np.eye(n_mv) + L_in)
        if decoupler is not None:  # at the plant input: (I + M K P M^-1)^-1 = M S_v M^-1
            M = np.asarray(decoupler, float)
            S_in = M @ S_in @ np.linalg.inv(M)
        peak = float(np.linalg.svd(S_in - 0.5 * np.eye(n_mv), compute_uv=False)[:, 0].max())
        dm = 1.0 / peak if peak > 0 else math.inf
    disk_gain, disk_phase = disk_to_gain_phase(dm)

    violations = _violations(margins, stable, slowest, requirements, sample_time_s)
    if census.unstable:
        violations = [census.refusal().rstrip(".")] + violations
    if not stable:
        verdict = f"UNSTABLE: {violations[0]}."
    elif violations:
        verdict = "stable, but below the minimum margins: " + "; ".join(violations) + "."
    else:
        verdict = (f"stable, margins met: PM >= {min(m.phase_margin_deg for m in margins):.1f} deg, "
                   f"GM >= {min(m.gain_margin for m in margins):.2f}, Ms <= {max(m.sensitivity_peak for m in margins):.2f}.")
    return RobustnessResult(
        domain="discrete" if discrete else "continuous", sample_time_s=sample_time_s,
        eigenvalues=tuple(complex(e) for e in eig), stable=stable, slowest_rate=slowest, loops=tuple(margins),
        mimo_sensitivity_peak=S_peak, disk_margin=dm, disk_gain_margin=disk_gain, disk_phase_margin_deg=disk_phase,
        requirements=requirements, violations=tuple(violations), verdict=verdict,
    )


class MarginCheck:
    """Screens tuning candidates of one controller spec against minimum margins.

    ``check(theta)`` runs :func:`analyze_robustness` (loop figures only, no MIMO peak) on the
    spec's loops at ``theta`` and returns the result; ``failure_reason(theta)`` is None for a
    candidate that is closed-loop stable with every margin met, and otherwise a sentence that
    an evaluation record can carry, so a fragile candidate is penalized like a failed run.

    Args:
        linear: the normalized plant's linearization.
        spec: the :class:`~autoctl.controller.spec.ControllerSpec`.
        plant: its :class:`~autoctl.plant.contract.PlantContract`.
        sample_time_s: the engine's control interval (analyse the sampled loop), or None.
        requirements: the minimum margins.
    """

    def __init__(self, linear: LinearModel, spec, plant, *, sample_time_s: float | None = None,
                 requirements: MarginRequirements = MarginRequirements()) -> None:
        # A decoupled spec's loops are screened on the decoupled plant (the module docstring).
        if not isinstance(requirements, MarginRequirements):
            raise UserInputError("requirements", f"must be a MarginRequirements, got {type(requirements).__name__}.")
        self.linear, self.spec, self.plant = linear, spec, plant
        self.decoupler = spec_input_mixing(spec, plant)
        self.sample_time_s, self.requirements = sample_time_s, requirements
        self._cache: dict[bytes, RobustnessResult] = {}
        self._census = None  # the loops' fixed modes do not depend on theta: computed once
        self._plant = None  # nor does the (sampled) plant system: built once, about half the cost of a check

    def check(self, theta: Sequence[float]) -> RobustnessResult:
        theta_arr = np.asarray(theta, float).reshape(-1)
        key = theta_arr.tobytes()
        if key not in self._cache:
            loops = pi_loops_from_spec(self.spec, self.plant, theta_arr)
            if self._census is None:
                decoupled = self.linear.with_input_mixing(self.decoupler)
                if measured_outputs(loops):  # a cascade: every mode, the measurements' rows too
                    self._census = _no_census(decoupled)
                    self._plant = _plant_system(decoupled.measured(), self.sample_time_s)
                else:
                    self._census = mode_census(decoupled, [(lp.cv_index, lp.mv_index) for lp in loops])
                    reduced = self._census.minimal if self._census.judged_apart else decoupled
                    self._plant = _plant_system(reduced, self.sample_time_s)
            self._cache[key] = analyze_robustness(
                self.linear, loops, sample_time_s=self.sample_time_s, requirements=self.requirements, mimo=False,
                census=self._census, decoupler=self.decoupler, plant=self._plant)
        return self._cache[key]

    def failure_reason(self, theta: Sequence[float]) -> str | None:
        result = self.check(theta)
        if result.meets_requirements:
            return None
        return "fragile: " + "; ".join(result.violations)
