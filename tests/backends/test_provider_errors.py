"""Reading a provider's failure: status, who sent it, the wait it asks for, the guard's error in a chain."""

from __future__ import annotations

import datetime as dt
import email.utils

from autoctl.backends.provider_errors import blocked_cause, exception_chain, retry_after_s, server_sent_status, status_code
from autoctl.errors import NetworkBlockedError


class _Failure(Exception):
    def __init__(self, status=None, headers=None):
        super().__init__("failed")
        self.status_code = status
        self.litellm_response_headers = headers


def test_status_and_who_sent_it():
    assert status_code(_Failure(429, {})) == 429 and status_code(_Failure("429")) is None
    assert server_sent_status(_Failure(500, {"x": "1"}))
    assert not server_sent_status(_Failure(500, None))  # LiteLLM's own "500" for a client-side failure


def test_retry_after_as_seconds_or_as_an_http_date():
    assert retry_after_s(_Failure(429, {"Retry-After": "7"})) == 7.0
    assert retry_after_s(_Failure(429, {"retry-after": "-3"})) == 0.0
    later = dt.datetime.now(dt.timezone.utc) + dt.timedelta(seconds=120)
    waited = retry_after_s(_Failure(429, {"Retry-After": email.utils.format_datetime(later, usegmt=True)}))
    assert 100 < waited <= 120
    assert retry_after_s(_Failure(429, {"Retry-After": "soon"})) is None
    assert retry_after_s(_Failure(429, None)) is None


def test_the_network_guard_is_found_through_wrapping_and_cycles():
    guard = NetworkBlockedError("blocked")
    try:
        try:
            raise guard
        except NetworkBlockedError as inner:
            raise RuntimeError("client error") from inner
    except RuntimeError as outer:
        wrapped = outer
    assert blocked_cause(wrapped) is guard
    looped = ValueError("a")
    looped.__context__ = looped  # a cycle ends the walk
    assert list(exception_chain(looped)) == [looped] and blocked_cause(looped) is None
