"""The report's figures (PNG, 150 dpi), the paper's five in the paper's order.

1. :func:`objective_trace_figure`: best-so-far objective over the evaluations (log scale), every
   evaluation marked by its phase (initial, seed, mesh, bo), failed evaluations marked at the top;
2. :func:`cv_tracking_figure`: the CVs of the baseline and optimized controllers with the
   set-point, one panel per CV;
3. :func:`tracking_error_figure`: tracking errors ``e = r − y`` per CV;
4. :func:`mv_figure`: the MVs per MV, with the actuator bounds when they are known;
5. :func:`disturbance_figure`: the measured-disturbance replay (``None`` when the plant has none).

Trajectories are the dicts :func:`~autoctl.evidence.record.load_trajectories` returns
(``{"baseline": {field: array, "names": {...}}, "optimized": {...}}``). Panels are titled with the
channel name, its description and its physical unit from ``plant["channels"]``; the left y axis is
in that physical unit, the right one normalized (a channel that never moves, or evidence without
signal information, keeps a normalized axis), and time is in the model's time unit. Scenario segment boundaries are drawn as faint
vertical lines. matplotlib is imported inside the functions (Agg backend), so importing this module
costs nothing.

Example:
    >>> trajectories = load_trajectories(run / "trajectories.npz")  # doctest: +SKIP
    >>> paths = write_figures(evidence, trajectories, run / "report" / "figures")  # doctest: +SKIP
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

DPI = 150
PANEL_WIDTH_IN = 9.0
PANEL_HEIGHT_IN = 2.5

#: File names, in the paper's order.
FIGURE_FILES: dict[str, str] = {
    "objective": "objective_trace.png",
    "cv_tracking": "cv_tracking.png",
    "tracking_error": "tracking_errors.png",
    "mv": "mv_trajectories.png",
    "disturbance": "disturbances.png",
}

#: Captions (the paper's, generalized to any plant).
FIGURE_CAPTIONS: dict[str, str] = {
    "objective": "Best-so-far objective value during tuning (every evaluation marked by its phase).",
    "cv_tracking": "Controlled-variable tracking for the baseline and optimized controllers, in physical units "
                   "(left axis; normalized on the right).",
    "tracking_error": "Tracking errors for the baseline and optimized controllers, in physical units (left axis; "
                      "normalized on the right).",
    "mv": "Manipulated-variable trajectories for the baseline and optimized controllers, in physical units (left "
          "axis; normalized on the right).",
    "disturbance": "Measured-disturbance replay applied to both controllers, in physical units (left axis; "
                   "normalized on the right).",
}
#: The panels' axes (physical left, normalized right) are the captions' words: a report test reads both.

_PHASE_STYLE = {  # phase -> (marker, colour, label)
    "initial": ("D", "tab:green", "initial"),
    "seed": ("s", "tab:orange", "seed"),
    "mesh": ("^", "tab:purple", "mesh"),
    "bo": ("o", "tab:blue", "BO (expected improvement)"),
}
# Long scenarios put both controllers on top of each other: the baseline is drawn wide and light
# underneath, the optimized run thin on top, so both stay visible where they coincide.
_BASELINE = {"color": "0.62", "lw": 2.4, "label": "baseline", "solid_capstyle": "butt"}
_OPTIMIZED = {"color": "tab:blue", "lw": 1.0, "label": "optimized"}
_SETPOINT = {"color": "black", "lw": 1.0, "ls": "--", "label": "set-point", "drawstyle": "steps-post"}
_BOUND = {"color": "tab:red", "lw": 1.0, "ls": ":", "label": "actuator bound"}


@dataclass(frozen=True)
class FigureSet:
    """The PNGs written for one report; ``disturbance`` is ``None`` when the plant has no disturbances."""

    objective: Path
    cv_tracking: Path
    tracking_error: Path
    mv: Path
    disturbance: Path | None

    def items(self) -> list[tuple[str, Path | None]]:
        return [(key, getattr(self, key)) for key in FIGURE_FILES]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    """tight_layout, then write ``path`` atomically (a half-written PNG never replaces a good one)."""
    plt = _pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    try:
        fig.savefig(tmp, dpi=DPI)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if tmp.exists():
            tmp.unlink()
    return path


# --------------------------------------------------------------------------- labels
def channel_title(name: str, plant: dict[str, Any] | None) -> str:
    """``"P — header pressure [Pa]"`` from ``plant["channels"]``; just the name when unknown."""
    info = ((plant or {}).get("channels") or {}).get(name) or {}
    text = name
    if info.get("description"):
        text += f" — {info['description']}"
    if info.get("unit"):
        text += f" [{info['unit']}]"
    return text


def _segment_boundaries(scenario: dict[str, Any] | None, t_end: float) -> list[float]:
    starts = {float(s.get("start_s", 0.0)) for s in (scenario or {}).get("segments", []) or []}
    return sorted(t for t in starts if 0.0 < t < t_end)


def _decorate_time_axis(axes, t: np.ndarray, boundaries: Sequence[float], unit: str = "s") -> None:
    for i, ax in enumerate(axes):
        for k, tb in enumerate(boundaries):
            ax.axvline(tb, color="0.45", lw=0.7, ls=(0, (4, 3)), alpha=0.35, zorder=0,
                       label="scenario segment boundary" if i == 0 and k == 0 else "_nolegend_")
        ax.grid(True, alpha=0.3, lw=0.5)
        if t.size:  # a small left margin keeps a step at t = 0 off the axis spine
            span = float(t[-1] - t[0]) or 1.0
            ax.set_xlim(float(t[0]) - 0.01 * span, float(t[-1]))
    axes[-1].set_xlabel(f"time [{unit}]")


def _panels(n: int, *, title: str):
    plt = _pyplot()
    fig, axes = plt.subplots(n, 1, figsize=(PANEL_WIDTH_IN, PANEL_HEIGHT_IN * n + 0.9), sharex=True, squeeze=False)
    # A plain text, not suptitle: tight_layout makes its own room for a suptitle and would double the gap.
    fig.text(0.5, 1.0 - 0.12 / fig.get_figheight(), title, ha="center", va="top", fontsize=12)
    return fig, list(axes[:, 0])


def _finish(fig, axes, path: Path, n_legend_cols: int) -> Path:
    """A single figure legend under the title (one entry per label), then tight_layout."""
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    height = fig.get_figheight()
    ncol = max(1, min(n_legend_cols, len(labels)))
    rows = math.ceil(len(labels) / ncol)
    fig.legend(handles, labels, loc="upper center", ncol=ncol, bbox_to_anchor=(0.5, 1.0 - 0.38 / height),
               frameon=False, fontsize=9)
    top = 1.0 - (0.42 + 0.24 * rows) / height  # inches kept for the title and the legend rows
    fig.tight_layout(rect=(0, 0, 1, top), h_pad=0.8)
    return _save(fig, path)


def _names(trajectories: dict[str, Any], kind: str) -> list[str]:
    names = trajectories["optimized"].get("names", {}).get(kind)
    if names is None:
        names = trajectories["baseline"].get("names", {}).get(kind, [])
    return list(names)


def _mathtext_number(value: float) -> str:
    """``2.643×10⁻⁴`` as mathtext, for legends."""
    mantissa, exponent = f"{value:.3e}".split("e")
    exponent = int(exponent)
    if -3 <= exponent <= 3:
        return f"{value:.4g}"
    return rf"${mantissa}\times10^{{{exponent}}}$"


def _column(run: dict[str, Any], field: str, j: int) -> np.ndarray:
    data = np.asarray(run[field], float)
    return data[:, j] if data.ndim == 2 else data


# --------------------------------------------------------------------------- 1. objective
def objective_trace_figure(evidence, path: str | Path) -> Path:
    """Best-so-far objective (step line, log y) with every evaluation marked by phase."""
    plt = _pyplot()
    tuning = evidence.tuning
    evals = list(tuning.evaluations)
    index = np.arange(1, len(evals) + 1)
    values = np.array([e.objective for e in evals], float)
    failed = np.array([bool(e.failed) or not np.isfinite(e.objective) for e in evals], bool)
    trace = np.array(tuning.incumbent_trace if tuning.incumbent_trace else [e.incumbent for e in evals], float)
    fig, ax = plt.subplots(figsize=(PANEL_WIDTH_IN, 4.8))
    # The axis range comes from real objectives: a penalty in the trace (a failed first run) stays off scale.
    ceiling = float(np.nanmin(values[failed])) if failed.any() else np.inf
    positive = np.concatenate([values[~failed], trace[trace < ceiling]])
    positive = positive[np.isfinite(positive) & (positive > 0)]
    log = positive.size > 0 and np.all(trace[np.isfinite(trace)] > 0)
    if log:
        ax.set_yscale("log")
    if trace.size:
        ax.step(np.arange(1, len(trace) + 1), trace, where="post", color="black", lw=1.6, label="best so far", zorder=3)
    for phase, (marker, colour, label) in _PHASE_STYLE.items():
        mask = np.array([e.phase == phase for e in evals], bool) & ~failed
        if mask.any():
            ax.scatter(index[mask], values[mask], marker=marker, s=26, facecolor="none", edgecolor=colour,
                       lw=1.1, label=f"{label} ({int(mask.sum())})", zorder=4)
    others = np.array([e.phase not in _PHASE_STYLE for e in evals], bool) & ~failed
    if others.any():
        ax.scatter(index[others], values[others], marker="x", s=22, color="0.4", label="other phase", zorder=4)
    if failed.any():
        # Failed runs carry a penalty far above every real objective: mark them on the top edge instead.
        import matplotlib.transforms as mtransforms

        blend = mtransforms.blended_transform_factory(ax.transData, ax.transAxes)
        ax.scatter(index[failed], np.full(int(failed.sum()), 0.96), transform=blend, marker="X", s=40,
                   color="tab:red", label=f"failed ({int(failed.sum())}, penalty off scale)", zorder=5, clip_on=False)
    if positive.size and log:
        lo, hi = float(positive.min()), float(positive.max())
        ax.set_ylim(lo / 1.6, hi * 2.5 if failed.any() else hi * 1.6)
    if 0 <= tuning.best_index < len(evals) and np.isfinite(tuning.best_objective):
        best = f"best: J = {_mathtext_number(tuning.best_objective)} (#{tuning.best_index + 1})"
        ax.scatter([tuning.best_index + 1], [tuning.best_objective], marker="*", s=160, color="gold",
                   edgecolor="black", lw=0.7, label=best, zorder=6)
    # Phase boundaries help to read the schedule: the fixed design first, then the surrogate.
    phases = [e.phase for e in evals]
    for k in range(1, len(phases)):
        if phases[k] != phases[k - 1]:
            ax.axvline(k + 0.5, color="0.7", lw=0.7, ls="--", zorder=0)
    ax.set_xlabel("evaluation")
    ax.set_ylabel("objective J = MAE$_n$ · max|e$_n$|  [normalized]")
    ax.set_title(f"Tuning progress — {len(evals)} evaluations, {int(failed.sum())} failed")
    ax.set_xlim(0.5, max(len(evals), 1) + 0.5)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # evaluations are counted, never halved
    ax.grid(True, which="major", alpha=0.35, lw=0.5)
    ax.grid(True, which="minor", alpha=0.12, lw=0.4)
    # Below the axes: the points can fill any corner of the plot.
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), fontsize=8.5, frameon=False, ncol=4)
    fig.tight_layout()
    return _save(fig, Path(path))


# --------------------------------------------------------------------------- 2.-5. trajectories
_PHYSICAL_PAIRS = {"cv": ("y", "y_n"), "mv": ("u", "u_n")}


def _physical_map(run: dict[str, Any], kind: str, j: int) -> tuple[float, float] | None:
    """``(a, b)`` with ``physical = a + b · normalized`` for channel ``j``, read off the replay itself.

    The normalization is affine, so two distinct samples fix it; a least-squares fit over all
    samples is as cheap and shrugs off rounding. ``None`` when the replay lacks physical values or
    the channel never moves (then the panel stays normalized).
    """
    phys_field, norm_field = _PHYSICAL_PAIRS[kind]
    if phys_field not in run or norm_field not in run:
        return None
    p, n = _column(run, phys_field, j), _column(run, norm_field, j)
    ok = np.isfinite(p) & np.isfinite(n)
    if ok.sum() < 2 or np.ptp(n[ok]) < 1e-12:
        return None
    b, a = np.polyfit(n[ok], p[ok], 1)
    if not (np.isfinite(a) and np.isfinite(b)) or abs(b) < 1e-300:
        return None
    return float(a), float(b)


def _compare_panels(trajectories, kind: str, field: str, *, title: str, ylabel: str, path: Path, plant,
                    scenario, setpoint_field: str | None = None, bounds: list[tuple[float, float] | None] | None = None,
                    zero_line: bool = False, show_command: bool = False, held: bool = False,
                    physical: bool = True, difference: bool = False, goals=None) -> Path:
    """One panel per channel of ``kind``: baseline and optimized ``field``; ``held`` draws zero-order holds.

    With ``physical`` the left axis is in the channel's physical unit and the right axis gives the
    normalized value; ``difference`` marks a difference of two values (an error), which has no offset.
    """
    hold = {"drawstyle": "steps-post"} if held else {}
    base, opt = trajectories["baseline"], trajectories["optimized"]
    names = _names(trajectories, kind)
    t = np.asarray(opt["t"], float)
    fig, axes = _panels(max(len(names), 1), title=title)
    for j, (name, ax) in enumerate(zip(names, axes)):
        affine = _physical_map(opt, kind, j) if physical else None
        a, b = (0.0, 1.0) if affine is None else ((0.0 if difference else affine[0]), affine[1])

        def conv(values, a=a, b=b):
            return a + b * np.asarray(values, float)

        if zero_line:
            ax.axhline(0.0, color="black", lw=0.7, alpha=0.6)
        ax.plot(np.asarray(base["t"], float), conv(_column(base, field, j)), **_BASELINE, **hold)
        ax.plot(t, conv(_column(opt, field, j)), **_OPTIMIZED, **hold)
        if show_command:
            for run, style in ((base, _BASELINE), (opt, _OPTIMIZED)):
                if "u_cmd_n" not in run:
                    continue
                cmd, applied = _column(run, "u_cmd_n", j), _column(run, field, j)
                if np.nanmax(np.abs(cmd - applied), initial=0.0) > 1e-9:  # only where clipping happened
                    ax.plot(np.asarray(run["t"], float), conv(cmd), color=style["color"], lw=0.9, ls="-.",
                            alpha=0.75, label=f"{style['label']} command (before clipping)", **hold)
        if setpoint_field:
            ax.plot(t, conv(_column(opt, setpoint_field, j)), **_SETPOINT)
            cv_goals = goals.for_cv(name) if goals is not None else None
            if cv_goals is not None:
                _goal_markers(ax, cv_goals, t, _column(opt, setpoint_field, j), _column(opt, field, j), conv)
        if bounds and j < len(bounds) and bounds[j] is not None:
            lo, hi = sorted(float(v) for v in conv(bounds[j]))
            ax.axhline(lo, **_BOUND)
            ax.axhline(hi, **{**_BOUND, "label": "_nolegend_"})
            ax.set_ylim(*_bounded_limits(ax.get_ylim(), lo, hi))
        ax.set_title(channel_title(name, plant), fontsize=10, loc="left")
        if affine is None:
            ax.set_ylabel(ylabel)
        else:
            unit = (((plant or {}).get("channels") or {}).get(name) or {}).get("unit") or "physical"
            ax.set_ylabel(f"{'error ' if difference else ''}[{unit}]")
            right = ax.secondary_yaxis("right", functions=(lambda p, a=a, b=b: (p - a) / b,
                                                            lambda n, a=a, b=b: a + b * n))
            right.set_ylabel(ylabel, fontsize=8.5)
    _decorate_time_axis(axes, t, _segment_boundaries(scenario, float(t[-1]) if t.size else 0.0),
                        (plant or {}).get("time_unit", "s"))
    return _finish(fig, axes, path, n_legend_cols=4)


def _goal_markers(ax, goals, t: np.ndarray, r_n: np.ndarray, y_n: np.ndarray, conv) -> None:
    """Per set-point step: the settling band around the new set-point, the overshoot limit and the
    settling-time window (``goals`` is the CV's merged :class:`~autoctl.goals.spec.CVGoals`)."""
    if not r_n.size:
        return
    steps = list(np.nonzero(np.abs(np.diff(r_n)) > 1e-12)[0] + 1)
    before = {k: float(r_n[k - 1]) for k in steps}
    if abs(float(r_n[0]) - float(y_n[0])) > 1e-12:  # a step at the first sample: from where the CV starts
        steps, before[0] = [0] + steps, float(y_n[0])
    ends = steps[1:] + [len(t) - 1]
    labels = {"band": f"settling band ±{goals.settling_band_percent:g} %", "over": "overshoot max",
              "window": "settling-time window"}
    for k, end in zip(steps, ends):
        t0, t1, r0, r1 = float(t[k]), float(t[end]), before[k], float(r_n[k])
        step = r1 - r0
        if goals.settling_time_max is not None or goals.settling_time_min is not None:
            half = goals.settling_band_percent / 100.0 * abs(step)
            lo, hi = sorted(float(v) for v in conv([r1 - half, r1 + half]))
            ax.fill_between([t0, t1], lo, hi, color="tab:green", alpha=0.12, lw=0, label=labels.pop("band", "_nolegend_"))
            start = t0 + (goals.settling_time_min or 0.0)
            stop = min(t1, t0 + goals.settling_time_max) if goals.settling_time_max is not None else t1
            if stop > start:
                ax.axvspan(start, stop, color="tab:green", alpha=0.06, lw=0, label=labels.pop("window", "_nolegend_"))
            if goals.settling_time_max is not None and t0 + goals.settling_time_max <= t1:
                ax.axvline(t0 + goals.settling_time_max, color="tab:green", lw=0.8, ls=":")
        if goals.overshoot_max_percent is not None:
            limit = float(conv([r1 + np.sign(step) * goals.overshoot_max_percent / 100.0 * abs(step)])[0])
            ax.plot([t0, t1], [limit, limit], color="tab:purple", lw=0.9, ls="--", label=labels.pop("over", "_nolegend_"))


def _bounded_limits(current: tuple[float, float], lo: float, hi: float) -> tuple[float, float]:
    """Show both bounds, but do not squash a trajectory that moves in a small part of the range."""
    ymin, ymax = min(current[0], lo), max(current[1], hi)
    pad = 0.04 * (ymax - ymin or 1.0)
    return ymin - pad, ymax + pad


def cv_tracking_figure(trajectories, path: str | Path, *, plant=None, scenario=None, goals=None) -> Path:
    """CVs, baseline vs optimized, with the set-point; physical units left, normalized right.

    With ``goals`` (a :class:`~autoctl.goals.spec.DesignGoals`), each set-point step also shows its
    settling band, settling-time window and overshoot limit.
    """
    return _compare_panels(trajectories, "cv", "y_n", title="Controlled variables (physical; normalized on the right)",
                           ylabel="normalized [–]", path=Path(path), plant=plant, scenario=scenario,
                           setpoint_field="r_n", goals=goals)


def tracking_error_figure(trajectories, path: str | Path, *, plant=None, scenario=None) -> Path:
    """Tracking errors ``e = r − y``, baseline vs optimized; physical left, normalized right."""
    return _compare_panels(trajectories, "cv", "e_n", title="Tracking errors e = r − y (physical; normalized on the right)",
                           ylabel="error, normalized [–]", path=Path(path), plant=plant, scenario=scenario,
                           zero_line=True, difference=True)


def mv_bounds_n(trajectories, signals: Sequence[Any] = ()) -> list[tuple[float, float] | None]:
    """Normalized actuator bounds per MV from the evidence's ``signals``; ``None`` where not stored."""
    by_name = {s.name: s for s in signals}
    out: list[tuple[float, float] | None] = []
    for name in _names(trajectories, "mv"):
        info = by_name.get(name)
        known = info is not None and info.lower_n is not None and info.upper_n is not None
        out.append((float(info.lower_n), float(info.upper_n)) if known else None)
    return out


def mv_figure(trajectories, path: str | Path, *, plant=None, scenario=None, signals: Sequence[Any] = ()) -> Path:
    """MVs, baseline vs optimized, with the actuator bounds when known; physical left, normalized right."""
    return _compare_panels(trajectories, "mv", "u_n", title="Manipulated variables (physical; normalized on the right)",
                           ylabel="normalized [–]", path=Path(path), plant=plant, scenario=scenario,
                           bounds=mv_bounds_n(trajectories, signals), show_command=True, held=True)


def disturbance_figure(trajectories, path: str | Path, *, plant=None, scenario=None) -> Path | None:
    """The measured-disturbance replay, one panel per disturbance; ``None`` (no file) without any."""
    names = _names(trajectories, "disturbance")
    opt, base = trajectories["optimized"], trajectories["baseline"]
    d_opt = np.asarray(opt.get("d_n", np.zeros((0, 0))), float)
    if not names or d_opt.ndim != 2 or d_opt.shape[1] == 0:
        return None
    t = np.asarray(opt["t"], float)
    d_base = np.asarray(base.get("d_n", d_opt), float)
    same = d_base.shape == d_opt.shape and np.allclose(d_base, d_opt, equal_nan=True)
    fig, axes = _panels(len(names), title="Measured-disturbance replay (normalized)"
                        + (" — identical for both controllers" if same else ""))
    for j, (name, ax) in enumerate(zip(names, axes)):
        if same:
            ax.plot(t, d_opt[:, j], color="tab:brown", lw=1.3, label="disturbance (both runs)", drawstyle="steps-post")
        else:
            ax.plot(np.asarray(base["t"], float), d_base[:, j], **{**_BASELINE, "label": "baseline run"},
                    drawstyle="steps-post")
            ax.plot(t, d_opt[:, j], **{**_OPTIMIZED, "label": "optimized run"}, drawstyle="steps-post")
        ax.set_title(channel_title(name, plant), fontsize=10, loc="left")
        ax.set_ylabel("normalized [–]")
    _decorate_time_axis(axes, t, _segment_boundaries(scenario, float(t[-1]) if t.size else 0.0),
                        (plant or {}).get("time_unit", "s"))
    return _finish(fig, axes, Path(path), n_legend_cols=4)


# --------------------------------------------------------------------------- all of them
def _design_goals(evidence):
    """The run's :class:`~autoctl.goals.spec.DesignGoals` from its evidence, or None (no goals)."""
    definition = (getattr(evidence, "goals", None) or {}).get("definition")
    if not definition:
        return None
    from ..goals.spec import DesignGoals

    return DesignGoals.model_validate(definition)


def write_figures(evidence, trajectories: dict[str, Any], out_dir: str | Path) -> FigureSet:
    """Write the five figures (four without disturbances) into ``out_dir``; returns their paths.

    Two of them (the CV and MV panels) are drawn in a forked child while this process draws the
    others, where that is safe (:mod:`autoctl.report.forked`): the same files, in about half the time.
    """
    from .forked import run_split

    out_dir = Path(out_dir)
    plant, scenario = evidence.plant, evidence.scenario
    disturbance_path = out_dir / FIGURE_FILES["disturbance"]

    def drawn(make):  # a path as text: what a forked child can send back
        def task():
            path = make()
            return None if path is None else str(path)
        return task

    paths = run_split(
        in_child={
            "cv_tracking": drawn(lambda: cv_tracking_figure(trajectories, out_dir / FIGURE_FILES["cv_tracking"],
                                                            plant=plant, scenario=scenario,
                                                            goals=_design_goals(evidence))),
            "mv": drawn(lambda: mv_figure(trajectories, out_dir / FIGURE_FILES["mv"], plant=plant, scenario=scenario,
                                          signals=evidence.signals)),
        },
        in_parent={
            "disturbance": drawn(lambda: disturbance_figure(trajectories, disturbance_path, plant=plant,
                                                            scenario=scenario)),
            "objective": drawn(lambda: objective_trace_figure(evidence, out_dir / FIGURE_FILES["objective"])),
            "tracking_error": drawn(lambda: tracking_error_figure(trajectories, out_dir / FIGURE_FILES["tracking_error"],
                                                                  plant=plant, scenario=scenario)),
        })
    written = None if paths["disturbance"] is None else Path(paths["disturbance"])
    if written is None and disturbance_path.exists():
        disturbance_path.unlink()  # a stale figure from an earlier report would contradict this one
    return FigureSet(objective=Path(paths["objective"]), cv_tracking=Path(paths["cv_tracking"]),
                     tracking_error=Path(paths["tracking_error"]), mv=Path(paths["mv"]), disturbance=written)
