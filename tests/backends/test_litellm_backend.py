"""LiteLLMBackend against a real OpenAI-compatible HTTP server on 127.0.0.1.

These are real ``litellm.completion`` calls over HTTP, not mocks: what is tested is what a user
gets when pointing autoctl at an OpenAI-compatible endpoint (vLLM, Ollama, a proxy).
"""

from __future__ import annotations

import os

import logging
import pickle

import pytest

from autoctl.backends import GenerationRequest, network
from autoctl.backends.litellm_backend import LiteLLMBackend
from autoctl.errors import (
    BackendAuthenticationError, BackendError, BackendResponseError, NetworkBlockedError, UserInputError,
)
from support.openai_server import Reply

KEY = "sk-test-0123456789abcdef"


def make_request(user_prompt: str = "pair the loops now", attempt: int = 1) -> GenerationRequest:
    return GenerationRequest("pairing", "You write Python modules.", user_prompt, max_output_tokens=256, attempt=attempt)


def make_backend(server, model: str = "openai/test-model", **options) -> LiteLLMBackend:
    # A try's deadline long enough for a loaded machine (the first call also imports LiteLLM's
    # provider modules); the tests of deadlines set their own.
    options = {"timeout_s": 60.0, "max_retries": 2, "backoff_s": 0.0, **options}
    return LiteLLMBackend(model, api_base=server.url + "/v1", api_key=KEY, **options)


@pytest.mark.allow_network
def test_text_usage_and_request_come_through(openai_server):
    openai_server.enqueue("PAIRING = {'T': 'Q'}")
    response = make_backend(openai_server, temperature=0.2, extra_params={"seed": 7}).generate(make_request())

    assert response.text == "PAIRING = {'T': 'Q'}"
    assert response.backend == "litellm:openai/test-model"
    assert response.model == "test-model"
    assert response.finish_reason == "stop" and response.retries == 0
    # The server counts words: 4 system + 4 user; 4 completion.
    assert (response.usage.prompt_tokens, response.usage.completion_tokens, response.usage.total_tokens) == (8, 4, 12)
    assert response.usage.cost_usd is None  # LiteLLM has no price for an unknown model
    assert response.wall_time_s > 0

    (sent,) = openai_server.chat_requests
    assert sent.path == "/v1/chat/completions"
    assert sent.headers["authorization"] == f"Bearer {KEY}"
    assert sent.body["model"] == "test-model"
    assert sent.body["max_tokens"] == 256
    assert sent.body["temperature"] == 0.2 and sent.body["seed"] == 7
    assert sent.messages == [
        {"role": "system", "content": "You write Python modules."},
        {"role": "user", "content": "pair the loops now"},
    ]


@pytest.mark.allow_network
def test_cost_is_recorded_for_a_priced_model(openai_server):
    openai_server.enqueue("x = 1")
    response = make_backend(openai_server, model="openai/gpt-4o-mini").generate(make_request())
    assert response.usage.cost_usd is not None and response.usage.cost_usd > 0


@pytest.mark.allow_network
def test_empty_system_prompt_is_left_out(openai_server):
    openai_server.enqueue("ok")
    request = GenerationRequest("scenario", "", "only user", max_output_tokens=16, attempt=1)
    make_backend(openai_server).generate(request)
    assert openai_server.chat_requests[0].messages == [{"role": "user", "content": "only user"}]


@pytest.mark.allow_network
@pytest.mark.parametrize("status", [500, 429, 503])
def test_transient_error_then_success_is_one_retry(openai_server, status):
    openai_server.enqueue(Reply.error(status), "recovered")
    response = make_backend(openai_server).generate(make_request())
    assert response.text == "recovered"
    assert response.retries == 1
    assert len(openai_server.chat_requests) == 2  # no hidden SDK-level retries on top of ours


@pytest.mark.allow_network
@pytest.mark.parametrize("status", [400, 401, 404])
def test_permanent_error_is_not_retried(openai_server, status):
    openai_server.enqueue(Reply.error(status, "the provider says no"), "never reached")
    with pytest.raises(BackendError, match="not retried") as info:
        make_backend(openai_server).generate(make_request())
    message = str(info.value)
    assert "litellm:openai/test-model" in message and "the provider says no" in message
    assert f"HTTP {status}" in message
    assert len(openai_server.chat_requests) == 1
    assert openai_server.pending == 1


@pytest.mark.allow_network
def test_timeouts_are_retried_then_reported_clearly(openai_server):
    openai_server.enqueue(Reply.stall(3.0), Reply.stall(3.0))
    backend = make_backend(openai_server, timeout_s=0.2, max_retries=1)
    with pytest.raises(BackendError) as info:
        backend.generate(make_request())
    message = str(info.value)
    assert "gave up on task 'pairing' after 2 attempt(s)" in message
    assert "timeout 0.2 s per attempt" in message and "Timeout" in message
    assert len(openai_server.chat_requests) == 2


@pytest.mark.allow_network
def test_retries_exhausted_on_server_errors(openai_server):
    openai_server.enqueue(*[Reply.error(500)] * 3)
    with pytest.raises(BackendError, match=r"after 3 attempt\(s\).*HTTP 500"):
        make_backend(openai_server, max_retries=2).generate(make_request())


@pytest.mark.allow_network
def test_key_never_leaks_into_repr_errors_or_logs(openai_server, caplog):
    # A hostile provider echoes the key back in its error messages.
    openai_server.enqueue(Reply.error(500, f"upstream failed for {KEY}"), "ok", Reply.error(401, f"Incorrect API key {KEY}"))
    backend = make_backend(openai_server)
    assert KEY not in repr(backend) and KEY not in str(backend)
    assert KEY not in repr(vars(backend))

    with caplog.at_level(logging.DEBUG):
        assert backend.generate(make_request()).retries == 1
        with pytest.raises(BackendError) as info:
            backend.generate(make_request())
    assert "Incorrect API key ***" in str(info.value)
    assert KEY not in str(info.value) and KEY not in repr(info.value)
    assert info.value.__cause__ is None and info.value.__suppress_context__
    assert "retry 1/2" in caplog.text and KEY not in caplog.text
    with pytest.raises(TypeError):
        pickle.dumps(backend)


def test_key_from_environment_variable(monkeypatch):
    monkeypatch.setenv("AUTOCTL_TEST_LLM_KEY", KEY)
    backend = LiteLLMBackend("openai/gpt-4o-mini", api_key_env="AUTOCTL_TEST_LLM_KEY")
    assert KEY not in repr(backend) and "env:AUTOCTL_TEST_LLM_KEY" in repr(backend)
    monkeypatch.delenv("AUTOCTL_TEST_LLM_KEY")
    with pytest.raises(UserInputError, match="AUTOCTL_TEST_LLM_KEY") as info:
        LiteLLMBackend("openai/gpt-4o-mini", api_key_env="AUTOCTL_TEST_LLM_KEY")
    assert info.value.field == "api_key_env"


def test_credentials_in_api_base_are_not_shown():
    backend = LiteLLMBackend("openai/x", api_base="https://user:hunter2secret@llm.example.com:8443/v1")
    assert "hunter2secret" not in repr(backend) and "llm.example.com:8443" in repr(backend)


@pytest.mark.parametrize(
    "options, field",
    [
        ({"timeout_s": 0}, "timeout_s"),
        ({"max_retries": -1}, "max_retries"),
        ({"backoff_s": -0.5}, "backoff_s"),
        ({"extra_params": {"max_tokens": 5}}, "extra_params"),
        ({"extra_params": {"api_key": "sk-sneaky"}}, "extra_params"),
        ({"api_key": "a", "api_key_env": "B"}, "api_key"),
    ],
)
def test_rejects_bad_options(options, field):
    with pytest.raises(UserInputError) as info:
        LiteLLMBackend("openai/gpt-4o-mini", **options)
    assert info.value.field == field


def test_blocked_network_fails_loudly_without_retrying():
    # No allow_network marker: even loopback is refused, and the refusal is not a "transient
    # connection error" to retry, although LiteLLM reports it as one.
    backend = LiteLLMBackend("openai/test-model", api_base="http://127.0.0.1:9/v1", api_key=KEY,
                             max_retries=3, backoff_s=10.0)
    with pytest.raises(NetworkBlockedError, match=r"connection to \('127.0.0.1', 9\)"):
        backend.generate(make_request())
    assert network.take_blocked_attempts() == ("connection to ('127.0.0.1', 9)",)


@pytest.mark.allow_network
def test_default_provider_endpoint_is_never_reached():
    # Even with the marker, api.openai.com is not loopback: the guard refuses the lookup.
    backend = LiteLLMBackend("openai/gpt-4o-mini", api_key=KEY, max_retries=0)
    with pytest.raises(NetworkBlockedError, match="api.openai.com"):
        backend.generate(make_request())
    assert network.take_blocked_attempts()


@pytest.mark.allow_network
def test_retry_after_on_429_is_honoured(openai_server):
    openai_server.enqueue(Reply.rate_limited(1), "after the wait")
    # backoff_s=0: without the header the retry would follow at once.
    response = make_backend(openai_server, backoff_s=0.0).generate(make_request())
    assert response.text == "after the wait" and response.retries == 1
    assert "RateLimitError (HTTP 429)" in response.transient_errors[0]
    first, second = openai_server.chat_requests
    gap_s = second.received_at - first.received_at
    # At least the 1 s asked for; the upper bound only tells a wait of seconds from one of minutes
    # (a header misread), far above what a loaded machine adds.
    assert 1.0 <= gap_s < 30.0, f"retry came {gap_s:.3f} s after the 429 asking for 1 s"


@pytest.mark.allow_network
def test_retry_after_beyond_the_limit_gives_up_at_once(openai_server):
    openai_server.enqueue(Reply.rate_limited(3600), "never reached")
    with pytest.raises(BackendError, match=r"asks to wait 3600 s .*Retry-After"):
        make_backend(openai_server).generate(make_request())
    assert len(openai_server.chat_requests) == 1


@pytest.mark.allow_network
def test_401_is_an_authentication_error_and_not_retried(openai_server):
    openai_server.enqueue(Reply.error(401, "Incorrect API key provided"), "never reached")
    with pytest.raises(BackendAuthenticationError, match=r"refused the credentials.*not retried.*HTTP 401") as info:
        make_backend(openai_server, max_retries=3).generate(make_request())
    assert "Incorrect API key provided" in str(info.value) and "HTTP 500" not in str(info.value)
    assert len(openai_server.chat_requests) == 1 and openai_server.pending == 1


@pytest.mark.allow_network
@pytest.mark.parametrize("body", [b'{"choices": [{"message": ', b'{"foo": 1}', b"<html>gateway page</html>"])
def test_malformed_200_body_is_reported_as_such_and_not_retried(openai_server, body):
    openai_server.enqueue(Reply.malformed(body), "never reached")
    with pytest.raises(BackendResponseError, match="not a readable chat completion") as info:
        make_backend(openai_server, max_retries=3).generate(make_request())
    assert "HTTP 500" not in str(info.value)
    assert len(openai_server.chat_requests) == 1 and openai_server.pending == 1


@pytest.mark.allow_network
def test_missing_key_is_refused_before_any_request(openai_server, monkeypatch):
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    openai_server.enqueue("never reached")
    backend = LiteLLMBackend("openai/test-model", api_base=openai_server.url + "/v1", max_retries=3)
    with pytest.raises(UserInputError, match="OPENAI_API_KEY is not set; no request was sent") as info:
        backend.generate(make_request())
    assert info.value.field == "OPENAI_API_KEY" and "export OPENAI_API_KEY" in str(info.value)
    assert openai_server.requests == []
    monkeypatch.setenv("OPENAI_API_KEY", KEY)  # the provider's own variable is enough
    assert backend.generate(make_request()).text == "never reached"


@pytest.mark.allow_network
def test_an_empty_key_is_refused_before_any_request_naming_the_variable(openai_server, monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", "")
    openai_server.enqueue("never reached")
    backend = LiteLLMBackend("openai/test-model", api_base=openai_server.url + "/v1", max_retries=3)
    with pytest.raises(UserInputError, match="OPENAI_API_KEY is set but empty; no request was sent") as info:
        backend.preflight()
    assert info.value.field == "OPENAI_API_KEY"
    assert openai_server.requests == [] and os.environ["OPENAI_API_KEY"] == ""  # the environment as it was


@pytest.mark.allow_network
def test_retries_are_logged_with_task_and_attempt(openai_server, caplog):
    openai_server.enqueue(Reply.error(503), "ok")
    with caplog.at_level(logging.WARNING, logger="autoctl.backends.litellm_backend"):
        make_backend(openai_server).generate(make_request(attempt=2))
    assert "task pairing attempt 2: transient failure" in caplog.text and "retry 1/2" in caplog.text


@pytest.mark.allow_network
def test_a_trickling_server_is_cut_at_the_total_deadline(openai_server):
    # One byte every 0.5 s keeps every read alive: a per-read timeout of 1 s never fires, and the
    # ~400-byte answer would take over 3 minutes. The try ends at its 1 s deadline instead.
    openai_server.enqueue(Reply.trickle(0.5))
    backend = make_backend(openai_server, timeout_s=1.0, max_retries=0)
    with pytest.raises(BackendError, match=r"no complete answer within the 1 s deadline") as info:
        backend.generate(make_request())
    assert "after 1 attempt(s)" in str(info.value)
    assert openai_server.trickles_finished == 0  # the answer was still trickling when the try ended


@pytest.mark.allow_network
def test_a_providers_error_text_is_cleaned(openai_server):
    hostile = "bad \x1b]52;c;Y3VybA==\x07request \x1b]8;;https://evil.example/\x1b\\[link=https://evil.example]x[/link]\x1b[2J"
    openai_server.enqueue(Reply.error(400, hostile + "\U000e0069" * 5))
    with pytest.raises(BackendError) as info:
        make_backend(openai_server).generate(make_request())
    message = str(info.value)
    assert "\x1b" not in message and "\x07" not in message and "\U000e0069" not in message
    assert "bad request" in message and "[5 hidden characters removed]" in message


# --- issue 17: the HTTP body is cut at the cap while it is read, before LiteLLM parses it -------------

@pytest.mark.allow_network
@pytest.mark.parametrize("announce_length", [True, False], ids=["content-length", "until-close"])
def test_a_100_mb_body_is_cut_at_the_cap_before_it_is_parsed(openai_server, announce_length):
    import tracemalloc

    from autoctl.backends.http_limits import MAX_RESPONSE_BYTES
    from autoctl.generation.answers import MAX_ANSWER_BYTES

    # The body cap leaves room for an answer at the answer cap, JSON-escaped, and its envelope.
    assert MAX_RESPONSE_BYTES >= 6 * MAX_ANSWER_BYTES + 64 * 1024
    openai_server.enqueue(Reply.oversize(100 * 2**20, announce_length=announce_length), "x = 1")
    backend = make_backend(openai_server, max_retries=1, timeout_s=60.0)  # a loaded machine: the cap stops it, not time
    tracemalloc.start()
    try:
        with pytest.raises(BackendResponseError) as refused:
            backend.generate(make_request())
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    message = str(refused.value)
    assert "not retried" in message and str(MAX_RESPONSE_BYTES) in message and "MAX_RESPONSE_BYTES" in message
    assert len(openai_server.chat_requests) == 1 and openai_server.pending == 1  # not asked again
    # What the client took: nothing when the length was announced, else the cap plus what the
    # kernel's socket buffers held when it hung up; never the 100 MB. Python's own heap stayed
    # far below one copy of the body.
    assert openai_server.body_bytes_sent < 100 * 2**20 // 4
    assert peak < 8 * MAX_RESPONSE_BYTES, peak


@pytest.mark.allow_network
def test_a_compressed_body_is_refused_and_not_decoded(openai_server):
    openai_server.enqueue(Reply.gzip_bomb(100 * 2**20))
    with pytest.raises(BackendResponseError, match="compressed body"):
        make_backend(openai_server, timeout_s=60.0).generate(make_request())
    assert openai_server.chat_requests[0].headers.get("accept-encoding") == "identity"


@pytest.mark.allow_network
def test_an_answer_under_the_cap_still_comes_through_and_the_trickle_stops_reading(openai_server):
    import threading
    import time

    openai_server.enqueue(Reply.oversize(200 * 1024), Reply.trickle(0.25))
    backend = make_backend(openai_server, timeout_s=1.5, max_retries=0)
    assert len(backend.generate(make_request()).text) == 200 * 1024
    started = time.monotonic()
    with pytest.raises(BackendError, match="deadline"):
        backend.generate(make_request())
    assert time.monotonic() - started < 5.0
    # The abandoned request thread is stopped by the same deadline inside the HTTP client at its
    # next byte, instead of reading the trickle to its end.
    deadline = time.monotonic() + 10
    while any(t.name == "autoctl-litellm-request" for t in threading.enumerate()) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(t.name == "autoctl-litellm-request" for t in threading.enumerate())
    assert openai_server.trickles_finished == 0
