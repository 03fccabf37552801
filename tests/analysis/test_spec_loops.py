"""A spec's loops as the analyses read them: checked gains, the law each loop runs."""

from __future__ import annotations

import pytest

from autoctl.analysis.spec_loops import PILoop
from autoctl.controller.laws import PIDLaw, PILaw
from autoctl.errors import UserInputError


def test_a_loop_carries_its_law_and_gains():
    pi = PILoop(cv_index=0, mv_index=1, sign=-1, kp=0.5, ki=0.1)
    assert isinstance(pi.law, PILaw) and pi.gains == {"kp": 0.5, "ki": 0.1} and not pi.has_derivative
    pid = PILoop(cv_index=0, mv_index=0, sign=1, kp=1.0, ki=0.2, kd=0.3, derivative_filter_s=0.05)
    assert isinstance(pid.law, PIDLaw) and pid.gains == {"kp": 1.0, "ki": 0.2, "kd": 0.3}


@pytest.mark.parametrize(("fields", "field"), [({"sign": 0}, "PILoop.sign"), ({"kp": -1.0}, "PILoop.kp"),
                                               ({"ki": float("nan")}, "PILoop.ki"),
                                               ({"kd": 0.1}, "PILoop.derivative_filter_s")])
def test_bad_loops_name_the_field(fields, field):
    with pytest.raises(UserInputError) as info:
        PILoop(**{"cv_index": 0, "mv_index": 0, "sign": 1, "kp": 1.0, "ki": 0.1, **fields})
    assert info.value.field == field
