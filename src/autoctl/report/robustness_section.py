"""The robustness section of the report: margins, per-CV change, the box the tuner ended in.

Plain tables (column names and string rows) built from an evidence record, which the writer
renders to Markdown and HTML like its other tables:

* :func:`margin_rows`: per controller (baseline, optimized) and loop, the phase and gain margins
  and the peak sensitivity, read with the other loops closed, with a plain verdict per controller;
* :func:`cv_change_rows`: per CV, MAE and peak error of both controllers and the change, with
  any CV that got worse flagged (J pools all CVs and can improve while one degrades);
* :func:`box_rows`: the boxes the tuner searched (one row without a trust region).

Nothing here recomputes anything: the figures are those :mod:`autoctl.analysis.robustness` put in
the evidence.
"""

from __future__ import annotations

from typing import Any

from .tables import NOT_AVAILABLE, format_number, format_parameter, format_percent

__all__ = ["CONTROLLERS", "box_rows", "cv_change_rows", "interior_line", "margin_rows", "summary_lines"]

#: The labels of the controllers whose margins the evidence holds, in report order.
CONTROLLERS = ("baseline", "optimized")

MARGIN_COLUMNS = ("Controller", "Loop", "Phase margin (deg)", "Gain margin", "Ms", "Open-loop unstable poles")
CV_COLUMNS = ("CV", "MAE baseline", "MAE optimized", "% Change", "max |e| baseline", "max |e| optimized",
              "% Change", "Note")
BOX_COLUMNS = ("From evaluation", "Parameter", "Lower", "Upper", "Moved", "Best was on face")


def _num(value: Any, digits: int = 3) -> str:
    if value is None:
        return "∞"  # the evidence writes an infinite margin (no crossover) as null
    try:
        return format_number(float(value), digits=digits)
    except (TypeError, ValueError):
        return NOT_AVAILABLE


def margin_rows(evidence) -> list[tuple[str, ...]]:
    """One row per controller and loop (see :data:`MARGIN_COLUMNS`)."""
    rob = evidence.robustness or {}
    rows = []
    for label in CONTROLLERS:
        res = rob.get(label)
        if not res:
            continue
        for loop in res.get("loops") or []:
            rows.append((label, str(loop.get("name", "")), _num(loop.get("phase_margin_deg")),
                         _num(loop.get("gain_margin")), _num(loop.get("sensitivity_peak")),
                         str(loop.get("open_loop_unstable_poles", ""))))
    return rows


def summary_lines(evidence) -> list[str]:
    """The verdict and the MIMO figures of each controller, one line each, plus the analysis note."""
    rob = evidence.robustness or {}
    if not rob:
        return []
    req = rob.get("requirements") or {}
    unit = getattr(evidence, "time_unit", None) or "s"
    lines = []
    for label in CONTROLLERS:
        res = rob.get(label)
        if not res:
            continue
        lines.append(f"**{label.capitalize()}:** {res.get('verdict', '')} Slowest closed-loop mode "
                     f"{_num(res.get('slowest_rate'))} per {unit}; MIMO sensitivity peak "
                     f"{_num(res.get('mimo_sensitivity_peak'))}; disk margin {_num(res.get('disk_margin'))} "
                     f"(gain × {_num(res.get('disk_gain_margin'))}, phase ± {_num(res.get('disk_phase_margin_deg'))} deg "
                     "in all loops at once).")
    dt = rob.get("sample_time_s")
    lines.append(f"Minimums: PM ≥ {_num(req.get('min_phase_margin_deg'))} deg, GM ≥ {_num(req.get('min_gain_margin'))}, "
                 f"Ms ≤ {_num(req.get('max_sensitivity_peak'))}; candidates below them were "
                 + ("penalized like failed runs during tuning." if rob.get("candidates_penalized")
                    else "not penalized during tuning (reported only).")
                 + (f" Sampled-data analysis at the control interval {_num(dt)} {unit}." if dt else ""))
    return lines


def whole_controller_lines(evidence) -> list[str]:
    """For a spec analysed only as a whole controller (valve-position or cascade control): each controller's
    closed-loop stability, what was screened during tuning, and why no loop-at-a-time margins; [] otherwise."""
    rob = evidence.robustness or {}
    reason = rob.get("margins_not_analysed")
    if not reason:
        return []
    unit = getattr(evidence, "time_unit", None) or "s"
    lines = []
    for label in CONTROLLERS:
        closed = (rob.get("closed_loop") or {}).get(label)
        if closed:
            lines.append(f"**{label.capitalize()}:** the linearized closed loop (every loop closed, sampled at "
                         f"{_num(rob.get('sample_time_s'))} {unit}) is {'stable' if closed.get('stable') else 'UNSTABLE'} "
                         f"(spectral radius {_num(closed.get('spectral_radius'), 6)}).")
    lines.append("Candidates whose linearized closed loop was unstable were "
                 + ("penalized like failed runs during tuning." if rob.get("candidates_penalized")
                    else "not penalized during tuning (reported only)."))
    lines.append(f"Loop-at-a-time margins: not analysed. {reason}")
    return lines


def cv_change_rows(evidence) -> list[tuple[str, ...]]:
    """One row per CV (see :data:`CV_COLUMNS`); ``WORSE`` in the note where the MAE grew."""
    rows = []
    for cv, c in (evidence.cv_changes or {}).items():
        rows.append((cv, _num(c.get("mae_baseline"), 4), _num(c.get("mae_best"), 4),
                     format_percent(c.get("mae_change_percent")), _num(c.get("max_abs_baseline"), 4),
                     _num(c.get("max_abs_best"), 4), format_percent(c.get("max_abs_change_percent")),
                     "WORSE" if c.get("worse") else ""))
    return rows


def box_rows(evidence) -> list[tuple[str, ...]]:
    """The tuning boxes in order (see :data:`BOX_COLUMNS`); one row per parameter and box."""
    tuning = evidence.tuning
    if tuning is None:
        return []
    history = tuning.box_history or [{"start_index": 0, "lower": tuning.box_lower, "upper": tuning.box_upper,
                                      "moved": [False] * len(tuning.parameter_names),
                                      "faces": [None] * len(tuning.parameter_names)}]
    rows = []
    for box in history:
        for j, name in enumerate(tuning.parameter_names):
            faces = box.get("faces") or []
            moved = box.get("moved") or []
            rows.append((str(int(box.get("start_index", 0)) + 1), name, format_parameter(box["lower"][j]),
                         format_parameter(box["upper"][j]), "yes" if j < len(moved) and moved[j] else "",
                         str(faces[j]) if j < len(faces) and faces[j] else ""))
    return rows


def interior_line(evidence) -> str:
    """Which best gains lie strictly inside the final box (a gain on a face may want to go further)."""
    tuning = evidence.tuning
    if tuning is None or not tuning.best_interior:
        return ""
    on_face = [n for n, inside in zip(tuning.parameter_names, tuning.best_interior) if not inside]
    moves = max(len(tuning.box_history) - 1, 0)
    mode = (f"trust region on, {moves} box move(s)" if tuning.trust_region is not None
            else "fixed box (trust region off)")
    if not on_face:
        return f"Every best gain lies inside the final box ({mode})."
    return f"Best gains on a face of the final box: {', '.join(on_face)} ({mode})."
