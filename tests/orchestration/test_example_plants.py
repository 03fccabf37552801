"""Short end-to-end designs of the new example plants with the default preset (small budgets).

Each must finish, pair as its docstring says, keep the linearized closed loop stable for baseline
and best, and end every set-point segment within 1 % of the step; the plants whose paired relative
gains are outside (0.5, 2) with a well-conditioned G(0) get the static decoupler, the others not.
"""

import pytest

import autoctl
from tests.support.plants import EXAMPLES

CASES = [
    ("blending_tank/blending_tank_model.py", {"level": "w2", "conc": "w1"}, False, "min"),
    ("cstr_unstable/cstr_model.py", {"C_A": "q", "T": "T_c"}, True, "min"),
    ("three_tank/three_tank_model.py", {"L1": "q1", "L2": "q2", "L3": "q3"}, False, "s"),
    ("wood_berry/wood_berry_model.py", {"x_D": "R", "x_B": "S"}, False, "min"),
    ("quadruple_tank_nmp/quadruple_tank_nmp_model.py", {"y1": "v2", "y2": "v1"}, False, "s"),
]


@pytest.mark.parametrize("model, pairing, unstable, unit", CASES, ids=[c[0].split("/")[0] for c in CASES])
def test_example_plant_designs_with_the_default_preset(tmp_path, model, pairing, unstable, unit):
    n_loops = len(pairing)
    result = autoctl.design(EXAMPLES / model, "template", out_dir=tmp_path / "run", budget=1 + 4 * n_loops + 6 + 1,
                            resume=False)
    assert {p.cv: p.mv for p in result.pairing.pairs} == pairing
    analysis = result.evidence.plant_analysis
    assert analysis["linearization"]["open_loop_unstable"] is unstable
    assert analysis["time_unit"] == unit and analysis["settling_rule"] == "setpoint"
    assert result.evidence.configuration["preset"] == "auto"
    assert not result.baseline.failed and not result.best.failed
    for label in ("baseline", "optimized"):
        assert analysis["closed_loop"][label]["stable"]
        assert analysis["setpoint_offsets"][label]["max"] <= 0.01
    assert result.best_metrics.objective <= result.baseline_metrics.objective
    # Decoupled where the rule says so (analysis/decoupling.py): the blending tank (λ 2.27, κ 7.4, rows sharing
    # their lags); not Wood-Berry (λ 2.01, κ 7.5, but its cross delays leave G D interacting, |λ| 2.05, below
    # the Nyquist frequency), the CSTR (κ 34), the three tanks (κ 12.6) nor the NMP quadruple tank (λ 1.64).
    decoupled = model.split("/")[0] == "blending_tank"
    assert (result.controller_spec.decoupler is not None) is decoupled
    if decoupled:
        assert "static decoupler: paired relative gains" in result.controller_spec.rationale


def test_the_trim_heater_designs_with_mid_ranging_chosen_by_the_template(tmp_path):
    # 1 CV, a fast trim heater with a tenth of the duty and a slow steam valve: the rule
    # (analysis/mid_ranging.py) moves the loop to the trim heater and adds the VPC on the steam valve.
    from autoctl.strategies import ControllerSpecStrategy

    model = EXAMPLES / "trim_heater" / "trim_heater_model.py"
    result = autoctl.design(model, "template", out_dir=tmp_path / "run", budget=16, resume=False)
    spec = result.controller_spec
    assert [(lp.cv, lp.mv) for lp in spec.loops] == [("T_tank", "Q_trim")]
    assert spec.valve_position.slow_mv == "u_steam" and "valve-position control" in spec.rationale
    assert spec.parameter_names[-2:] == ["Kp_vp_u_steam", "Ki_vp_u_steam"]
    closed = result.evidence.robustness["closed_loop"]
    assert closed["baseline"]["stable"] and closed["optimized"]["stable"]
    assert "valve-position" in result.evidence.robustness["margins_not_analysed"]
    assert not result.best.failed and result.best_metrics.objective <= result.baseline_metrics.objective
    off = autoctl.design(model, "template", out_dir=tmp_path / "off", budget=16, resume=False,
                         strategies=[ControllerSpecStrategy(mid_ranging="off")])
    assert off.controller_spec.valve_position is None and [lp.mv for lp in off.controller_spec.loops] == ["u_steam"]


def test_margin_goals_on_a_mid_ranging_design_are_refused_by_name(tmp_path):
    from autoctl.errors import UserInputError

    with pytest.raises(UserInputError, match="mid_ranging='off'") as info:
        autoctl.design(EXAMPLES / "trim_heater" / "trim_heater_model.py", "template", out_dir=tmp_path / "run",
                       budget=20, resume=False, goals={"cvs": {"T_tank": {"phase_margin_min_deg": 45.0}}})
    assert info.value.field == "controller_spec.valve_position"


def test_the_jacketed_reactor_designs_with_a_cascade_chosen_by_the_template(tmp_path):
    # 1 CV, its MV moves the jacket temperature (a monitored CV: a secondary measurement) ~9x faster and the
    # unmeasured coolant temperature moves it: the rule (analysis/cascade.py) closes an inner loop on it.
    from autoctl.strategies import ControllerSpecStrategy

    model = EXAMPLES / "jacketed_reactor" / "jacketed_reactor_model.py"
    result = autoctl.design(model, "template", out_dir=tmp_path / "run", budget=16, resume=False)
    spec = result.controller_spec
    assert spec.structures == ["cascade"] and spec.loops[0].secondary == "T_jacket"
    assert spec.parameter_names == ["Kp_T_reactor", "Ki_T_reactor", "Kp_inner_T_reactor", "Ki_inner_T_reactor"]
    # No feedforward from the unmeasured T_j0; the measured T_0's also moves the inner set-point.
    assert "T_j0" not in spec.feedforward[0].expression and "T_0" in spec.feedforward[0].expression
    assert list(spec.loops[0].secondary_disturbance_gains) == ["T_0"] and "cascade: T_reactor" in spec.rationale
    # Margins with the loop broken at its MV (inner and outer loops together), screened during tuning.
    for label in ("baseline", "optimized"):
        assert result.robustness[label].stable and result.robustness[label].meets_requirements
    assert result.evidence.robustness["candidates_penalized"]
    assert not result.best.failed and result.best_metrics.objective <= result.baseline_metrics.objective
    report = result.write_report().markdown.read_text()
    assert "cascade: PI on T_reactor sets the set-point of an inner PI on T_jacket" in report
    assert "| optimized | T_reactor&lt;-F_j |" in report
    off = autoctl.design(model, "template", out_dir=tmp_path / "off", budget=12, resume=False,
                         strategies=[ControllerSpecStrategy(cascade="off")])
    assert off.controller_spec.structures == ["pi"]
    with pytest.raises(autoctl.UserInputError, match="cascade"):
        ControllerSpecStrategy(cascade="sometimes")
