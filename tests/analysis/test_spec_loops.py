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


def test_margins_refuse_a_mid_ranging_spec_by_name_and_the_whole_controller_has_the_vpc():
    import numpy as np

    from autoctl import load_plant
    from autoctl.analysis.spec_loops import pi_loops_from_spec, spec_feedback
    from autoctl.controller import ControllerSpec
    from tests.support.plants import TRIM_HEATER, mid_ranging_spec

    plant = load_plant(TRIM_HEATER)
    spec = ControllerSpec.model_validate(mid_ranging_spec())
    with pytest.raises(UserInputError, match="valve-position") as info:
        pi_loops_from_spec(spec, plant)
    assert info.value.field == "controller_spec.valve_position"
    K = spec_feedback(spec, plant, None, None)  # continuous: u_steam = -(-1)(Kp_v + Ki_v/s)(Kp + Ki/s) e
    assert K.A.shape == (2, 2) and np.allclose(K.D, [[3.0], [0.05 * 3.0]])
    plain = ControllerSpec.model_validate({k: v for k, v in mid_ranging_spec().items() if k != "valve_position"}
                                          | {"parameters": mid_ranging_spec()["parameters"][:2]})
    assert len(pi_loops_from_spec(plain, plant)) == 1 and spec_feedback(plain, plant, None, 0.1).A.shape == (1, 1)
