"""The report's robustness section, from the numbers in the evidence (synthetic run, real analysis)."""

from __future__ import annotations

import numpy as np

from autoctl.analysis.linear import LinearModel
from autoctl.analysis.robustness import PILoop, analyze_robustness
from autoctl.evidence.record import EvidenceRecord
from autoctl.report import robustness_section as section
from autoctl.report import tables
from autoctl.tuning.box import ParameterBox
from autoctl.tuning.trust_region import BoxMove, trust_region_step


def _linear() -> LinearModel:
    A = np.diag([-1.0, -0.5])
    return LinearModel(A=A, B=np.array([[1.0, 0.3], [0.2, 0.5]]), Bd=np.zeros((2, 0)), C=np.eye(2),
                       D=np.zeros((2, 2)), Dd=np.zeros((2, 0)))


def _evidence(run_dir) -> EvidenceRecord:
    ev = EvidenceRecord.read(run_dir)
    loops = lambda kp: [PILoop(0, 0, 1, kp=kp, ki=0.5, name="P<-m_out"), PILoop(1, 1, 1, kp=kp, ki=0.2, name="T<-Q")]
    robust = {"requirements": {"min_phase_margin_deg": 30.0, "min_gain_margin": 2.0, "max_sensitivity_peak": 2.0},
              "candidates_penalized": True, "sample_time_s": 0.25,
              "baseline": analyze_robustness(_linear(), loops(1.0), sample_time_s=0.25).to_dict(),
              "optimized": analyze_robustness(_linear(), loops(9.0), sample_time_s=0.25).to_dict()}
    box = ParameterBox(tuple(ev.tuning.parameter_names), tuple(ev.tuning.box_lower), tuple(ev.tuning.box_upper),
                       tuple(ev.comparison.baseline.theta.values()), (False, True, False, True))
    step = trust_region_step(box, [1.5, 0.001, 1.0, 0.001], [0] * 4, [10] * 4)
    history = [BoxMove(0, box, (None,) * 4, (False,) * 4).to_dict(), BoxMove(20, step.box, step.faces, step.moved).to_dict()]
    tuning = ev.tuning.model_copy(update={
        "trust_region": {"check_every": 8}, "box_history": history, "final_box_lower": list(step.box.lower),
        "final_box_upper": list(step.box.upper), "best_interior": [True, True, True, False]})
    cv_changes = {"P": {"mae_baseline": 0.01, "mae_best": 0.008, "mae_change_percent": -20.0, "max_abs_baseline": 0.1,
                        "max_abs_best": 0.1, "max_abs_change_percent": 0.0, "worse": False},
                  "T": {"mae_baseline": 0.005, "mae_best": 0.0055, "mae_change_percent": 10.0, "max_abs_baseline": 0.1,
                        "max_abs_best": 0.09, "max_abs_change_percent": -10.0, "worse": True}}
    return ev.model_copy(update={"robustness": robust, "tuning": tuning, "cv_changes": cv_changes})


def test_margin_rows_and_verdicts_come_from_the_evidence(run_dir):
    ev = _evidence(run_dir)
    rows = section.margin_rows(ev)
    assert [r[:2] for r in rows] == [("baseline", "P<-m_out"), ("baseline", "T<-Q"),
                                     ("optimized", "P<-m_out"), ("optimized", "T<-Q")]
    first = ev.robustness["baseline"]["loops"][0]
    assert float(rows[0][2]) == float(f"{first['phase_margin_deg']:.3g}")
    lines = section.summary_lines(ev)
    assert lines[0].startswith("**Baseline:** stable, margins met")
    assert "**Optimized:** UNSTABLE" in lines[1]  # Kp = 9 breaks the sampled loop
    assert "penalized like failed runs" in lines[2]


def test_cv_rows_flag_the_worse_cv_and_the_box_rows_show_the_move(run_dir):
    ev = _evidence(run_dir)
    cv = section.cv_change_rows(ev)
    assert [r[0] for r in cv] == ["P", "T"] and cv[0][-1] == "" and cv[1][-1] == "WORSE"
    boxes = section.box_rows(ev)
    assert len(boxes) == 8 and boxes[4][0] == "21"
    assert boxes[4][1:] == ("Kp_P", "0.5", "2.5", "yes", "upper")
    assert section.interior_line(ev) == "Best gains on a face of the final box: Ki_T (trust region on, 1 box move(s))."
    # Table II shows the box the tuner ended in.
    kp = next(r for r in tables.parameter_table(ev) if r.name == "Kp_P")
    assert (kp.lower, kp.upper) == (0.5, 2.5)


def test_an_old_record_without_the_section_renders_without_it(run_dir):
    ev = EvidenceRecord.read(run_dir)
    assert section.margin_rows(ev) == [] and section.summary_lines(ev) == [] and section.cv_change_rows(ev) == []
    assert len(section.box_rows(ev)) == len(ev.tuning.parameter_names)
