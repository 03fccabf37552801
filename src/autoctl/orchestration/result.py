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
        robustness: ``{"baseline": RobustnessResult, "optimized": ...}``, the margins of both
            controllers on the linearized plant (empty when the plant could not be linearized).
        cv_changes: per CV, the :class:`~autoctl.simulation.metrics.CVChange` baseline -> optimized.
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
    robustness: dict[str, Any] = field(default_factory=dict, repr=False)  # label -> analysis.robustness.RobustnessResult
    cv_changes: dict[str, Any] = field(default_factory=dict, repr=False)  # CV -> simulation.metrics.CVChange

    def margins(self, theta=None, *, requirements=None):
        """Stability margins of any candidate ``theta`` (default the best), on request.

        The same analysis as ``robustness`` (linearized plant at nominal, sampled at the control
        interval, each loop broken with the others closed); returns a
        :class:`~autoctl.analysis.robustness.RobustnessResult`.
        """
        from ..analysis.linear import linearize
        from ..analysis.robustness import MarginRequirements, analyze_robustness, pi_loops_from_spec, spec_input_mixing

        theta = self.best_theta if theta is None else theta
        loops = pi_loops_from_spec(self.controller_spec, self.plant, theta)
        return analyze_robustness(linearize(self.plant), loops, sample_time_s=self.engine.settings.dt_control_s,
                                  requirements=requirements or MarginRequirements(),
                                  decoupler=spec_input_mixing(self.controller_spec, self.plant))

    @property
    def controller(self):
        """The tuned controller as a :class:`~autoctl.export.RuntimeController` (``step(y, r, d) -> u``,
        physical units, the engine's control interval); a fresh, reset instance on each access."""
        from ..export import ControllerLaw, RuntimeController

        law = ControllerLaw.from_design(self.plant, self.controller_spec, self.best_theta,
                                        self.engine.settings.dt_control_s)
        return RuntimeController(law)

    def to_control(self):
        """python-control systems of the design: each loop's controller (continuous and sampled), the
        linearized plant and the closed loop with every loop closed (:mod:`autoctl.export.python_control`)."""
        from ..export.python_control import control_systems

        return control_systems(self.plant, self.controller_spec, self.best_theta, self.engine.settings.dt_control_s)

    @property
    def worse_cvs(self) -> list[str]:
        """CVs whose MAE grew from baseline to optimized (J pools all CVs and can hide this)."""
        return [cv for cv, change in self.cv_changes.items() if change.worse]
    goal_verdicts: list | None = None           # per goal, the optimized controller (None: no goals)
    baseline_goal_verdicts: list | None = None  # per goal, the baseline

    @property
    def goals_met(self) -> bool | None:
        """True when the optimized controller meets every goal; None when the design has no goals."""
        if self.goal_verdicts is None:
            return None
        from ..goals import all_met

        return all_met(self.goal_verdicts)

    @property
    def improvement_percent(self) -> float:
        return self.evidence.comparison.objective_change_percent

    def write_report(self, out_dir: str | Path | None = None) -> ReportFiles:
        """Write report.md/report.html with the paper's figures and tables; returns the file paths."""
        from ..report.writer import write_report

        return write_report(self.out_dir, out_dir=out_dir)

    def summary_rows(self) -> list[tuple[str, str, str, str]]:
        """``(quantity, baseline, optimized, change)`` rows: J, every gain, every CV's MAE, the margins."""
        rows = [("objective J", f"{self.baseline_metrics.objective:.4g}", f"{self.best_metrics.objective:.4g}",
                 f"{self.improvement_percent:+.2f}%")]
        for name, b, o in zip(self.controller_spec.parameter_names, self.controller_spec.theta_initial, self.best_theta):
            rows.append((name, f"{b:.4g}", f"{o:.4g}", f"{(o - b) / abs(b) * 100:+.1f}%" if b else "—"))
        for cv in self.baseline_metrics.per_cv:
            b, o = self.baseline_metrics.per_cv[cv].mae, self.best_metrics.per_cv[cv].mae
            worse = " WORSE" if cv in self.worse_cvs else ""
            rows.append((f"MAE {cv}", f"{b:.4g}", f"{o:.4g}", (f"{(o - b) / abs(b) * 100:+.1f}%" if b else "—") + worse))
        for label in ("baseline", "optimized"):
            res = self.robustness.get(label)
            if res is not None:
                rows.append((f"margins ({label})", "stable" if res.stable else "UNSTABLE",
                             f"PM {res.min_phase_margin_deg:.0f} deg, GM {res.min_gain_margin:.3g}, "
                             f"Ms {res.max_sensitivity_peak:.2f}", "ok" if res.meets_requirements else "BELOW MIN"))
        checked = self.evidence.validation
        if checked and checked.get("steps"):
            steps = checked["steps"]
            passed = {k: sum(row[k]["verdict"] == "passed" for row in steps) for k in ("initial", "optimized")}
            rows.append((f"validation ({checked['step_factor']:g}x steps)", f"{passed['initial']}/{len(steps)} passed",
                         f"{passed['optimized']}/{len(steps)} passed",
                         "ok" if passed["optimized"] >= passed["initial"] else "FLAGGED"))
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
