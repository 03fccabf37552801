"""The design policy: resolved once in load, asked by the stages (which never branch on goals)."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from autoctl.goals import design_stage
from autoctl.goals.loading import resolve_goals
from autoctl.orchestration import design_plan, stages
from autoctl.orchestration.config import DesignConfig
from autoctl.orchestration.design_policy import DesignPolicy, GoalPolicy, TuningRun, design_policy
from autoctl.plant import load_plant
from support.plants import write_first_order

GOALS = {"all_cvs": {"phase_margin_min_deg": 45, "settling_time_max": 0.5}}


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    return load_plant(write_first_order(tmp_path_factory.mktemp("policy")))


def test_without_goals_the_policy_changes_nothing(plant):
    policy = design_policy(None)
    assert type(policy) is DesignPolicy and policy.goals is None and not policy.constrained
    assert policy.control_interval(plant, 0.25) == 0.25 and policy.settling_probe_horizon(plant, 40.0) == 40.0
    scenario = object()
    assert policy.scenario(scenario, plant, 0.25) == (scenario, "")
    assert not hasattr(policy, "controller_structure")  # the controller-spec strategy chooses the structures
    assert policy.box_factors((0.5, 2.0), (0.2, 5.0), {"kp_factors"}) == ((0.5, 2.0), (0.2, 5.0))
    assert policy.generation_metadata() == {} and policy.configuration() == {}
    run = policy.start_tuning(engine=None)
    assert type(run) is TuningRun and run.verdicts(None, None) is None and run.evidence(None, None) is None
    assert run.stage_summary() == {}


def test_with_goals_the_goal_rules_apply_and_the_goals_enter_the_hash(plant):
    goals = resolve_goals(GOALS, plant)
    policy = design_policy(goals)
    assert isinstance(policy, GoalPolicy) and policy.goals is goals and policy.constrained
    # The goal rules are goals.design_stage's: the policy only says they apply.
    assert policy.control_interval(plant, 0.25) == design_stage.control_interval(goals, plant, 0.25) < 0.25
    assert policy.settling_probe_horizon(plant, 1.0) == design_stage.settling_probe_horizon(goals, plant, 1.0)
    dumped = goals.model_dump(mode="json", exclude_defaults=True)
    assert policy.configuration() == {"goals": dumped} and policy.generation_metadata() == {"design_goals": dumped}
    # A wider box for goals, unless the user set the factors.
    assert policy.box_factors((0.5, 2.0), (0.2, 5.0), set()) == (design_stage.GOAL_KP_FACTORS,
                                                                   design_stage.GOAL_KI_FACTORS)
    assert policy.box_factors((0.5, 2.0), (0.2, 5.0), {"kp_factors", "ki_factors"}) == ((0.5, 2.0), (0.2, 5.0))


def test_load_resolves_the_policy_and_a_policy_of_ones_own_plugs_into_the_stages(tmp_path):
    path = write_first_order(tmp_path)
    plain = stages.load(path, "template", DesignConfig(out_dir=tmp_path / "a", budget=12, n_mesh=0))
    assert type(plain.policy) is DesignPolicy and plain.goals is None
    config = DesignConfig(out_dir=tmp_path / "b", budget=12, n_mesh=0, goals=GOALS)
    with_goals = stages.load(path, "template", config)
    assert isinstance(with_goals.policy, GoalPolicy) and with_goals.goals is with_goals.policy.goals

    class HalfInterval(DesignPolicy):
        def control_interval(self, plant, base):
            return base / 2

    mine = dataclasses.replace(plain, policy=HalfInterval())
    base = design_plan.control_interval(config, plain)
    assert design_plan.control_interval(config, mine) == base / 2
    assert design_plan.design_options(config, mine).dt_control_s == base / 2
    # A control interval the user set wins over any policy's.
    pinned = DesignConfig(out_dir=tmp_path / "c", budget=12, n_mesh=0, dt_control_s=0.125)
    loaded = dataclasses.replace(stages.load(path, "template", pinned), policy=HalfInterval())
    assert design_plan.control_interval(pinned, loaded) == 0.125


def test_the_stages_ask_the_policy_and_never_branch_on_goals():
    source = (Path(stages.__file__)).read_text()
    branches = [line.strip() for line in source.splitlines() if re.match(r"\s*(if|elif)\b.*\bgoal", line)]
    conditional = re.findall(r"\bif [^\n]*goals is (?:not )?None", source)
    assert branches == [] and conditional == []
    assert "design_stage" not in source  # the goal rules are reached through the policy only
