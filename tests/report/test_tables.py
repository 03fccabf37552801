"""Tables I and II: the rendered numbers are the evidence's, rounded to four significant digits."""

from __future__ import annotations

import math
import re
from html.parser import HTMLParser

import pytest

from autoctl.evidence.record import EvidenceRecord
from autoctl.report import tables
from autoctl.report.tables import (
    MetricRow, ParameterRow, error_metrics_table, format_number, format_percent, parameter_table, percent_change,
    to_html, to_markdown,
)

_FROM_SUPERSCRIPT = str.maketrans("⁻⁰¹²³⁴⁵⁶⁷⁸⁹", "-0123456789")


def parse_number(text: str) -> float | None:
    """Inverse of the report's number format (``6.561×10⁻⁷``, ``0.003095``, ``n/a``)."""
    text = text.strip()
    if text in ("n/a", "—", ""):
        return None
    if "×10" in text:
        mantissa, exponent = text.split("×10")
        return float(mantissa) * 10.0 ** int(exponent.translate(_FROM_SUPERSCRIPT))
    return float(text)


def parse_markdown_table(markdown: str, first_header: str) -> list[list[str]]:
    """The body rows of the first table whose header starts with ``first_header``; blank cells filled down."""
    lines = markdown.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f"| {first_header} |"))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
        if rows and cells[0] == "":
            cells[0] = rows[-1][0]
        rows.append(cells)
    return rows


def rounded(value: float) -> float:
    return float(f"{value:.3e}")  # four significant digits, the way the tables round


@pytest.fixture(scope="module")
def evidence(run_dir) -> EvidenceRecord:
    return EvidenceRecord.read(run_dir)


@pytest.mark.parametrize("value, text", [
    (0.003095, "0.003095"), (0.01249, "0.01249"), (0.0015, "0.001500"), (6.5612e-7, "6.561×10⁻⁷"),
    (2.912e-9, "2.912×10⁻⁹"), (0.100287, "0.1003"), (1.0, "1.000"), (0.0, "0"), (12345.0, "1.234×10⁴"),
    (-0.2, "-0.2000"), (None, "n/a"), (float("nan"), "n/a"),
])
def test_format_number_like_the_paper(value, text):
    assert format_number(value) == text


def test_format_number_html_uses_superscripts():
    assert format_number(6.5612e-7, style="html") == "6.561×10<sup>−7</sup>"
    assert format_number(6.5612e-7, style="plain") == "6.561e-07"


@pytest.mark.parametrize("base, opt, change", [
    (3.104e-4, 2.280e-4, (2.280e-4 - 3.104e-4) / 3.104e-4 * 100),
    (-2.0, -1.0, 50.0),  # divides by |baseline|: a rise towards zero is positive
    (0.004691, 0.003143, -32.9993605),
])
def test_percent_change(base, opt, change):
    assert percent_change(base, opt) == pytest.approx(change)


def test_percent_change_undefined_shows_a_dash():
    assert percent_change(0.0, 1.0) is None
    assert percent_change(None, 1.0) is None
    assert percent_change(float("nan"), 1.0) is None
    assert format_percent(None) == "—"
    assert format_percent(-26.3714) == "-26.37"
    assert format_percent(12.5) == "+12.50"


def test_error_table_rows_follow_the_paper(evidence):
    rows = error_metrics_table(evidence)
    errors = [r for r in rows if r.group == "error"]
    assert [r.channel for r in errors[::6]] == ["Aggregate", "P", "T"]
    assert [r.label for r in errors[:6]] == ["MAE", "RMSE", "Final |e|", "Max |e|", "Tail MAE", "Tail RMSE"]
    actuation = [r for r in rows if r.group == "actuation"]
    assert [(r.channel, r.metric) for r in actuation] == [
        (ch, m) for ch in ("All MVs", "m_out", "Q") for m in ("total_variation", "saturation_fraction")]
    assert len(rows) == 18 + 6


def test_error_table_markdown_holds_the_evidence_numbers(evidence):
    base, opt = evidence.comparison.baseline.metrics, evidence.comparison.optimized.metrics
    parsed = parse_markdown_table(to_markdown(error_metrics_table(evidence)), "Channel")
    assert len(parsed) == 24
    keys = dict((label, key) for key, label in tables.ERROR_METRICS + tables.ACTUATION_METRICS)
    for channel, label, b, o, change in parsed:
        name = channel.split(" (")[0]
        key = keys[label]
        if name == "Aggregate":
            b_ref, o_ref = base["aggregate"][key], opt["aggregate"][key]
        elif name == "All MVs":
            b_ref, o_ref = base["actuation_aggregate"][key], opt["actuation_aggregate"][key]
        elif name in base["per_cv"]:
            b_ref, o_ref = base["per_cv"][name][key], opt["per_cv"][name][key]
        else:
            b_ref, o_ref = base["per_mv"][name][key], opt["per_mv"][name][key]
        for text, ref in ((b, b_ref), (o, o_ref)):
            assert parse_number(text) == pytest.approx(rounded(ref), rel=1e-12, abs=0.0)
        if b_ref == 0:
            assert change == "—"
        else:
            assert float(change) == pytest.approx(round((o_ref - b_ref) / abs(b_ref) * 100, 2), abs=1e-9)


def test_zero_baseline_saturation_has_a_dash(evidence):
    row = next(r for r in error_metrics_table(evidence) if r.channel == "Q" and r.metric == "saturation_fraction")
    assert row.baseline == 0.0 and row.optimized > 0
    assert row.cells("md")[-1] == "—"


def test_parameter_table_holds_theta_and_the_local_box(evidence):
    rows = parameter_table(evidence)
    assert [r.name for r in rows] == evidence.tuning.parameter_names
    parsed = parse_markdown_table(to_markdown(rows), "Parameter")
    for (name, loop, b, o, change, lo, hi, note), j in zip(parsed, range(len(rows))):
        assert float(b) == pytest.approx(float(f"{evidence.comparison.baseline.theta[name]:.6g}"))
        assert float(o) == pytest.approx(float(f"{evidence.comparison.optimized.theta[name]:.6g}"))
        assert float(lo) == evidence.tuning.box_lower[j] and float(hi) == evidence.tuning.box_upper[j]
    by_name = {row[0]: row for row in parsed}
    assert by_name["Kp_P"][1] == "P → m_out, Kp"
    assert by_name["Kp_P"][-1] == "at upper bound"  # 1.5 is the local upper bound
    assert by_name["Ki_P"][3] == "0.00067" and by_name["Ki_P"][4] == "-33.00"
    assert by_name["Kp_T"][3] == "1.09273"


def test_parameter_note_at_bounds():
    assert ParameterRow("k", "", 1.0, 0.5, 0.5, 2.0).note == "at lower bound"
    assert ParameterRow("k", "", 1.0, 1.0, 0.5, 2.0).note == ""
    assert ParameterRow("k", "", 1.0, 1.0, None, None).note == ""


class _TableReader(HTMLParser):
    def __init__(self):
        super().__init__()
        self.rowspans, self.cells, self.open = [], [], []

    def handle_starttag(self, tag, attrs):
        self.open.append(tag)
        if tag == "th" and dict(attrs).get("rowspan"):
            self.rowspans.append(int(dict(attrs)["rowspan"]))

    def handle_endtag(self, tag):
        assert self.open and self.open[-1] == tag, f"unbalanced </{tag}>"
        self.open.pop()

    def handle_data(self, data):
        if self.open and self.open[-1] in ("td", "th", "sup"):
            self.cells.append(data)


def test_html_tables_are_well_formed_and_grouped(evidence):
    reader = _TableReader()
    reader.feed(to_html(error_metrics_table(evidence)))
    assert not reader.open
    assert reader.rowspans == [6, 6, 6, 2, 2, 2]
    html_text = to_html(error_metrics_table(evidence))
    assert "×10<sup>−" in html_text and "Final |e|" in html_text
    reader = _TableReader()
    reader.feed(to_html(parameter_table(evidence)))
    assert not reader.open and "at upper bound" in reader.cells


def test_failed_replay_renders_not_available():
    row = MetricRow("error", "P", "mae", "MAE", float("nan"), 0.1)
    assert row.cells("md")[2:] == ["n/a", "0.1000", "—"]
    assert math.isnan(row.baseline)


def test_markdown_cells_are_escaped():
    text = tables.markdown_table(("a", "b"), [("x|y", "line\nbreak")])
    assert "x\\|y" in text and "line break" in text


def test_a_channel_that_does_not_move_shows_no_change_of_its_rounding_noise():
    still = MetricRow("actuation", "Q", "tv", "TV", 3.1e-17, 0.0)
    assert still.change_percent is None and still.cells("plain")[-1] == "—"
    moving = MetricRow("actuation", "Q", "tv", "TV", 2.0e-3, 1.0e-3)
    assert moving.cells("plain")[-1] == "-50.00"
