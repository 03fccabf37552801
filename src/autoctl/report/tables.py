"""The report's two tables, as data first and as Markdown or HTML second.

* Table I (:func:`error_metrics_table`): normalized error metrics of the baseline and optimized
  controllers, for the aggregate of all CVs and for each CV, plus actuation rows (total variation and
  saturation fraction, for all MVs together and for each MV);
* Table II (:func:`parameter_table`): the PI parameters of both controllers, with the local box the
  tuner searched.

Rows keep the raw floats; only rendering rounds them. Numbers are written like the paper: four
significant digits, scientific notation (``6.561×10⁻⁷``) below ``1e-4`` or from ``1e4`` on. The change
column is ``(optimized − baseline) / |baseline| · 100`` and shows ``—`` where the baseline is zero.

Example:
    >>> rows = error_metrics_table(EvidenceRecord.read("runs/gas"))  # doctest: +SKIP
    >>> print(to_markdown(rows))  # doctest: +SKIP
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass
from typing import Any, ClassVar, Collection, Literal, Sequence

from ..text_safety import markdown_cell

#: Error metrics in the paper's order: key in the metrics dict -> row label.
ERROR_METRICS: tuple[tuple[str, str], ...] = (
    ("mae", "MAE"),
    ("rmse", "RMSE"),
    ("final_abs", "Final |e|"),
    ("max_abs", "Max |e|"),
    ("tail_mae", "Tail MAE"),
    ("tail_rmse", "Tail RMSE"),
)
#: Actuation metrics: key -> row label.
ACTUATION_METRICS: tuple[tuple[str, str], ...] = (
    ("total_variation", "Total variation"),
    ("saturation_fraction", "Saturation fraction"),
)
AGGREGATE_CV_LABEL = "Aggregate"
AGGREGATE_MV_LABEL = "All MVs"
DASH = "—"
NOT_AVAILABLE = "n/a"

Style = Literal["md", "html", "plain"]

_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


# --------------------------------------------------------------------------- numbers
def format_number(value: float | None, *, digits: int = 4, style: Style = "md") -> str:
    """``value`` with ``digits`` significant digits, scientific below 1e-4 and from 1e4 on.

    ``style="md"`` writes ``6.561×10⁻⁷``, ``"html"`` writes ``6.561×10<sup>−7</sup>``, ``"plain"``
    writes ``6.561e-07``. ``None`` and NaN give ``n/a``.

    >>> format_number(0.003095), format_number(6.5612e-7), format_number(0.0)
    ('0.003095', '6.561×10⁻⁷', '0')
    """
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return NOT_AVAILABLE
    value = float(value)
    if math.isinf(value):
        return "∞" if value > 0 else "−∞"
    if value == 0:
        return "0"
    return _styled(f"{value:#.{digits}g}", style)


def format_parameter(value: float | None, *, style: Style = "md") -> str:
    """Parameters get six significant digits without trailing zeros (``1.09273``, ``0.00067``)."""
    if value is None or math.isnan(float(value)):
        return NOT_AVAILABLE
    return _styled(f"{float(value):.6g}", style)


def _styled(text: str, style: Style) -> str:
    """Rewrite Python's ``6.561e-07`` in the requested style."""
    if "e" not in text:
        return text.rstrip(".")
    if style == "plain":
        return text
    mantissa, exponent = text.split("e")
    exponent = str(int(exponent))
    if style == "html":
        return f"{mantissa}×10<sup>{exponent.replace('-', '−')}</sup>"
    return f"{mantissa}×10{exponent.translate(_SUPERSCRIPT)}"


#: Below this a normalized metric is rounding noise (a channel that does not move): its % change is shown as —.
NORMALIZED_NOISE_FLOOR = 1e-12


def percent_change(baseline: float | None, optimized: float | None) -> float | None:
    """``(optimized − baseline) / |baseline| · 100``; ``None`` if the baseline is zero or a value missing."""
    if baseline is None or optimized is None:
        return None
    baseline, optimized = float(baseline), float(optimized)
    if baseline == 0 or not (math.isfinite(baseline) and math.isfinite(optimized)):
        return None
    return (optimized - baseline) / abs(baseline) * 100.0


def format_percent(change: float | None) -> str:
    """``-26.37``, ``+3.10``, or ``—`` when undefined."""
    if change is None:
        return DASH
    return f"{change:+.2f}" if change != 0 else "0.00"


# --------------------------------------------------------------------------- rows
@dataclass(frozen=True)
class MetricRow:
    """One row of Table I: a metric of one channel (or of the aggregate) for both controllers."""

    columns: ClassVar[tuple[str, ...]] = ("Channel", "Metric", "Baseline", "Optimized", "% Change")
    numeric_columns: ClassVar[tuple[int, ...]] = (2, 3, 4)

    group: str  # "error" (normalized tracking error of CVs) or "actuation" (normalized MV movement)
    channel: str  # CV or MV name, AGGREGATE_CV_LABEL or AGGREGATE_MV_LABEL
    metric: str  # key in the metrics dict, e.g. "mae"
    label: str  # e.g. "MAE"
    baseline: float | None
    optimized: float | None
    description: str = ""  # the channel's description from the plant, for the rendered label

    @property
    def change_percent(self) -> float | None:
        # Table I's metrics are normalized (dimensionless, O(1e-3 .. 1) when a channel moves): a baseline
        # below the rounding noise of double-precision sums is no movement, and a change from it no change.
        if self.baseline is not None and abs(float(self.baseline)) < NORMALIZED_NOISE_FLOOR:
            return None
        return percent_change(self.baseline, self.optimized)

    @property
    def channel_label(self) -> str:
        """``P (header pressure)``; the bare name without a description."""
        return f"{self.channel} ({self.description})" if self.description else self.channel

    def cells(self, style: Style) -> list[str]:
        return [self.channel_label, self.label, format_number(self.baseline, style=style),
                format_number(self.optimized, style=style), format_percent(self.change_percent)]


@dataclass(frozen=True)
class ParameterRow:
    """One row of Table II: a controller parameter, both values, and the local box it was tuned in."""

    columns: ClassVar[tuple[str, ...]] = (
        "Parameter", "Loop", "Baseline", "Optimized", "% Change", "Local lower", "Local upper", "Note",
    )
    numeric_columns: ClassVar[tuple[int, ...]] = (2, 3, 4, 5, 6)

    name: str
    loop: str  # "P → m_out, Kp" or "" when the controller spec does not say
    baseline: float | None
    optimized: float | None
    lower: float | None
    upper: float | None

    @property
    def change_percent(self) -> float | None:
        return percent_change(self.baseline, self.optimized)

    @property
    def note(self) -> str:
        """``at upper bound`` / ``at lower bound`` when the optimum sits on the local box."""
        if self.optimized is None or self.lower is None or self.upper is None:
            return ""
        tol = 1e-6 * max(abs(self.upper - self.lower), 1e-300)
        if abs(self.optimized - self.upper) <= tol:
            return "at upper bound"
        if abs(self.optimized - self.lower) <= tol:
            return "at lower bound"
        return ""

    def cells(self, style: Style) -> list[str]:
        return [self.name, self.loop, format_parameter(self.baseline, style=style),
                format_parameter(self.optimized, style=style), format_percent(self.change_percent),
                format_parameter(self.lower, style=style), format_parameter(self.upper, style=style), self.note]


# --------------------------------------------------------------------------- building
def _metric(metrics: dict[str, Any], *path: str) -> float | None:
    node: Any = metrics
    for key in path:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    return None if node is None else float(node)


def error_metrics_table(evidence) -> list[MetricRow]:
    """Table I from an :class:`~autoctl.evidence.record.EvidenceRecord`.

    Rows: the aggregate and each CV × (MAE, RMSE, Final |e|, Max |e|, Tail MAE, Tail RMSE), then all
    MVs and each MV × (total variation, saturation fraction). CVs and MVs keep the evidence's order.
    """
    base = evidence.comparison.baseline.metrics
    opt = evidence.comparison.optimized.metrics
    channels = (evidence.plant or {}).get("channels") or {}

    def about(name: str) -> str:
        return str((channels.get(name) or {}).get("description") or "")

    rows: list[MetricRow] = []
    cvs = list(dict.fromkeys([*base.get("per_cv", {}), *opt.get("per_cv", {})]))
    for channel, path in [(AGGREGATE_CV_LABEL, ("aggregate",))] + [(cv, ("per_cv", cv)) for cv in cvs]:
        for key, label in ERROR_METRICS:
            rows.append(MetricRow("error", channel, key, label, _metric(base, *path, key), _metric(opt, *path, key),
                                  about(channel) if channel in cvs else ""))
    mvs = list(dict.fromkeys([*base.get("per_mv", {}), *opt.get("per_mv", {})]))
    for channel, path in [(AGGREGATE_MV_LABEL, ("actuation_aggregate",))] + [(mv, ("per_mv", mv)) for mv in mvs]:
        for key, label in ACTUATION_METRICS:
            rows.append(MetricRow("actuation", channel, key, label, _metric(base, *path, key),
                                  _metric(opt, *path, key), about(channel) if channel in mvs else ""))
    return rows


WORST_END_OFFSET = ("worst_end_offset_percent", "Worst end offset (% of step)")


def with_worst_end_offsets(rows: list[MetricRow], worst: dict[str, tuple[float, float]]) -> list[MetricRow]:
    """Table I with a "worst end offset" row after each CV's error rows (see report.control_quality).

    ``worst`` maps a CV to its largest per-segment end offset (baseline, optimized), in % of the step.
    """
    out: list[MetricRow] = []
    for i, row in enumerate(rows):
        out.append(row)
        last_of_cv = row.group == "error" and row.channel in worst and (
            i + 1 == len(rows) or (rows[i + 1].group, rows[i + 1].channel) != (row.group, row.channel))
        if last_of_cv:
            b, o = worst[row.channel]
            out.append(MetricRow("error", row.channel, WORST_END_OFFSET[0], WORST_END_OFFSET[1], b, o, row.description))
    return out


def parameter_table(evidence) -> list[ParameterRow]:
    """Table II: every tuned parameter (in ``tuning.parameter_names`` order) with its local box."""
    tuning = evidence.tuning
    base = evidence.comparison.baseline.theta
    opt = evidence.comparison.optimized.theta
    names = list(dict.fromkeys([*tuning.parameter_names, *base, *opt]))
    from ..controller.laws import LAWS

    labels = {param.kind: param.label for law in LAWS.values() for param in law.parameters}  # kp -> Kp
    loops = (evidence.controller_spec or {}).get("loops", [])
    where: dict[str, str] = {}
    for p in (evidence.controller_spec or {}).get("parameters", []):
        try:
            lp = loops[int(p["loop"])]
            kind = labels.get(p.get("kind"), str(p.get("kind", "")))
            inner = f" (on {lp['secondary']})" if str(p.get("kind", "")).endswith("_inner") and lp.get("secondary") else ""
            where[p["name"]] = f"{lp['cv']} → {lp['mv']}, {kind}{inner}"
        except (KeyError, IndexError, TypeError, ValueError):
            continue
    rows = []
    # The box the tuner ended in: the local box itself unless a trust region moved it.
    box_lower = tuning.final_box_lower or tuning.box_lower
    box_upper = tuning.final_box_upper or tuning.box_upper
    for name in names:
        j = tuning.parameter_names.index(name) if name in tuning.parameter_names else None
        lower = box_lower[j] if j is not None and j < len(box_lower) else None
        upper = box_upper[j] if j is not None and j < len(box_upper) else None
        rows.append(ParameterRow(name, where.get(name, ""), base.get(name), opt.get(name), lower, upper))
    return rows


# --------------------------------------------------------------------------- rendering
def markdown_escape(text: str) -> str:
    """Make ``text`` safe inside a Markdown table cell (:func:`autoctl.text_safety.markdown_cell`).

    Control and hidden characters removed, newlines flattened, pipes escaped, HTML escaped, links
    and images neutralized; the report's own `code` and **bold** keep working.
    """
    return markdown_cell(text)


def _numeric(columns: Sequence[str], numeric: Collection[int] | None) -> set[int]:
    return set(range(1, len(columns))) if numeric is None else set(numeric)


def markdown_table(columns: Sequence[str], rows: Sequence[Sequence[str]], *,
                   numeric: Collection[int] | None = None) -> str:
    """A GitHub-flavoured Markdown table; the ``numeric`` columns (default: all but the first) align right."""
    right = _numeric(columns, numeric)
    align = ["---:" if i in right else "---" for i in range(len(columns))]
    lines = ["| " + " | ".join(markdown_escape(c) for c in columns) + " |", "| " + " | ".join(align) + " |"]
    lines += ["| " + " | ".join(markdown_escape(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def html_table(columns: Sequence[str], rows: Sequence[Sequence[str]], *, numeric: Collection[int] | None = None,
               escape_cells: bool = True, css_class: str = "data") -> str:
    """An HTML table; cells are escaped unless ``escape_cells`` is False (pre-rendered HTML)."""
    right = _numeric(columns, numeric)
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = []
    for row in rows:
        cells = []
        for i, cell in enumerate(row):
            text = html.escape(str(cell)) if escape_cells else str(cell)
            cls = ' class="num"' if i in right else ""
            cells.append(f"<td{cls}>{text}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f'<table class="{css_class}"><thead><tr>{head}</tr></thead><tbody>' + "".join(body) + "</tbody></table>"


def to_markdown(rows: Sequence[MetricRow] | Sequence[ParameterRow]) -> str:
    """Table I or II as Markdown. In Table I a channel is named on the first row of its group only."""
    if not rows:
        return "_(no rows)_"
    columns = type(rows[0]).columns
    cells = [row.cells("md") for row in rows]
    if isinstance(rows[0], MetricRow):
        previous = None
        for row, cell in zip(rows, cells):
            key = (row.group, row.channel)
            cell[0] = row.channel_label if key != previous else ""
            previous = key
    return markdown_table(columns, cells, numeric=type(rows[0]).numeric_columns)


def to_html(rows: Sequence[MetricRow] | Sequence[ParameterRow]) -> str:
    """Table I or II as an HTML ``<table>``; Table I groups rows per channel with ``rowspan``."""
    if not rows:
        return "<p><em>(no rows)</em></p>"
    columns = type(rows[0]).columns
    if not isinstance(rows[0], MetricRow):
        cells = []
        for row in rows:  # numbers carry <sup> markup; the text cells are escaped here
            cell = row.cells("html")
            cell[0], cell[1], cell[-1] = html.escape(cell[0]), html.escape(cell[1]), html.escape(cell[-1])
            cells.append(cell)
        return html_table(columns, cells, numeric=type(rows[0]).numeric_columns, escape_cells=False)
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body, i = [], 0
    while i < len(rows):
        j = i
        while j < len(rows) and (rows[j].group, rows[j].channel) == (rows[i].group, rows[i].channel):
            j += 1
        for k in range(i, j):
            cell = rows[k].cells("html")
            first = (f'<th scope="rowgroup" rowspan="{j - i}">{html.escape(rows[k].channel_label)}</th>'
                     if k == i else "")
            sep = ' class="group-start"' if k == i else ""
            body.append(f"<tr{sep}>{first}<td>{html.escape(cell[1])}</td>"
                        + "".join(f'<td class="num">{c}</td>' for c in cell[2:]) + "</tr>")
        i = j
    return f'<table class="data metrics"><thead><tr>{head}</tr></thead><tbody>' + "".join(body) + "</tbody></table>"
