"""ScriptedBackend: a real backend driven by a script, recording what it was asked."""

from __future__ import annotations

import pytest

from autoctl.backends import GenerationRequest, ScriptedBackend
from autoctl.errors import BackendError, UserInputError


def make_request(user_prompt: str = "pair the loops", attempt: int = 1) -> GenerationRequest:
    return GenerationRequest("pairing", "be terse", user_prompt, max_output_tokens=64, attempt=attempt)


def test_answers_in_turn_and_records_requests():
    backend = ScriptedBackend(["first answer", "second"])
    one = backend.generate(make_request("a b c"))
    two = backend.generate(make_request("repair please", attempt=2))
    assert (one.text, two.text) == ("first answer", "second")
    assert [r.user_prompt for r in backend.requests] == ["a b c", "repair please"]
    assert backend.last_request.attempt == 2
    assert backend.remaining == 0
    assert one.backend == backend.name == "scripted"
    assert one.retries == 0 and one.finish_reason == "stop"


def test_usage_is_deterministic_word_counts():
    response = ScriptedBackend(["x = 1"]).generate(make_request("a b c"))
    # prompt = "be terse" (2) + "a b c" (3); completion = "x = 1" (3)
    assert (response.usage.prompt_tokens, response.usage.completion_tokens, response.usage.total_tokens) == (5, 3, 8)
    assert response.usage.cost_usd == 0.0


def test_running_out_raises_backend_error_saying_so():
    backend = ScriptedBackend(["only one"])
    backend.generate(make_request())
    with pytest.raises(BackendError, match=r"ran out of responses.*given 1.*request 2"):
        backend.generate(make_request())
    assert len(backend.requests) == 2  # the unanswered request is still recorded


def test_function_script_sees_each_request():
    backend = ScriptedBackend(lambda request: f"attempt {request.attempt}: {request.user_prompt}")
    assert backend.generate(make_request("go", attempt=3)).text == "attempt 3: go"
    assert backend.remaining is None


def test_function_returning_non_text_is_a_backend_error():
    with pytest.raises(BackendError, match="expected str"):
        ScriptedBackend(lambda request: 42).generate(make_request())  # type: ignore[arg-type,return-value]


def test_scripted_exception_is_raised_at_its_turn():
    backend = ScriptedBackend([BackendError("provider down"), "recovered"])
    with pytest.raises(BackendError, match="provider down"):
        backend.generate(make_request())
    assert backend.generate(make_request()).text == "recovered"


@pytest.mark.parametrize("responses", ["a bare string", 42, [1, 2]])
def test_rejects_malformed_scripts(responses):
    with pytest.raises(UserInputError):
        ScriptedBackend(responses)
