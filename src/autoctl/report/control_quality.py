"""Control quality per set-point step: end offset, overshoot and settling time, read from the replays.

Whole-run numbers read at the end of the scenario (Table I's ``Final |e|`` and ``Tail MAE``) see
only the last segment, where every set-point is back at nominal; an offset that a loop keeps after
each step is invisible there. This module judges each set-point step on its own segment:

* **end offset**: ``|r − y|`` at the segment's last sample, as a percentage of the step;
* **overshoot**: how far ``y`` passed ``r`` in the step's direction, as a percentage of the step;
* **settling time**: from the step until ``|r − y|`` stays within ``band`` (the run's settling band,
  2 % of the step by default) to the end of the segment; ``None`` (shown as "not settled") when the
  last sample is outside the band.

Everything is computed on the normalized trajectories (``r_n``, ``y_n``), so percentages do not
depend on units. Segment numbers are 1-based, as everywhere a person reads them.
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..analysis.settling import setpoint_settling_time

SETTLING_BAND_FRACTION = 0.02
"""Settling band as a fraction of the step where the evidence names none (the plan's default)."""


def run_settling_band(evidence) -> float:
    """The settling band the run judged with (``configuration.settling_band``; the default for older records)."""
    band = (getattr(evidence, "configuration", None) or {}).get("settling_band")
    try:
        band = float(band)
    except (TypeError, ValueError):
        return SETTLING_BAND_FRACTION
    return band if 0 < band < 1 else SETTLING_BAND_FRACTION


@dataclass(frozen=True)
class StepQuality:
    """One controller's response to one set-point step."""

    segment: int  # 1-based segment number in the scenario
    label: str
    cv: str
    step_n: float
    end_offset_percent: float
    overshoot_percent: float
    settling_time_s: float | None


def _cv_index(trajectories: dict[str, Any], label: str, cv: str) -> int | None:
    names = (trajectories[label].get("names") or {}).get("cv") or []
    return names.index(cv) if cv in names else None


def setpoint_steps(scenario: dict[str, Any], run: dict[str, Any], cv_names: Sequence[str], *,
                   band_fraction: float = SETTLING_BAND_FRACTION) -> list[StepQuality]:
    """Every set-point step of ``scenario`` in one replay ``run`` (``t``, ``r_n``, ``y_n`` arrays)."""
    t = np.asarray(run["t"], float)
    r, y = np.asarray(run["r_n"], float), np.asarray(run["y_n"], float)
    if t.size == 0 or r.ndim != 2 or y.shape != r.shape:
        return []
    out: list[StepQuality] = []
    for number, seg in enumerate(scenario.get("segments") or [], start=1):
        k0 = int(np.searchsorted(t, float(seg["start_s"]) - 1e-9))
        k1 = int(np.searchsorted(t, float(seg["end_s"]) - 1e-9))
        if k1 - k0 < 2:
            continue
        # The CVs whose set-point steps at the segment's start (a generated scenario may step
        # several at once, or not name the channel); a disturbance segment steps none.
        for j, cv in enumerate(cv_names):
            level = r[k0, j]
            before = r[k0 - 1, j] if k0 > 0 else y[0, j]
            step = float(level - before)
            if abs(step) < 1e-12:
                continue
            err = level - y[k0:k1, j]
            size = abs(step)
            overshoot = max(0.0, float(np.max(-np.sign(step) * err))) / size * 100.0
            settle = setpoint_settling_time(t[k0:k1] - t[k0], y[k0:k1, j], float(level), step,
                                            band_fraction=band_fraction).settled_s
            out.append(StepQuality(number, str(seg.get("label", "")), cv, step, abs(float(err[-1])) / size * 100.0,
                                   overshoot, settle))
    return out


def step_table(scenario: dict[str, Any], trajectories: dict[str, Any], *,
               band_fraction: float = SETTLING_BAND_FRACTION) -> list[tuple[StepQuality, StepQuality]]:
    """Pairs (baseline, optimized) for every set-point step, in scenario order."""
    names = (trajectories["optimized"].get("names") or {}).get("cv") or []
    base = {(q.segment, q.cv): q for q in setpoint_steps(scenario, trajectories["baseline"], names,
                                                         band_fraction=band_fraction)}
    opt = setpoint_steps(scenario, trajectories["optimized"], names, band_fraction=band_fraction)
    return [(base[(q.segment, q.cv)], q) for q in opt if (q.segment, q.cv) in base]


def worst_end_offsets(pairs: Sequence[tuple[StepQuality, StepQuality]]) -> dict[str, tuple[float, float]]:
    """Per CV: the largest end offset (% of step) of the baseline and of the optimized controller."""
    worst: dict[str, list[float]] = {}
    for b, o in pairs:
        current = worst.setdefault(b.cv, [0.0, 0.0])
        current[0], current[1] = max(current[0], b.end_offset_percent), max(current[1], o.end_offset_percent)
    return {cv: (v[0], v[1]) for cv, v in worst.items()}


def physical_total_variation(trajectories: dict[str, Any]) -> dict[str, tuple[float, float]]:
    """Per MV: ``sum |Δu|`` in the MV's physical unit, baseline and optimized."""
    names = (trajectories["optimized"].get("names") or {}).get("mv") or []
    out = {}
    for j, name in enumerate(names):
        values = []
        for label in ("baseline", "optimized"):
            u = np.asarray(trajectories[label].get("u", np.zeros((0, 0))), float)
            values.append(float(np.sum(np.abs(np.diff(u[:, j])))) if u.ndim == 2 and u.shape[1] > j else math.nan)
        out[name] = (values[0], values[1])
    return out


_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def failure_groups(evaluations: Sequence[Any]) -> list[tuple[str, list[int]]]:
    """Failed evaluations grouped by reason (numbers in the reason blanked out), most frequent first.

    Returns ``(reason pattern, [1-based evaluation numbers])``; the pattern keeps the first
    reason's wording with each number replaced by ``…``.
    """
    groups: dict[str, list[int]] = defaultdict(list)
    for e in evaluations:
        if getattr(e, "failed", False):
            reason = " ".join(str(getattr(e, "failure_reason", None) or "no reason recorded").split())
            groups[_NUMBER.sub("…", reason)].append(int(e.index) + 1)
    return sorted(groups.items(), key=lambda item: (-len(item[1]), item[1][0]))
