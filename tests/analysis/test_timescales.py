"""Linearization-based dynamics and time scales: eigenvalues, steady-state gains, units, stiffness."""

import numpy as np
import pytest

from autoctl import load_plant
from autoctl.analysis.timescales import (
    PAPER_TIME_SCALES, analyze_dynamics, choose_time_scales, linear_gain_matrices, steady_state_gains,
)
from autoctl.errors import UserInputError
from tests.support.plants import write_state_space


def test_unstable_plant_steady_state_gain_is_minus_c_a_inverse_b(tmp_path):
    # dx = 0.5 x + 2 u, y = 1 + 3 x: open-loop unstable, G0 = -C A^-1 B = -3 * 2 / 0.5 = -12 (physical).
    plant = load_plant(write_state_space(tmp_path, [[0.5]], [[2.0]], [[3.0]], u_half_range=1.0, span=1.0))
    dyn = analyze_dynamics(plant)
    assert dyn.open_loop_unstable
    np.testing.assert_allclose(dyn.unstable_eigenvalues.real, [0.5])
    # Normalized: u_n spans 2 physical units over [0, 1], y_n = (y - 1) / 2 per span -> factor 2 / 2 = 1.
    gains = linear_gain_matrices(dyn)
    assert gains["method"] == "steady_state"
    np.testing.assert_allclose(gains["G_u"], [[-12.0]], rtol=1e-9)
    assert gains["open_loop_unstable"] is True
    assert "open-loop unstable (0.5)" in dyn.describe()


def test_steady_state_gain_of_a_coupled_unstable_mimo_plant_matches_numpy(tmp_path):
    A = np.array([[0.3, 1.0], [0.0, -2.0]])
    B = np.array([[1.0, 0.5], [0.0, 1.0]])
    C = np.eye(2)
    plant = load_plant(write_state_space(tmp_path, A, B, C))
    dyn = analyze_dynamics(plant)
    np.testing.assert_allclose(dyn.G0_u, -C @ np.linalg.solve(A, B), rtol=1e-9)
    assert dyn.open_loop_unstable


def test_integrating_plant_has_no_steady_state_gain_and_a_finite_horizon_one(tmp_path):
    plant = load_plant(write_state_space(tmp_path, [[0.0, 0.0], [0.0, -1.0]], [[1.0, 0.0], [0.0, 1.0]], np.eye(2)))
    dyn = analyze_dynamics(plant)
    assert dyn.G0_u is None and dyn.has_integrator and not dyn.open_loop_unstable
    assert steady_state_gains(dyn.linear) is None
    gains = linear_gain_matrices(dyn)
    assert gains["method"] == "finite_horizon" and gains["horizon_s"] == pytest.approx(4.0)
    np.testing.assert_allclose(gains["G_u"], [[4.0, 0.0], [0.0, 1 - np.exp(-4.0)]], rtol=1e-8)


@pytest.mark.parametrize("unit, tau, expected_dt", [("s", 120.0, 10.0), ("min", 2.0, 0.2), ("h", 0.05, 0.005)])
def test_control_interval_follows_the_plant_in_its_own_unit(tmp_path, unit, tau, expected_dt):
    plant = load_plant(write_state_space(tmp_path, [[-1.0 / tau]], [[1.0 / tau]], [[1.0]], time_unit=unit))
    ts = choose_time_scales(analyze_dynamics(plant), time_unit=plant.time_unit)
    assert ts.time_unit == unit
    assert ts.dt_control == pytest.approx(expected_dt)  # tau / 10, rounded down to 1, 2, 2.5, 5 x 10^k
    assert ts.settling_max_horizon == pytest.approx(200 * tau, rel=0.01)
    assert ts.sources["dt_control"] == "plant"


def test_same_plant_in_seconds_and_minutes_gets_the_same_physical_time_scales(tmp_path):
    sec = load_plant(write_state_space(tmp_path, [[-1 / 300.0]], [[1 / 300.0]], [[1.0]], time_unit="s", filename="s.py"))
    mnt = load_plant(write_state_space(tmp_path, [[-1 / 5.0]], [[1 / 5.0]], [[1.0]], time_unit="min", filename="m.py"))
    ts_s = choose_time_scales(analyze_dynamics(sec), time_unit="s")
    ts_m = choose_time_scales(analyze_dynamics(mnt), time_unit="min")
    assert ts_s.slow_time == pytest.approx(60 * ts_m.slow_time)
    assert ts_s.settling_max_horizon == pytest.approx(60 * ts_m.settling_max_horizon, rel=0.01)


def test_overrides_win_over_metadata_which_wins_over_the_plant(tmp_path):
    plant = load_plant(write_state_space(tmp_path, [[-0.1]], [[0.1]], [[1.0]]))
    dyn = analyze_dynamics(plant)
    ts = choose_time_scales(dyn, overrides={"dt_control": 0.1}, metadata_control={"dt_control": 0.2,
                                                                                   "settling_max_horizon": 500.0})
    assert ts.dt_control == 0.1 and ts.sources["dt_control"] == "design()"
    assert ts.settling_max_horizon == 500.0 and ts.sources["settling_max_horizon"] == "MODEL_METADATA.control"
    paper = choose_time_scales(dyn, mode="paper")
    assert paper.dt_control == PAPER_TIME_SCALES["dt_control"] and paper.rk4_substeps == 4


def test_substeps_keep_every_mode_inside_rk4s_stability_region(tmp_path):
    # A relevant slow mode (tau 10) and a weakly coupled fast one (tau 0.05): dt from the slow mode,
    # substeps from the fast one.
    A = [[-0.1, 0.0], [0.0, -20.0]]
    B = [[0.1], [20.0]]
    C = [[1.0, 1e-5]]
    plant = load_plant(write_state_space(tmp_path, A, B, C))
    ts = choose_time_scales(analyze_dynamics(plant))
    assert ts.dt_control == pytest.approx(1.0)
    assert ts.dt_control / ts.rk4_substeps * 20.0 <= 2.0


def test_a_stiff_plant_is_refused_with_its_figures(tmp_path):
    A = [[-0.01, 0.0], [0.0, -1.0e4]]
    B = [[0.01], [1.0e4]]
    C = [[1.0, 1e-6]]
    plant = load_plant(write_state_space(tmp_path, A, B, C))
    with pytest.raises(UserInputError, match=r"stiff: fastest mode tau = 0\.0001 s, control interval 10 s"):
        choose_time_scales(analyze_dynamics(plant), time_unit="s")
    # An explicit substep count that is too small is refused too, and names the count needed.
    with pytest.raises(UserInputError, match="substeps leave it outside"):
        choose_time_scales(analyze_dynamics(plant), overrides={"rk4_substeps": 10})


def test_a_large_slow_plant_gets_its_windows_bounded_and_says_so():
    from autoctl.analysis.timescales import MAX_STATE_STEPS_PER_WINDOW, LinearDynamics, choose_time_scales

    # 40 states, time constants from 0.1 to 200: 200 x 200 / (0.1 / 10) = 4 million intervals unbounded.
    lam = -1.0 / np.logspace(-1, np.log10(200.0), 40)
    from autoctl.analysis.linear import LinearModel

    lin = LinearModel(A=np.diag(lam), B=np.ones((40, 1)), Bd=np.zeros((40, 0)), C=np.ones((1, 40)),
                      D=np.zeros((1, 1)), Dd=np.zeros((1, 0)))
    dyn = LinearDynamics(linear=lin, eigenvalues=lam.astype(complex), relevant=np.ones(40, bool),
                         integrating=np.zeros(40, bool), G0_u=None, G0_d=None, integrator_gain_u=np.zeros((1, 1)),
                         time_unit="min")
    ts = choose_time_scales(dyn, time_unit="min")
    assert ts.settling_max_horizon / ts.dt_control * 40 <= MAX_STATE_STEPS_PER_WINDOW * 1.001
    assert ts.sources["settling_max_horizon"] == "plant, bounded"
    assert "state-steps per window" in ts.as_dict()["work_bound"] and "max_horizon" in ts.work_bound
