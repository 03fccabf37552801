"""Short designs of the plantwide examples (examples/plantwide, small budgets): each finishes stable
on the linearized loop, ends every set-point segment within 1 % of the step, and records its reason."""

from __future__ import annotations

import pytest

import autoctl
from tests.support.plants import EXAMPLES

PLANTWIDE = EXAMPLES / "plantwide"


def _design(tmp_path, name, **options):
    result = autoctl.design(PLANTWIDE / f"{name}_model.py", "template", out_dir=tmp_path / name, budget=12,
                            resume=False, **options)
    analysis = result.evidence.plant_analysis
    for label in ("baseline", "optimized"):
        assert analysis["closed_loop"][label]["stable"]
        assert analysis["setpoint_offsets"][label]["max"] <= 0.01
    return result, analysis


def test_a_conserved_total_is_left_as_it_is_and_the_level_loop_designs(tmp_path):
    result, analysis = _design(tmp_path, "conserved_tanks")
    modes = analysis["closed_loop"]["optimized"]["fixed_modes"]
    assert [m["combination"] for m in modes] == ["h1 + 2 h2"] and modes[0]["kind"] == "uncontrollable"
    autoctl.write_report(tmp_path / "conserved_tanks", formats=("md",))
    assert "h1 + 2 h2" in (tmp_path / "conserved_tanks" / "report" / "report.md").read_text()


@pytest.mark.slow
def test_a_double_integrator_designs_with_pid(tmp_path):
    result, _ = _design(tmp_path, "surge_tank_rate", n_mesh=2)
    assert result.controller_spec.pid_loops == [0]
    assert "pid" in result.controller_spec.rationale.lower()


def test_four_mvs_one_cv_selects_the_coolant_and_holds_the_others(tmp_path):
    result, _ = _design(tmp_path, "reactor_four_inputs")
    assert [(p.cv, p.mv) for p in result.pairing.pairs] == [("C_A_out", "T_c")]
    selection = result.evidence.pairing["input_selection"]
    assert selection["spare_mvs"] == ["q", "C_Af", "T_f"] and "minimum singular value" in selection["reason"]
    autoctl.write_report(tmp_path / "reactor_four_inputs", formats=("md",))
    assert "Input selection" in (tmp_path / "reactor_four_inputs" / "report" / "report.md").read_text()


def test_a_monitored_cv_gets_no_loop(tmp_path):
    result, analysis = _design(tmp_path, "reactor_monitored")
    assert [(p.cv, p.mv) for p in result.pairing.pairs] == [("C_A_out", "T_c")]
    assert analysis["monitored_cvs"] == ["T_out"]


def test_more_cvs_than_mvs_without_a_mark_controls_the_cv_the_mv_moves_most(tmp_path):
    from autoctl.orchestration.plant_views import controlled_cvs_chosen
    from autoctl.plant import load_plant

    text = (PLANTWIDE / "reactor_monitored_model.py").read_text().replace(
        '    "control": {"monitored_cvs": ["T_out"]},\n', "")
    (tmp_path / "reactor_auto.py").write_text(text)
    plant = controlled_cvs_chosen(load_plant(tmp_path / "reactor_auto.py")).controlled_part()
    assert [c.name for c in plant.cvs] == ["T_out"] and plant.control["monitored"] == ["C_A_out"]
    assert "output selection" in plant.control["output_selection"]
