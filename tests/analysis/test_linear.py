"""The linear model's python-control view agrees with its own finite-horizon gains."""

from __future__ import annotations

import control
import numpy as np

from autoctl.analysis.linear import linearize
from support.modules import example_plant


def test_python_control_state_space_matches_the_linear_model():
    plant = example_plant("quadruple_tank")  # self-regulating: the DC gain is finite
    lin = linearize(plant)
    dc = np.asarray(control.dcgain(lin.to_control()))
    assert np.allclose(dc, -lin.C @ np.linalg.solve(lin.A, lin.B) + lin.D, rtol=1e-9)
    # A long horizon's step gain approaches the DC gain.
    assert np.allclose(lin.step_gain(5000.0), dc, rtol=1e-3)
