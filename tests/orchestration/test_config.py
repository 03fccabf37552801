"""DesignConfig: one validated set of options, defaults written once, shared by design() and the CLI."""

from __future__ import annotations

import re

import pytest

from autoctl.cli import _parser
from autoctl.errors import UserInputError
from autoctl.orchestration.config import DesignConfig
from autoctl.tuning import TuningConfig
from autoctl.tuning.box import PAPER_KI_FACTORS, PAPER_KP_FACTORS


def test_defaults_are_the_tuner_and_the_paper_defaults():
    config = DesignConfig()
    assert (config.n_mesh, config.q, config.seed) == (TuningConfig.n_mesh, TuningConfig.q, 0)
    # Unset box and time scales come from MODEL_METADATA.control, else the paper's box and the plant's time scales.
    assert (config.kp_factors, config.ki_factors, config.dt_control_s) == (None, None, None)
    assert config.preset == "auto"
    from autoctl.orchestration.time_plan import plan_time_scales
    from autoctl import load_plant
    from support.plants import GAS_PREHEATER

    plan = plan_time_scales(load_plant(GAS_PREHEATER), "paper", config.model_dump())
    assert (plan.kp_factors, plan.ki_factors) == (PAPER_KP_FACTORS, PAPER_KI_FACTORS)
    assert (plan.time_scales.dt_control, plan.time_scales.rk4_substeps) == (0.25, 4)
    # Two loops, four gains: 1 initial + 8 seed points + 6 mesh + 40 BO, the paper's 55.
    assert config.tuning_config(dim=4).total_evaluations(4) == 55


def test_the_cli_reads_its_defaults_from_the_config():
    args = _parser().parse_args(["design", "model.py", "--out", "o"])
    for name in ("budget", "n_mesh", "preset", "anti_windup", "seed"):
        assert getattr(args, name) == DesignConfig.model_fields[name].default, name


def test_auto_batches_the_bo_rounds_and_paper_keeps_its_schedule_unless_the_user_sets_q():
    from autoctl.tuning import TuningConfig
    from autoctl.tuning.schedule import AUTO_BATCH_SIZE

    auto, paper = DesignConfig().tuning_config(dim=4), DesignConfig(preset="paper").tuning_config(dim=4)
    assert auto.q == AUTO_BATCH_SIZE > 1 and auto.total_evaluations(4) == paper.total_evaluations(4) == 55
    assert paper == TuningConfig()  # the paper's one-at-a-time schedule, every setting as it was
    assert DesignConfig(q=1).tuning_config(dim=4).q == 1
    goals = DesignConfig().tuning_config(dim=4, constrained=True)  # goals: one at a time, the lighter rounds
    assert goals.q == 1 and (goals.refit_every, goals.fit_maxiter, goals.acq_maxiter) == (
        auto.refit_every, auto.fit_maxiter, auto.acq_maxiter)
    assert DesignConfig(preset="paper").tuning_config(dim=4, constrained=True) == TuningConfig()
    assert DesignConfig(tuning_options={"num_restarts": 3}).tuning_config(dim=12).num_restarts == 3
    assert DesignConfig().tuning_config(dim=12).num_restarts > auto.num_restarts  # sized to the dimension
    # Fewer, shorter fits and acquisition optimizations than the paper's (docs/benchmarks.md, third session).
    assert auto.refit_every > 1 and auto.fit_maxiter < paper.fit_maxiter and auto.acq_maxiter < paper.acq_maxiter
    assert DesignConfig(tuning_options={"acq_maxiter": 30}).tuning_config(dim=4).acq_maxiter == 30  # the user's wins


def test_the_budget_counts_the_design_points_the_schedule_really_has():
    # Without seed points, a budget of 8 for four gains is 1 initial + 6 mesh + 1 BO: valid.
    config = DesignConfig(budget=8, tuning_options={"seed_points": False})
    tuning = config.tuning_config(dim=4)
    assert (tuning.n_design(4), tuning.n_bo_evaluations, tuning.total_evaluations(4)) == (7, 1, 8)
    with pytest.raises(UserInputError, match=r"budget.*at least 16 \(1 initial \+ 8 seed points \+ 6 mesh"):
        DesignConfig(budget=15).tuning_config(dim=4)
    no_initial = DesignConfig(budget=15, tuning_options={"include_initial": False}).tuning_config(dim=4)
    assert (no_initial.n_design(4), no_initial.n_bo_evaluations) == (14, 1)


@pytest.mark.parametrize(("options", "field"), [
    ({"budgett": 10}, "design(budgett=...)"),
    ({"seed": -1}, "seed"),
    ({"seed": True}, "seed"),
    ({"preset": "fast"}, "preset"),
    ({"dt_control_s": 0.0}, "dt_control_s"),
    ({"kp_factors": (0.5,)}, "kp_factors"),
    ({"budget": 0}, "budget"),
    ({"tuning_options": {"n_mesh": 2}}, "tuning_options"),
    ({"tuning_options": {"n_bo_evaluations": 5}, "budget": 30}, "tuning_options.n_bo_evaluations"),
    ({"tuning_options": {"not_a_field": 1}}, "tuning_options"),
])
def test_bad_options_are_refused_naming_the_field(options, field):
    with pytest.raises(UserInputError) as info:
        DesignConfig.from_options(options)
    bare = re.sub(r" \(--[a-z-]+\)", "", info.value.field)  # "seed (--seed)": the option and its CLI flag
    assert bare.split(".")[0] == field.split(".")[0] and bare.startswith(field), info.value


def test_options_passed_next_to_a_config_override_it(tmp_path):
    config = DesignConfig(seed=3, n_mesh=2)
    merged = DesignConfig.from_options({**config.model_dump(exclude_unset=True), "seed": 4})
    assert (merged.seed, merged.n_mesh) == (4, 2)
    assert config.cache_path(tmp_path) == tmp_path / "cache"
    assert DesignConfig(cache_dir=False).cache_path(tmp_path) is None


@pytest.mark.parametrize("options", [{"dt_control_s": "0.25"}, {"kp_factors": ("0.5", 1.5)},
                                     {"sandbox_timeout_s": "60"}, {"budget": "20"}, {"n_mesh": "2"}])
def test_strings_are_not_numbers(options):
    with pytest.raises(UserInputError, match="valid number|valid integer"):
        DesignConfig.from_options(options)


# ---------------------------------------------------------------------- work bounded before any work
@pytest.mark.parametrize(("options", "field", "words"), [
    # a ms/s slip: a settling goal far beyond the plant's time scales (its work is bounded by the goal
    # segment cap, so it is the plausibility check that names it)
    ({"goals": {"all_cvs": {"settling_time_max": 120000}}}, "goals.all_cvs.settling_time_max",
     ["= 120000 s is longer than the longest settling window", "is 120000 meant as 120?", "--max-horizon"]),
    ({"goals": {"cvs": {"y": {"settling_time_max": 120000}}}}, "goals.cvs.y.settling_time_max",
     ["is 120000 meant as 120?"]),
    # a goal far below the plant's time scales: a control interval of goal / 50
    ({"goals": {"all_cvs": {"settling_time_max": 0.01}}}, "goals.all_cvs.settling_time_max",
     ["= 0.01 s asks for a control interval of 0.0002 s", "simulated steps per evaluation", "500,000", "--dt"]),
    ({"dt_control_s": 1e-6}, "dt_control_s (--dt)", ["control interval of 1e-06 s", "500,000", "coarser --dt"]),
])
def test_numbers_that_size_the_simulation_are_bounded_before_any_work(tmp_path, options, field, words):
    import autoctl
    from support.plants import write_first_order

    model = write_first_order(tmp_path)
    with pytest.raises(UserInputError) as info:
        autoctl.design(model, out_dir=tmp_path / "run", budget=8, n_mesh=2, **options)
    assert info.value.field == field, info.value
    assert all(w in str(info.value) for w in words), str(info.value)
    assert not (tmp_path / "run" / "generated").exists()  # nothing generated, nothing simulated


def test_ceilings_of_options_that_size_work():
    for options in ({"budget": 10**6}, {"n_mesh": 10**5}, {"q": 1000}, {"rk4_substeps": 10**5},
                    {"max_horizon": float("inf")}, {"sandbox_timeout_s": 1e9}):
        with pytest.raises(UserInputError):
            DesignConfig.from_options(options)
