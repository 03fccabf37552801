"""Frequency-domain goals, measured on the linearized closed loop.

The margins themselves are computed by ``autoctl.analysis.robustness`` (loop-at-a-time
gain and phase margins with the other loops closed, Ms, closed-loop eigenvalues, from python-control
on the CasADi linearization). This module only turns its figures into verdicts, through a small
typed interface, so that the goal code does not depend on how the margins are computed:

* :class:`LoopFigures` / :class:`FrequencyFigures` hold what a goal needs;
* a :data:`FrequencyAnalyzer` maps a parameter vector ``theta`` to :class:`FrequencyFigures`;
* :func:`default_analyzer` builds one from ``autoctl.analysis.robustness``; a caller may pass any
  other (``design(frequency_analyzer=...)``). Without an analyzer, frequency goals are reported as
  not measured, never silently met.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from .spec import DesignGoals
from .verdicts import SLACK_CAP, GoalVerdict, judged_on_linearization, make_verdict


@dataclass(frozen=True)
class LoopFigures:
    """One loop (by CV) broken at its MV with every other loop closed."""

    phase_margin_deg: float       # inf: no gain crossover
    gain_margin_db: float         # inf: no phase crossover
    sensitivity_peak: float       # Ms = max |1 / (1 + L(jw))|


@dataclass(frozen=True)
class FrequencyFigures:
    """Figures of the linearized closed loop for one ``theta`` (times in the model's time unit)."""

    loops: Mapping[str, LoopFigures]
    closed_loop_pole_real_max: float   # largest real part of the closed-loop poles, 1 / time unit
    judged_on: str = ""                # the loop(s) read (verdicts.judged_on_linearization); "": not said

    @property
    def stable(self) -> bool:
        return self.closed_loop_pole_real_max < 0


FrequencyAnalyzer = Callable[[np.ndarray], FrequencyFigures]


def default_analyzer(plant, spec, dt_control_s: float) -> FrequencyAnalyzer:
    """``theta -> FrequencyFigures`` from :func:`autoctl.analysis.robustness.analyze_robustness`.

    The plant is linearized once at its nominal point; each ``theta`` is analysed as the sampled
    loop the engine runs (zero-order hold at ``dt_control_s``), loop at a time with the other loops
    closed. The gain margin is robustness's two-sided factor, in dB. A spec with PID loops is also
    read as the continuous loop it stands for, and each margin is the worse of the two readings
    (the closed loop must be stable in both).
    """
    from ..analysis.linear import linearize
    from ..analysis.robustness import analyze_robustness, pi_loops_from_spec, spec_input_mixing

    linear = linearize(plant)
    decoupler = spec_input_mixing(spec, plant)  # None: decentralized
    cache: dict[bytes, FrequencyFigures] = {}
    loop_read = judged_on_linearization(dt_control_s, plant.time_unit, continuous_too=bool(spec.pid_loops))

    def figures(res) -> dict[str, LoopFigures]:
        return {lp.cv: LoopFigures(m.phase_margin_deg,
                                   20 * math.log10(m.gain_margin) if math.isfinite(m.gain_margin) else math.inf,
                                   m.sensitivity_peak)
                for lp, m in zip(spec.loops, res.loops)}

    def analyze(theta) -> FrequencyFigures:
        key = np.asarray(theta, float).tobytes()
        if key not in cache:
            loops_ = pi_loops_from_spec(spec, plant, theta)
            res = analyze_robustness(linear, loops_, sample_time_s=dt_control_s, mimo=False, decoupler=decoupler)
            loops = figures(res)
            rate = res.slowest_rate if res.stable else max(res.slowest_rate, 0.0)
            if spec.pid_loops:
                # A derivative filter a few control intervals long reads differently sampled and as the
                # continuous design it stands for; a PID's margins must hold in both readings.
                cont = analyze_robustness(linear, loops_, sample_time_s=None, mimo=False, decoupler=decoupler)
                if not cont.stable:
                    rate = max(rate, cont.slowest_rate, 0.0)
                loops = {cv: LoopFigures(min(f.phase_margin_deg, c.phase_margin_deg),
                                         min(f.gain_margin_db, c.gain_margin_db),
                                         max(f.sensitivity_peak, c.sensitivity_peak))
                         for (cv, f), c in zip(loops.items(), figures(cont).values())}
            # An unstable loop's margins mean nothing; the slowest rate says it (>= 0).
            cache[key] = FrequencyFigures(loops, rate, loop_read)
        return cache[key]

    return analyze


def measure_frequency_domain(goals: DesignGoals, figures: FrequencyFigures | None, plant, loops) -> list[GoalVerdict]:
    """Verdicts of the frequency-domain goals. ``loops`` are the spec's loops (CV names in order)."""
    out = _frequency_verdicts(goals, figures, plant, loops)
    loop = "" if figures is None else figures.judged_on
    return [v.model_copy(update={"judged_on": loop}) for v in out] if loop else out


def _frequency_verdicts(goals: DesignGoals, figures: FrequencyFigures | None, plant, loops) -> list[GoalVerdict]:
    tu = plant.time_unit
    unmeasured = "not measured: no frequency analyzer"
    unstable = None if figures is None or figures.stable else (
        f"closed loop unstable: pole real part {figures.closed_loop_pole_real_max:.3g} 1/{tu}")
    out: list[GoalVerdict] = []
    loop_cvs = [lp.cv for lp in loops]
    for cv in plant.cvs:
        g = goals.for_cv(cv.name)
        if g is None:
            continue
        for name, attr in (("phase_margin_min_deg", "phase_margin_deg"), ("gain_margin_min_db", "gain_margin_db")):
            bound = getattr(g, name)
            if bound is None:
                continue
            unit = "deg" if "phase" in name else "dB"
            if cv.name not in loop_cvs:
                out.append(make_verdict(name, cv.name, bound, "min", None, unit=unit, note="this CV has no loop"))
            elif figures is None:
                out.append(make_verdict(name, cv.name, bound, "min", None, unit=unit, note=unmeasured))
            elif unstable:
                out.append(make_verdict(name, cv.name, bound, "min", -math.inf, unit=unit, note=unstable,
                                        slack_value=SLACK_CAP))
            else:
                value = getattr(figures.loops[cv.name], attr)
                out.append(make_verdict(name, cv.name, bound, "min", value if math.isfinite(value) else 1e9,
                                        unit=unit, where=f"loop {cv.name}, others closed",
                                        note="" if math.isfinite(value) else "no crossover"))
    if goals.sensitivity_peak_max is not None:
        bound = goals.sensitivity_peak_max
        if figures is None:
            out.append(make_verdict("sensitivity_peak_max", None, bound, "max", None, note=unmeasured))
        elif unstable:
            out.append(make_verdict("sensitivity_peak_max", None, bound, "max", math.inf, note=unstable,
                                    slack_value=SLACK_CAP))
        else:
            worst = max(figures.loops.items(), key=lambda kv: kv[1].sensitivity_peak)
            out.append(make_verdict("sensitivity_peak_max", None, bound, "max", worst[1].sensitivity_peak,
                                    where=f"loop {worst[0]}"))
    if goals.closed_loop_pole_real_max is not None:
        bound = goals.closed_loop_pole_real_max
        if figures is None:
            out.append(make_verdict("closed_loop_pole_real_max", None, bound, "max", None, unit=f"1/{tu}",
                                    note=unmeasured))
        else:
            out.append(make_verdict("closed_loop_pole_real_max", None, bound, "max",
                                    figures.closed_loop_pole_real_max, unit=f"1/{tu}", zero_scale=1.0))
    return out
