"""The sections of a design report, each a function of the evidence that returns document blocks.

:mod:`autoctl.report.writer` assembles them (success and failure reports); each section reads only
the evidence (and, for the control quality, the replayed trajectories) and escapes every text that
came from a backend or the plant file (:func:`~autoctl.text_safety.markdown_inline`).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any, Sequence

from pydantic import ValidationError

from ..evidence.record import EvidenceRecord
from ..text_safety import markdown_inline
from . import control_quality
from . import robustness_section as robustness_tables
from . import tables
from .document import Bullets, Figure, Heading, Paragraph, Table
from .figures import FIGURE_CAPTIONS
from .tables import format_number, format_percent

REASON_CHARS = 120  # generation errors are truncated to this in the attempts table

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


def summary(evidence: EvidenceRecord) -> list[Any]:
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
    return [Heading(2, "Summary"), Bullets(tuple(items))]


def goals(evidence: EvidenceRecord) -> list[Any]:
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
    return [Heading(2, "Design goals"), Paragraph(text),
            Table(("goal", "bound", "baseline", "optimized", "verdict", "margin", "where", "judged on"), tuple(rows),
                   numeric=(2, 3, 5))]


def _matrix_table(matrix: Any, rows: Sequence[str], cols: Sequence[str]) -> Table | None:
    if not isinstance(matrix, list) or not matrix:
        return None
    body = []
    for i, line in enumerate(matrix):
        name = rows[i] if i < len(rows) else f"row {i}"
        body.append((name, *(_n(v) for v in line)))
    ncols = max(len(line) for line in matrix)
    header = ["CV \\ MV", *(cols[j] if j < len(cols) else f"col {j}" for j in range(ncols))]
    return Table(tuple(header), tuple(body))


def _roles(evidence: EvidenceRecord, role: str) -> list[str]:
    return [n for n, info in (evidence.plant.get("channels") or {}).items() if (info or {}).get("role") == role]


def pairing(evidence: EvidenceRecord) -> list[Any]:
    p = evidence.pairing or {}
    blocks: list[Any] = [Heading(2, "Pairing")]
    pairs = p.get("pairs") or []
    if pairs:
        rows = tuple((_channel(evidence, x.get("cv", "?")), _channel(evidence, x.get("mv", "?"))) for x in pairs)
        blocks.append(Table(("CV", "MV"), rows, numeric=()))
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
            blocks += [Paragraph(f"**{title}:**"), table]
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
        blocks.append(Paragraph("; ".join(facts) + "."))
    if selection:
        spare = ", ".join(selection.get("spare_mvs") or []) or "none"
        blocks.append(Paragraph(f"**Input selection:** {selection.get('reason', '')} MVs at their nominal: {spare}."))
    if p.get("rationale"):
        blocks.append(Paragraph(f"**Rationale:** {markdown_inline(p['rationale'])}"))
    return blocks


def _read_spec(raw: dict):
    """The evidence's controller spec as a :class:`~autoctl.controller.spec.ControllerSpec` (schema 1
    included), or None where it does not validate (a damaged record still gets a report)."""
    from ..controller.spec import ControllerSpec

    try:
        return ControllerSpec.model_validate(raw) if raw else None
    except ValidationError:
        return None


def controller(evidence: EvidenceRecord) -> list[Any]:
    raw = evidence.controller_spec or {}
    spec = _read_spec(raw)
    blocks: list[Any] = [Heading(2, "Controller structure")]
    kind = spec.kind if spec is not None else raw.get("kind", "decentralized")
    mixed = spec is not None and spec.decoupler is not None
    blocks.append(Paragraph(f"Kind `{kind}` (one control law per loop" + (", their outputs mixed by a static "
                            "decoupler" if mixed else "") + "), in normalized coordinates: PI loops "
                            "`u = u_ff + sign · (Kp · e + Ki · ∫e dt)`" + (" (through `D`, below)" if mixed else "")
                            + ", clipped to the actuator bounds."))
    if spec is not None and "pid" in spec.structures:
        blocks.append(Paragraph("PID loops (ISA form): `u = u_ff + sign · (Kp · (r_b − y) + Ki · ∫e dt − Kd · D)`, "
                                 "`r_b = r_nom + b · (r − r_nom)`, `D` the derivative of `y − c · r` through the "
                                 "filter `1 / (Tf · s + 1)`."))
    unit = evidence.time_unit or (evidence.plant or {}).get("time_unit") or "s"
    # Each loop's structure as its spec names it, described by its law (controller/laws).
    described = [lp.law().describe(unit) for lp in spec.loops] if spec is not None else [
        str(lp.get("structure", "?")).upper() for lp in raw.get("loops") or []]
    loops = raw.get("loops") or []
    if loops:
        blocks.append(Table(("Loop", "CV", "MV", "Sign", "Structure"), tuple(
            (str(i), lp.get("cv", "?"), lp.get("mv", "?"), f"{int(lp.get('sign', 1)):+d}", text)
            for i, (lp, text) in enumerate(zip(loops, described), start=1)), numeric=(0, 3)))
    generate = next((st for st in evidence.stages or [] if st.name == "generate"), None)
    reasons = (generate.summary.get("controller_structure") if generate is not None else None) or []
    if reasons:
        blocks.append(Paragraph("**Why each structure:**"))
        blocks.append(Bullets(tuple(f"{r.get('cv', '?')}: {str(r.get('structure', 'pi')).upper()}: "
                                     f"{markdown_inline(r.get('reason', ''))}"
                                     for r in reasons)))
    decoupler = spec.decoupler if spec is not None else None
    if decoupler is not None:
        outputs = [f"v_{lp.cv}" for lp in spec.loops]
        blocks.append(Paragraph("**Static decoupler:** the loops' outputs `v` are mixed before the MVs, "
                                "`u[MV of loop r] = u_ff + Σ_c D[r][c] · v_c` (normalized), then clipped; the loops "
                                "are tuned and analysed on the decoupled plant `G · D`, and anti-windup acts through "
                                f"`D`. {markdown_inline(decoupler.description)}"))
        blocks.append(Table(("MV", *outputs), tuple((lp.mv, *(f"{v:.4g}" for v in row))
                                                    for lp, row in zip(spec.loops, decoupler.matrix)),
                            numeric=tuple(range(1, len(outputs) + 1))))
    ff = raw.get("feedforward") or []
    if ff:
        blocks.append(Paragraph("**Feedforward rules:**"))
        rows = tuple((r.get("mv", "?"), f"`{r.get('expression', '')}`", r.get("coordinates", "physical"),
                      r.get("description", "")) for r in ff)
        blocks.append(Table(("MV", "Expression", "Coordinates", "Description"), rows, numeric=()))
    else:
        blocks.append(Paragraph("**Feedforward:** none."))
    aw = raw.get("anti_windup") or {}
    kind = aw.get("kind", "none") if isinstance(aw, dict) else str(aw)
    text = f"**Anti-windup:** `{kind}`"
    if isinstance(aw, dict) and aw.get("tracking_time_s") is not None:
        text += f", tracking time {_model_time(evidence, aw['tracking_time_s'])}"
    elif kind == "back_calculation":
        text += ", tracking time Ti = Kp/Ki per loop"
    blocks.append(Paragraph(text + "."))
    if raw.get("rationale"):
        blocks.append(Paragraph(f"**Rationale:** {markdown_inline(raw['rationale'])}"))
    return blocks


def dynamics(evidence: EvidenceRecord) -> list[Any]:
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
    return [Heading(2, "Plant dynamics and time scales"), Bullets(tuple(items))] if items else []


def scenario(evidence: EvidenceRecord) -> list[Any]:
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
    return [Heading(2, "Scenario"), Bullets(tuple(items))]


def attempts(evidence: EvidenceRecord) -> list[Any]:
    attempts = evidence.generation_attempts
    blocks: list[Any] = [Heading(2, "Generation attempts")]
    if not attempts:
        return blocks + [Paragraph("No generation attempts were recorded.")]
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
    blocks.append(Table(("Task", "Attempt", "Backend", "Result", "Prompt tokens", "Completion tokens",
                          "Cost (USD)", "Cached"), tuple(rows), numeric=(1, 4, 5, 6)))
    return blocks


def control_quality_section(evidence: EvidenceRecord, trajectories: dict[str, Any]) -> list[Any]:
    """Per set-point step: end offset and overshoot (% of the step), settling time; MV movement."""
    band_fraction = control_quality.run_settling_band(evidence)
    pairs = control_quality.step_table(evidence.scenario or {}, trajectories, band_fraction=band_fraction)
    blocks: list[Any] = [Heading(2, "Control quality per set-point step")]
    if not pairs:
        return blocks + [Paragraph("The scenario has no set-point step.")]
    band = band_fraction * 100
    blocks.append(Paragraph(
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
    blocks.append(Table(("Segment", "Set-point", "Step (normalized)", "End offset %", "Overshoot %", "Settling time"),
                         rows, numeric=(0, 2, 3, 4, 5)))
    tv = control_quality.physical_total_variation(trajectories)
    if tv:
        units = {n: (info or {}).get("unit", "") for n, info in (evidence.plant.get("channels") or {}).items()}
        blocks.append(Paragraph("**MV total variation** Σ|Δu| in physical units (Table I gives it normalized):"))
        blocks.append(Table(("MV", "Unit", "Baseline", "Optimized", "% Change"), tuple(
            (mv, units.get(mv, ""), _n(b), _n(o), format_percent(tables.percent_change(b, o)))
            for mv, (b, o) in tv.items()), numeric=(2, 3, 4)))
    return blocks


def validation(evidence: EvidenceRecord) -> list[Any]:
    """Both controllers on the steps beyond the tuning scenario (:mod:`autoctl.orchestration.validation`)."""
    v = evidence.validation
    if not v:
        return []
    blocks: list[Any] = [Heading(2, "Validation beyond the tuning scenario")]
    band = 100 * float(v.get("band_fraction", 0.02))
    penalized = ("The tuner penalized, like a fragile one, every candidate that would have been the best so far "
                 "but was unstable or oscillated on a step where the baseline does neither."
                 if v.get("tuner_penalizes") else
                 "The tuner did not see these steps (only the auto preset without goals holds candidates to them).")
    blocks.append(Paragraph(
        f"Each looped set-point, then each measured disturbance the scenario steps, stepped "
        f"{float(v.get('step_factor', 3)):g}x the tuning scenario's largest step, up and down, each held for "
        f"{_model_time(evidence, v.get('segment_length'))}. Verdicts: passed (within {band:g} % of the step by the "
        "segment's end; after a disturbance step every CV, on the set-point steps' scale), not settled, oscillates "
        f"(an unsettled loop crossing the band back and forth in the segment's second half), unstable (the run "
        f"fails). {penalized}" + (" An operating point the plant lists is moved to from the nominal point (its "
                                  "set-points and disturbances at once), held a segment and judged like a load change, "
                                  "on the scale of its largest set-point move."
                                  if any(row.get("signal") == "operating_point" for row in v.get("steps") or ())
                                  else "")))

    def verdict(entry: dict) -> str:
        when = entry.get("settling_time")
        return str(entry.get("verdict", "")) + ("" if when is None else f" ({_model_time(evidence, when)})")

    rows = tuple((markdown_inline(str(row.get("channel", row.get("cv", "")))),
                  {"disturbance": "disturbance", "operating_point": "operating point"}.get(
                      str(row.get("signal")), "set-point"),
                  f"{float(row.get('step_n', 0.0)):+.3g}", verdict(row["initial"]), verdict(row["optimized"]),
                  markdown_inline(str(row["optimized"].get("detail") or row["initial"].get("detail") or "")))
                 for row in v.get("steps") or [])
    if rows:
        blocks.append(Table(("Channel", "Step of", "Step (normalized)", "Baseline", "Optimized", "Detail"), rows,
                            numeric=(2,)))
    notices = [markdown_inline(str(n)) for n in v.get("notices") or []]
    if notices:
        blocks.append(Bullets(tuple(notices)))
    return blocks


def failures(evidence: EvidenceRecord) -> list[Any]:
    groups = control_quality.failure_groups(evidence.tuning.evaluations)
    if not groups:
        return []
    rows = tuple((reason, str(len(numbers)), ", ".join(f"#{n}" for n in numbers)) for reason, numbers in groups)
    return [Heading(2, "Failed evaluations"),
            Paragraph("Penalized with J = 1000; grouped by reason (numbers in a reason shown as …)."),
            Table(("Reason", "Count", "Evaluations"), rows, numeric=(1,))]


def stages(evidence: EvidenceRecord) -> list[Any]:
    if not evidence.stages:
        return []
    return [Heading(2, "Stages"), Table(("Stage", "Status", "Wall time"), tuple(
        (s.name, s.status, _seconds(s.wall_time_s)) for s in evidence.stages), numeric=(2,))]


def figures(drawn: dict[str, Path], skipped: dict[str, str], out_dir: Path) -> list[Any]:
    """The drawn figures (key -> PNG under ``out_dir``), numbered, and a line for each one not drawn."""
    blocks: list[Any] = [Heading(2, "Figures")]
    for n, (key, path) in enumerate(drawn.items(), start=1):
        rel = path.relative_to(out_dir).as_posix() if path.is_relative_to(out_dir) else str(path)
        blocks.append(Figure(key, rel, path, f"Figure {n}. {FIGURE_CAPTIONS[key]}"))
    for key, why in skipped.items():
        blocks.append(Paragraph(f"{FIGURE_CAPTIONS[key].rstrip('.')}: not drawn — {why}"))
    return blocks


def robustness(evidence: EvidenceRecord) -> list[Any]:
    """Stability margins of both controllers, per-CV change and the tuning boxes."""
    blocks: list[Any] = [Heading(2, "Robustness and per-CV change")]
    whole = robustness_tables.whole_controller_lines(evidence)
    lines = robustness_tables.summary_lines(evidence)
    if whole:  # valve-position or cascade control: the closed-loop eigenvalues, no loop-at-a-time margins
        blocks.append(Bullets(tuple(whole)))
    elif lines:
        blocks.append(Bullets(tuple(lines)))
        blocks.append(Table(robustness_tables.MARGIN_COLUMNS, tuple(robustness_tables.margin_rows(evidence)),
                             numeric=(2, 3, 4, 5)))
        blocks.append(Paragraph("Each loop is broken at its MV with the other loops closed, on the plant linearized "
                                 "at nominal; gain margin is the factor the loop gain may rise or fall by "
                                 "(∞: no phase crossover), Ms the peak of |1 / (1 + L)|."))
    else:
        blocks.append(Paragraph("Margins were not computed (no linearization of this plant)."))
    rows = robustness_tables.cv_change_rows(evidence)
    if rows:
        worse = [r[0] for r in rows if r[-1]]
        blocks.append(Paragraph("**Per-CV change, baseline → optimized** (same scenario): "
                                 + (f"worse: {', '.join(worse)}." if worse else "no CV got worse.")))
        blocks.append(Table(robustness_tables.CV_COLUMNS, tuple(rows), numeric=(1, 2, 3, 4, 5, 6)))
    interior = robustness_tables.interior_line(evidence)
    if interior:
        blocks.append(Paragraph(f"**Tuning box:** {interior}"))
        blocks.append(Table(robustness_tables.BOX_COLUMNS, tuple(robustness_tables.box_rows(evidence)),
                             numeric=(0, 2, 3)))
    return blocks
