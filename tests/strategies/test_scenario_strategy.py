"""The scenario's semantic rules: the work one evaluation may simulate is bounded, the refusal in control terms."""

from __future__ import annotations

from pathlib import Path

import pytest

from autoctl import load_plant
from autoctl.errors import ArtifactRejected
from autoctl.simulation.scenario import step_test_scenario
from autoctl.strategies.scenario import MAX_STATE_STEPS_PER_EVALUATION, check_scenario

LV = Path(__file__).resolve().parents[2] / "examples" / "plantwide" / "distillation_lv_model.py"


def test_a_scenario_too_long_for_the_plant_is_refused_with_its_figures():
    plant = load_plant(LV)  # 41 states
    short = step_test_scenario(plant, 75.0, dt_control_s=0.1, settling_times_s={"xD": 25.0, "xB": 16.0})
    assert check_scenario(short, plant, dt_control_s=0.1) is short
    # Segments from a slow initial controller (T_block 3 x 8,800 min): 2.1 million intervals per evaluation.
    slow = step_test_scenario(plant, 26400.0, dt_control_s=0.1, settling_times_s={"xD": 8800.0, "xB": 8800.0})
    assert slow.duration_s / 0.1 * 41 > MAX_STATE_STEPS_PER_EVALUATION
    with pytest.raises(ArtifactRejected, match=r"41-state plant per evaluation .* state-steps, more than the "
                                               r"40,000,000 .*T_block 26400 min.* faster initial gains .* longer control"):
        check_scenario(slow, plant, dt_control_s=0.1)  # no duration bound from the plan: the work bound decides
