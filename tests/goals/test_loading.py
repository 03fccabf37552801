"""Goals parse from TOML, JSON, MODEL_METADATA and dicts; bad input names its field and the fix."""

from __future__ import annotations

import json

import pytest

from autoctl.errors import GoalsError, UserInputError
from autoctl.goals import DesignGoals, parse_goals, read_goals_file, resolve_goals
from autoctl.plant.adapter import load_plant
from support.plants import first_order_metadata, write_first_order

TOML = """
[all_cvs]
phase_margin_min_deg = 45
steady_state_error_max_percent = 1

[cvs.y]
settling_time_max = 30
settling_time_min = 5
overshoot_max_percent = 10

[cvs.y.disturbances.w]
peak_max = 0.2
recovery_time_max = 40

[mvs.u]
rate_max = 0.5
"""


@pytest.fixture
def plant(tmp_path):
    return load_plant(write_first_order(tmp_path))


def test_toml_file_parses_and_all_cvs_merges_under_each_cv(tmp_path, plant):
    path = tmp_path / "goals.toml"
    path.write_text(TOML)
    goals = resolve_goals(path, plant)
    y = goals.for_cv("y")
    assert (y.settling_time_max, y.settling_time_min, y.overshoot_max_percent) == (30, 5, 10)
    assert y.phase_margin_min_deg == 45 and y.steady_state_error_max_percent == 1  # from all_cvs
    assert y.disturbances["w"].peak_max == 0.2
    assert goals.mvs["u"].rate_max == 0.5
    assert goals.needs_frequency_analysis


def test_json_file_gives_the_same_goals_as_toml(tmp_path):
    toml_path, json_path = tmp_path / "g.toml", tmp_path / "g.json"
    toml_path.write_text(TOML)
    json_path.write_text(json.dumps(read_goals_file(toml_path).model_dump(exclude_unset=True)))
    assert read_goals_file(json_path) == read_goals_file(toml_path)


def test_model_metadata_goals_section_is_the_default(tmp_path):
    meta = first_order_metadata(goals={"cvs": {"y": {"settling_time_max": 12.0}}})
    plant = load_plant(write_first_order(tmp_path, meta))
    assert resolve_goals(None, plant).for_cv("y").settling_time_max == 12.0


def test_no_goals_anywhere_is_none(plant):
    assert resolve_goals(None, plant) is None
    assert resolve_goals({}, plant) is None


@pytest.mark.parametrize(("raw", "field", "words"), [
    ({"cvs": {"y": {"settling_time_mx": 3}}}, "design(goals=...).cvs.y.settling_time_mx", "spelling"),
    ({"cvs": {"y": {"settling_time_max": -1}}}, "design(goals=...).cvs.y.settling_time_max", "larger"),
    ({"cvs": {"y": {"settling_time_max": "soon"}}}, "design(goals=...).cvs.y.settling_time_max", "number"),
    ({"cvs": {"y": {"settling_time_max": 5, "settling_time_min": 9}}}, "design(goals=...).cvs.y", "below"),
    ({"cvs": {"T": {"settling_time_max": 5}}}, "design(goals=...).cvs.T", "['y']"),
    ({"mvs": {"valve": {"rate_max": 1}}}, "design(goals=...).mvs.valve", "['u']"),
    ({"cvs": {"y": {"disturbances": {"q": {"peak_max": 1}}}}}, "design(goals=...).cvs.y.disturbances.q", "['w']"),
    ({"cvs": {"y": {"disturbances": {"w": {"recovery_time_max": 1}}}}}, "design(goals=...).cvs.y.disturbances.w",
     "recovery_band"),
    (42, "design(goals=...)", "mapping"),
    ({"cvs": {"y": {"settling_time_max": float("inf")}}}, "design(goals=...).cvs.y.settling_time_max", "finite"),
    ({"all_cvs": {"overshoot_max_percent": float("nan")}}, "design(goals=...).all_cvs.overshoot_max_percent",
     "finite"),
    ({"closed_loop_pole_real_max": float("nan")}, "design(goals=...).closed_loop_pole_real_max", "finite"),
])
def test_bad_goals_raise_a_goals_error_naming_the_field(plant, raw, field, words):
    with pytest.raises(GoalsError) as info:
        resolve_goals(raw, plant)
    assert info.value.field == field
    assert words in str(info.value)
    assert isinstance(info.value, UserInputError)


def test_bad_metadata_section_is_named_as_model_metadata(tmp_path):
    meta = first_order_metadata(goals={"cvs": {"y": {"overshoot_max_percent": -5}}})
    plant = load_plant(write_first_order(tmp_path, meta))
    with pytest.raises(GoalsError, match=r"MODEL_METADATA\.goals\.cvs\.y\.overshoot_max_percent"):
        resolve_goals(None, plant)


def test_goals_file_errors_name_the_file(tmp_path, plant):
    bad = tmp_path / "bad.toml"
    bad.write_text("[cvs.y]\nsettling_time_max = = 3\n")
    with pytest.raises(GoalsError, match="bad.toml: is not valid TOML"):
        resolve_goals(bad, plant)
    with pytest.raises(GoalsError, match="no such file"):
        resolve_goals(tmp_path / "missing.toml", plant)
    other = tmp_path / "goals.yaml"
    other.write_text("cvs: {}")
    with pytest.raises(GoalsError, match="use a .toml or .json file"):
        resolve_goals(other, plant)
    typo = tmp_path / "typo.toml"
    typo.write_text("[cvs.y]\novershoot_max = 5\n")
    with pytest.raises(GoalsError, match=r"typo.toml:goals\.cvs\.y\.overshoot_max"):
        resolve_goals(typo, plant)


def test_design_goals_object_passes_through(plant):
    goals = DesignGoals(cvs={"y": {"rise_time_max": 4.0}})
    assert resolve_goals(goals, plant) is goals
    assert parse_goals(goals) is goals
