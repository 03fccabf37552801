"""Set-point steps checked for steady-state reachability before any simulation."""

from __future__ import annotations

from autoctl.analysis.reachability import reachable_offsets
from autoctl.plant import load_plant
from tests.support.plants import EXAMPLES, write_first_order


def test_a_step_beyond_the_yield_maximum_is_moved_the_other_way_with_a_notice():
    plant = load_plant(EXAMPLES / "plantwide" / "van_de_vusse_model.py")
    out = reachable_offsets(plant, [{"cv": "C_B_out", "mv": "D"}], 0.1)["C_B_out"]
    assert out["offsets"] == [-0.1, -0.05]
    assert "no upward step can be held" in out["notice"] and "extremum" in out["notice"]


def test_reachable_steps_are_kept_and_a_per_cv_step_is_honoured(tmp_path):
    plant = load_plant(write_first_order(tmp_path))
    pairs = [{"cv": plant.cvs[0].name, "mv": plant.mvs[0].name}]
    assert reachable_offsets(plant, pairs, 0.1)[plant.cvs[0].name] == {
        "offsets": [0.1, -0.1], "requested": [0.1, -0.1], "notice": None}
    assert reachable_offsets(plant, pairs, 0.1, steps={plant.cvs[0].name: 0.05})[plant.cvs[0].name]["offsets"] == [
        0.05, -0.05]


def test_a_step_past_the_mv_bound_is_named(tmp_path):
    plant = load_plant(write_first_order(tmp_path))
    pairs = [{"cv": plant.cvs[0].name, "mv": plant.mvs[0].name}]
    out = reachable_offsets(plant, pairs, 50.0)[plant.cvs[0].name]
    assert out["offsets"] is None or out["notice"]
