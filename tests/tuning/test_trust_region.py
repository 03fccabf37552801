"""The trust-region box step and its use inside tune()."""

import math

import numpy as np
import pytest

from autoctl.errors import UserInputError
from autoctl.tuning import ParameterBox, TuningConfig, tune
from autoctl.tuning.trust_region import TrustRegionConfig, face_positions, trust_region_step

BOX = ParameterBox(("Kp", "Ki"), (0.5, 2.5e-4), (1.5, 4e-3), (1.0, 1e-3), (False, True))
GLOBAL = ((0.0, 0.0), (10.0, 1.0))


def test_interior_best_leaves_the_box_unchanged():
    step = trust_region_step(BOX, (1.1, 1.2e-3), *GLOBAL)
    assert step.box is BOX and not step.any_moved
    assert step.faces == (None, None)


def test_best_on_upper_kp_face_expands_that_dimension_only():
    step = trust_region_step(BOX, (1.5, 1e-3), *GLOBAL)
    assert step.faces == ("upper", None) and step.moved == (True, False)
    # Re-centred on 1.5 with twice the width 1.0: [0.5, 2.5]; Ki untouched.
    assert step.box.lower == pytest.approx((0.5, 2.5e-4)) and step.box.upper == pytest.approx((2.5, 4e-3))
    assert step.box.initial == (1.5, 1e-3)


def test_log_scaled_dimension_grows_by_ratios_and_stays_log_scaled():
    step = trust_region_step(BOX, (1.0, 2.5e-4), *GLOBAL)
    assert step.faces == (None, "lower")
    lo, hi = step.box.lower[1], step.box.upper[1]
    # Width 16x centred (geometrically) on 2.5e-4 with expansion 2: [2.5e-4 / 16, 2.5e-4 * 16].
    assert lo == pytest.approx(2.5e-4 / 16) and hi == pytest.approx(2.5e-4 * 16)
    assert step.box.log_scale == (False, True)
    assert math.log(hi / lo) == pytest.approx(2 * math.log(16))


def test_expansion_one_only_recentres():
    step = trust_region_step(BOX, (1.5, 4e-3), *GLOBAL, TrustRegionConfig(expansion=1.0))
    assert step.box.lower == pytest.approx((1.0, 1e-3)) and step.box.upper == pytest.approx((2.0, 1.6e-2))


def test_global_bounds_clip_the_move_and_are_reported():
    box = ParameterBox(("Kp", "Ki"), (0.5, 2.5e-4), (1.5, 4e-3), (1.0, 1e-3), (False, True))
    step = trust_region_step(box, (1.5, 4e-3), (0.0, 0.0), (1.5, 5e-3))
    assert step.at_global_bound == (True, False)
    assert step.moved == (False, True)  # Kp cannot grow past its global bound
    assert step.box.upper == pytest.approx((1.5, 5e-3))
    assert face_positions(step.box, (1.5, 4e-3)) == ("upper", None)


def test_step_is_deterministic_and_validates():
    a = trust_region_step(BOX, (0.5, 4e-3), *GLOBAL)
    b = trust_region_step(BOX, (0.5, 4e-3), *GLOBAL)
    assert a == b
    with pytest.raises(UserInputError, match="best_theta"):
        trust_region_step(BOX, (3.0, 1e-3), *GLOBAL)
    with pytest.raises(UserInputError, match="expansion"):
        TrustRegionConfig(expansion=0.5)
    with pytest.raises(UserInputError, match="check_every"):
        TrustRegionConfig(check_every=0)


def _far_objective(thetas):
    # Optimum at Kp = 3, Ki = 0.02: outside the local box on both axes.
    return (thetas[:, 0] - 3.0) ** 2 + np.log(thetas[:, 1] / 2e-2) ** 2 + 1e-3


CONFIG = TuningConfig(n_mesh=2, n_bo_evaluations=12, raw_samples=64, num_restarts=2)


def test_tune_with_trust_region_reaches_past_the_box_in_the_same_budget():
    fixed = tune(_far_objective, BOX, CONFIG)
    moved = tune(_far_objective, BOX, CONFIG, trust_region=TrustRegionConfig(check_every=3),
                 global_bounds=GLOBAL)
    assert len(moved.records) == len(fixed.records) == CONFIG.total_evaluations(2)
    assert len(fixed.box_history) == 1 and fixed.interior == (False, False)
    assert len(moved.box_history) >= 2
    final = moved.final_box
    assert final.upper[0] > BOX.upper[0] and final.upper[1] > BOX.upper[1]
    assert final.log_scale == BOX.log_scale
    assert moved.best_J < fixed.best_J
    assert moved.best_theta[0] > BOX.upper[0] or moved.best_theta[1] > BOX.upper[1]
    # Every evaluation lies in the box that was current when it was made.
    for i, rec in enumerate(moved.records):
        box = [m.box for m in moved.box_history if m.start_index <= i][-1]
        assert np.all(np.array(rec.theta) >= np.array(box.lower)) and np.all(np.array(rec.theta) <= np.array(box.upper))


def test_tune_with_trust_region_is_deterministic_and_resumes():
    tr = TrustRegionConfig(check_every=3)
    first = tune(_far_objective, BOX, CONFIG, trust_region=tr, global_bounds=GLOBAL)
    again = tune(_far_objective, BOX, CONFIG, trust_region=tr, global_bounds=GLOBAL)
    assert np.array_equal(first.thetas, again.thetas)
    # Resume from the first 14 records: the moves are replayed, the sequence is identical.
    resumed = tune(_far_objective, BOX, CONFIG, trust_region=tr, global_bounds=GLOBAL,
                   history=first.records[:14])
    assert np.array_equal(first.thetas, resumed.thetas)
    assert [m.start_index for m in first.box_history] == [m.start_index for m in resumed.box_history]


def test_interior_optimum_keeps_the_box():
    def near(thetas):
        return (thetas[:, 0] - 1.1) ** 2 + np.log(thetas[:, 1] / 1.1e-3) ** 2 + 1e-3

    result = tune(near, BOX, CONFIG, trust_region=TrustRegionConfig(check_every=3), global_bounds=GLOBAL)
    assert len(result.box_history) == 1 and result.interior == (True, True)
