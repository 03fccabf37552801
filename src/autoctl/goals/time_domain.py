"""Time-domain goals measured on one closed-loop simulation (the design's scenario, the one engine).

Each set-point step of a CV (a segment whose start changes that CV's set-point) is measured on
its own, from the step to the end of its segment, in physical units; a verdict keeps the worst step.
Definitions (docs/source-model.md, "Design goals"):

* settling time: from the step until ``|y - r|`` stays within ``settling_band_percent`` of the step
  size until the segment ends, against the *set-point* (python-control's ``step_info`` measures
  against the final value). A response still outside the band at the segment's end has not settled;
  the tuner then sees the stand-in ``T_segment * |e_end| / band`` so the constraint stays graded;
* rise time: from the step until ``y`` first covers 90 % of the step, minus the time it first covers
  10 % (``step_info`` uses the final value instead of the set-point);
* overshoot: the largest excursion beyond the set-point, in percent of the step;
* steady-state error: the mean ``|r - y|`` over the last 5 % of the segment, in percent of the step
  (what ``1 - dcgain`` of the closed loop gives when the segment is long enough);
* end-of-segment offset: ``|r - y|`` at the last sample of every segment, CV unit;
* disturbance peak and recovery: on segments that start with a step of that measured disturbance;
* MV rate and total variation: ``|du| / dt`` over the scenario, and ``sum |du|`` within a segment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .spec import CVGoals, DesignGoals
from .verdicts import SLACK_CAP, GoalVerdict, judged_on_simulation, make_verdict

TAIL_FRACTION = 0.05


@dataclass(frozen=True)
class StepWindow:
    """One segment of the scenario: sample range ``[start, stop)`` and what stepped at its start."""

    start: int
    stop: int
    label: str
    setpoint_steps: dict[int, float]      # CV index -> step size (physical)
    disturbance_steps: dict[int, float]   # disturbance index -> step size (physical)


def step_windows(sim, scenario) -> list[StepWindow]:
    """The scenario's segments (or, without any, the intervals between events) as sample windows."""
    dt, n = sim.dt_control_s, len(sim.t)
    if scenario is not None and scenario.segments:
        spans = [(seg.start_s, seg.end_s, seg.label) for seg in scenario.segments]
    else:
        times = sorted({0.0, *(ev.time_s for ev in getattr(scenario, "events", []))})
        ends = times[1:] + [n * dt]
        spans = [(a, b, f"t = {a:g}") for a, b in zip(times, ends)]
    windows = []
    for a, b, label in spans:
        k0 = int(math.ceil(a / dt - 1e-9))
        k1 = min(int(math.ceil(b / dt - 1e-9)), n)
        if k1 - k0 < 2:
            continue
        sp = {}
        dist = {}
        if k0 > 0:
            for i in range(sim.r.shape[1]):
                jump = float(sim.r[k0, i] - sim.r[k0 - 1, i])
                if abs(jump) > 1e-12 * max(1.0, abs(sim.r[k0, i])):
                    sp[i] = jump
            for j in range(sim.d.shape[1]):
                jump = float(sim.d[k0, j] - sim.d[k0 - 1, j])
                if abs(jump) > 1e-12 * max(1.0, abs(sim.d[k0, j])):
                    dist[j] = jump
        windows.append(StepWindow(k0, k1, label, sp, dist))
    return windows


@dataclass(frozen=True)
class StepFigures:
    """The figures of one set-point step response (physical units, time unit of the model)."""

    settling_time: float          # inf when not settled by the segment's end
    settling_stand_in: float      # graded stand-in for the tuner when not settled
    rise_time: float              # inf when 90 % is never reached
    rise_stand_in: float
    overshoot_percent: float
    steady_state_error_percent: float


def step_figures(t: np.ndarray, y: np.ndarray, r_before: float, r_after: float, band_percent: float) -> StepFigures:
    """Figures of the response ``y`` (from the step on) to a set-point step ``r_before -> r_after``."""
    step = r_after - r_before
    tt = t - t[0]
    duration = tt[-1] + (tt[1] - tt[0] if len(tt) > 1 else 0.0)
    err = y - r_after
    band = band_percent / 100.0 * abs(step)
    outside = np.flatnonzero(np.abs(err) > band)
    if outside.size == 0:
        settling = 0.0
        stand_in = 0.0
    elif outside[-1] == len(y) - 1:
        settling = math.inf
        stand_in = duration * abs(err[-1]) / band
    else:
        settling = float(tt[outside[-1] + 1])
        stand_in = settling
    progress = (y - y[0]) / step
    reached10 = np.flatnonzero(progress >= 0.1)
    reached90 = np.flatnonzero(progress >= 0.9)
    if reached90.size:
        rise = float(tt[reached90[0]] - tt[reached10[0]])
        rise_stand_in = rise
    else:
        rise = math.inf
        best = max(float(np.nanmax(progress)), 1e-3)
        rise_stand_in = duration * 0.9 / best
    overshoot = max(0.0, float(np.nanmax((y - r_after) * np.sign(step))) / abs(step) * 100.0)
    tail = max(1, int(round(TAIL_FRACTION * len(y))))
    sse = float(np.mean(np.abs(err[-tail:]))) / abs(step) * 100.0
    return StepFigures(settling, stand_in, rise, rise_stand_in, overshoot, sse)


def _failed(goals: DesignGoals, plant, reason: str) -> list[GoalVerdict]:
    """A failed run misses every time-domain goal by the cap."""
    out = []
    for cv in plant.cvs:
        g = goals.for_cv(cv.name)
        if g is None:
            continue
        for name, sense in _CV_STEP_GOALS + (("end_offset_max", "max"),):
            bound = getattr(g, name)
            if bound is not None:
                out.append(make_verdict(name, cv.name, bound, sense, math.inf, note=f"run failed: {reason}",
                                        slack_value=SLACK_CAP))
        for dist, dg in g.disturbances.items():
            for name in ("peak_max", "recovery_time_max"):
                bound = getattr(dg, name)
                if bound is not None:
                    out.append(make_verdict(f"disturbances.{dist}.{name}", cv.name, bound, "max", math.inf,
                                            note=f"run failed: {reason}", slack_value=SLACK_CAP))
    for mv, mg in goals.mvs.items():
        for name in ("rate_max", "total_variation_max"):
            bound = getattr(mg, name)
            if bound is not None:
                out.append(make_verdict(name, mv, bound, "max", math.inf, note=f"run failed: {reason}",
                                        slack_value=SLACK_CAP))
    return out


_CV_STEP_GOALS = (
    ("settling_time_max", "max"), ("settling_time_min", "min"), ("rise_time_max", "max"),
    ("overshoot_max_percent", "max"), ("steady_state_error_max_percent", "max"),
)


def measure_time_domain(goals: DesignGoals, sim, scenario, plant) -> list[GoalVerdict]:
    """Verdicts of every time-domain goal on simulation ``sim`` of ``scenario`` (each names its loop)."""
    loop = judged_on_simulation(sim.dt_control_s, plant.time_unit)
    verdicts = _failed(goals, plant, sim.failure_reason or "failed") if sim.failed else _measured(goals, sim, scenario,
                                                                                                  plant)
    return [v.model_copy(update={"judged_on": loop}) for v in verdicts]


def _measured(goals: DesignGoals, sim, scenario, plant) -> list[GoalVerdict]:
    tu = plant.time_unit
    windows = step_windows(sim, scenario)
    verdicts: list[GoalVerdict] = []
    for i, cv in enumerate(plant.cvs):
        g = goals.for_cv(cv.name)
        if g is None:
            continue
        verdicts += _cv_step_verdicts(g, i, cv, sim, windows, tu)
        if g.end_offset_max is not None:
            offsets = [(abs(float(sim.r[w.stop - 1, i] - sim.y[w.stop - 1, i])), w.label) for w in windows]
            worst, where = max(offsets) if offsets else (None, "")
            verdicts.append(make_verdict("end_offset_max", cv.name, g.end_offset_max, "max", worst, unit=cv.unit,
                                         where=where, zero_scale=max(1e-9, abs(cv.nominal) * 1e-3)))
        for dist_name, dg in g.disturbances.items():
            j = [d.name for d in plant.disturbances].index(dist_name)
            verdicts += _disturbance_verdicts(dg, i, j, cv, dist_name, sim, windows, tu)
    for mv_name, mg in goals.mvs.items():
        m = list(sim.mv_names).index(mv_name)
        unit = plant.mvs[m].unit
        du = np.diff(sim.u[:, m])
        if mg.rate_max is not None:
            k = int(np.argmax(np.abs(du))) if du.size else 0
            rate = float(np.abs(du[k]) / sim.dt_control_s) if du.size else 0.0
            verdicts.append(make_verdict("rate_max", mv_name, mg.rate_max, "max", rate, unit=f"{unit}/{tu}".lstrip("/"),
                                         where=f"t = {sim.t[k + 1] if du.size else 0:g} {tu}"))
        if mg.total_variation_max is not None:
            tvs = [(float(np.sum(np.abs(np.diff(sim.u[max(w.start - 1, 0):w.stop, m])))), w.label) for w in windows]
            worst, where = max(tvs) if tvs else (0.0, "")
            verdicts.append(make_verdict("total_variation_max", mv_name, mg.total_variation_max, "max", worst,
                                         unit=unit, where=where))
    return verdicts


def _cv_step_verdicts(g: CVGoals, i: int, cv, sim, windows, tu: str) -> list[GoalVerdict]:
    wanted = [(name, sense) for name, sense in _CV_STEP_GOALS if getattr(g, name) is not None]
    if not wanted:
        return []
    steps = [w for w in windows if i in w.setpoint_steps]
    if not steps:
        return [make_verdict(name, cv.name, getattr(g, name), sense, None,
                             note="the scenario has no set-point step of this CV") for name, sense in wanted]
    figures = []
    for w in steps:
        f = step_figures(sim.t[w.start:w.stop], sim.y[w.start:w.stop, i], float(sim.r[w.start - 1, i]),
                         float(sim.r[w.start, i]), g.settling_band_percent)
        figures.append((w, f))
    out = []
    for name, sense in wanted:
        bound = getattr(g, name)
        if name == "settling_time_max":
            w, f = max(figures, key=lambda wf: wf[1].settling_stand_in)
            note = "" if math.isfinite(f.settling_time) else (
                f"not settled: |r - y| = {f.steady_state_error_percent:.3g} % of the step at the segment's end")
            out.append(make_verdict(name, cv.name, bound, sense, f.settling_time, unit=tu, where=w.label, note=note,
                                    slack_value=None if math.isfinite(f.settling_time)
                                    else (f.settling_stand_in - bound) / bound))
        elif name == "settling_time_min":
            w, f = min(figures, key=lambda wf: wf[1].settling_stand_in)
            out.append(make_verdict(name, cv.name, bound, sense, f.settling_stand_in, unit=tu, where=w.label))
        elif name == "rise_time_max":
            w, f = max(figures, key=lambda wf: wf[1].rise_stand_in)
            out.append(make_verdict(name, cv.name, bound, sense, f.rise_time, unit=tu, where=w.label,
                                    slack_value=None if math.isfinite(f.rise_time)
                                    else (f.rise_stand_in - bound) / bound))
        elif name == "overshoot_max_percent":
            w, f = max(figures, key=lambda wf: wf[1].overshoot_percent)
            out.append(make_verdict(name, cv.name, bound, sense, f.overshoot_percent, unit="%", where=w.label,
                                    zero_scale=1.0))
        else:
            w, f = max(figures, key=lambda wf: wf[1].steady_state_error_percent)
            out.append(make_verdict(name, cv.name, bound, sense, f.steady_state_error_percent, unit="%",
                                    where=w.label, zero_scale=1.0))
    return out


def _disturbance_verdicts(dg, i: int, j: int, cv, dist_name: str, sim, windows, tu: str) -> list[GoalVerdict]:
    steps = [w for w in windows if j in w.disturbance_steps]
    names = [n for n in ("peak_max", "recovery_time_max") if getattr(dg, n) is not None]
    label = f"disturbances.{dist_name}"
    if not steps:
        return [make_verdict(f"{label}.{n}", cv.name, getattr(dg, n), "max", None,
                             note=f"the scenario has no step of {dist_name}") for n in names]
    out = []
    peaks, recoveries = [], []
    band = dg.recovery_band if dg.recovery_band is not None else (dg.peak_max or 0.0) / 2.0
    for w in steps:
        err = np.abs(sim.r[w.start:w.stop, i] - sim.y[w.start:w.stop, i])
        peaks.append((float(np.max(err)), w.label))
        outside = np.flatnonzero(err > band)
        duration = (w.stop - w.start) * sim.dt_control_s
        if outside.size == 0:
            recoveries.append((0.0, 0.0, w.label))
        elif outside[-1] == len(err) - 1:
            recoveries.append((math.inf, duration * float(err[-1]) / band, w.label))
        else:
            value = float((outside[-1] + 1) * sim.dt_control_s)
            recoveries.append((value, value, w.label))
    if dg.peak_max is not None:
        worst, where = max(peaks)
        out.append(make_verdict(f"{label}.peak_max", cv.name, dg.peak_max, "max", worst, unit=cv.unit, where=where))
    if dg.recovery_time_max is not None:
        value, stand_in, where = max(recoveries, key=lambda r: r[1])
        out.append(make_verdict(f"{label}.recovery_time_max", cv.name, dg.recovery_time_max, "max", value, unit=tu,
                                where=where, note="" if math.isfinite(value) else "not recovered by the segment's end",
                                slack_value=None if math.isfinite(value)
                                else (stand_in - dg.recovery_time_max) / dg.recovery_time_max))
    return out
