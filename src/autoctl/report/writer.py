"""The design report: Markdown and self-contained HTML from a run folder's evidence.

:func:`write_report` reads ``evidence.json`` and ``trajectories.npz`` from a run folder, draws the
figures (:mod:`autoctl.report.figures`), builds Tables I and II (:mod:`autoctl.report.tables`) and
writes ``report.md`` and ``report.html`` next to a ``figures/`` folder. The report is one list of
blocks rendered twice, so the Markdown and the HTML always say the same thing. The HTML embeds the
PNGs (base64) and links each to its file, so it can be mailed on its own.

Example:
    >>> files = write_report("runs/gas_preheater")  # doctest: +SKIP
    >>> files.markdown, files.html, files.figures["objective"]  # doctest: +SKIP
"""

from __future__ import annotations

import base64
import html
import os
import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from pydantic import ValidationError

from ..errors import UserInputError
from ..evidence.atomic import atomic_write_text
from ..evidence.record import EvidenceRecord, load_trajectories
from ..text_safety import clean_text, markdown_inline
from . import control_quality
from . import robustness_section as robustness_tables
from . import tables
from .figures import FIGURE_CAPTIONS, write_figures
from .tables import format_number, format_percent, html_table, markdown_table

FORMATS = ("md", "html")
EVIDENCE_FILE = "evidence.json"
TRAJECTORIES_FILE = "trajectories.npz"
REASON_CHARS = 120  # generation errors are truncated to this in the attempts table


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote. ``markdown``/``html`` are ``None`` for a format not asked for."""

    out_dir: Path
    markdown: Path | None
    html: Path | None
    figures: dict[str, Path] = field(default_factory=dict)  # key (see figures.FIGURE_FILES) -> PNG
    skipped_figures: dict[str, str] = field(default_factory=dict)  # key -> why it was not drawn


# --------------------------------------------------------------------------- document blocks
@dataclass(frozen=True)
class _Heading:
    level: int
    text: str


@dataclass(frozen=True)
class _Paragraph:
    text: str  # inline `code` spans and **bold** are the only markup


@dataclass(frozen=True)
class _Bullets:
    items: tuple[str, ...]


@dataclass(frozen=True)
class _Table:
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    numeric: tuple[int, ...] | None = None  # right-aligned columns; default all but the first


@dataclass(frozen=True)
class _RawTable:
    markdown: str
    html: str


@dataclass(frozen=True)
class _Figure:
    key: str
    relpath: str
    path: Path
    caption: str


# Backslash escapes (what text_safety.markdown_inline writes for generated text), `code`, **bold**.
_INLINE = re.compile(r"\\([!-/:-@\[-`{-~])|`([^`]+)`|\*\*([^*]+)\*\*")


def _inline_html(text: str) -> str:
    text = clean_text(text)
    out, pos = [], 0
    for m in _INLINE.finditer(text):
        out.append(html.escape(text[pos:m.start()]))
        if m.group(1) is not None:
            out.append(html.escape(m.group(1)))
        else:
            out.append(f"<code>{html.escape(m.group(2))}</code>" if m.group(2) is not None
                       else f"<strong>{html.escape(m.group(3))}</strong>")
        pos = m.end()
    out.append(html.escape(text[pos:]))
    return "".join(out).replace("\n", "<br>")


def _render_markdown(blocks: Sequence[Any]) -> str:
    parts = []
    for b in blocks:
        if isinstance(b, _Heading):
            parts.append("#" * b.level + " " + b.text)
        elif isinstance(b, _Paragraph):
            parts.append(b.text)
        elif isinstance(b, _Bullets):
            parts.append("\n".join(f"- {item}" for item in b.items))
        elif isinstance(b, _Table):
            parts.append(markdown_table(b.columns, b.rows, numeric=b.numeric))
        elif isinstance(b, _RawTable):
            parts.append(b.markdown)
        elif isinstance(b, _Figure):
            parts.append(f"![{b.caption}]({b.relpath})\n\n*{b.caption}*")
    return "\n\n".join(parts) + "\n"


_CSS = """
body{font-family:-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;max-width:1100px;margin:2em auto;
padding:0 1em;color:#222;line-height:1.45}
h1{border-bottom:2px solid #444;padding-bottom:.2em}h2{border-bottom:1px solid #ccc;margin-top:1.8em}
table.data{border-collapse:collapse;margin:.8em 0;font-size:.92em}
table.data th,table.data td{border:1px solid #ccc;padding:.25em .6em;vertical-align:top}
table.data thead th{background:#f0f0f0}td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
table.metrics tr.group-start td,table.metrics tr.group-start th{border-top:2px solid #888}
th[scope=rowgroup]{text-align:left;background:#fafafa}
figure{margin:1.5em 0}figure img{max-width:100%;border:1px solid #ddd}
figcaption{font-style:italic;color:#444;margin-top:.3em}code{background:#f4f4f4;padding:0 .2em}
"""


def _render_html(blocks: Sequence[Any], title: str, *, embed: bool = True) -> str:
    parts = []
    for b in blocks:
        if isinstance(b, _Heading):
            parts.append(f"<h{b.level}>{html.escape(b.text)}</h{b.level}>")
        elif isinstance(b, _Paragraph):
            parts.append(f"<p>{_inline_html(b.text)}</p>")
        elif isinstance(b, _Bullets):
            parts.append("<ul>" + "".join(f"<li>{_inline_html(i)}</li>" for i in b.items) + "</ul>")
        elif isinstance(b, _Table):
            rows = [[_inline_html(str(c)) for c in row] for row in b.rows]
            parts.append(html_table(b.columns, rows, numeric=b.numeric, escape_cells=False))
        elif isinstance(b, _RawTable):
            parts.append(b.html)
        elif isinstance(b, _Figure):
            src = b.relpath
            if embed:
                src = "data:image/png;base64," + base64.b64encode(b.path.read_bytes()).decode("ascii")
            parts.append(
                f'<figure id="fig-{b.key}"><a href="{html.escape(b.relpath)}">'
                f'<img src="{src}" alt="{html.escape(b.caption)}" data-file="{html.escape(b.relpath)}"></a>'
                f"<figcaption>{html.escape(b.caption)}</figcaption></figure>"
            )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>\n"
        + "\n".join(parts) + "\n</body></html>\n"
    )


# --------------------------------------------------------------------------- loading
def load_run(run_dir: str | Path) -> tuple[EvidenceRecord, dict[str, dict[str, Any]]]:
    """The evidence record and trajectories of a run folder; raises UserInputError naming what is wrong."""
    run_dir = Path(run_dir)
    fix = ("pass the run folder a design run wrote (it holds evidence.json and trajectories.npz), "
           "or rerun the design to produce it.")
    if not run_dir.is_dir():
        raise UserInputError("run_dir", f"{run_dir} is not a folder.", fix)
    for name in (EVIDENCE_FILE, TRAJECTORIES_FILE):
        if not (run_dir / name).is_file():
            raise UserInputError("run_dir", f"{run_dir / name} is missing.", fix)
    try:
        evidence = EvidenceRecord.read(run_dir)
    except ValidationError as exc:
        raise UserInputError(f"{EVIDENCE_FILE}", f"not a valid {EvidenceRecord.__name__} "
                             f"({exc.error_count()} problems, first: {exc.errors()[0]['msg']} at "
                             f"{'.'.join(map(str, exc.errors()[0]['loc']))}).",
                             "rerun the design with this autoctl version; the file may be from another "
                             "version or damaged.") from None
    except ValueError as exc:  # not JSON at all
        raise UserInputError(EVIDENCE_FILE, f"cannot be read ({exc}).", "rerun the design.") from None
    try:
        trajectories = load_trajectories(run_dir / TRAJECTORIES_FILE)
    except (OSError, ValueError, KeyError) as exc:
        raise UserInputError(TRAJECTORIES_FILE, f"cannot be read ({exc}).", "rerun the design.") from None
    for label in ("baseline", "optimized"):
        missing = [f for f in ("t", "y_n", "r_n", "e_n", "u_n", "names") if f not in trajectories.get(label, {})]
        if missing:
            raise UserInputError(f"{TRAJECTORIES_FILE}:{label}",
                                 f"the {label} replay is missing {missing}.", "rerun the design.")
    return evidence, trajectories


def _read_failed(run_dir: Path) -> EvidenceRecord | None:
    """The evidence of a failed design in ``run_dir`` (which has no trajectories), else None."""
    path = run_dir / EVIDENCE_FILE
    if not path.is_file():
        return None
    try:
        evidence = EvidenceRecord.read(path)
    except (ValidationError, ValueError):
        return None  # load_run reports an unreadable record with its own message
    return evidence if evidence.status == "failed" else None


# --------------------------------------------------------------------------- sections
def _n(value: Any) -> str:
    try:
        return format_number(float(value))
    except (TypeError, ValueError):
        return tables.NOT_AVAILABLE


def _seconds(value: Any) -> str:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return tables.NOT_AVAILABLE
    if value >= 7200:
        return f"{value:.1f} s ({value / 3600:.2f} h)"
    if value >= 120:
        return f"{value:.1f} s ({value / 60:.1f} min)"
    return f"{value:.3g} s"


def _model_time(evidence: EvidenceRecord, value: Any) -> str:
    """A time of the model (scenario, settling, probe) in the model's own ``time_unit``."""
    unit = evidence.time_unit or (evidence.plant or {}).get("time_unit") or "s"
    if unit == "s":
        return _seconds(value)
    try:
        return f"{float(value):.4g} {unit}"
    except (TypeError, ValueError):
        return tables.NOT_AVAILABLE


def _channel(evidence: EvidenceRecord, name: str) -> str:
    """``P (header pressure, Pa)`` from the plant's channel table; the bare name when unknown."""
    info = (evidence.plant.get("channels") or {}).get(name) or {}
    extra = ", ".join(x for x in (info.get("description"), info.get("unit")) if x)
    return f"{name} ({extra})" if extra else name


def _summary(evidence: EvidenceRecord) -> list[Any]:
    cmp, tuning = evidence.comparison, evidence.tuning
    j0, j1 = cmp.baseline.metrics.get("objective"), cmp.optimized.metrics.get("objective")
    phases = Counter(e.phase for e in tuning.evaluations)
    phase_text = ", ".join(f"{phases[p]} {p}" for p in ("initial", "seed", "mesh", "bo") if phases[p])
    other = sorted(set(phases) - {"initial", "seed", "mesh", "bo"})
    if other:
        phase_text += ", " + ", ".join(f"{phases[p]} {p}" for p in other)
    failures = sum(1 for e in tuning.evaluations if e.failed)
    items = [
        f"**Objective** J: {_n(j0)} (baseline) → {_n(j1)} (optimized), "
        f"change {format_percent(cmp.objective_change_percent)} %.",
        f"**Evaluations:** {len(tuning.evaluations)} ({phase_text or 'none'}); **failures:** {failures}; "
        f"tuning status `{tuning.status}`.",
        f"**Best evaluation:** #{tuning.best_index + 1} with J = {_n(tuning.best_objective)}.",
        f"**Tuning wall time:** {_seconds(tuning.wall_time_s)}"
        + (f" (surrogate fitting {_seconds(tuning.surrogate_fit_time_s)})"
           if tuning.surrogate_fit_time_s is not None else "") + ".",
    ]
    for label, run in (("baseline", cmp.baseline), ("optimized", cmp.optimized)):
        if run.metrics.get("failed"):
            items.append(f"**The {label} replay failed:** "
                         f"{markdown_inline(run.metrics.get('failure_reason') or 'no reason given')}.")
    return [_Heading(2, "Summary"), _Bullets(tuple(items))]


def _goals(evidence: EvidenceRecord) -> list[Any]:
    """The goals table: per goal the bound, baseline and optimized values, met or missed and by how much."""
    g = evidence.goals
    if not g:
        return []
    mark = {True: "✓ met", False: "✗ missed", None: "? not measured"}
    rows = []
    for b, o in zip(g.get("baseline", []), g.get("optimized", [])):
        label = f"{o['channel']}.{o['goal']}" if o.get("channel") else o["goal"]
        op = "≤" if o["sense"] == "max" else "≥"
        rows.append((f"`{label}`", f"{op} {_n(o['bound'])} {o.get('unit', '')}".rstrip(),
                     "—" if b.get("measured") is None else _n(b["measured"]),
                     "—" if o.get("measured") is None else _n(o["measured"]), mark[o.get("met")],
                     "—" if o.get("margin") is None else _n(o["margin"]),
                     "; ".join(x for x in (o.get("where", ""), o.get("note", "")) if x) or "—",
                     o.get("judged_on") or "—"))
    verdict = ("Every goal is met by the optimized controller." if g.get("all_met") else
               f"Not every goal is met: {len(g.get('unmet', []))} missed, {len(g.get('unmeasured', []))} not measured.")
    text = (f"{verdict} Selection: {g.get('selection', '')}; {g.get('feasible_evaluations', 0)} of "
            f"{len(evidence.tuning.evaluations)} evaluations met every measured goal. Margin = bound − measured "
            "for a maximum, measured − bound for a minimum (negative: missed by that much).")
    if g.get("note"):
        text += f" Scenario: {g['note']}."
    return [_Heading(2, "Design goals"), _Paragraph(text),
            _Table(("goal", "bound", "baseline", "optimized", "verdict", "margin", "where", "judged on"), tuple(rows),
                   numeric=(2, 3, 5))]


def _matrix_table(matrix: Any, rows: Sequence[str], cols: Sequence[str]) -> _Table | None:
    if not isinstance(matrix, list) or not matrix:
        return None
    body = []
    for i, line in enumerate(matrix):
        name = rows[i] if i < len(rows) else f"row {i}"
        body.append((name, *(_n(v) for v in line)))
    ncols = max(len(line) for line in matrix)
    header = ["CV \\ MV", *(cols[j] if j < len(cols) else f"col {j}" for j in range(ncols))]
    return _Table(tuple(header), tuple(body))


def _roles(evidence: EvidenceRecord, role: str) -> list[str]:
    return [n for n, info in (evidence.plant.get("channels") or {}).items() if (info or {}).get("role") == role]


def _pairing(evidence: EvidenceRecord) -> list[Any]:
    p = evidence.pairing or {}
    blocks: list[Any] = [_Heading(2, "Pairing")]
    pairs = p.get("pairs") or []
    if pairs:
        rows = tuple((_channel(evidence, x.get("cv", "?")), _channel(evidence, x.get("mv", "?"))) for x in pairs)
        blocks.append(_Table(("CV", "MV"), rows, numeric=()))
    cvs = _roles(evidence, "cv") or [x.get("cv", "?") for x in pairs]
    mvs = _roles(evidence, "mv") or [x.get("mv", "?") for x in pairs]
    from_linearization = (p.get("probe") or {}).get("method") == "linearization"
    gain_title = ("Gain matrix G (normalized, from the linearization: "
                  + ("steady state" if (p.get("probe") or {}).get("kind") == "steady_state" else "finite horizon") + ")"
                  if from_linearization else "Finite-horizon gain matrix G (normalized, held-step probe)")
    selection = p.get("input_selection")
    paired_mvs = [x.get("mv", "?") for x in pairs]  # with spare MVs the RGA is the paired subsystem's
    for key, title in (("gain_matrix", gain_title),
                       ("rga", "Relative gain array (RGA)" + (" of the chosen square subsystem" if selection else ""))):
        table = _matrix_table(p.get(key), cvs, paired_mvs if key == "rga" and selection else mvs)
        if table is not None:
            blocks += [_Paragraph(f"**{title}:**"), table]
    facts = []
    if p.get("niederlinski_index") is not None:
        ni = float(p["niederlinski_index"])
        unstable = bool(p.get("open_loop_unstable"))
        if unstable:
            # Niederlinski's theorem assumes a stable plant; for an unstable one its sign proves nothing.
            facts.append(f"Niederlinski index NI = {_n(ni)} (computed from the linearization's steady-state gains; "
                         "the plant is open-loop unstable, so NI's stability test does not apply: closed-loop "
                         "stability is checked on the linearized loop instead)")
        else:
            facts.append(f"Niederlinski index NI = {_n(ni)}" + (" (> 0: no instability from closing the loops "
                                                               "with integral action)" if ni > 0 else
                                                               " (≤ 0: this pairing is unstable under integral action)"))
    if p.get("probe_horizon_s") and not from_linearization:
        facts.append(f"probe horizon {_model_time(evidence, p['probe_horizon_s'])}")
    if facts:
        blocks.append(_Paragraph("; ".join(facts) + "."))
    if selection:
        spare = ", ".join(selection.get("spare_mvs") or []) or "none"
        blocks.append(_Paragraph(f"**Input selection:** {selection.get('reason', '')} MVs at their nominal: {spare}."))
    if p.get("rationale"):
        blocks.append(_Paragraph(f"**Rationale:** {markdown_inline(p['rationale'])}"))
    return blocks


def _read_spec(raw: dict):
    """The evidence's controller spec as a :class:`~autoctl.controller.spec.ControllerSpec` (schema 1
    included), or None where it does not validate (a damaged record still gets a report)."""
    from ..controller.spec import ControllerSpec

    try:
        return ControllerSpec.model_validate(raw) if raw else None
    except ValidationError:
        return None


def _controller(evidence: EvidenceRecord) -> list[Any]:
    raw = evidence.controller_spec or {}
    spec = _read_spec(raw)
    blocks: list[Any] = [_Heading(2, "Controller structure")]
    kind = spec.kind if spec is not None else raw.get("kind", "decentralized")
    blocks.append(_Paragraph(f"Kind `{kind}` (one control law per loop), in normalized coordinates: PI loops "
                             "`u = u_ff + sign · (Kp · e + Ki · ∫e dt)`, clipped to the actuator bounds."))
    if spec is not None and "pid" in spec.structures:
        blocks.append(_Paragraph("PID loops (ISA form): `u = u_ff + sign · (Kp · (r_b − y) + Ki · ∫e dt − Kd · D)`, "
                                 "`r_b = r_nom + b · (r − r_nom)`, `D` the derivative of `y − c · r` through the "
                                 "filter `1 / (Tf · s + 1)`."))
    unit = evidence.time_unit or (evidence.plant or {}).get("time_unit") or "s"
    # Each loop's structure as its spec names it, described by its law (controller/laws).
    described = [lp.law().describe(unit) for lp in spec.loops] if spec is not None else [
        str(lp.get("structure", "?")).upper() for lp in raw.get("loops") or []]
    loops = raw.get("loops") or []
    if loops:
        blocks.append(_Table(("Loop", "CV", "MV", "Sign", "Structure"), tuple(
            (str(i), lp.get("cv", "?"), lp.get("mv", "?"), f"{int(lp.get('sign', 1)):+d}", text)
            for i, (lp, text) in enumerate(zip(loops, described), start=1)), numeric=(0, 3)))
    generate = next((st for st in evidence.stages or [] if st.name == "generate"), None)
    reasons = (generate.summary.get("controller_structure") if generate is not None else None) or []
    if reasons:
        blocks.append(_Paragraph("**Why each structure:**"))
        blocks.append(_Bullets(tuple(f"{r.get('cv', '?')}: {str(r.get('structure', 'pi')).upper()}: "
                                     f"{markdown_inline(r.get('reason', ''))}"
                                     for r in reasons)))
    ff = raw.get("feedforward") or []
    if ff:
        blocks.append(_Paragraph("**Feedforward rules:**"))
        rows = tuple((r.get("mv", "?"), f"`{r.get('expression', '')}`", r.get("coordinates", "physical"),
                      r.get("description", "")) for r in ff)
        blocks.append(_Table(("MV", "Expression", "Coordinates", "Description"), rows, numeric=()))
    else:
        blocks.append(_Paragraph("**Feedforward:** none."))
    aw = raw.get("anti_windup") or {}
    kind = aw.get("kind", "none") if isinstance(aw, dict) else str(aw)
    text = f"**Anti-windup:** `{kind}`"
    if isinstance(aw, dict) and aw.get("tracking_time_s") is not None:
        text += f", tracking time {_model_time(evidence, aw['tracking_time_s'])}"
    elif kind == "back_calculation":
        text += ", tracking time Ti = Kp/Ki per loop"
    blocks.append(_Paragraph(text + "."))
    if raw.get("rationale"):
        blocks.append(_Paragraph(f"**Rationale:** {markdown_inline(raw['rationale'])}"))
    return blocks


def _dynamics(evidence: EvidenceRecord) -> list[Any]:
    """Open-loop dynamics, time scales, settling rule and the linearized closed loop (``plant_analysis``)."""
    a = evidence.plant_analysis
    if not a:
        return []
    unit = a.get("time_unit", "s")
    items = []
    lin = a.get("linearization") or {}
    if lin:
        eig = ", ".join(f"{re:.4g}" + (f"{im:+.4g}j" if abs(im) > 1e-12 else "") for re, im in lin.get("eigenvalues", []))
        verdict = ("**open-loop unstable**: every probe ran in closed loop and the gains come from the linearization"
                   if lin.get("open_loop_unstable") else "open-loop stable" + (" with integrating modes"
                                                                               if lin.get("integrating_modes") else ""))
        items.append(f"Linearization at the nominal point: {verdict}; eigenvalues [{eig}] 1/{unit}.")
    ts = a.get("time_scales") or {}
    if ts:
        src = ts.get("sources") or {}
        items.append(f"Time scales ({src.get('dt_control', 'plant')}): control interval {ts.get('dt_control'):.4g} {unit}, "
                     f"{ts.get('rk4_substeps')} RK4 substeps, settling windows {ts.get('settling_initial_horizon'):.4g} "
                     f"to {ts.get('settling_max_horizon'):.4g} {unit}.")
    rule = a.get("settling_rule")
    if rule:
        items.append("Settling rule: " + ("against the set-point (|y − r| within "
                                          f"{100 * a.get('settling_band', 0.02):g} % of the step to the window's end)"
                                          if rule == "setpoint" else "the paper's, against the window's final level")
                     + f"; T_block = {a.get('t_block_factor', 1):g} × the slowest settling time.")
    for label, cl in (a.get("closed_loop") or {}).items():
        off = ((a.get("setpoint_offsets") or {}).get(label) or {}).get("max")
        items.append(f"{label.capitalize()} controller: linearized closed loop "
                     + ("stable" if cl.get("stable") else "**unstable**")
                     + f" (spectral radius {cl.get('spectral_radius', float('nan')):.4g})"
                     + ("" if off is None else f"; largest end-of-segment set-point offset {100 * off:.2f} % of the step")
                     + ".")
    fixed = next((cl.get("fixed_modes") for cl in (a.get("closed_loop") or {}).values() if cl.get("fixed_modes")), None)
    for mode in fixed or ():  # modes the loops cannot act on (analysis/fixed_modes.py), judged apart
        items.append(f"Mode the loops cannot act on: {mode.get('description', '')}.")
    return [_Heading(2, "Plant dynamics and time scales"), _Bullets(tuple(items))] if items else []


def _scenario(evidence: EvidenceRecord) -> list[Any]:
    s = evidence.scenario or {}
    items = []
    if s.get("name"):
        items.append(f"Name: {markdown_inline(s['name'])}.")
    if s.get("duration_s") is not None:
        items.append(f"Duration: {_model_time(evidence, s['duration_s'])}.")
    block = _model_time(evidence, s["t_block_s"]) if s.get("t_block_s") else "not block-built"
    items.append(f"Segment length T_block: {block}.")
    settle = s.get("settling_times_s") or {}
    if settle:
        items.append("Settling times: " + ", ".join(f"`{k}` {_model_time(evidence, v)}" for k, v in settle.items()) + ".")
    text = f"Segments: {len(s.get('segments') or [])}"
    if "events" in s:
        text += f"; events: {len(s.get('events') or [])}"
    items.append(text + ".")
    return [_Heading(2, "Scenario"), _Bullets(tuple(items))]


def _attempts(evidence: EvidenceRecord) -> list[Any]:
    attempts = evidence.generation_attempts
    blocks: list[Any] = [_Heading(2, "Generation attempts")]
    if not attempts:
        return blocks + [_Paragraph("No generation attempts were recorded.")]
    rows, tokens_in, tokens_out, cost = [], 0, 0, 0.0
    for a in attempts:
        if a.get("ok"):
            result = "ok"
        else:
            reason = " ".join(str(a.get("error_reason") or "").split())
            if len(reason) > REASON_CHARS:
                reason = reason[:REASON_CHARS - 1] + "…"
            result = f"{a.get('error_stage') or 'error'}: {reason}" if reason else str(a.get("error_stage") or "error")
        pt, ct, usd = a.get("prompt_tokens"), a.get("completion_tokens"), a.get("cost_usd")
        tokens_in += int(pt or 0)
        tokens_out += int(ct or 0)
        cost += float(usd or 0.0)
        rows.append((str(a.get("task", "?")), str(a.get("attempt", "")), str(a.get("backend", "")), result,
                     "" if pt is None else str(pt), "" if ct is None else str(ct),
                     "" if usd is None else f"{float(usd):.4f}", "yes" if a.get("cached") else "no"))
    ok = sum(1 for a in attempts if a.get("ok"))
    rows.append(("total", str(len(attempts)), "", f"{ok} ok, {len(attempts) - ok} rejected",
                 str(tokens_in), str(tokens_out), f"{cost:.4f}", ""))
    blocks.append(_Table(("Task", "Attempt", "Backend", "Result", "Prompt tokens", "Completion tokens",
                          "Cost (USD)", "Cached"), tuple(rows), numeric=(1, 4, 5, 6)))
    return blocks


def _control_quality(evidence: EvidenceRecord, trajectories: dict[str, Any]) -> list[Any]:
    """Per set-point step: end offset and overshoot (% of the step), settling time; MV movement."""
    pairs = control_quality.step_table(evidence.scenario or {}, trajectories)
    blocks: list[Any] = [_Heading(2, "Control quality per set-point step")]
    if not pairs:
        return blocks + [_Paragraph("The scenario has no set-point step.")]
    band = control_quality.SETTLING_BAND_FRACTION * 100
    blocks.append(_Paragraph(
        "Each set-point step judged on its own segment (baseline / optimized). End offset: |r − y| at the "
        f"segment's end, % of the step. Overshoot: past the set-point in the step's direction, % of the step. "
        f"Settling: until |r − y| stays within {band:g} % of the step to the segment's end."))

    def pct(v: float) -> str:
        return f"{v:.3g}"

    def settle(v: float | None) -> str:
        return "not settled" if v is None else _seconds(v)

    rows = tuple((f"{b.segment}", f"{b.cv}: {b.label}" if b.cv not in b.label else b.label, f"{b.step_n:+.3g}", f"{pct(b.end_offset_percent)} / {pct(o.end_offset_percent)}",
                  f"{pct(b.overshoot_percent)} / {pct(o.overshoot_percent)}",
                  f"{settle(b.settling_time_s)} / {settle(o.settling_time_s)}") for b, o in pairs)
    blocks.append(_Table(("Segment", "Set-point", "Step (normalized)", "End offset %", "Overshoot %", "Settling time"),
                         rows, numeric=(0, 2, 3, 4, 5)))
    tv = control_quality.physical_total_variation(trajectories)
    if tv:
        units = {n: (info or {}).get("unit", "") for n, info in (evidence.plant.get("channels") or {}).items()}
        blocks.append(_Paragraph("**MV total variation** Σ|Δu| in physical units (Table I gives it normalized):"))
        blocks.append(_Table(("MV", "Unit", "Baseline", "Optimized", "% Change"), tuple(
            (mv, units.get(mv, ""), _n(b), _n(o), format_percent(tables.percent_change(b, o)))
            for mv, (b, o) in tv.items()), numeric=(2, 3, 4)))
    return blocks


def _failures(evidence: EvidenceRecord) -> list[Any]:
    groups = control_quality.failure_groups(evidence.tuning.evaluations)
    if not groups:
        return []
    rows = tuple((reason, str(len(numbers)), ", ".join(f"#{n}" for n in numbers)) for reason, numbers in groups)
    return [_Heading(2, "Failed evaluations"),
            _Paragraph("Penalized with J = 1000; grouped by reason (numbers in a reason shown as …)."),
            _Table(("Reason", "Count", "Evaluations"), rows, numeric=(1,))]


def _stages(evidence: EvidenceRecord) -> list[Any]:
    if not evidence.stages:
        return []
    return [_Heading(2, "Stages"), _Table(("Stage", "Status", "Wall time"), tuple(
        (s.name, s.status, _seconds(s.wall_time_s)) for s in evidence.stages), numeric=(2,))]


def _figures(figures: dict[str, Path], skipped: dict[str, str], out_dir: Path) -> list[Any]:
    blocks: list[Any] = [_Heading(2, "Figures")]
    for n, (key, path) in enumerate(figures.items(), start=1):
        rel = path.relative_to(out_dir).as_posix() if path.is_relative_to(out_dir) else str(path)
        blocks.append(_Figure(key, rel, path, f"Figure {n}. {FIGURE_CAPTIONS[key]}"))
    for key, why in skipped.items():
        blocks.append(_Paragraph(f"{FIGURE_CAPTIONS[key].rstrip('.')}: not drawn — {why}"))
    return blocks


def _robustness(evidence: EvidenceRecord) -> list[Any]:
    """Stability margins of both controllers, per-CV change and the tuning boxes."""
    blocks: list[Any] = [_Heading(2, "Robustness and per-CV change")]
    lines = robustness_tables.summary_lines(evidence)
    if lines:
        blocks.append(_Bullets(tuple(lines)))
        blocks.append(_Table(robustness_tables.MARGIN_COLUMNS, tuple(robustness_tables.margin_rows(evidence)),
                             numeric=(2, 3, 4, 5)))
        blocks.append(_Paragraph("Each loop is broken at its MV with the other loops closed, on the plant linearized "
                                 "at nominal; gain margin is the factor the loop gain may rise or fall by "
                                 "(∞: no phase crossover), Ms the peak of |1 / (1 + L)|."))
    else:
        blocks.append(_Paragraph("Margins were not computed (no linearization of this plant)."))
    rows = robustness_tables.cv_change_rows(evidence)
    if rows:
        worse = [r[0] for r in rows if r[-1]]
        blocks.append(_Paragraph("**Per-CV change, baseline → optimized** (same scenario): "
                                 + (f"worse: {', '.join(worse)}." if worse else "no CV got worse.")))
        blocks.append(_Table(robustness_tables.CV_COLUMNS, tuple(rows), numeric=(1, 2, 3, 4, 5, 6)))
    interior = robustness_tables.interior_line(evidence)
    if interior:
        blocks.append(_Paragraph(f"**Tuning box:** {interior}"))
        blocks.append(_Table(robustness_tables.BOX_COLUMNS, tuple(robustness_tables.box_rows(evidence)),
                             numeric=(0, 2, 3)))
    return blocks


def _failure_blocks(evidence: EvidenceRecord, run_dir: Path) -> list[Any]:
    """The report of a failed design: where it stopped, and everything it had established."""
    name = evidence.plant.get("name", "unnamed plant")
    f = evidence.failure
    blocks: list[Any] = [_Heading(1, f"Control design report — {name} (FAILED)")]
    blocks.append(_Paragraph(f"autoctl {evidence.autoctl_version}, run created {evidence.created_utc}."))
    items = [f"**Failed in stage** `{f.stage}` with `{f.error_type}`." if f else "**Failed** (no failure record).",
             f"**Message:** {markdown_inline(f.message)}" if f else ""]
    if f and f.field:
        items.append(f"**Field:** {markdown_inline(f.field)}.")
    if f and f.fix:
        items.append(f"**Fix:** {markdown_inline(f.fix)}")
    done = [s.name for s in evidence.stages if s.status == "completed"]
    items.append(f"**Stages completed before the failure:** {', '.join(done) if done else 'none'}.")
    blocks += [_Heading(2, "Failure"), _Bullets(tuple(i for i in items if i))]
    lin = evidence.linearization or {}
    if lin.get("eigenvalues") is not None:
        eig = [complex(re, im) for re, im in lin["eigenvalues"]]
        unstable = [e for e in eig if e.real > 0]
        text = ", ".join(f"{e.real:.4g}" + (f"{e.imag:+.4g}j" if e.imag else "") for e in eig)
        blocks += [_Heading(2, "Linearization at nominal"),
                   _Paragraph(f"Open-loop eigenvalues (per time unit): {text or 'none'}; "
                              + (f"{len(unstable)} in the right half-plane." if unstable else "none in the right half-plane."))]
    elif lin.get("error"):
        blocks += [_Heading(2, "Linearization at nominal"), _Paragraph(f"Not available: {lin['error']}")]
    if evidence.pairing:
        blocks += _pairing(evidence)
    if evidence.controller_spec:
        blocks += _controller(evidence)
    if evidence.scenario:
        blocks += _scenario(evidence)
    blocks += _attempts(evidence) + _stages(evidence)
    blocks += [_Heading(2, "How to reproduce"),
               _Paragraph(f"Regenerate this report with `autoctl report {run_dir}`; the evidence it reads is "
                          f"`{run_dir / EVIDENCE_FILE}` (schema `{evidence.schema_id}`, status `failed`).")]
    return blocks


def _build_blocks(evidence: EvidenceRecord, figures: dict[str, Path], skipped: dict[str, str], out_dir: Path,
                 run_dir: Path, trajectories: dict[str, Any] | None = None) -> list[Any]:
    name = evidence.plant.get("name", "unnamed plant")
    blocks: list[Any] = [_Heading(1, f"Control design report — {name}")]
    meta = f"autoctl {evidence.autoctl_version}, run created {evidence.created_utc}."
    if evidence.plant.get("description"):
        meta = f"{evidence.plant['description']} — {meta}"
    blocks.append(_Paragraph(meta))
    blocks += (_summary(evidence) + _goals(evidence) + _dynamics(evidence) + _pairing(evidence)
               + _controller(evidence) + _scenario(evidence))
    base, opt = evidence.comparison.baseline.metrics, evidence.comparison.optimized.metrics
    tail = base.get("tail_fraction", opt.get("tail_fraction"))
    blocks += [
        _Heading(2, "Table I — Normalized error and actuation metrics"),
        _Paragraph("Lower is better. Errors are on the normalized tracking error e = r − y"
                   + (f"; the tail is the last {float(tail) * 100:.3g} % of the scenario" if tail is not None else "")
                   + ". % Change = (optimized − baseline) / |baseline| · 100 (— where the baseline is 0). "
                   "Final |e| and the tail are read at the end of the scenario, when every set-point is back at "
                   "nominal; the worst end offset judges each set-point step on its own segment (next section)."),
    ]
    rows_i = tables.error_metrics_table(evidence)
    pairs = control_quality.step_table(evidence.scenario or {}, trajectories) if trajectories else []
    rows_i = tables.with_worst_end_offsets(rows_i, control_quality.worst_end_offsets(pairs))
    blocks.append(_RawTable(tables.to_markdown(rows_i), tables.to_html(rows_i)))
    if trajectories:
        blocks += _control_quality(evidence, trajectories)
    rows_ii = tables.parameter_table(evidence)
    blocks += [
        _Heading(2, "Table II — Controller parameters"),
        _Paragraph("Baseline: the parameters the controller generation proposed. Optimized: the tuner's best. "
                   "The local box is the region the tuner searched (the last one, where the trust region "
                   "moved it; see the tuning boxes below)."),
        _RawTable(tables.to_markdown(rows_ii), tables.to_html(rows_ii)),
    ]
    blocks += _robustness(evidence) + _failures(evidence)
    blocks += _figures(figures, skipped, out_dir) + _attempts(evidence) + _stages(evidence)
    blocks += [_Heading(2, "How to reproduce"),
               _Paragraph(f"Regenerate this report with `autoctl report {run_dir}`; the evidence it reads is "
                          f"`{run_dir / EVIDENCE_FILE}` (schema `{evidence.schema_id}`).")]
    return blocks


# --------------------------------------------------------------------------- entry point
def _write_shared(path: Path, text: str) -> Path:
    """Atomic write, then mode 0644: a report is made to be read by others, and the temporary file
    behind the atomic write is private (0600). (Reading the umask would mean setting it: not thread-safe.)"""
    atomic_write_text(path, text)
    os.chmod(path, 0o644)
    return path


def write_report(run_dir: str | Path, *, out_dir: str | Path | None = None,
                 formats: Sequence[str] = FORMATS) -> ReportFiles:
    """Write the report of the run in ``run_dir``.

    Args:
        run_dir: a run folder holding ``evidence.json`` and ``trajectories.npz``.
        out_dir: where to write ``report.md``, ``report.html`` and ``figures/``; default ``run_dir/report``.
        formats: any of ``"md"`` and ``"html"``.

    Returns:
        The paths written.

    Raises:
        UserInputError: ``run_dir`` lacks a file or holds an unreadable one, or a format is unknown.
        RunFolderError: a design is running in ``run_dir``.
    """
    formats = (formats,) if isinstance(formats, str) else tuple(formats)
    unknown = [f for f in formats if f not in FORMATS]
    if unknown or not formats:
        raise UserInputError("formats", f"{unknown or 'nothing'} requested.", f"use one or more of {list(FORMATS)}.")
    run_dir = Path(run_dir)
    out_dir = Path(out_dir) if out_dir is not None else run_dir / "report"
    from ..runfolder import RunFolderLock, clean_temporaries

    if not run_dir.is_dir() or not out_dir.resolve().is_relative_to(run_dir.resolve()):
        # Nothing to lock (the error names the folder), or written elsewhere: the run folder is only read.
        return _write_report_files(run_dir, out_dir, formats)
    # Written into the run folder: not while a design is writing there.
    with RunFolderLock(run_dir, purpose="report"):
        if out_dir.is_dir():
            clean_temporaries(out_dir)
        return _write_report_files(run_dir, out_dir, formats)


def _write_report_files(run_dir: Path, out_dir: Path, formats) -> ReportFiles:
    failed = _read_failed(run_dir)
    if failed is not None:
        blocks = _failure_blocks(failed, run_dir)
        title = f"Control design report — {failed.plant.get('name', 'unnamed plant')} (FAILED)"
        md_path = _write_shared(out_dir / "report.md", _render_markdown(blocks)) if "md" in formats else None
        html_path = _write_shared(out_dir / "report.html", _render_html(blocks, title)) if "html" in formats else None
        return ReportFiles(out_dir=out_dir, markdown=md_path, html=html_path)
    evidence, trajectories = load_run(run_dir)
    figure_set = write_figures(evidence, trajectories, out_dir / "figures")
    figures = {k: p for k, p in figure_set.items() if p is not None}
    skipped = {k: "the plant has no measured disturbances." for k, p in figure_set.items() if p is None}
    blocks = _build_blocks(evidence, figures, skipped, out_dir, run_dir, trajectories)
    title = f"Control design report — {evidence.plant.get('name', 'unnamed plant')}"
    md_path = _write_shared(out_dir / "report.md", _render_markdown(blocks)) if "md" in formats else None
    html_path = _write_shared(out_dir / "report.html", _render_html(blocks, title)) if "html" in formats else None
    return ReportFiles(out_dir=out_dir, markdown=md_path, html=html_path, figures=figures, skipped_figures=skipped)
