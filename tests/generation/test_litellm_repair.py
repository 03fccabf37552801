"""The validation-and-repair loop through a real LiteLLM client and a local OpenAI-compatible server.

The "model" on 127.0.0.1 answers the pairing task five times: a syntax error, a module importing
``os``, one that loops forever, one that pairs both CVs with one MV, and finally the template's
valid module; then valid controller-spec and scenario modules. One generation is run for the whole
file (module-scoped, under the same loopback-only network guard the suite's autouse fixture uses),
and each test checks one aspect of what happened.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import pytest

from autoctl.backends import network
from autoctl.backends.litellm_backend import LiteLLMBackend
from autoctl.backends.scripted import ScriptedBackend
from autoctl.generation.pipeline import GenerationOutcome, run_design_generation
from autoctl.generation.sandbox import SandboxLimits
from support.modules import (
    INFINITE_LOOP_PAIRING,
    SYNTAX_ERROR_PAIRING,
    TWO_CVS_ONE_MV_PAIRING,
    example_plant,
    import_os_pairing,
    prompt_metadata,
    template_design,
    template_module_text,
)
from support.openai_server import OpenAIServer, RecordedRequest

# Long enough for a valid module to probe the plant on a busy machine, short enough to wait out once.
TIMEOUT_S = 8.0
PAIRING_STAGES = ["syntax", "policy", "timeout", "semantics", None]


@dataclass
class RepairRun:
    outcome: GenerationOutcome
    requests: list[RecordedRequest]
    replies: list[str]
    marker: Path
    workdir: Path


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> RepairRun:
    plant = example_plant("gas_preheater")
    root = tmp_path_factory.mktemp("litellm_repair")
    marker = root / "os_module_ran.marker"
    replies = [
        SYNTAX_ERROR_PAIRING,
        import_os_pairing(marker),
        INFINITE_LOOP_PAIRING,
        TWO_CVS_ONE_MV_PAIRING,
        template_module_text("gas_preheater", "pairing"),
        # LLMs like fences; the pipeline strips one wrapping fence.
        "```python\n" + template_module_text("gas_preheater", "controller_spec") + "```",
        template_module_text("gas_preheater", "scenario"),
    ]
    network.take_blocked_attempts()
    with OpenAIServer() as server, network.block_network(allow_loopback=True):
        server.enqueue(*replies)
        backend = LiteLLMBackend("openai/test-model", api_base=server.url + "/v1", api_key="sk-test",
                                 timeout_s=30.0, max_retries=0)
        outcome = run_design_generation(plant, backend, workdir=root / "work", metadata=prompt_metadata(plant),
                                        limits=SandboxLimits(timeout_s=TIMEOUT_S), cache_dir=root / "cache")
        requests = server.chat_requests
        assert server.pending == 0
    assert network.take_blocked_attempts() == ()
    return RepairRun(outcome, requests, replies, marker, root / "work")


def test_a_cached_rerun_keeps_the_original_accounting(run, tmp_path):
    # Named like the LiteLLM backend (part of the cache key) but with nothing to say: any request fails.
    silent = ScriptedBackend([], name="litellm:openai/test-model")
    plant = example_plant("gas_preheater")
    again = run_design_generation(plant, silent, workdir=tmp_path / "work", metadata=prompt_metadata(plant),
                                  limits=SandboxLimits(timeout_s=TIMEOUT_S), cache_dir=run.workdir.parent / "cache")
    assert silent.requests == []
    fields = ("task", "attempt", "ok", "error_stage", "prompt_sha256", "response_sha256", "prompt_tokens",
              "completion_tokens", "cost_usd", "generation_time_s")
    assert [tuple(getattr(a, f) for f in fields) for a in again.attempts] == [
        tuple(getattr(a, f) for f in fields) for a in run.outcome.attempts]
    assert all(a.cached for a in again.attempts)
    assert sum(a.completion_tokens for a in again.attempts) > 0


def user_content(request: RecordedRequest) -> str:
    (message,) = [m for m in request.messages if m["role"] == "user"]
    return message["content"]


def test_every_pairing_attempt_is_recorded_with_its_stage(run):
    attempts = run.outcome.attempts
    assert [(a.task, a.attempt) for a in attempts] == [("pairing", k) for k in range(1, 6)] + [
        ("controller_spec", 1), ("scenario", 1)]
    pairing = attempts[:5]
    assert [a.error_stage for a in pairing] == PAIRING_STAGES
    assert [a.ok for a in pairing] == [False, False, False, False, True]
    assert all(a.backend == "litellm:openai/test-model" and a.model == "test-model" for a in attempts)
    assert [a.response_text for a in attempts] == run.replies
    assert all(not a.cached for a in attempts)


def test_rejections_give_clear_reasons(run):
    syntax, policy, timeout, semantics, _ = (a.error_reason for a in run.outcome.attempts[:5])
    assert re.search(r"pairing_strategy\.py, line 5, column \d+: '\(' was never closed", syntax)
    assert "probe = plant.probe_gains(step_n=0.01" in syntax  # the offending line
    assert "import of module `os` is not allowed" in policy
    assert re.search(r"line 3 \(`import os`\)", policy)
    assert "did not finish within" in timeout and f"{TIMEOUT_S:g}" in timeout
    assert "MV 'm_out' is paired with 2 CVs ['P', 'T']; the pairing must be one-to-one" in semantics


def test_each_repair_prompt_holds_the_task_the_error_and_the_failed_file(run):
    pairing_requests = run.requests[:5]
    first = user_content(pairing_requests[0])
    assert "failed validation" not in first
    for k in range(1, 5):
        prompt = user_content(pairing_requests[k])
        failed = run.outcome.attempts[k - 1]
        assert prompt.startswith(first)  # the original task instructions, unchanged
        assert f"failed validation at the {failed.error_stage} stage" in prompt
        assert failed.error_reason in prompt
        assert run.replies[k - 1] in prompt  # the failed module in full
    # Downstream tasks start fresh; every request carries the same global rules as system message.
    for request in run.requests[5:]:
        assert "failed validation" not in user_content(request)
    systems = {m["content"] for r in run.requests for m in r.messages if m["role"] == "system"}
    assert len(systems) == 1 and "Global rules" in systems.pop()


def test_token_usage_is_recorded_per_attempt(run):
    # The server counts words: prompt = all message words, completion = the reply's words.
    assert len(run.requests) == len(run.outcome.attempts) == 7
    for request, attempt, reply in zip(run.requests, run.outcome.attempts, run.replies):
        assert attempt.prompt_tokens == sum(len(m["content"].split()) for m in request.messages)
        assert attempt.completion_tokens == len(reply.split())
        assert attempt.generation_time_s > 0
    # Repair prompts grow with the failed file they carry.
    tokens = [a.prompt_tokens for a in run.outcome.attempts[:5]]
    assert tokens[0] < min(tokens[1:])


def test_final_artifacts_equal_the_template_backends(run):
    reference = template_design("gas_preheater").outcome
    assert run.outcome.pairing == reference.pairing
    assert run.outcome.controller_spec == reference.controller_spec
    assert run.outcome.scenario == reference.scenario
    assert run.outcome.module_hashes == reference.module_hashes  # the fence did not reach the module
    for task in ("pairing", "controller_spec", "scenario"):
        assert Path(run.outcome.modules[task]).read_text() == template_module_text("gas_preheater", task)


def test_every_attempt_is_kept_on_disk(run):
    for k, reply in enumerate(run.replies[:5], start=1):
        assert (run.workdir / "attempts" / f"pairing_strategy.attempt{k}.py").read_text() == reply
    assert run.outcome.attempts[0].module_path.endswith("attempts/pairing_strategy.attempt1.py")
    assert run.outcome.attempts[4].module_path == str(run.workdir / "pairing_strategy.py")


def test_hostile_code_never_ran_in_this_process(run):
    # The os module would have created the marker at import and on call; it was refused unread.
    assert not run.marker.exists()
    assert run.outcome.attempts[1].sandbox_job_time_s is None  # static refusal: no sandboxed job ran
    # The endless loop (which would have hung this test run in-process) was stopped by the sandbox
    # clock, after about TIMEOUT_S.
    assert TIMEOUT_S * 0.9 <= run.outcome.attempts[2].validation_time_s < TIMEOUT_S + 60.0  # + a loaded machine
