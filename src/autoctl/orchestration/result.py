"""What :func:`~autoctl.design` returns: the artifacts, both replays, the tuning record, the evidence."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..controller.spec import ControllerSpec
from ..evidence.record import EvidenceRecord
from ..plant.contract import PlantContract
from ..simulation.engine import ClosedLoopEngine
from ..simulation.metrics import Metrics
from ..simulation.result import SimulationResult
from ..simulation.scenario import Scenario
from ..strategies.pairing import PairingResult

if TYPE_CHECKING:
    from ..report.writer import ReportFiles
    from ..tuning import TuningResult

_HEADER = ("", "baseline", "optimized", "change")


@dataclass
class DesignResult:
    """What :func:`design` returns: artifacts, replays, tuning record, evidence, report writer.

    Attributes:
        results: every strategy's validated result by name (pieces of your own included).
    """

    plant: PlantContract
    pairing: PairingResult
    controller_spec: ControllerSpec
    scenario: Scenario
    baseline: SimulationResult
    baseline_metrics: Metrics
    best: SimulationResult
    best_metrics: Metrics
    best_theta: np.ndarray
    tuning: TuningResult
    evidence: EvidenceRecord
    out_dir: Path
    engine: ClosedLoopEngine = field(repr=False)
    results: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def improvement_percent(self) -> float:
        return self.evidence.comparison.objective_change_percent

    def write_report(self, out_dir: str | Path | None = None) -> ReportFiles:
        """Write report.md/report.html with the paper's figures and tables; returns the file paths."""
        from ..report.writer import write_report

        return write_report(self.out_dir, out_dir=out_dir)

    def summary_rows(self) -> list[tuple[str, str, str, str]]:
        """``(quantity, baseline, optimized, change)`` rows: J, every gain, every CV's MAE."""
        rows = [("objective J", f"{self.baseline_metrics.objective:.4g}", f"{self.best_metrics.objective:.4g}",
                 f"{self.improvement_percent:+.2f}%")]
        for name, b, o in zip(self.controller_spec.parameter_names, self.controller_spec.theta_initial, self.best_theta):
            rows.append((name, f"{b:.4g}", f"{o:.4g}", f"{(o - b) / abs(b) * 100:+.1f}%" if b else "—"))
        for cv in self.baseline_metrics.per_cv:
            b, o = self.baseline_metrics.per_cv[cv].mae, self.best_metrics.per_cv[cv].mae
            rows.append((f"MAE {cv}", f"{b:.4g}", f"{o:.4g}", f"{(o - b) / abs(b) * 100:+.1f}%" if b else "—"))
        return rows

    def summary_table(self) -> str:
        """:meth:`summary_rows` as aligned plain text with a header line (what the CLI prints)."""
        rows = [_HEADER, *self.summary_rows()]
        widths = [max(len(r[i]) for r in rows) for i in range(4)]
        return "\n".join("  ".join(cell.ljust(w) for cell, w in zip(row, widths)) for row in rows)

    def _repr_html_(self) -> str:
        head = "<tr><th></th><th>baseline</th><th>optimized</th><th>change</th></tr>"
        body = "".join(f"<tr><td>{a}</td><td>{b}</td><td>{c}</td><td>{d}</td></tr>" for a, b, c, d in self.summary_rows())
        pairs = ", ".join(f"{p.cv}↔{p.mv}" for p in self.pairing.pairs)
        return (f"<div><b>autoctl design: {self.plant.name}</b> — pairing {pairs}, "
                f"{len(self.tuning.records)} evaluations<table>{head}{body}</table></div>")

    def __repr__(self) -> str:
        return (f"DesignResult(plant={self.plant.name!r}, J {self.baseline_metrics.objective:.4g} -> "
                f"{self.best_metrics.objective:.4g} ({self.improvement_percent:+.2f}%), out_dir={str(self.out_dir)!r})")
