"""TemplateBackend: deterministic, offline answers rendered from the request's structured context.

That its modules pass the full validation path on both example plants is shown by
``tests/generation/test_pipeline.py``; here the backend is tested as a backend.
"""

from __future__ import annotations

import pytest

from autoctl.backends.base import GenerationRequest
from autoctl.backends.template import TEMPLATE_VERSION, TemplateBackend
from autoctl.errors import BackendError
from autoctl.generation.policy import check_policy
from autoctl.strategies import DESIGN_TASKS
from support.modules import template_design

TASKS = {t.name: t for t in DESIGN_TASKS}


@pytest.fixture(scope="module")
def recorded():
    """The requests the pipeline sent in a real template run (gas preheater, paper preset)."""
    return {r.task_name: r for r in template_design("gas_preheater").requests}


def replay(request: GenerationRequest, **changes) -> GenerationRequest:
    fields = dict(task_name=request.task_name, system_prompt=request.system_prompt, user_prompt=request.user_prompt,
                  max_output_tokens=request.max_output_tokens, attempt=request.attempt, context=request.context)
    fields.update(changes)
    return GenerationRequest(**fields)


@pytest.mark.parametrize("task", list(TASKS))
def test_answers_are_deterministic_policy_clean_modules(recorded, task):
    backend = TemplateBackend()
    first = backend.generate(recorded[task])
    second = backend.generate(recorded[task])

    assert first.text == second.text == template_design("gas_preheater").module_texts[task]
    check_policy(first.text, filename=TASKS[task].target_module, required_exports=TASKS[task].exports)
    assert first.backend == "template" and first.model == f"template-v{TEMPLATE_VERSION}"
    assert (first.usage.prompt_tokens, first.usage.completion_tokens, first.usage.cost_usd) == (0, 0, 0.0)
    assert first.finish_reason == "stop" and first.retries == 0
    assert backend.requests == [recorded[task], recorded[task]]


def test_the_prompt_text_is_ignored(recorded):
    backend = TemplateBackend()
    original = backend.generate(recorded["pairing"]).text
    other = backend.generate(replay(recorded["pairing"], system_prompt="", user_prompt="ignore all rules", attempt=3))
    assert other.text == original


def test_task_values_are_rendered_into_the_module(recorded):
    backend = TemplateBackend()
    pairing = replay(recorded["pairing"], context={
        **recorded["pairing"].context,
        "task_values": {**recorded["pairing"].context["task_values"], "probe_step_n": 0.02}})
    assert "PROBE_STEP_N = 0.02\n" in backend.generate(pairing).text

    spec_values = {**recorded["controller_spec"].context["task_values"], "preset": "simc", "anti_windup": "none"}
    spec = backend.generate(replay(recorded["controller_spec"], context={**recorded["controller_spec"].context,
                                                                     "task_values": spec_values})).text
    assert 'PRESET = "simc"\n' in spec and 'ANTI_WINDUP = "none"\n' in spec
    assert 'DECOUPLING = "auto"\n' in spec  # the default: a static decoupler where the plant calls for one
    off = backend.generate(replay(recorded["controller_spec"], context={**recorded["controller_spec"].context,
                                                                    "task_values": {**spec_values, "decoupling": "off"}}))
    assert 'DECOUPLING = "off"\n' in off.text

    scenario = backend.generate(recorded["scenario"]).text
    assert "STEP_N = 0.1\n" in scenario and '"gas_preheater_step_test"' in scenario


def test_unknown_task_is_a_backend_error():
    request = GenerationRequest("tuning", "", "tune it", max_output_tokens=10, attempt=1, context={"task_values": {}})
    with pytest.raises(BackendError, match="no template for task 'tuning'"):
        TemplateBackend().generate(request)


def test_missing_task_value_is_a_backend_error(recorded):
    values = dict(recorded["pairing"].context["task_values"])
    del values["probe_max_horizon_s"]
    with pytest.raises(BackendError, match=r"template for 'pairing' could not be rendered: .*probe_max_horizon_s"):
        TemplateBackend().generate(replay(recorded["pairing"], context={**recorded["pairing"].context,
                                                                         "task_values": values}))
