"""Byte and time limits on a provider's HTTP answer, enforced while its body is read.

LiteLLM (and the provider SDKs under it) read a response body whole and then parse it: a hostile
or broken provider sending 100 MB costs the parent that much several times over before any check
of ours could run. Here the body is cut while it is read, at :data:`MAX_RESPONSE_BYTES` or at the
try's deadline, whichever comes first, so no more than the cap is ever held or parsed.

How it reaches LiteLLM (both are LiteLLM's documented module settings, installed once by
:func:`install`): ``litellm.client_session``, the ``httpx.Client`` its OpenAI-compatible routes hand
to the OpenAI SDK, gets a response hook that wraps each body's byte stream; ``litellm.sync_transport``,
the transport of LiteLLM's own HTTP handler (the other providers), is wrapped the same way. The
limits of a request come from a context variable that :func:`run_limited` sets around one try (the
backend runs each try in a thread with a copy of its context); a request made outside it, by
other code sharing LiteLLM, is not limited.

Compressed bodies are not accepted: the request asks for ``Accept-Encoding: identity`` and a body
that comes compressed anyway is refused, since its decoded size (a gzip bomb) is not what the
stream counts.
"""

from __future__ import annotations

import contextvars
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

__all__ = ["MAX_RESPONSE_BYTES", "RequestLimits", "install", "run_limited"]

#: Largest provider HTTP body read (bytes): 8 x the answer cap of ``generation.answers``
#: (``MAX_ANSWER_BYTES``, 256 KiB). An answer at that cap, JSON-escaped (a few per cent for code;
#: \\u escapes of controls, up to 6 x, are refused by the answer check anyway) plus the completion's
#: envelope, fits; a larger body holds no answer the pipeline would keep.
MAX_RESPONSE_BYTES = 2 * 1024 * 1024


@dataclass
class RequestLimits:
    """The limits of one try, and what stopped it (``exceeded``: a sentence, or ``None``)."""

    max_bytes: int
    deadline: float  # time.monotonic() after which no further byte is accepted
    received: int = 0
    exceeded: str | None = None
    deadline_passed: bool = False  # what stopped it was the deadline, not the size


class ResponseLimitExceeded(Exception):
    """Raised inside the HTTP client when a body passes its cap or deadline (then wrapped by the SDK)."""


_current: contextvars.ContextVar[RequestLimits | None] = contextvars.ContextVar("autoctl_http_limits", default=None)


def run_limited(request: RequestLimits, function: Any, /, **kwargs: Any) -> Any:
    """``function(**kwargs)`` with every provider response it reads held to ``request``'s limits."""
    token = _current.set(request)
    try:
        return function(**kwargs)
    finally:
        _current.reset(token)


def _stop(request: RequestLimits, reason: str) -> None:
    request.exceeded = reason
    raise ResponseLimitExceeded(reason)


def _capped_stream(inner: Any, request: RequestLimits) -> Any:
    """``inner`` (an httpx byte stream), counting bytes and stopping at the cap or the deadline."""
    import httpx

    class CappedStream(httpx.SyncByteStream):  # httpx reads only a SyncByteStream synchronously
        def __iter__(self) -> Iterator[bytes]:
            for chunk in inner:
                request.received += len(chunk)
                if request.received > request.max_bytes:
                    _stop(request, f"the provider's HTTP body passed the cap of {request.max_bytes} bytes "
                                   f"(MAX_RESPONSE_BYTES); reading stopped at {request.received} bytes")
                if time.monotonic() > request.deadline:
                    request.deadline_passed = True
                    _stop(request, "the provider's HTTP body was still arriving at the try's deadline "
                                   f"({request.received} bytes read)")
                yield chunk

        def close(self) -> None:
            close = getattr(inner, "close", None)
            if close is not None:
                close()

    return CappedStream()


def _limit_response(response: Any) -> None:
    """httpx response hook (and transport step): put the body's stream under the current limits."""
    request = _current.get()
    if request is None:
        return
    encoding = response.headers.get("content-encoding", "identity").strip().lower()
    if encoding not in ("", "identity"):
        response.close()
        _stop(request, f"the provider sent a compressed body (Content-Encoding: {encoding[:40]}) although the "
                       "request asked for identity; its decoded size cannot be bounded while it is read")
    length = response.headers.get("content-length", "")
    if length.isdigit() and int(length) > request.max_bytes:
        response.close()
        _stop(request, f"the provider announced an HTTP body of {int(length)} bytes (Content-Length), more than "
                       f"the cap of {request.max_bytes} bytes (MAX_RESPONSE_BYTES); nothing was read")
    response.stream = _capped_stream(response.stream, request)


def _ask_for_identity(request: Any) -> None:
    if _current.get() is not None:
        request.headers["Accept-Encoding"] = "identity"


def _capped_transport(inner: Any) -> Any:
    """An httpx transport that applies :func:`_limit_response` to what ``inner`` returns."""
    import httpx

    class CappedTransport(httpx.BaseTransport):
        def handle_request(self, request: httpx.Request) -> httpx.Response:
            _ask_for_identity(request)
            response = inner.handle_request(request)
            _limit_response(response)
            return response

        def close(self) -> None:
            inner.close()

    return CappedTransport()


def install(litellm: Any) -> None:
    """Make LiteLLM's HTTP client and transport honour :func:`run_limited` (idempotent).

    A ``client_session`` the user configured keeps working: the hooks are added to it.
    """
    import httpx

    if getattr(litellm, "_autoctl_http_limits", False):
        return
    client = getattr(litellm, "client_session", None)
    if client is None:
        client = litellm.client_session = httpx.Client(follow_redirects=True)
    hooks = client.event_hooks
    hooks.setdefault("request", []).append(_ask_for_identity)
    hooks.setdefault("response", []).append(_limit_response)
    client.event_hooks = hooks
    litellm.sync_transport = _capped_transport(getattr(litellm, "sync_transport", None) or httpx.HTTPTransport())
    litellm._autoctl_http_limits = True
