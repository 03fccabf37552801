"""Can a PI meet one loop's targets on the linearization, or does it take a PID?

The structure choice of a design with goals (:mod:`autoctl.goals.design_stage`) asks this per loop
before any simulation: each candidate controller is closed around the loop's own channel (the other
loops open), sampled as the engine runs it (zero-order hold, the integrator ``I[k+1] = I[k] + Δt e[k]``,
the derivative on the measurement through the ZOH filter of :mod:`autoctl.controller.laws.pid`), and its
set-point step response is measured against the set-point: settling time in the band, rise time
(10 % to 90 %), overshoot. Candidates that meet the time-domain targets then get their phase and gain
margins from :func:`autoctl.analysis.robustness.analyze_robustness`, the same figures the goal
verdicts use (for a PID, the worse of the sampled and the continuous reading).

Candidates (normalized coordinates, the model's time unit):

* PI: the rules of :mod:`.pi_rules` on the channel's low-order fit, ``τc`` from the settling target
  times :data:`TAU_C_FACTORS`, and the integral time of the rule times :data:`TI_FACTORS`;
* PID on a second-order channel ``(b1 s + b0) / (s^2 + a1 s + a0)`` (placement first where the pair
  is lightly damped, IMC first otherwise): where it is stable, the IMC
  (pole-cancelling) PID ``Kp = a1 / (b0 τc)``, ``Ki = a0 / (b0 τc)``, ``Kd = 1 / (b0 τc)`` whose loop is
  ``1 / (τc s)`` (real or complex poles alike: it is how a lightly damped pair is damped), ``τc`` from
  the settling target times :data:`TAU_C_FACTORS`; then pole placement
  (:func:`autoctl.controller.structure.placement_gains`) at a triple pole ``-w`` for
  :data:`PLACEMENT_SPEEDS` around the settling target (the only rule for an unstable pair);
* PID on a stable channel of higher order: SIMC PID on its half-rule second-order fit
  (:func:`.pid_rules.simc_pid`);
* the IMC PID with the derivative on the error (set-point weight ``c = 1``) and a filter ``Tf`` of
  :data:`IMC_FILTER_RATIOS` times ``τc``; the placement with the derivative on the measurement
  (``c = 0``) and the proportional weights ``b`` of :data:`PLACEMENT_WEIGHTS_B`; SIMC PID with
  ``b = 1``, ``c = 0``;
* other filters ``Tf = Td / N`` for :data:`FILTER_NS`; no filter below half a control interval (a
  faster filter only amplifies the sampled measurement's steps).

This is a prediction on the linear channel, not a guarantee: interaction with the other loops and
actuator limits are what the constrained tuner then sees on the one simulation path.

Public API: :class:`LoopTargets`, :class:`Candidate`, :func:`measure_candidate`,
:func:`pi_candidates`, :func:`pid_candidates`, :func:`first_meeting`, :func:`refined_meeting` (a local
search from the nearest candidate where none meets), :func:`target_violation`, :func:`lightly_damped_pair`,
:func:`least_damped_light_pair`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..controller.laws import ControlLaw, PIDLaw, PILaw
from .linear import LinearModel
from .pi_rules import channel_poles_zeros, fit_channel, goal_tau_c, rule_gains
from .pid_rules import simc_pid, stable_sopdt_fit

#: Multiples of the goal's closed-loop time constant tried for PI (nearest first).
TAU_C_FACTORS = (1.0, 0.7, 1.4, 0.5, 2.0, 0.35, 2.8, 0.25)
#: Multiples of the rule's integral time tried for PI.
TI_FACTORS = (1.0, 2.0, 0.5)
#: Triple-pole speeds for PID placement, as multiples of ``SETTLING_W / target settling time``.
PLACEMENT_SPEEDS = (1.0, 1.4, 0.7, 2.0, 2.8)
#: Triple-pole 2 % settling time is about 8.4 / w.
SETTLING_W = 8.4
#: Derivative filter ratios ``N = Td / Tf``.
FILTER_NS = (10.0, 5.0, 20.0)
#: The IMC PID's filter ``Tf`` as a fraction of its ``τc`` (loop damping 1, 0.7, 1.4 for 1/4, 1/2, 1/8).
IMC_FILTER_RATIOS = (0.25, 0.5, 0.125)
#: Proportional set-point weights ``b`` tried with the placement rule.
PLACEMENT_WEIGHTS_B = (1.0, 0.5, 0.0)
#: A complex pole pair with damping below this is "lightly damped" (a resonance PI cannot damp).
LIGHT_DAMPING = 0.2
#: Step-response window, as a multiple of the settling target (or of the slowest channel time).
HORIZON_FACTOR = 4.0


@dataclass(frozen=True)
class LoopTargets:
    """What one loop must achieve (model time unit; percentages of the step); ``None``: not asked."""

    settling_time_max: float | None = None
    settling_time_min: float | None = None
    settling_band_percent: float = 2.0
    rise_time_max: float | None = None
    overshoot_max_percent: float | None = None
    phase_margin_min_deg: float | None = None
    gain_margin_min_db: float | None = None
    sensitivity_peak_max: float | None = None

    @property
    def is_empty(self) -> bool:
        return all(getattr(self, name) is None for name in (
            "settling_time_max", "settling_time_min", "rise_time_max", "overshoot_max_percent",
            "phase_margin_min_deg", "gain_margin_min_db", "sensitivity_peak_max"))

    @property
    def settling_target(self) -> float | None:
        lo, hi = self.settling_time_min, self.settling_time_max
        if lo and hi:
            return math.sqrt(lo * hi)
        return 2.0 / 3.0 * hi if hi else (1.5 * lo if lo else None)


@dataclass
class Candidate:
    """One controller for the loop and, once measured, its figures."""

    structure: str  # "pi" | "pid"
    sign: int
    kp: float
    ki: float
    kd: float = 0.0
    derivative_filter_s: float | None = None
    setpoint_weight_b: float = 1.0  # ISA set-point weights (controller.spec): proportional
    setpoint_weight_c: float = 0.0  # and derivative (0: on the measurement)
    origin: str = ""
    figures: dict = field(default_factory=dict)
    missed: list = field(default_factory=list)  # target names not met ([] once met)

    @property
    def meets(self) -> bool:
        return bool(self.figures) and not self.missed

    @property
    def law(self) -> ControlLaw:
        """The candidate's law (:mod:`autoctl.controller.laws`): PID where ``kd > 0``, else PI."""
        if self.kd > 0:
            return PIDLaw(self.sign, self.derivative_filter_s, self.setpoint_weight_b, self.setpoint_weight_c)
        return PILaw(self.sign)

    @property
    def gains(self) -> dict[str, float]:
        gains = {"kp": self.kp, "ki": self.ki}
        return {**gains, "kd": self.kd} if self.kd > 0 else gains

    def describe(self, time_unit: str) -> str:
        f = self.figures
        if not f.get("stable", False):
            return f"{self.structure.upper()} ({self.origin}): unstable"
        parts = [f"Ts {f['settling_time']:.3g} {time_unit}", f"overshoot {f['overshoot_percent']:.3g} %"]
        if "phase_margin_deg" in f:
            parts.append(f"PM {f['phase_margin_deg']:.3g} deg")
        return f"{self.structure.upper()} ({self.origin}): " + ", ".join(parts)


def _channel_system(lin: LinearModel, i: int, j: int, dt: float):
    """ZOH discretization of the channel from MV ``j`` to CV ``i``: ``(Ad, bd, c)``."""
    single = LinearModel(lin.A, lin.B[:, [j]], lin.Bd, lin.C[[i], :], lin.D[[i]][:, [j]], lin.Dd[[i], :])
    Ad, bd = single.discretize(dt)
    return Ad, bd[:, 0], np.asarray(lin.C, float)[i, :]


def _step_figures(system, cand: Candidate, dt: float, horizon: float, band_percent: float) -> dict:
    """The sampled closed loop's set-point step (r = 1), as the engine's law computes it."""
    Ad, bd, c = system
    n = Ad.shape[0]
    # The candidate's law with inputs [r, y]: z+ = A z + B [r; y], u = C z + D [r; y], y = c x.
    law = cand.law.matrices(cand.gains, dt)
    size = n + law.A.shape[0]
    M, N = np.zeros((size, size)), np.zeros(size)
    M[:n, :n] = Ad + np.outer(bd, law.D[0, 1] * c)
    M[:n, n:] = np.outer(bd, law.C[0])
    N[:n] = bd * law.D[0, 0]
    M[n:, :n] = np.outer(law.B[:, 1], c)
    M[n:, n:] = law.A
    N[n:] = law.B[:, 0]
    radius = float(np.max(np.abs(np.linalg.eigvals(M))))
    if not radius < 1.0 - 1e-9:
        return {"stable": False, "spectral_radius": radius}
    steps = max(int(math.ceil(horizon / dt)), 10)
    z, y = np.zeros(size), np.empty(steps + 1)
    for k in range(steps + 1):
        y[k] = c @ z[:n]
        z = M @ z + N
    t = np.arange(steps + 1) * dt
    outside = np.nonzero(np.abs(y - 1.0) > band_percent / 100.0)[0]
    settled = outside.size == 0 or outside[-1] < steps
    settling = (0.0 if outside.size == 0 else float(t[outside[-1] + 1])) if settled else math.inf
    reach = [np.nonzero(y >= level)[0] for level in (0.1, 0.9)]
    rise = float(t[reach[1][0]] - t[reach[0][0]]) if reach[1].size else math.inf
    return {"stable": True, "spectral_radius": radius, "settling_time": settling, "rise_time": rise,
            "overshoot_percent": max(0.0, float(np.max(y)) - 1.0) * 100.0}


def _time_missed(fig: dict, targets: LoopTargets) -> list[str]:
    if not fig.get("stable"):
        return ["stability"]
    checks = {"settling_time_max": (targets.settling_time_max, fig["settling_time"], "max"),
              "settling_time_min": (targets.settling_time_min, fig["settling_time"], "min"),
              "rise_time_max": (targets.rise_time_max, fig["rise_time"], "max"),
              "overshoot_max_percent": (targets.overshoot_max_percent, fig["overshoot_percent"], "max")}
    return [name for name, (bound, value, kind) in checks.items()
            if bound is not None and (value > bound if kind == "max" else value < bound)]


def measure_candidate(lin: LinearModel, i: int, j: int, dt: float, cand: Candidate, targets: LoopTargets,
                      *, horizon: float, system=None, margins: str = "when_timely") -> Candidate:
    """Fill ``cand.figures`` and ``cand.missed``; the margins only when the time-domain targets are met
    (``margins="when_timely"``, what ranking the rules' candidates needs) or always (``"always"``, what
    the local search of :func:`refined_meeting` needs to tell near from far)."""
    system = system if system is not None else _channel_system(lin, i, j, dt)
    cand.figures = _step_figures(system, cand, dt, horizon, targets.settling_band_percent)
    cand.missed = _time_missed(cand.figures, targets)
    if not cand.missed or (margins == "always" and "stability" not in cand.missed):
        _measure_margins(lin, i, j, dt, cand, targets)
    return cand


def _measure_margins(lin: LinearModel, i: int, j: int, dt: float, cand: Candidate, targets: LoopTargets) -> None:
    """Add the margins to a candidate whose step was measured (where ``targets`` ask for margins)."""
    from .robustness import PILoop, analyze_robustness

    if all(v is None for v in (targets.phase_margin_min_deg, targets.gain_margin_min_db,
                               targets.sensitivity_peak_max)):
        return
    loop = PILoop(cv_index=i, mv_index=j, sign=cand.sign, kp=cand.kp, ki=cand.ki, kd=cand.kd,
                  derivative_filter_s=cand.derivative_filter_s if cand.kd > 0 else None)
    # A PID is read sampled and as its continuous design, the worse of the two counting (as the goal
    # verdicts of autoctl.goals.frequency_domain do).
    readings = [analyze_robustness(lin, [loop], sample_time_s=step, mimo=False)
                for step in ((dt, None) if cand.kd > 0 else (dt,))]
    pm = min(float(r.loops[0].phase_margin_deg) for r in readings)
    gm_db = min(20 * math.log10(r.loops[0].gain_margin) if math.isfinite(r.loops[0].gain_margin) else math.inf
                for r in readings)
    ms = max(float(r.loops[0].sensitivity_peak) for r in readings)
    cand.figures.update(phase_margin_deg=pm, gain_margin_db=gm_db, sensitivity_peak=ms)
    if not all(r.stable for r in readings):
        cand.missed.append("stability")
    for name, bound, value, kind in (("phase_margin_min_deg", targets.phase_margin_min_deg, pm, "min"),
                                     ("gain_margin_min_db", targets.gain_margin_min_db, gm_db, "min"),
                                     ("sensitivity_peak_max", targets.sensitivity_peak_max, ms, "max")):
        if bound is not None and (value > bound if kind == "max" else value < bound):
            cand.missed.append(name)


def pi_candidates(lin: LinearModel, i: int, j: int, dt: float, targets: LoopTargets) -> list[Candidate]:
    """PI candidates from the rules (module doc), nearest to the settling target first."""
    model = fit_channel(lin, i, j, dt=dt)
    if model.gain == 0 or not math.isfinite(model.gain):
        return []
    base = goal_tau_c(model, dt, (targets.settling_time_min, targets.settling_time_max))
    out = []
    for factor in TAU_C_FACTORS:
        kp, ki = rule_gains(model, base * factor)
        for ti_factor in TI_FACTORS:
            out.append(Candidate("pi", model.sign, kp, ki / ti_factor,
                                 origin=f"{model.kind} rule, tau_c {base * factor:.3g}, Ti x {ti_factor:g}"))
    return out


def _third_order_placements(lin: LinearModel, i: int, j: int, filtered) -> list[Candidate]:
    """Placement of an unstable third-order channel whole (an unstable pole and two lags, an unstable
    pair and a lag): :func:`autoctl.controller.structure.third_order_placement_gains` at the speeds
    :data:`~autoctl.controller.structure.THIRD_ORDER_SPEED_FRACTIONS` of ``a2 / 3``."""
    from ..controller.structure import (THIRD_ORDER_SPEED_FRACTIONS, third_order_channel,
                                        third_order_pid_condition, third_order_placement_gains)

    model = third_order_channel(lin, i, j)
    if model is None or third_order_pid_condition(model) is not None:
        return []
    out = []
    for fraction in THIRD_ORDER_SPEED_FRACTIONS:
        w = fraction * model[1] / 3.0
        kp, ki, kd = third_order_placement_gains(*model, w)
        signs = {int(np.sign(v)) for v in (kp, ki, kd)}
        if len(signs) != 1 or 0 in signs or not all(map(math.isfinite, (kp, ki, kd))):
            continue
        sign = signs.pop()
        for b in PLACEMENT_WEIGHTS_B:
            for n in FILTER_NS:
                out.append(Candidate("pid", sign, abs(kp), abs(ki), abs(kd), filtered(abs(kp), abs(kd), n),
                                     setpoint_weight_b=b,
                                     origin=f"third-order placement at (s + {w:.3g})^3 (s + a2 - 3w), N {n:g}, b {b:g}"))
    return out


def pid_candidates(lin: LinearModel, i: int, j: int, dt: float, targets: LoopTargets) -> list[Candidate]:
    """PID candidates: placement on a second-order channel, else SIMC PID on a stable channel, else
    the whole third-order channel placed (an unstable channel with lags)."""
    from ..controller.structure import placement_gains, second_order_channel

    out = []
    model = second_order_channel(lin, i, j)
    poles, _, _ = channel_poles_zeros(lin, i, j)
    target = targets.settling_target

    def filtered(kp, kd, n):
        return max(kd / kp / n, dt / 2)

    if model is not None:
        b1, b0, a1, a0 = model
        natural = math.sqrt(abs(a0)) if a0 else max(float(np.max(np.abs(poles), initial=0.0)), 1e-9)
        imc = []
        if a1 > 0 and a0 > 0 and b0 != 0 and (b1 == 0 or b1 / b0 > 0):  # stable, minimum phase: IMC
            tau_c0 = (target - dt / 2) / 3.9 if target else 1.0 / (2.0 * natural)
            for factor in TAU_C_FACTORS:
                tau_c = max(tau_c0 * factor, 2 * dt)
                kp, ki, kd = a1 / (abs(b0) * tau_c), a0 / (abs(b0) * tau_c), 1.0 / (abs(b0) * tau_c)
                for ratio in IMC_FILTER_RATIOS:
                    # The loop is 1 / (tau_c s (Tf s + 1)): Tf is a fraction of tau_c (Td / N can be far
                    # slower than the loop on a slow resonance). c = 1: the derivative acts on the error,
                    # so the set-point path keeps the cancellation (on the measurement, the plant's
                    # poles return in it).
                    imc.append(Candidate("pid", 1 if b0 > 0 else -1, kp, ki, kd, max(tau_c * ratio, dt / 2),
                                         setpoint_weight_c=1.0,
                                         origin=f"IMC PID, tau_c {tau_c:.3g}, Tf = tau_c x {ratio:g}"))
        w0 = SETTLING_W / target if target else 2.0 * natural
        for speed in PLACEMENT_SPEEDS:
            w = w0 * speed
            try:
                kp, ki, kd = placement_gains(*model, w)
            except np.linalg.LinAlgError:
                continue
            signs = {int(np.sign(v)) for v in (kp, ki, kd)}
            if len(signs) != 1 or 0 in signs or not all(map(math.isfinite, (kp, ki, kd))):
                continue
            sign = signs.pop()
            for b in PLACEMENT_WEIGHTS_B:
                for n in FILTER_NS:
                    # b < 1 takes the controller zeros (and their overshoot) out of the set-point path;
                    # b = 0 is I-PD, whose set-point response is the placed triple pole's alone.
                    out.append(Candidate("pid", sign, abs(kp), abs(ki), abs(kd), filtered(abs(kp), abs(kd), n),
                                         setpoint_weight_b=b,
                                         origin=f"placement at a triple pole -{w:.3g}, N {n:g}, b {b:g}"))
        # A lightly damped pair is better moved (placement) than cancelled (IMC): a cancelled resonance
        # still rings after a disturbance, and how well it cancels depends on the sampling.
        return out + imc if lightly_damped_pair(lin, i, j) is not None else imc + out
    fit = stable_sopdt_fit(lin, i, j, dt=dt)
    if fit is None:
        return out + _third_order_placements(lin, i, j, filtered)
    k, tau1, tau2, theta = fit
    base = max(theta, 4 * dt) if not target else max(theta, 4 * dt, (target - theta) / 3.9)
    for factor in TAU_C_FACTORS:
        for n in FILTER_NS:
            g = simc_pid(fit, base * factor, n)
            out.append(Candidate("pid", g["sign"], g["kp"], g["ki"], g["kd"], filtered(g["kp"], g["kd"], n),
                                 origin=f"SIMC PID, tau_c {base * factor:.3g}, N {n:g}"))
    return out


def horizon_for(lin: LinearModel, i: int, j: int, targets: LoopTargets, dt: float) -> float:
    """The step-response window: ``HORIZON_FACTOR`` x the settling bound, else 10 x the slowest
    channel time (a channel of pure integrators: 1000 control intervals, as :mod:`.pi_rules` does)."""
    bound = targets.settling_time_max or targets.settling_time_min
    if bound:
        return HORIZON_FACTOR * bound
    poles, _, _ = channel_poles_zeros(lin, i, j)
    finite = np.abs(poles[np.abs(poles) > 1e-9])
    return HORIZON_FACTOR * (10.0 / float(finite.min()) if finite.size else 1000.0 * dt)


def first_meeting(lin: LinearModel, i: int, j: int, dt: float, candidates, targets: LoopTargets):
    """``(the first candidate that meets every target or None, the candidates measured)``."""
    system = _channel_system(lin, i, j, dt)
    horizon = horizon_for(lin, i, j, targets, dt)
    measured = []
    for cand in candidates:
        measured.append(measure_candidate(lin, i, j, dt, cand, targets, horizon=horizon, system=system))
        if cand.meets:
            return cand, measured
    return None, measured


def least_damped_light_pair(poles) -> tuple[float, float] | None:
    """``(damping, natural frequency)`` of the least-damped complex pair among ``poles`` whose damping
    is below :data:`LIGHT_DAMPING`, or None."""
    pairs = [(float(-p.real / abs(p)), float(abs(p))) for p in np.asarray(poles, complex)
             if p.imag > 1e-12 * max(abs(p), 1.0)]
    light = [pz for pz in pairs if pz[0] < LIGHT_DAMPING]
    return min(light) if light else None


def lightly_damped_pair(lin: LinearModel, i: int, j: int) -> tuple[float, float] | None:
    """:func:`least_damped_light_pair` of the channel's poles (CV ``i``, MV ``j``)."""
    return least_damped_light_pair(channel_poles_zeros(lin, i, j)[0])


#: Evaluations of the local search :func:`refined_meeting` spends from its start, at most.
REFINE_EVALUATIONS = 150


class _Met(Exception):
    """Raised inside the local search to end it at the first candidate that meets every target."""


def target_violation(cand: Candidate, targets: LoopTargets) -> float:
    """How far a measured candidate is from meeting ``targets``: 0 when it meets them, else the sum of
    each missed target's relative shortfall (``inf`` for an unstable loop). Margins count only where
    they were measured (:func:`measure_candidate` with ``margins="always"``)."""
    f = cand.figures
    if not f.get("stable") or "stability" in cand.missed:
        return math.inf
    short = 0.0
    for bound, value, kind in ((targets.settling_time_max, f["settling_time"], "max"),
                               (targets.settling_time_min, f["settling_time"], "min"),
                               (targets.rise_time_max, f["rise_time"], "max"),
                               (targets.overshoot_max_percent, f["overshoot_percent"], "max"),
                               (targets.phase_margin_min_deg, f.get("phase_margin_deg"), "min"),
                               (targets.gain_margin_min_db, f.get("gain_margin_db"), "min"),
                               (targets.sensitivity_peak_max, f.get("sensitivity_peak"), "max")):
        if bound is None or value is None:
            continue
        scale = abs(bound) if bound != 0 else 1.0
        gap = value - bound if kind == "max" else bound - value
        short += max(0.0, gap / scale) if math.isfinite(gap) else math.inf
    return short


def refined_meeting(lin: LinearModel, i: int, j: int, dt: float, tried, targets: LoopTargets,
                    *, max_evaluations: int = REFINE_EVALUATIONS):
    """``(a candidate meeting every target or None, evaluations spent)``: a Nelder–Mead search on the
    log gains from the stable candidate of ``tried`` nearest to meeting (:func:`target_violation`),
    with its structure, sign, set-point weights and filter ratio ``Td / Tf`` kept. For when no rule's
    candidate meets the targets: the rules' gains are starting points, not the only choices."""
    from scipy.optimize import minimize

    system, horizon = _channel_system(lin, i, j, dt), horizon_for(lin, i, j, targets, dt)
    for cand in tried:  # the margins of every stable candidate, for the ranking (their steps are measured)
        if cand.figures.get("stable") and "phase_margin_deg" not in cand.figures:
            _measure_margins(lin, i, j, dt, cand, targets)
    ranked = sorted((c for c in tried if math.isfinite(target_violation(c, targets))),
                    key=lambda c: target_violation(c, targets))
    if not ranked:
        return None, 0
    start = ranked[0]
    ratio = (start.kd / start.kp) / start.derivative_filter_s if start.kd > 0 else None  # N = Td / Tf
    names = ("kp", "ki", "kd") if start.kd > 0 else ("kp", "ki")
    found: list[Candidate] = []

    def candidate(log_gains) -> Candidate:
        gains = dict(zip(names, np.exp(log_gains)))
        tf = None if ratio is None else max(gains["kd"] / gains["kp"] / ratio, dt / 2)
        return Candidate(start.structure, start.sign, gains["kp"], gains["ki"], gains.get("kd", 0.0), tf,
                         start.setpoint_weight_b, start.setpoint_weight_c,
                         origin=f"{start.origin}, refined on the linearization")

    def violation(log_gains) -> float:
        cand = measure_candidate(lin, i, j, dt, candidate(log_gains), targets, horizon=horizon, system=system,
                                 margins="always")
        if cand.meets:
            found.append(cand)
            raise _Met
        score = target_violation(cand, targets)
        return score if math.isfinite(score) else 1e6

    x0 = np.log([getattr(start, name) for name in names])
    evaluations = [0]

    def counted(log_gains):
        evaluations[0] += 1
        return violation(log_gains)

    try:
        minimize(counted, x0, method="Nelder-Mead",
                 options={"maxfev": max_evaluations, "initial_simplex": x0 + np.vstack([np.zeros(len(x0)),
                                                                                       0.3 * np.eye(len(x0))])})
    except _Met:
        pass
    return (found[0] if found else None), evaluations[0]
