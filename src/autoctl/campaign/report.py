"""The campaign report: per-factor summaries and two figures, from the campaign table.

``report.md`` in the campaign folder holds

* one table per factor with more than one level: designs, completed, success rate, and the median
  and interquartile range (25th–75th percentile) of the objective change ``reduction_percent``
  over the completed designs (negative is better);
* ``figures/reduction_by_preset_and_plant.png``: a box plot of the reduction per (plant, preset);
* ``figures/success_plant_x_preset.png``: a heat map of the success rate, plant × preset;
* the list of designs that failed or raised, with their reason.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..evidence.atomic import atomic_write_text
from .results import FACTOR_COLUMNS

BOX_PLOT = "figures/reduction_by_preset_and_plant.png"
HEAT_MAP = "figures/success_plant_x_preset.png"


def _levels(rows, column) -> list:
    return sorted({r.get(column) for r in rows}, key=lambda v: (v is None, str(v)))


def factor_summary(rows: list[dict[str, Any]], column: str) -> list[dict[str, Any]]:
    """Per level of ``column``: n, completed, success rate, median and IQR of the reduction (%)."""
    summary = []
    for level in _levels(rows, column):
        group = [r for r in rows if r.get(column) == level]
        reductions = np.array([r["reduction_percent"] for r in group
                               if r.get("status") == "completed" and r.get("reduction_percent") is not None], float)
        q25, median, q75 = (np.percentile(reductions, [25, 50, 75]) if reductions.size else (np.nan,) * 3)
        summary.append({"level": level, "designs": len(group),
                        "completed": sum(r.get("status") == "completed" for r in group),
                        "success_rate": sum(bool(r.get("success")) for r in group) / len(group),
                        "median_reduction_percent": float(median), "iqr_reduction_percent": (float(q25), float(q75))})
    return summary


def _fmt(value: float) -> str:
    return "—" if value is None or not np.isfinite(value) else f"{value:+.1f}"


def _markdown_summary(rows, column) -> str:
    lines = [f"### by {column}", "", f"| {column} | designs | completed | success | median reduction % | IQR % |",
             "| --- | ---: | ---: | ---: | ---: | --- |"]
    for s in factor_summary(rows, column):
        lo, hi = s["iqr_reduction_percent"]
        lines.append(f"| {s['level'] if s['level'] is not None else '(default)'} | {s['designs']} | {s['completed']} | "
                     f"{s['success_rate']:.0%} | {_fmt(s['median_reduction_percent'])} | {_fmt(lo)} … {_fmt(hi)} |")
    return "\n".join(lines)


def reduction_box_plot(rows: list[dict[str, Any]], path: Path) -> Path:
    from ..report.figures import _pyplot, _save

    plt = _pyplot()
    groups, labels = [], []
    for plant in _levels(rows, "plant"):
        for preset in _levels(rows, "preset"):
            values = [r["reduction_percent"] for r in rows if r.get("plant") == plant and r.get("preset") == preset
                      and r.get("status") == "completed" and r.get("reduction_percent") is not None]
            if values:
                groups.append(values)
                labels.append(f"{plant}\n{preset}")
    fig, ax = plt.subplots(figsize=(max(4.0, 1.3 * len(groups) + 1.5), 3.6))
    if groups:
        ax.boxplot(groups, showmeans=False)
        for k, values in enumerate(groups, start=1):  # the designs themselves: a box of 3 hides little
            ax.plot([k] * len(values), values, "o", ms=3, color="0.3", alpha=0.7)
        ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=8)
    else:
        ax.text(0.5, 0.5, "no completed design yet", ha="center", va="center", transform=ax.transAxes)
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_ylabel("objective change J*/J0 − 1 [%]")
    ax.set_title("reduction per plant and preset (lower is better)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def success_heat_map(rows: list[dict[str, Any]], path: Path) -> Path:
    from ..report.figures import _pyplot, _save

    plt = _pyplot()
    plants, presets = _levels(rows, "plant"), _levels(rows, "preset")
    rate = np.full((len(plants), len(presets)), np.nan)
    counts = np.zeros_like(rate, dtype=int)
    for i, plant in enumerate(plants):
        for j, preset in enumerate(presets):
            group = [r for r in rows if r.get("plant") == plant and r.get("preset") == preset]
            if group:
                rate[i, j] = sum(bool(r.get("success")) for r in group) / len(group)
                counts[i, j] = len(group)
    fig, ax = plt.subplots(figsize=(1.6 * len(presets) + 2.5, 0.7 * len(plants) + 1.6))
    image = ax.imshow(rate, vmin=0.0, vmax=1.0, cmap="RdYlGn", aspect="auto")
    ax.set_xticks(range(len(presets)), [str(p) for p in presets])
    ax.set_yticks(range(len(plants)), [str(p) for p in plants])
    for i in range(len(plants)):
        for j in range(len(presets)):
            text = "—" if np.isnan(rate[i, j]) else f"{rate[i, j]:.0%}\n(n={counts[i, j]})"
            ax.text(j, i, text, ha="center", va="center", fontsize=8)
    fig.colorbar(image, ax=ax, label="success rate")
    ax.set_title("success, plant × preset", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def write_campaign_report(out_dir: Path, rows: list[dict[str, Any]], *, title: str = "campaign") -> Path:
    """Write ``report.md`` and its two figures into the campaign folder; returns the Markdown path."""
    out_dir = Path(out_dir)
    reduction_box_plot(rows, out_dir / BOX_PLOT)
    success_heat_map(rows, out_dir / HEAT_MAP)
    statuses = {s: sum(r.get("status") == s for r in rows) for s in ("completed", "failed", "error", "pending")}
    varied = [c for c in FACTOR_COLUMNS if len(_levels(rows, c)) > 1] or ["plant"]
    parts = [
        f"# Campaign report: {title}", "",
        f"{len(rows)} designs: " + ", ".join(f"{n} {s}" for s, n in statuses.items() if n) + ". "
        "Reduction = J*/J0 − 1 in percent (negative is better), over completed designs; success = completed, "
        "optimized replay without failure, J* ≤ J0, no goal missed, the loop margins met and no validation step "
        "oscillating or lost where the initial controller held. Table: `campaign.csv`.", "",
        "## Per-factor summaries", "",
        *[_markdown_summary(rows, c) + "\n" for c in varied],
        "## Figures", "", f"![reduction per plant and preset]({BOX_PLOT})", "", f"![success plant x preset]({HEAT_MAP})", "",
    ]
    problems = [r for r in rows if r.get("status") in ("failed", "error")]
    if problems:
        parts += ["## Failed designs", "", "| design | status | reason |", "| --- | --- | --- |"]
        parts += [f"| {r['design_id']} | {r['status']} | {str(r.get('error') or '').replace('|', '/')[:300]} |"
                  for r in problems]
        parts.append("")
    return atomic_write_text(out_dir / "report.md", "\n".join(parts))
