"""The strategy context carries the design's goals: as data, per CV, and into auto_pi's closed-loop time
constants; the generated (sandboxed) template sees the same goals as a hand-written strategy."""

from __future__ import annotations

import pytest

from autoctl.plant import load_plant
from autoctl.strategies.context import StrategyContext, make_context
from tests.support.plants import write_state_space

GOALS = {"all_cvs": {"phase_margin_min_deg": 45.0}, "cvs": {"y0": {"settling_time_max": 6.0, "settling_time_min": 2.0}}}


@pytest.fixture()
def plant(tmp_path):
    return load_plant(write_state_space(tmp_path, [[-1.0]], [[1.0]], [[1.0]], u_half_range=2.0, name="lag"))


def test_goals_as_data_and_per_cv(plant):
    ctx = StrategyContext.from_plant(plant, dt_control_s=0.05, design_goals=GOALS)
    assert ctx.design_goals["cvs"]["y0"]["settling_time_max"] == 6.0
    assert ctx.settling_window("y0") == {"min": 2.0, "max": 6.0, "band_percent": 2.0}
    assert StrategyContext.from_plant(plant).design_goals == {} and StrategyContext.from_plant(plant).settling_window("y0") == {}


def test_auto_pi_takes_tau_c_from_the_settling_goal(plant):
    pairs = [{"cv": "y0", "mv": "u0"}]
    plain = StrategyContext.from_plant(plant, dt_control_s=0.05).auto_pi(pairs)["loops"][0]
    goal = StrategyContext.from_plant(plant, dt_control_s=0.05, design_goals=GOALS).auto_pi(pairs)["loops"][0]
    assert plain["tau_c_from"] == "SIMC tight choice" and goal["tau_c_from"] == "settling goal"
    # Window (2, 6): target sqrt(12), tau_c = (target - theta) / 3.9 with theta = dt / 2.
    assert goal["tau_c"] == pytest.approx((12 ** 0.5 - 0.025) / 3.9)
    assert goal["kp"] < plain["kp"]


def test_the_sandbox_context_gets_the_same_goals(plant):
    from autoctl.plant.description import describe_plant

    ctx = make_context({"description": describe_plant(plant), "dt_control_s": 0.05, "design_goals": GOALS})
    assert ctx.settling_window("y0")["max"] == 6.0


def test_static_decoupler_and_auto_pi_on_the_decoupled_plant(tmp_path):
    from tests.support.plants import write_interacting_2x2

    ctx = StrategyContext.from_plant(load_plant(write_interacting_2x2(tmp_path)), dt_control_s=0.1)
    pairs = [{"cv": "y0", "mv": "u0"}, {"cv": "y1", "mv": "u1"}]
    out = ctx.static_decoupler(pairs)
    assert out["chosen"] and out["spec"]["kind"] == "static" and len(out["spec"]["matrix"]) == 2
    plain, decoupled = ctx.auto_pi(pairs), ctx.auto_pi(pairs, out["spec"])
    # The rules fit the same first-order channel (G D has G's diagonal), but check the closed loop on the
    # decoupled plant: there each loop is alone on 2 / (s + 1), so it decays faster than with the
    # interaction, and its Ms is its own loop's.
    assert [lp["kp"] for lp in decoupled["loops"]] == [lp["kp"] for lp in plain["loops"]]
    assert decoupled["closed_loop"]["spectral_radius"] < plain["closed_loop"]["spectral_radius"] - 0.02
    assert decoupled["loops"][0]["ms"] < plain["loops"][0]["ms"]
