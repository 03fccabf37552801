"""Input and output selection for non-square plants: the MV per CV (or the CVs to control) and why."""

from __future__ import annotations

import numpy as np
import pytest

from autoctl.analysis.input_selection import select_inputs, select_outputs


def test_one_cv_four_mvs_takes_the_strongest_scaled_mv():
    G = [[-0.51, 0.34, -1.47, -3.07]]
    out = select_inputs(G, ["C_A"], ["q", "C_Af", "T_f", "T_c"])
    assert out["pairing"] == [3] and out["spare_mvs"] == ["q", "C_Af", "T_f"]
    assert "T_c" in out["reason"] and "stay at their nominal" in out["reason"]
    # An MV with no room (sitting on a bound) offers no control, however large its gain.
    out = select_inputs(G, ["C_A"], ["q", "C_Af", "T_f", "T_c"], mv_room=[0.5, 0.5, 0.5, 0.0])
    assert out["pairing"] == [2]


def test_a_subsystem_with_a_negative_paired_relative_gain_is_not_chosen():
    # MVs 0, 1 give the strongest but a negative-RGA square system; MVs 0, 2 a diagonal one.
    G = np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 1.0]])
    out = select_inputs(G, ["y1", "y2"], ["a", "b", "c"])
    chosen = sorted(out["pairing"])
    assert all(c["admissible"] or "not positive" in c.get("why_not", "") for c in out["candidates"])
    sub = G[:, out["pairing"]]
    rga = sub * np.linalg.inv(sub).T
    assert np.all(np.diag(rga) > 0) and chosen != []


def test_pinned_pairs_are_kept_and_the_rest_chosen():
    G = [[-0.51, 0.34, -1.47, -3.07]]
    out = select_inputs(G, ["C_A"], ["q", "C_Af", "T_f", "T_c"], pinned={"C_A": "q"})
    assert out["pairing"] == [0] and "pinned: C_A<-q" in out["reason"]


def test_no_admissible_subsystem_is_a_clear_error():
    with pytest.raises(ValueError, match="no subsystem of one MV per CV is admissible"):
        select_inputs([[1.0, 2.0], [2.0, 4.0]], ["y1", "y2"], ["a", "b"])


def test_output_selection_controls_the_cv_the_mv_moves_most():
    out = select_outputs([[0.05], [1.2]], ["C_A", "T"], ["T_c"])
    assert out["controlled"] == ["T"] and out["monitored"] == ["C_A"]
    assert "monitored_cvs" in out["reason"]
