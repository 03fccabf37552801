"""The control interval of a design with goals: resolves the tightest settling goal, finer for a
lightly damped pair and for an unstable pair; a design without goals keeps the default."""

from __future__ import annotations

import pytest

from autoctl.goals import design_stage
from autoctl.goals.loading import resolve_goals
from autoctl.plant import load_plant
from tests.support.plants import write_state_space

CASES = {  # A of a two-state plant, expected interval for settling_time_max = 10 s and default 0.25
    "well_damped": ([[0.0, 1.0], [-1.0, -1.4]], 0.2),          # 10 / 50 = 0.2
    "lightly_damped": ([[0.0, 1.0], [-1.0, -0.2]], 0.05),      # 10 / 200 = 0.05
    "unstable_pair": ([[0.0, 1.0], [-2.0, 3.0]], 0.01),        # 0.02 / 2 (fastest unstable rate 2)
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_control_interval_from_the_goals_and_the_plant(tmp_path, name):
    A, expected = CASES[name]
    plant = load_plant(write_state_space(tmp_path, A, [[0.0], [1.0]], [[1.0, 0.0]], name=name))
    goals = resolve_goals({"cvs": {"y0": {"settling_time_max": 10.0}}}, plant)
    assert design_stage.control_interval(goals, plant, 0.25) == pytest.approx(expected)
    assert design_stage.control_interval(None, plant, 0.25) == 0.25


def test_a_slow_settling_window_lengthens_the_initial_settling_probe(tmp_path):
    plant = load_plant(write_state_space(tmp_path, [[-1.0]], [[1.0]], [[1.0]], name="lag"))
    slow = resolve_goals({"cvs": {"y0": {"settling_time_max": 400.0, "settling_time_min": 100.0}}}, plant)
    assert design_stage.settling_probe_horizon(slow, plant, 50.0) == 5 * 400.0
    fast = resolve_goals({"cvs": {"y0": {"settling_time_max": 4.0}}}, plant)
    assert design_stage.settling_probe_horizon(fast, plant, 50.0) == 50.0
    assert design_stage.settling_probe_horizon(None, plant, 50.0) == 50.0


def test_a_delay_plant_in_controllable_canonical_form_gets_its_structure_without_a_crash():
    """A lag times a 5th-order Padé delay in controllable canonical form (max |A| about 1e11): the
    channel used to lose every state to a basis-dependent tolerance and crash in the structure choice."""
    import control
    import numpy as np
    from scipy.signal import tf2ss

    from autoctl.analysis.linear import LinearModel
    from autoctl.goals import design_stage as stage
    from autoctl.goals.spec import DesignGoals

    num, den = control.pade(0.05, 5)
    g = control.tf([2.0], [10.0, 1.0]) * control.tf(num, den)
    A, B, C, D = tf2ss(np.asarray(g.num[0][0]), np.asarray(g.den[0][0]))
    lin = LinearModel(A=A, B=B, Bd=np.zeros((6, 0)), C=C, D=D, Dd=np.zeros((1, 0)))
    goals = DesignGoals.model_validate({"cvs": {"y0": {"settling_time_max": 20.0, "phase_margin_min_deg": 45.0}}})
    pid, reason = stage._goal_driven_structure(lin, 0, 0, 0.05, stage.loop_targets(goals, "y0"), "s")
    assert pid is None and "a PI from the rules meets the loop's goals" in reason


def test_a_fine_plant_interval_is_coarsened_to_bound_a_goal_segment(tmp_path):
    """A plant interval far finer than a slow settling goal needs (a fast mode the goal does not
    care about) is coarsened so that a goal segment holds at most MAX_INTERVALS_PER_GOAL_SEGMENT
    intervals, never beyond the settling goal's own resolution (settling / 50)."""
    plant = load_plant(write_state_space(tmp_path, [[-0.01]], [[0.01]], [[1.0]], name="slow_lag"))
    goals = resolve_goals({"cvs": {"y0": {"settling_time_max": 400.0}}}, plant)
    # 2.5 x 400 s = 1000 s per segment: at 0.01 s that is 100,000 intervals; the bound asks >= 0.1 s.
    assert design_stage.MAX_INTERVALS_PER_GOAL_SEGMENT == 10_000
    assert design_stage.control_interval(goals, plant, 0.01) == pytest.approx(0.1)
    assert design_stage.control_interval(goals, plant, 0.2) == 0.2  # 5,000 intervals: kept
    # A settling goal whose resolution is finer than the bound's interval caps it there.
    tight = resolve_goals({"cvs": {"y0": {"settling_time_max": 4.0}}}, plant)
    assert design_stage.control_interval(tight, plant, 0.0001) == pytest.approx(0.001)


def test_an_unstable_pole_with_two_lags_gets_a_pid_where_no_pi_meets_the_phase_margin():
    """-0.945 / ((4.85 s - 1)(0.72 s + 1)(0.31 s + 1)) (the bench's unstable_with_lags seed 2): no PI
    reaches PM 45.8 deg; the whole third-order channel placed as a PID does, on the sampled channel."""
    import numpy as np
    from scipy.signal import tf2ss

    from autoctl.analysis.linear import LinearModel
    from autoctl.goals import design_stage as stage
    from autoctl.goals.spec import DesignGoals

    A, B, C, D = tf2ss([-0.9449], [1.083, 4.78, 3.818, -1.0])
    lin = LinearModel(A=A, B=B, Bd=np.zeros((3, 0)), C=C, D=D, Dd=np.zeros((1, 0)))
    goals = DesignGoals.model_validate({"cvs": {"y0": {"settling_time_max": 155.2, "phase_margin_min_deg": 45.8}}})
    pid, reason = stage._goal_driven_structure(lin, 0, 0, 0.05, stage.loop_targets(goals, "y0"), "s")
    assert pid is not None and "no PI of" in reason and "third-order placement" in reason, reason
