"""autoctl.check_strategy / check_backend (autoctl/conformance.py): every built-in piece passes, and a
piece that breaks a contract fails with the check's name."""

from __future__ import annotations

import pytest

import autoctl
from autoctl.backends import ScriptedBackend
from autoctl.backends.base import Backend
from autoctl.backends.litellm_backend import LiteLLMBackend
from autoctl.backends.template import TemplateBackend
from autoctl.conformance import BACKEND_CHECKS, STRATEGY_CHECKS
from autoctl.errors import ConformanceError
from autoctl.plant import load_plant
from autoctl.strategies import PairingStrategy, TaskSpec, default_strategies
from support.plants import GAS_PREHEATER


@pytest.fixture(scope="module")
def plant():
    return load_plant(GAS_PREHEATER)


@pytest.mark.parametrize("strategy", default_strategies(), ids=lambda s: s.name)
def test_every_built_in_strategy_conforms(strategy, plant):
    assert autoctl.check_strategy(strategy, plant=plant) == [c.__name__ for c in STRATEGY_CHECKS]


def test_a_hand_written_strategy_conforms():
    strategy = PairingStrategy().with_function(lambda ctx: {"pairs": []})
    assert "check_generated_or_hand_written" in autoctl.check_strategy(strategy)


class _EscapingModule(PairingStrategy):
    task = TaskSpec("pairing", "../pairing.py", "build_pairing", ("build_pairing",))


class _CrashingValidate(PairingStrategy):
    def validate(self, raw, plant, upstream, options=None):
        return upstream["pairing"]


class _ReadsNothingThere(PairingStrategy):
    task = TaskSpec("tuning_hint", "hint.py", "hint", ("hint",), reads=("nowhere",))


@pytest.mark.parametrize("strategy, check, words", [
    (object(), "check_is_a_strategy", "subclass autoctl.strategies.Strategy"),
    (_EscapingModule(), "check_task", "plain module file name"),
    (_CrashingValidate(), "check_validate_rejects_bad_input", "raised KeyError"),
    (_ReadsNothingThere(), "check_fits_the_defaults", "which no strategy provides"),
])
def test_a_broken_strategy_names_its_contract(strategy, check, words):
    with pytest.raises(ConformanceError, match=words) as info:
        autoctl.check_strategy(strategy)
    assert info.value.check == check and str(info.value).startswith(check + ":")


def test_the_template_and_scripted_backends_conform():
    names = [c.__name__ for c in BACKEND_CHECKS]
    assert autoctl.check_backend(TemplateBackend()) == names
    scripted = ScriptedBackend(["ANSWER = 42\n"] * 2)
    assert autoctl.check_backend(scripted) == names
    assert [r.task_name for r in scripted.requests] == ["conformance", "conformance"]


@pytest.mark.allow_network
def test_the_litellm_backend_conforms_against_a_local_server(openai_server):
    for _ in range(2):
        openai_server.enqueue("ANSWER = 42\n")
    backend = LiteLLMBackend("openai/test-model", api_base=openai_server.url + "/v1", api_key="sk-test-0123456789",
                             timeout_s=60.0, max_retries=0, backoff_s=0.0)
    assert autoctl.check_backend(backend)[-1] == "check_usage_is_consistent"
    assert len(openai_server.chat_requests) == 2


class _StringBackend(Backend):
    name = "strings"

    def generate(self, request):
        return "ANSWER = 42"


class _NamelessBackend(_StringBackend):
    name = ""


class _CrashingBackend(_StringBackend):
    def generate(self, request):
        raise RuntimeError("provider SDK blew up")


@pytest.mark.parametrize("backend, check, words", [
    (_NamelessBackend(), "check_is_a_backend", "non-empty name"),
    (_StringBackend(), "check_generate_answers", "return a GenerationResponse"),
    (_CrashingBackend(), "check_generate_answers", "raises BackendError when it cannot answer"),
])
def test_a_broken_backend_names_its_contract(backend, check, words):
    with pytest.raises(ConformanceError, match=words) as info:
        autoctl.check_backend(backend)
    assert info.value.check == check
