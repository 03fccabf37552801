"""What a provider's failure says: its HTTP status, whether the server sent it, the wait it asks for.

LiteLLM and the HTTP clients under it wrap errors in one another; these helpers read the cause
chain so that :class:`~autoctl.backends.litellm_backend.LiteLLMBackend` can tell a transient failure
(retried) from a permanent one (raised), and a test's network guard from a real outage. The three
exception types are the backend's own signals between its request loop and its retry policy.
"""

from __future__ import annotations

import datetime as _dt
import email.utils
from collections.abc import Iterator

from ..errors import NetworkBlockedError

__all__ = ["BodyTooLarge", "DeadlinePassed", "Transient", "blocked_cause", "exception_chain", "retry_after_s",
           "server_sent_status", "status_code"]


def status_code(exc: BaseException) -> int | None:
    code = getattr(exc, "status_code", None)
    return code if isinstance(code, int) else None


def exception_chain(exc: BaseException) -> Iterator[BaseException]:
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        yield current
        seen.add(id(current))
        current = current.__cause__ or current.__context__


def server_sent_status(exc: BaseException) -> bool:
    """Whether the status code came from the server's HTTP status line, not from LiteLLM's mapping.

    LiteLLM raises its "HTTP 500" InternalServerError also for failures on the client side
    (an unparsable 200 body, missing credentials); only a real error status carries the
    response headers or an ``httpx.HTTPStatusError`` underneath.
    """
    if getattr(exc, "litellm_response_headers", None) is not None:
        return True
    return any(type(e).__name__ == "HTTPStatusError" for e in exception_chain(exc))


def retry_after_s(exc: BaseException) -> float | None:
    """The ``Retry-After`` header of the failed response, in seconds (delta or HTTP date)."""
    headers = None
    for candidate in (getattr(exc, "response", None), exc):
        headers = getattr(candidate, "headers", None)
        if headers:
            break
    if not headers:
        headers = getattr(exc, "litellm_response_headers", None)
    if not headers:
        return None
    value = next((str(v) for k, v in dict(headers).items() if str(k).lower() == "retry-after"), None)
    if value is None:
        return None
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    if when.tzinfo is None:
        when = when.replace(tzinfo=_dt.timezone.utc)
    return max(0.0, (when - _dt.datetime.now(_dt.timezone.utc)).total_seconds())


class DeadlinePassed(Exception):
    """One try ran past its total deadline (``timeout_s``)."""


class BodyTooLarge(Exception):
    """The provider's HTTP body passed ``max_response_bytes`` (or came compressed) while it was read."""


class Transient(Exception):
    """A failure worth retrying; carries the server's requested wait, if any."""

    def __init__(self, description: str, retry_after_s: float | None) -> None:
        super().__init__(description)
        self.description = description
        self.retry_after_s = retry_after_s


def blocked_cause(exc: BaseException) -> NetworkBlockedError | None:
    """The guard's error, if it is anywhere in the cause/context chain (HTTP clients wrap it)."""
    return next((e for e in exception_chain(exc) if isinstance(e, NetworkBlockedError)), None)
