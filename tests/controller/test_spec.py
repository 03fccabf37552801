"""The controller specification (autoctl.controller.spec): layout validation, plant checks, JSON."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from pydantic import ValidationError

from autoctl.controller import AntiWindup, ControllerSpec
from autoctl.errors import ExpressionError, SpecError
from autoctl.plant import load_plant
from support.plants import GAS_PREHEATER, gas_preheater_spec_dict


@pytest.fixture(scope="module")
def plant():
    return load_plant(GAS_PREHEATER)


def invalid(spec: dict) -> str:
    with pytest.raises(ValidationError) as info:
        ControllerSpec.model_validate(spec)
    return str(info.value)


def spec_with(**changes) -> dict:
    return gas_preheater_spec_dict(**changes)


# ---------------------------------------------------------------------- layout
def test_gas_preheater_spec_is_valid_and_lays_out_theta():
    spec = ControllerSpec.model_validate(gas_preheater_spec_dict())
    assert spec.n_parameters == 4
    assert spec.parameter_names == ["kp_P", "ki_P", "kp_T", "ki_T"]
    assert spec.theta_initial.tolist() == [1.0, 0.001, 1.0, 0.001]
    assert spec.parameter_index(1, "ki") == 3
    assert spec.controller_state_names == ["I_P", "I_T"]


def test_defaults_are_version_two_decentralized_with_clamping():
    raw = gas_preheater_spec_dict()
    del raw["anti_windup"], raw["feedforward"]
    spec = ControllerSpec.model_validate(raw)
    assert (spec.schema_version, spec.kind, spec.anti_windup.kind) == (2, "decentralized", "clamping")
    assert spec.structures == ["pi", "pi"] and spec.feedforward == []


def test_a_stored_schema_1_spec_reads_with_each_loops_structure():
    """Evidence written before loops named their structure (kind 'decentralized_pi' for a PID design)."""
    raw = json.loads((Path(__file__).parent / "data" / "controller_spec_schema1_pid_pi.json").read_text())
    assert raw["schema_version"] == 1 and raw["kind"] == "decentralized_pi" and "structure" not in raw["loops"][0]
    spec = ControllerSpec.model_validate(raw)
    assert (spec.schema_version, spec.kind, spec.structures, spec.pid_loops) == (2, "decentralized", ["pid", "pi"], [0])
    assert spec.loops[0].derivative_filter_s == raw["loops"][0]["derivative_filter_s"]
    assert spec.controller_state_names == ["I_y0", "I_y1", "F_y0"]
    assert [type(law).__name__ for law in spec.laws] == ["PIDLaw", "PILaw"]
    # Written again, it is schema 2 and reads back to the same spec.
    dumped = spec.model_dump(mode="json")
    assert dumped["loops"][1] == {"cv": "y1", "mv": "u1", "sign": 1, "structure": "pi"}
    assert ControllerSpec.model_validate(dumped) == spec


def test_structure_and_gains_must_agree():
    raw = gas_preheater_spec_dict()
    raw["loops"][0]["structure"] = "pid"
    assert "derivative_filter_s" in invalid(raw)
    raw["loops"][0]["derivative_filter_s"] = 0.5
    assert "missing ['kd of loop 0']" in invalid(raw)
    raw = gas_preheater_spec_dict()
    raw["loops"][0]["structure"] = "pi"
    raw["parameters"].append({"name": "kd_P", "loop": 0, "kind": "kd", "initial": 1.0, "lower": 0.1, "upper": 10.0})
    assert "kind 'kd' is not a gain of loop 0" in invalid(raw)
    raw = gas_preheater_spec_dict()
    raw["loops"][0]["structure"] = "mpc"
    assert "'pi', 'pid'" in invalid(raw)


def test_cv_in_two_loops_is_rejected():
    raw = spec_with(loops=[{"cv": "P", "mv": "m_out", "sign": -1}, {"cv": "P", "mv": "Q", "sign": 1}])
    assert "cv ['P'] used by more than one loop; pairing must be one-to-one" in invalid(raw)


def test_mv_in_two_loops_is_rejected():
    raw = spec_with(loops=[{"cv": "P", "mv": "Q", "sign": -1}, {"cv": "T", "mv": "Q", "sign": 1}])
    assert "mv ['Q'] used by more than one loop" in invalid(raw)


def test_loop_without_ki_is_rejected():
    raw = gas_preheater_spec_dict()
    raw["parameters"] = [p for p in raw["parameters"] if p["name"] != "ki_T"]
    assert "missing ['ki of loop 1']" in invalid(raw)


def test_loop_with_two_kp_is_rejected():
    raw = gas_preheater_spec_dict()
    raw["parameters"].append({**raw["parameters"][0], "name": "kp_P2"})
    assert "parameter kp_P2: loop 0 already has a kp" in invalid(raw)


def test_parameter_of_a_missing_loop_is_rejected():
    raw = gas_preheater_spec_dict()
    raw["parameters"][3]["loop"] = 2
    assert "parameter ki_T: loop 2 does not exist (2 loops)" in invalid(raw)


def test_parameter_names_must_be_unique():
    raw = gas_preheater_spec_dict()
    raw["parameters"][3]["name"] = "kp_T"
    assert "names must be unique" in invalid(raw)


def test_unordered_parameter_bounds_are_rejected():
    raw = gas_preheater_spec_dict()
    raw["parameters"][0].update(lower=5.0, upper=2.0, initial=3.0)
    assert "parameter kp_P: bounds not ordered (5.0 >= 2.0)" in invalid(raw)


def test_initial_value_outside_the_bounds_is_rejected():
    raw = gas_preheater_spec_dict()
    raw["parameters"][1]["initial"] = 2.0
    assert "parameter ki_P: initial 2.0 outside [0.0, 1.0]" in invalid(raw)


def test_negative_gain_bounds_are_rejected():
    raw = gas_preheater_spec_dict()
    raw["parameters"][0].update(lower=-1.0, initial=-0.5)
    assert "gains are magnitudes (the loop sign carries direction)" in invalid(raw)


def test_non_finite_parameter_is_rejected():
    raw = gas_preheater_spec_dict()
    raw["parameters"][0]["upper"] = float("inf")
    assert "initial and bounds must be finite" in invalid(raw)


def test_two_feedforward_rules_for_one_mv_are_rejected():
    raw = gas_preheater_spec_dict()
    raw["feedforward"].append({"mv": "Q", "expression": "Q_nom"})
    assert "feedforward: at most one rule per MV" in invalid(raw)


def test_loop_sign_must_be_plus_or_minus_one():
    raw = gas_preheater_spec_dict()
    raw["loops"][0]["sign"] = 0
    assert "loops.0.pi.sign" in invalid(raw)  # the loop's structure names its model


def test_unknown_field_is_rejected():
    assert "Extra inputs are not permitted" in invalid(spec_with(anti_wind_up={"kind": "none"}))


def test_back_calculation_tracking_time_must_be_positive():
    with pytest.raises(ValidationError):
        AntiWindup(kind="back_calculation", tracking_time_s=0.0)


def test_spec_is_frozen():
    spec = ControllerSpec.model_validate(gas_preheater_spec_dict())
    with pytest.raises(ValidationError):
        spec.rationale = "changed"


def test_with_theta_replaces_the_initial_values_only():
    spec = ControllerSpec.model_validate(gas_preheater_spec_dict())
    tuned = spec.with_theta([2.0, 0.002, 0.5, 0.004])
    assert tuned.theta_initial.tolist() == [2.0, 0.002, 0.5, 0.004]
    assert tuned.theta_lower.tolist() == spec.theta_lower.tolist()
    assert tuned.loops == spec.loops


# ---------------------------------------------------------------------- against the plant
def spec_error(raw: dict, plant) -> SpecError:
    spec = ControllerSpec.model_validate(raw)
    with pytest.raises(SpecError) as info:
        spec.check_against(plant)
    return info.value


def test_valid_spec_fits_the_gas_preheater(plant):
    ControllerSpec.model_validate(gas_preheater_spec_dict()).check_against(plant)


def test_unknown_cv_is_named(plant):
    raw = gas_preheater_spec_dict()
    raw["loops"][1]["cv"] = "T_out"
    err = spec_error(raw, plant)
    assert err.field == "loops[1].cv"
    assert "'T_out' is not a CV of gas_preheater" in str(err) and "['P', 'T']" in str(err)


def test_unknown_mv_is_named(plant):
    raw = gas_preheater_spec_dict()
    raw["loops"][0]["mv"] = "m_in"  # a disturbance, not an MV
    err = spec_error(raw, plant)
    assert err.field == "loops[0].mv"
    assert "'m_in' is not an MV of gas_preheater" in str(err)


def test_cv_without_a_loop_is_named(plant):
    raw = gas_preheater_spec_dict()
    raw["loops"] = raw["loops"][:1]
    raw["parameters"] = raw["parameters"][:2]
    err = spec_error(raw, plant)
    assert err.field == "loops"
    assert "CVs ['T'] have no loop" in str(err)


def test_feedforward_for_an_unknown_mv_is_named(plant):
    raw = gas_preheater_spec_dict()
    raw["feedforward"][1]["mv"] = "heater"
    err = spec_error(raw, plant)
    assert err.field == "feedforward[1].mv"
    assert "'heater' is not an MV" in str(err)


def test_feedforward_with_an_unknown_name_is_named(plant):
    raw = gas_preheater_spec_dict()
    raw["feedforward"][1]["expression"] = "m_in*c_p*(T_sp - T_inlet)"
    err = spec_error(raw, plant)
    assert isinstance(err, ExpressionError)
    assert err.field == "feedforward[1].expression"
    assert "unknown name 'T_inlet'" in str(err) and "T_in_nom" in str(err)


def test_feedforward_may_not_use_an_mv_as_a_signal(plant):
    raw = gas_preheater_spec_dict()
    raw["feedforward"][0]["expression"] = "Q / 1e6"  # MVs are outputs of the controller, not inputs
    assert spec_error(raw, plant).field == "feedforward[0].expression"


def test_feedforward_may_use_nominals_setpoints_constants_and_time(plant):
    raw = gas_preheater_spec_dict()
    raw["feedforward"][1]["expression"] = "Q_nom + 0*(P + P_sp + m_out_nom + R_s + V + c_v + t)"
    ControllerSpec.model_validate(raw).check_against(plant)


# ---------------------------------------------------------------------- JSON
def test_json_round_trip_is_identical():
    raw = gas_preheater_spec_dict(anti_windup={"kind": "back_calculation", "tracking_time_s": 12.5}, rationale="π ok")
    spec = ControllerSpec.model_validate(raw)
    text = spec.model_dump_json()
    again = ControllerSpec.model_validate_json(text)
    assert again == spec
    assert again.model_dump_json() == text


def test_json_with_a_bad_layout_is_rejected():
    raw = gas_preheater_spec_dict()
    text = ControllerSpec.model_validate(raw).model_dump_json().replace('"ki_T"', '"kp_T"')
    with pytest.raises(ValidationError, match="names must be unique"):
        ControllerSpec.model_validate_json(text)
