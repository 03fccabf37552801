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

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from pydantic import ValidationError

from ..errors import UserInputError
from ..evidence.atomic import atomic_write_text
from ..evidence.record import EvidenceRecord, load_trajectories
from ..text_safety import markdown_inline
from . import control_quality, sections, tables
from .document import Bullets, Heading, Paragraph, RawTable, render_html, render_markdown
from .figures import write_figures

FORMATS = ("md", "html")
EVIDENCE_FILE = "evidence.json"
TRAJECTORIES_FILE = "trajectories.npz"


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote. ``markdown``/``html`` are ``None`` for a format not asked for."""

    out_dir: Path
    markdown: Path | None
    html: Path | None
    figures: dict[str, Path] = field(default_factory=dict)  # key (see figures.FIGURE_FILES) -> PNG
    skipped_figures: dict[str, str] = field(default_factory=dict)  # key -> why it was not drawn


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


def _failure_blocks(evidence: EvidenceRecord, run_dir: Path) -> list[Any]:
    """The report of a failed design: where it stopped, and everything it had established."""
    name = evidence.plant.get("name", "unnamed plant")
    f = evidence.failure
    blocks: list[Any] = [Heading(1, f"Control design report — {name} (FAILED)")]
    blocks.append(Paragraph(f"autoctl {evidence.autoctl_version}, run created {evidence.created_utc}."))
    items = [f"**Failed in stage** `{f.stage}` with `{f.error_type}`." if f else "**Failed** (no failure record).",
             f"**Message:** {markdown_inline(f.message)}" if f else ""]
    if f and f.field:
        items.append(f"**Field:** {markdown_inline(f.field)}.")
    if f and f.fix:
        items.append(f"**Fix:** {markdown_inline(f.fix)}")
    done = [s.name for s in evidence.stages if s.status == "completed"]
    items.append(f"**Stages completed before the failure:** {', '.join(done) if done else 'none'}.")
    blocks += [Heading(2, "Failure"), Bullets(tuple(i for i in items if i))]
    lin = evidence.linearization or {}
    if lin.get("eigenvalues") is not None:
        eig = [complex(re, im) for re, im in lin["eigenvalues"]]
        unstable = [e for e in eig if e.real > 0]
        text = ", ".join(f"{e.real:.4g}" + (f"{e.imag:+.4g}j" if e.imag else "") for e in eig)
        blocks += [Heading(2, "Linearization at nominal"),
                   Paragraph(f"Open-loop eigenvalues (per time unit): {text or 'none'}; "
                              + (f"{len(unstable)} in the right half-plane." if unstable else "none in the right half-plane."))]
    elif lin.get("error"):
        blocks += [Heading(2, "Linearization at nominal"), Paragraph(f"Not available: {lin['error']}")]
    if evidence.pairing:
        blocks += sections.pairing(evidence)
    if evidence.controller_spec:
        blocks += sections.controller(evidence)
    if evidence.scenario:
        blocks += sections.scenario(evidence)
    blocks += sections.attempts(evidence) + sections.stages(evidence)
    blocks += [Heading(2, "How to reproduce"),
               Paragraph(f"Regenerate this report with `autoctl report {run_dir}`; the evidence it reads is "
                          f"`{run_dir / EVIDENCE_FILE}` (schema `{evidence.schema_id}`, status `failed`).")]
    return blocks


def _build_blocks(evidence: EvidenceRecord, figures: dict[str, Path], skipped: dict[str, str], out_dir: Path,
                 run_dir: Path, trajectories: dict[str, Any] | None = None) -> list[Any]:
    name = evidence.plant.get("name", "unnamed plant")
    blocks: list[Any] = [Heading(1, f"Control design report — {name}")]
    meta = f"autoctl {evidence.autoctl_version}, run created {evidence.created_utc}."
    if evidence.plant.get("description"):
        meta = f"{evidence.plant['description']} — {meta}"
    blocks.append(Paragraph(meta))
    blocks += (sections.summary(evidence) + sections.goals(evidence) + sections.dynamics(evidence) + sections.pairing(evidence)
               + sections.controller(evidence) + sections.scenario(evidence))
    base, opt = evidence.comparison.baseline.metrics, evidence.comparison.optimized.metrics
    tail = base.get("tail_fraction", opt.get("tail_fraction"))
    blocks += [
        Heading(2, "Table I — Normalized error and actuation metrics"),
        Paragraph("Lower is better. Errors are on the normalized tracking error e = r − y"
                   + (f"; the tail is the last {float(tail) * 100:.3g} % of the scenario" if tail is not None else "")
                   + ". % Change = (optimized − baseline) / |baseline| · 100 (— where the baseline is 0). "
                   "Final |e| and the tail are read at the end of the scenario, when every set-point is back at "
                   "nominal; the worst end offset judges each set-point step on its own segment (next section)."),
    ]
    rows_i = tables.error_metrics_table(evidence)
    pairs = (control_quality.step_table(evidence.scenario or {}, trajectories,
                                        band_fraction=control_quality.run_settling_band(evidence))
             if trajectories else [])
    rows_i = tables.with_worst_end_offsets(rows_i, control_quality.worst_end_offsets(pairs))
    blocks.append(RawTable(tables.to_markdown(rows_i), tables.to_html(rows_i)))
    if trajectories:
        blocks += sections.control_quality_section(evidence, trajectories)
    blocks += sections.validation(evidence)
    rows_ii = tables.parameter_table(evidence)
    blocks += [
        Heading(2, "Table II — Controller parameters"),
        Paragraph("Baseline: the parameters the controller generation proposed. Optimized: the tuner's best. "
                   "The local box is the region the tuner searched (the last one, where the trust region "
                   "moved it; see the tuning boxes below)."),
        RawTable(tables.to_markdown(rows_ii), tables.to_html(rows_ii)),
    ]
    blocks += sections.robustness(evidence) + sections.failures(evidence)
    blocks += sections.figures(figures, skipped, out_dir) + sections.attempts(evidence) + sections.stages(evidence)
    blocks += [Heading(2, "How to reproduce"),
               Paragraph(f"Regenerate this report with `autoctl report {run_dir}`; the evidence it reads is "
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
        md_path = _write_shared(out_dir / "report.md", render_markdown(blocks)) if "md" in formats else None
        html_path = _write_shared(out_dir / "report.html", render_html(blocks, title)) if "html" in formats else None
        return ReportFiles(out_dir=out_dir, markdown=md_path, html=html_path)
    evidence, trajectories = load_run(run_dir)
    figure_set = write_figures(evidence, trajectories, out_dir / "figures")
    figures = {k: p for k, p in figure_set.items() if p is not None}
    skipped = {k: "the plant has no measured disturbances." for k, p in figure_set.items() if p is None}
    blocks = _build_blocks(evidence, figures, skipped, out_dir, run_dir, trajectories)
    title = f"Control design report — {evidence.plant.get('name', 'unnamed plant')}"
    md_path = _write_shared(out_dir / "report.md", render_markdown(blocks)) if "md" in formats else None
    html_path = _write_shared(out_dir / "report.html", render_html(blocks, title)) if "html" in formats else None
    return ReportFiles(out_dir=out_dir, markdown=md_path, html=html_path, figures=figures, skipped_figures=skipped)
