"""The request/response value types and the Backend interface."""

from __future__ import annotations

import dataclasses

import pytest

from autoctl.backends import Backend, GenerationRequest, GenerationResponse, TokenUsage
from autoctl.errors import UserInputError


def make_request(**changes) -> GenerationRequest:
    fields = dict(task_name="pairing", system_prompt="sys", user_prompt="user", max_output_tokens=100, attempt=1)
    fields.update(changes)
    return GenerationRequest(**fields)


def test_request_is_frozen_and_copies_its_context():
    context = {"mvs": ["F"]}
    request = make_request(context=context)
    context["mvs"] = ["changed"]
    context["new"] = 1
    assert request.context == {"mvs": ["F"]}
    with pytest.raises(dataclasses.FrozenInstanceError):
        request.attempt = 2  # type: ignore[misc]


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"task_name": ""}, "GenerationRequest.task_name"),
        ({"max_output_tokens": 0}, "GenerationRequest.max_output_tokens"),
        ({"attempt": 0}, "GenerationRequest.attempt"),
        ({"attempt": True}, "GenerationRequest.attempt"),
        ({"user_prompt": None}, "GenerationRequest.user_prompt"),
        ({"context": [1, 2]}, "GenerationRequest.context"),
    ],
)
def test_request_rejects_bad_fields(changes, field):
    with pytest.raises(UserInputError) as info:
        make_request(**changes)
    assert info.value.field == field


def test_usage_fills_total_and_adds_up():
    usage = TokenUsage(prompt_tokens=10, completion_tokens=5)
    assert usage.total_tokens == 15
    assert TokenUsage().total_tokens is None
    summed = usage + TokenUsage(prompt_tokens=1, completion_tokens=2, cost_usd=0.5)
    assert summed == TokenUsage(prompt_tokens=11, completion_tokens=7, total_tokens=18, cost_usd=0.5)
    with pytest.raises(UserInputError):
        TokenUsage(prompt_tokens=-1)


def test_response_rejects_negative_time_and_retries():
    with pytest.raises(UserInputError):
        GenerationResponse(text="", backend="x", model=None, usage=TokenUsage(), wall_time_s=-1.0)
    with pytest.raises(UserInputError):
        GenerationResponse(text="", backend="x", model=None, usage=TokenUsage(), wall_time_s=0.0, retries=-1)


def test_backend_is_abstract_and_a_minimal_subclass_works():
    with pytest.raises(TypeError):
        Backend()  # type: ignore[abstract]

    class Echo(Backend):
        name = "echo"

        def generate(self, request):
            return GenerationResponse(request.user_prompt, self.name, None, TokenUsage(), 0.0)

    assert Echo().generate(make_request(user_prompt="hi")).text == "hi"
    assert "echo" in repr(Echo())
