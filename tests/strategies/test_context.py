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


# ---------------------------------------------------------------- initial design and probe windows from the closed loop
def test_auto_pi_keeps_the_rules_where_they_serve(plant):
    out = StrategyContext.from_plant(plant, dt_control_s=0.05).auto_pi([{"cv": "y0", "mv": "u0"}])
    assert out["method"] == "rules" and "structured" not in out and "rules" not in out


def test_the_linear_settling_prediction_matches_the_probe(plant):
    ctx = StrategyContext.from_plant(plant, dt_control_s=0.05)
    spec = _spec(ctx, kp=0.5, ki=1.0)
    predicted = ctx.linear_settling_time(spec, "y0", step_n=0.1)
    measured = ctx.settling_time(spec, "y0", step_n=0.1, initial_horizon_s=20.0, max_horizon_s=200.0, rule="setpoint")
    assert predicted["settled_s"] == pytest.approx(measured["settled_s"], abs=0.051)  # within one interval
    assert predicted["n_states"] == 1 and predicted["slowest_time_s"] > 0


def test_probe_windows_skip_only_what_the_closed_loop_shows_too_short():
    from autoctl.analysis.settling import probe_windows

    assert probe_windows(50.0, 2000.0, None) == [50.0]
    assert probe_windows(50.0, 2000.0, 20.0) == [50.0]  # confirmed by the first window
    assert probe_windows(50.0, 2000.0, 130.0) == [100.0, 200.0, 400.0]  # 50 left out: 2 x 50 <= 130
    assert probe_windows(50.0, 2000.0, 5000.0) == [2000.0]  # capped: the probe then reports it unsettled


def _spec(ctx, kp, ki):
    return {"loops": [{"cv": "y0", "mv": "u0", "sign": 1, "structure": "pi"}],
            "parameters": [{"name": "Kp_y0", "loop": 0, "kind": "kp", "initial": kp, "lower": kp / 100, "upper": kp * 100},
                           {"name": "Ki_y0", "loop": 0, "kind": "ki", "initial": ki, "lower": ki / 100, "upper": ki * 100}],
            "feedforward": [], "anti_windup": {"kind": "clamping"}}


def test_a_probe_too_slow_to_measure_is_refused_in_control_terms(plant):
    from autoctl.errors import ScenarioError

    ctx = StrategyContext.from_plant(plant, dt_control_s=0.05)
    slow = _spec(ctx, kp=1e-3, ki=1e-5)  # a closed-loop time constant of ~1000 s on a 1 s lag
    with pytest.raises(ScenarioError, match=r"settles y0 only after .*slowest closed-loop time constant .* state-steps "
                                            r"of simulation .* more than the 10,000,000 .* faster initial gains .* "
                                            r"longer control interval"):
        ctx.settling_probe_plan(slow, {"y0": 0.1}, initial_horizon_s=2.0, max_horizon_s=5e6)


def test_the_probe_from_the_planned_window_measures_what_the_doubling_would(plant):
    ctx = StrategyContext.from_plant(plant, dt_control_s=0.05)
    spec = _spec(ctx, kp=0.1, ki=0.1)  # settles in ~19 s: windows 2, 4 and 8 are too short to confirm it
    plan = ctx.settling_probe_plan(spec, {"y0": 0.1}, initial_horizon_s=2.0, max_horizon_s=400.0)["y0"]
    assert plan["windows_s"] == [16.0, 32.0, 64.0] and plan["initial_horizon_s"] == 16.0
    kw = dict(step_n=0.1, max_horizon_s=400.0, rule="setpoint")
    assert ctx.settling_time(spec, "y0", initial_horizon_s=16.0, **kw) == ctx.settling_time(spec, "y0", initial_horizon_s=2.0, **kw)


def test_the_columns_initial_gains_come_from_the_whole_model_unless_goals_set_them():
    from pathlib import Path

    lv = load_plant(Path(__file__).resolve().parents[2] / "examples" / "plantwide" / "distillation_lv_model.py")
    pairs = [{"cv": "xD", "mv": "L"}, {"cv": "xB", "mv": "V"}]
    out = StrategyContext.from_plant(lv, dt_control_s=0.1).auto_pi(pairs)
    assert out["method"] == "structured" and out["rules"]["method"] == "rules"
    assert all(lp["kp"] * 0.1 <= room + 1e-9 for lp, room in zip(out["loops"], StrategyContext.from_plant(lv).mv_room()))
    goals = {"cvs": {"xD": {"settling_time_max": 600.0}}}
    with_goals = StrategyContext.from_plant(lv, dt_control_s=0.1, design_goals=goals).auto_pi(pairs)
    assert with_goals["method"] == "rules" and "structured" not in with_goals


def test_near_an_extremum_the_return_to_the_nominal_is_probed_and_is_the_slow_step():
    # The van de Vusse reactor sits near its yield maximum: the step away (down) is quick, the return up to
    # the nominal, where the gain vanishes, slow; the scenario's block is sized on the slower of the two.
    from pathlib import Path

    from autoctl.controller import ControllerSpec

    model = Path(__file__).parents[2] / "examples" / "plantwide" / "van_de_vusse_model.py"
    ctx = StrategyContext.from_plant(load_plant(model), dt_control_s=0.001)
    pairs = [{"cv": "C_B_out", "mv": "D"}]
    assert ctx.reachable_steps(pairs)["C_B_out"]["notice"]
    loop = ctx.auto_pi(pairs)["loops"][0]
    spec = ControllerSpec.model_validate({
        "loops": [{"cv": "C_B_out", "mv": "D", "sign": loop["sign"]}],
        "parameters": [{"name": n, "loop": 0, "kind": n, "initial": loop[n], "lower": loop[n] / 100,
                        "upper": loop[n] * 100} for n in ("kp", "ki")]})
    kw = dict(step_n=-0.1, initial_horizon_s=0.05, max_horizon_s=20.0, rule="setpoint")
    away = ctx.settling_time(spec, "C_B_out", **kw)
    both = ctx.settling_time(spec, "C_B_out", and_back=True, **kw)
    assert both["settled_back_s"] > away["settled_s"] and both["settled_s"] == both["settled_back_s"]
