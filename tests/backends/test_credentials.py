"""A provider key never prints or pickles; credential-like variables and URL passwords are recognised."""

from __future__ import annotations

import pickle

import pytest

from autoctl.backends.credentials import Secret, is_secret_variable, key_hint, redact_url


def test_a_secret_shows_stars_and_refuses_to_pickle():
    secret = Secret("sk-live-123456")
    assert repr(secret) == str(secret) == "'***'" and f"{secret}" == "'***'"
    assert secret.reveal() == "sk-live-123456"
    with pytest.raises(TypeError, match="not picklable"):
        pickle.dumps(secret)


@pytest.mark.parametrize(("name", "secret"), [("OPENAI_API_KEY", True), ("github_token", True), ("DB_PASSWORD", True),
                                              ("MY_SECRET_X", True), ("PATH", False), ("HOME", False)])
def test_credential_like_variables(name, secret):
    assert is_secret_variable(name) is secret


def test_urls_lose_their_user_and_password():
    assert redact_url("http://user:pw@host:8000/v1?q=1") == "http://***@host:8000/v1?q=1"
    assert redact_url("http://127.0.0.1:8000/v1") == "http://127.0.0.1:8000/v1"
    assert redact_url(None) is None
    assert redact_url("http://[::1") == "<unparsable url>"
    assert "$MY_KEY" in key_hint("MY_KEY") and "api_key_env" in key_hint(None)
