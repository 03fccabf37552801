"""The parameter box: validation, unit-cube round trips, the paper's local box."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autoctl.errors import UserInputError
from autoctl.tuning.box import ParameterBox, local_box


@st.composite
def boxes(draw):
    d = draw(st.integers(1, 6))
    names, lower, upper, log = [], [], [], []
    for i in range(d):
        use_log = draw(st.booleans())
        if use_log:
            lo = 10.0 ** draw(st.floats(-6, 3))
            hi = lo * draw(st.floats(1.01, 1e4))
        else:
            lo = draw(st.floats(-1e3, 1e3))
            hi = lo + draw(st.floats(1e-3, 1e3))
        names.append(f"p{i}")
        lower.append(lo)
        upper.append(hi)
        log.append(use_log)
    initial = [lo + 0.5 * (hi - lo) for lo, hi in zip(lower, upper)]
    return ParameterBox(tuple(names), tuple(lower), tuple(upper), tuple(initial), tuple(log))


@settings(max_examples=60, deadline=None)
@given(box=boxes(), data=st.data())
def test_unit_round_trip_both_ways(box, data):
    n = data.draw(st.integers(1, 5))
    z = np.array(data.draw(st.lists(st.lists(st.floats(0.0, 1.0), min_size=box.dim, max_size=box.dim),
                                    min_size=n, max_size=n)))
    theta = box.from_unit(z)
    assert theta.shape == (n, box.dim)
    assert np.all(theta >= np.array(box.lower)) and np.all(theta <= np.array(box.upper))
    np.testing.assert_allclose(box.to_unit(theta), z, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(box.from_unit(box.to_unit(theta)), theta, rtol=1e-9, atol=1e-9)
    # A single point keeps its (d,) shape.
    assert box.from_unit(z[0]).shape == (box.dim,)


@settings(max_examples=30, deadline=None)
@given(box=boxes())
def test_faces_map_exactly(box):
    d = box.dim
    assert box.from_unit(np.zeros(d)).tolist() == list(box.lower)
    assert box.from_unit(np.ones(d)).tolist() == list(box.upper)
    assert box.to_unit(np.array(box.lower)).tolist() == [0.0] * d
    assert box.to_unit(np.array(box.upper)).tolist() == [1.0] * d


def test_log_scale_puts_geometric_midpoint_at_half():
    box = ParameterBox(("Ki",), (1e-4,), (1e-2,), (1e-3,), (True,))
    assert box.to_unit(np.array([1e-3]))[0] == pytest.approx(0.5, abs=1e-12)


def test_clip_into_box():
    box = ParameterBox(("a", "b"), (0.0, 1.0), (1.0, 2.0), (0.5, 1.5), (False, False))
    np.testing.assert_array_equal(box.clip(np.array([[-1.0, 5.0], [0.3, 1.2]])), [[0.0, 2.0], [0.3, 1.2]])


def test_paper_local_box():
    box = local_box((1.0, 0.001, 1.0, 0.001), ("kp", "ki", "kp", "ki"), (0, 0, 0, 0), (10, 1, 10, 1),
                    names=("p.Kp", "p.Ki", "T.Kp", "T.Ki"))
    assert box.lower == (0.5, 0.00025, 0.5, 0.00025)
    assert box.upper == (1.5, 0.004, 1.5, 0.004)
    assert box.log_scale == (False, True, False, True)
    assert box.initial == (1.0, 0.001, 1.0, 0.001)


def test_local_box_is_clipped_to_global_bounds():
    box = local_box((1.0, 0.001), ("kp", "ki"), (0.8, 5e-4), (1.2, 1.0), names=("Kp", "Ki"))
    assert box.lower == (0.8, 5e-4) and box.upper == (1.2, 0.004)


def test_local_box_other_kinds_and_wide_ratio_goes_log():
    box = local_box((2.0, 1.0), ("kd", "kp"), (0, 0), (100, 100), names=("Kd", "Kp"),
                    other_factors={"kd": (0.1, 10.0)}, kp_factors=(0.5, 1.5))
    assert box.lower == (0.2, 0.5) and box.upper == (20.0, 1.5)
    assert box.log_scale == (True, False)
    with pytest.raises(UserInputError) as err:
        local_box((2.0,), ("kd",), (0,), (100,), names=("Kd",))
    assert err.value.field == "kinds[0]"


def test_local_box_negative_gain_keeps_order():
    box = local_box((-1.0,), ("kp",), (-10.0,), (0.0,), names=("Kp",))
    assert box.lower == (-1.5,) and box.upper == (-0.5,)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        (dict(lower=(1.0,), upper=(1.0,), initial=(1.0,)), "upper[0]"),
        (dict(lower=(0.0,), upper=(1.0,), initial=(2.0,)), "initial[0]"),
        (dict(lower=(0.0,), upper=(1.0,), initial=(0.5,), log_scale=(True,)), "log_scale[0]"),
        (dict(lower=(0.0, 1.0), upper=(1.0,), initial=(0.5,)), "lower"),
        (dict(lower=(float("nan"),), upper=(1.0,), initial=(0.5,)), "lower[0]"),
    ],
)
def test_bad_box_names_the_field(kwargs, field):
    args = dict(names=("a",), log_scale=(False,)) | kwargs
    with pytest.raises(UserInputError) as err:
        ParameterBox(**args)
    assert err.value.field == field


def test_bad_shapes_and_factors():
    box = ParameterBox(("a", "b"), (0.0, 0.0), (1.0, 1.0), (0.5, 0.5), (False, False))
    with pytest.raises(UserInputError) as err:
        box.to_unit(np.zeros(3))
    assert err.value.field == "theta"
    with pytest.raises(UserInputError) as err:
        local_box((1.0,), ("kp",), (0,), (10,), names=("Kp",), kp_factors=(1.2, 1.5))
    assert err.value.field == "kp_factors"
    with pytest.raises(UserInputError) as err:
        local_box((0.0,), ("kp",), (-1,), (10,), names=("Kp",))
    assert err.value.field == "initial[0]"
