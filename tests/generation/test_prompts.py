"""Prompts: the paper's three layers (global rules, task rules, embedded context) and stable hashes."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from autoctl.generation import prompts
from autoctl.generation.policy import ALLOWED_IMPORTS
from autoctl.strategies import ControllerSpecStrategy, PairingStrategy, ScenarioStrategy
from autoctl.strategies.context import StrategyContext
from support.modules import example_plant, template_design
from support.plants import GAS_PREHEATER

PAIRING, CONTROLLER_SPEC, SCENARIO = PairingStrategy(), ControllerSpecStrategy(), ScenarioStrategy()
DESIGN_TASKS = (PAIRING, CONTROLLER_SPEC, SCENARIO)
TASKS = {t.name: t for t in DESIGN_TASKS}


@pytest.fixture(scope="module")
def design():
    return template_design("gas_preheater")


@pytest.fixture(scope="module")
def requests(design):
    return {r.task_name: r for r in design.requests}


def context_for(design, task, *, upstream_modules=None, **task_values) -> dict:
    """The prompt context the pipeline builds, rebuilt here from its recorded inputs."""
    request = {r.task_name: r for r in design.requests}[task.name]
    upstream = {name: getattr(design.outcome, name).model_dump(mode="json") for name in task.reads}
    return {
        "model_filename": GAS_PREHEATER.name,
        "model_source": GAS_PREHEATER.read_text(encoding="utf-8"),
        "metadata": design.metadata,
        "upstream_modules": upstream_modules or {},
        "upstream_results": upstream,
        "task_values": {**request.context["task_values"], **task_values},
    }


# ---------------------------------------------------------------------- layer 1: global rules
def test_system_prompt_holds_the_global_rules(requests):
    system = prompts.system_prompt()
    assert "Do not modify the source model" in system
    assert "exactly one importable, pure-Python module and nothing else" in system
    assert "no markdown fences" in system and "no additional files" in system
    assert "no code that\n   runs at import time" in system
    for module in ALLOWED_IMPORTS:
        assert module in system
    # Every task gets the same system message.
    assert {r.system_prompt for r in requests.values()} == {system}


# ---------------------------------------------------------------------- layer 2: task rules
@pytest.mark.parametrize("task", DESIGN_TASKS, ids=lambda t: t.name)
def test_task_rules_name_the_module_and_its_exports(requests, task):
    prompt = requests[task.name].user_prompt
    assert prompt.startswith(f"Task: {task.name} -> module `{task.task.target_module}`.")
    assert f"Export exactly: `{task.task.entry}`." in prompt
    assert f"`{task.task.entry}(ctx" in prompt


def test_pairing_rules(requests):
    prompt = requests["pairing"].user_prompt
    assert "ctx.probe_gains(" in prompt and "the normalized wrapper is the source of truth" in prompt
    assert "Never pair a CV with an MV on a negative relative gain." in prompt
    assert "one-to-one (a permutation), covering every CV" in prompt


def test_controller_spec_rules_carry_the_preset_and_the_feedforward_names(requests):
    prompt = requests["controller_spec"].user_prompt
    assert "Kp = 1.0 and Ki = 0.001 per loop (the paper's conservative preset)" in prompt
    for name in ("m_in", "T_in", "P_sp", "T_sp", "m_out_nom", "c_p", "R_s"):
        assert name in prompt
    simc = {r.task_name: r for r in template_design("gas_preheater", "simc").requests}
    assert "SIMC PI gains fitted from the probe responses (ctx.simc_pi)" in simc["controller_spec"].user_prompt


def test_controller_spec_rules_describe_the_decoupler_as_the_design_asks(design):
    auto = prompts.task_prompt(CONTROLLER_SPEC, context_for(design, CONTROLLER_SPEC))
    assert '"decoupler" (optional, default none: decentralized)' in auto
    assert "ctx.auto_pi(pairs, decoupler)" in auto and "says whether the pairing needs one" in auto
    off = prompts.task_prompt(CONTROLLER_SPEC, context_for(design, CONTROLLER_SPEC, decoupling="off"))
    assert 'leave "decoupler"' in off and "says whether the pairing needs one" not in off
    always = prompts.task_prompt(CONTROLLER_SPEC, context_for(design, CONTROLLER_SPEC, decoupling="always"))
    assert "force=True" in always
    assert "ctx.static_decoupler(pairs, force: bool = False)" in prompts.api_reference()


def test_scenario_rules(requests):
    prompt = requests["scenario"].user_prompt
    assert "ctx.settling_time(controller_spec, cv, step_n=0.1" in prompt
    assert "Every CV must settle; do not invent a default" in prompt
    assert "T_block = the slowest settling time" in prompt


# ---------------------------------------------------------------------- layer 3: embedded context
@pytest.mark.parametrize("task", DESIGN_TASKS, ids=lambda t: t.name)
def test_prompt_embeds_model_source_metadata_and_api_reference(requests, design, task):
    prompt = requests[task.name].user_prompt
    assert f"## Source model `{GAS_PREHEATER.name}` (read-only)" in prompt
    assert GAS_PREHEATER.read_text(encoding="utf-8") in prompt  # the whole file
    assert json.dumps(design.metadata, indent=1, default=str) in prompt
    assert prompts.api_reference() in prompt


def test_api_reference_covers_the_strategy_api():
    reference = prompts.api_reference()
    public = [n for n in dir(StrategyContext) if not n.startswith("_") and n != "from_plant"]
    for name in public:
        assert f"ctx.{name}" in reference
    line = next(ln for ln in reference.splitlines() if ln.startswith("ctx.probe_gains("))
    assert "step_n" in line and "= 0.01" in line and "self" not in line  # its signature, without self
    assert "ctx.cv_names  (property)" in reference


def test_later_tasks_embed_validated_upstream_results(requests, design):
    pairing_json = json.dumps(design.outcome.pairing.model_dump(mode="json"), indent=1)
    spec_json = json.dumps(design.outcome.controller_spec.model_dump(mode="json"), indent=1)
    assert "Validated upstream" not in requests["pairing"].user_prompt
    assert "## Validated upstream result `pairing` (passed to your entry function)" in requests["controller_spec"].user_prompt
    assert pairing_json in requests["controller_spec"].user_prompt
    assert pairing_json in requests["scenario"].user_prompt
    assert spec_json in requests["scenario"].user_prompt
    assert spec_json not in requests["controller_spec"].user_prompt


def test_later_tasks_embed_validated_upstream_modules(requests, design):
    assert design.module_texts["pairing"] in requests["controller_spec"].user_prompt
    assert design.module_texts["pairing"] in requests["scenario"].user_prompt
    assert design.module_texts["controller_spec"] in requests["scenario"].user_prompt


def test_task_prompt_embeds_upstream_modules_keyed_by_task_name(design):
    """What task_prompt does embed: modules keyed by the upstream task's name, and only upstream ones."""
    ctx = context_for(design, SCENARIO, upstream_modules={
        "pairing": "PAIRING_MODULE_TEXT", "controller_spec": "SPEC_MODULE_TEXT", "tuning": "UNRELATED"})
    prompt = prompts.task_prompt(SCENARIO, ctx)
    assert "## Validated upstream module `pairing`\nPAIRING_MODULE_TEXT" in prompt
    assert "SPEC_MODULE_TEXT" in prompt and "UNRELATED" not in prompt


@pytest.mark.parametrize(
    ("task", "option", "value"),
    [(CONTROLLER_SPEC, "anti_windup", "none"), (PAIRING, "probe_step_n", 0.02), (SCENARIO, "step_n", 0.05)],
    ids=["anti_windup", "probe_step_n", "scenario_step_n"],
)
def test_design_options_reach_the_prompt(design, task, option, value):
    assert prompts.task_prompt(task, context_for(design, task, **{option: value})) != prompts.task_prompt(
        task, context_for(design, task))


# ---------------------------------------------------------------------- repair and hashes
def test_repair_prompt_is_task_plus_error_plus_failed_file(design):
    ctx = context_for(design, PAIRING)
    failed = "def select_pairing(ctx):\n    return {'pairs': []}\n"
    repair = prompts.repair_prompt(PAIRING, ctx, stage="schema", reason="pairs: List should have at least 1 item",
                                   failed_source=failed)
    task_part = prompts.task_prompt(PAIRING, ctx)
    assert repair.startswith(task_part)
    tail = repair[len(task_part):]
    assert "failed validation at the schema stage:\npairs: List should have at least 1 item" in tail
    assert "The failed module, in full:\n" + failed in tail
    assert "complete corrected module" in tail


@pytest.mark.parametrize("task", DESIGN_TASKS, ids=lambda t: t.name)
def test_recorded_prompt_hash_is_the_hash_of_what_was_sent(requests, design, task):
    request = requests[task.name]
    expected = hashlib.sha256((request.system_prompt + request.user_prompt).encode()).hexdigest()
    assert design.outcome.prompt_hashes[task.name] == expected == prompts.sha256_text(
        request.system_prompt + request.user_prompt)


def test_prompt_rendering_is_a_pure_function_of_its_inputs(requests, design):
    """Rebuilt from the same inputs, the first task's prompt is identical (so is its hash)."""
    again = prompts.task_prompt(PAIRING, context_for(design, PAIRING))
    assert again == prompts.task_prompt(PAIRING, context_for(design, PAIRING)) == requests["pairing"].user_prompt
    assert prompts.system_prompt() == requests["pairing"].system_prompt


def test_prompt_hashes_depend_only_on_what_the_prompt_says():
    paper = template_design("gas_preheater", "paper").outcome.prompt_hashes
    simc = template_design("gas_preheater", "simc").outcome.prompt_hashes
    tank = template_design("quadruple_tank", "paper").outcome.prompt_hashes
    assert paper["pairing"] == simc["pairing"]  # the preset is not part of the pairing task
    assert paper["controller_spec"] != simc["controller_spec"]
    assert all(paper[t] != tank[t] for t in paper)  # another plant, another model file


def test_templates_hash_is_stable_and_versioned():
    assert prompts.templates_hash(DESIGN_TASKS) == prompts.templates_hash(DESIGN_TASKS)
    assert len(prompts.templates_hash()) == 64
    # The strategies' task rules are part of the hash.
    assert prompts.templates_hash(DESIGN_TASKS) != prompts.templates_hash()
    assert prompts.PROMPT_VERSION
    for name in ("global_rules.md.j2", "context.md.j2", "repair.md.j2"):
        assert prompts.template_text(name)
    for strategy in DESIGN_TASKS:
        assert strategy.prompt_text() and strategy.offline_text()
    assert example_plant("gas_preheater").source_path == str(GAS_PREHEATER)
