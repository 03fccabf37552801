"""The MODEL_METADATA schema (autoctl.plant.metadata): defaults, and one named error per mistake."""

from __future__ import annotations

import pytest

from autoctl.errors import PlantContractError
from autoctl.plant.metadata import parse_metadata
from support.plants import first_order_metadata


def parse_error(meta) -> PlantContractError:
    with pytest.raises(PlantContractError) as info:
        parse_metadata(meta)
    return info.value


def test_valid_metadata_parses_with_documented_defaults():
    meta = first_order_metadata()
    del meta["time_unit"], meta["constants"]
    parsed = parse_metadata(meta)
    assert parsed.symbolic == "auto"
    assert parsed.steady_state_tolerance == 1e-6
    assert parsed.time_unit == "s"
    assert parsed.constants == {}
    assert parsed.states[0].scale == 1.0
    assert (parsed.disturbances[0].source_map.offset, parsed.disturbances[0].source_map.scale) == (0.0, 1.0)


def test_mv_normalization_defaults_to_minmax():
    meta = first_order_metadata()
    del meta["mvs"][0]["normalization"]
    assert parse_metadata(meta).mvs[0].normalization.kind == "minmax"


def test_disturbances_may_be_omitted():
    meta = first_order_metadata()
    del meta["disturbances"]
    assert parse_metadata(meta).disturbances == []


def test_metadata_must_be_a_dict():
    err = parse_error([("name", "x")])
    assert err.field == "MODEL_METADATA"
    assert "must be a dict, got list" in str(err)


def test_missing_channel_key_is_named():
    meta = first_order_metadata()
    del meta["mvs"][0]["nominal"]
    err = parse_error(meta)
    assert err.field == "MODEL_METADATA.mvs[0].nominal"
    assert "Field required" in str(err) and "add this key" in str(err)


def test_missing_mvs_list_is_named():
    meta = first_order_metadata()
    del meta["mvs"]
    err = parse_error(meta)
    assert err.field == "MODEL_METADATA.mvs"
    assert "Field required" in str(err)


def test_empty_mvs_list_is_rejected():
    err = parse_error(first_order_metadata(mvs=[]))
    assert err.field == "MODEL_METADATA.mvs"
    assert "at least one entry" in str(err)


def test_unknown_key_is_named_with_a_spelling_hint():
    meta = first_order_metadata()
    meta["mvs"][0]["normalisation"] = meta["mvs"][0].pop("normalization")
    err = parse_error(meta)
    assert err.field == "MODEL_METADATA.mvs[0].normalisation"
    assert "Extra inputs are not permitted" in str(err)
    assert "check its spelling" in str(err)


def test_unknown_top_level_key_is_named():
    err = parse_error(first_order_metadata(symbolic_mode="callback"))
    assert err.field == "MODEL_METADATA.symbolic_mode"


def test_misspelt_required_key_names_the_typo_not_the_missing_key():
    meta = first_order_metadata()
    meta["mvs"][0]["bound"] = meta["mvs"][0].pop("bounds")
    err = parse_error(meta)
    assert err.field == "MODEL_METADATA.mvs[0].bound"
    assert "check its spelling" in str(err)


def test_number_given_as_text_is_rejected():
    meta = first_order_metadata()
    meta["mvs"][0]["nominal"] = "three"
    err = parse_error(meta)
    assert err.field == "MODEL_METADATA.mvs[0].nominal"
    assert "give a number" in str(err)


@pytest.mark.parametrize("where, value", [("nominal", "100"), ("nominal", True), ("bounds", ["0", 10.0])])
def test_a_numeric_string_or_bool_is_not_a_number(where, value):
    meta = first_order_metadata()
    meta["mvs"][0][where] = value
    err = parse_error(meta)
    assert err.field.startswith(f"MODEL_METADATA.mvs[0].{where}")
    assert "without quotes" in str(err)


def test_integers_and_numpy_numbers_are_numbers():
    import numpy as np

    meta = first_order_metadata()
    meta["mvs"][0]["nominal"] = np.float64(meta["mvs"][0]["nominal"])
    meta["cvs"][0]["nominal"] = int(meta["cvs"][0]["nominal"])
    assert parse_metadata(meta).cvs[0].nominal == int(meta["cvs"][0]["nominal"])


def test_bounds_need_two_entries():
    meta = first_order_metadata()
    meta["mvs"][0]["bounds"] = [0.0]
    assert parse_error(meta).field == "MODEL_METADATA.mvs[0].bounds[1]"


def test_unknown_normalization_kind_is_rejected():
    meta = first_order_metadata()
    meta["cvs"][0]["normalization"] = {"kind": "zscore"}
    err = parse_error(meta)
    assert err.field == "MODEL_METADATA.cvs[0].normalization.kind"
    assert "nominal_centered" in str(err)


def test_symbolic_must_be_auto_or_callback():
    err = parse_error(first_order_metadata(symbolic="numpy"))
    assert err.field == "MODEL_METADATA.symbolic"
    assert "'auto' or 'callback'" in str(err)


def test_steady_state_tolerance_must_be_positive():
    err = parse_error(first_order_metadata(steady_state_tolerance=0.0))
    assert err.field == "MODEL_METADATA.steady_state_tolerance"
    assert "greater than 0" in str(err)


def test_duplicate_names_within_a_group_are_rejected():
    meta = first_order_metadata()
    meta["mvs"].append(dict(meta["mvs"][0]))
    err = parse_error(meta)
    assert err.field == "MODEL_METADATA.mvs"
    assert "duplicate names ['u']" in str(err)


def test_missing_function_names_are_rejected():
    meta = first_order_metadata()
    del meta["functions"]["outputs"]
    assert parse_error(meta).field == "MODEL_METADATA.functions.outputs"


def test_parse_does_not_modify_its_input():
    meta = first_order_metadata()
    before = first_order_metadata()
    parse_metadata(meta)
    assert meta == before
