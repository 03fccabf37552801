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


def test_a_load_the_mv_cannot_reject_is_cut_to_what_it_can_and_named(tmp_path):
    # y = 2 u + w at steady state, u in [0, 10], held at y = 7: w from -13 to 7 can be rejected, i.e.
    # normalized offsets from -7 to +3 (w nominal 1, nominal-centred with span 1: w = 1 + 2 w_n).
    from autoctl.analysis.reachability import rejectable_loads

    plant = load_plant(write_first_order(tmp_path))
    pairs = [{"cv": "y", "mv": "u"}]
    assert rejectable_loads(plant, pairs, {"w": (1.0, -1.0)}) == {"w": {"offsets": [1.0, -1.0], "notice": None}}
    out = rejectable_loads(plant, pairs, {"w": (4.0, -10.0)})["w"]
    assert out["offsets"] == [2.0, -5.0]
    assert "+4 cannot be rejected" in out["notice"] and "-10 cannot be rejected" in out["notice"]
    assert "an MV reaches its bound first" in out["notice"]
    # No cut of +20 fits (+10 and +5 neither): both excursions go the other way.
    out = rejectable_loads(plant, pairs, {"w": (20.0, -2.0)})["w"]
    assert out["offsets"] == [-2.0, -1.0] and "both excursions go down" in out["notice"]
    out = rejectable_loads(plant, pairs, {"w": (20.0, -40.0)})["w"]
    assert out["offsets"] is None and "no load step of +20, -40" in out["notice"]
