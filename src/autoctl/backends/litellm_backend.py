"""A backend that asks a real LLM, through LiteLLM (any provider it supports).

LiteLLM is imported lazily, on the first request, because it is heavy (seconds) and because the
first import must be preceded by environment settings that keep it offline: otherwise it downloads
a price map from the internet at import time, from native (Rust) code that the test-suite network
guard cannot see.

Transient failures (timeouts, connection errors, HTTP 429 and 5xx) are retried here with
exponential backoff; permanent ones (400, 401, 403, 404, 422, ...) raise a
:class:`~autoctl.errors.BackendError` at once. API keys are held in a wrapper that never prints
and are scrubbed from every message this module produces.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import threading
import time
from collections.abc import Mapping
from types import ModuleType
from typing import Any
from urllib.parse import urlsplit, urlunsplit

from . import network
from .base import Backend, GenerationRequest, GenerationResponse, TokenUsage
from ..errors import BackendError, BackendUnavailable, NetworkBlockedError, UserInputError

__all__ = ["LiteLLMBackend"]

log = logging.getLogger(__name__)

MAX_BACKOFF_S = 60.0
"""Upper bound on one backoff sleep, in seconds, however many retries are configured."""

# Keyword arguments of ``litellm.completion`` that this backend sets itself; letting
# ``extra_params`` override them would bypass the retry policy or smuggle a key past scrubbing.
_RESERVED_PARAMS = frozenset(
    {
        "model",
        "messages",
        "max_tokens",
        "max_completion_tokens",
        "api_key",
        "api_base",
        "base_url",
        "timeout",
        "request_timeout",
        "max_retries",
        "num_retries",
        "temperature",
        "stream",
        "no-log",
    }
)

# Environment variables whose values look like credentials; they are scrubbed from messages too,
# since LiteLLM may read a provider key (e.g. OPENAI_API_KEY) without us ever seeing it.
_SECRET_ENV_MARKERS = ("API_KEY", "_TOKEN", "SECRET", "PASSWORD")
_MIN_SCRUB_LENGTH = 6  # shorter "keys" are test placeholders; scrubbing them would garble text

_litellm_lock = threading.Lock()
_litellm_module: ModuleType | None = None


def _load_litellm() -> ModuleType:
    """Import LiteLLM once, offline-configured and quiet.

    Raises:
        BackendUnavailable: LiteLLM is not installed.
    """
    global _litellm_module
    with _litellm_lock:
        if _litellm_module is not None:
            return _litellm_module
        # Must happen before the first import: LiteLLM fetches its model price map from GitHub at
        # import time otherwise. setdefault so a user's explicit choice still wins.
        os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")
        try:
            import litellm
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.split(".")[0] == "litellm":
                raise BackendUnavailable(
                    "the LiteLLM backend needs the 'litellm' package, which is not installed: pip install litellm"
                ) from None
            raise
        # No "Give Feedback / Get Help" banners or debug prints on errors.
        litellm.suppress_debug_info = True
        litellm.set_verbose = False
        # Old LiteLLM releases had an SDK-side usage ping behind a boolean flag; newer ones reuse
        # the name for a proxy-only subpackage, which must not be clobbered.
        if isinstance(getattr(litellm, "telemetry", None), bool):
            litellm.telemetry = False
        _litellm_module = litellm
        return litellm


def _check_available() -> None:
    """Fail at construction, cheaply (no import), if LiteLLM is missing."""
    if _litellm_module is None and importlib.util.find_spec("litellm") is None:
        raise BackendUnavailable(
            "the LiteLLM backend needs the 'litellm' package, which is not installed: pip install litellm"
        )


class _Secret:
    """Holds a credential; its repr and str never show it."""

    __slots__ = ("_value",)

    def __init__(self, value: str) -> None:
        self._value = value

    def reveal(self) -> str:
        return self._value

    def __repr__(self) -> str:
        return "'***'"

    __str__ = __repr__

    def __reduce__(self):  # pickling would write the key wherever the pickle goes
        raise TypeError("API keys are not picklable")


def _redact_url(url: str | None) -> str | None:
    """Drop ``user:password@`` from a URL so it can be shown."""
    if url is None:
        return None
    try:
        parts = urlsplit(url)
    except ValueError:
        return "<unparsable url>"
    if parts.username is None and parts.password is None:
        return url
    host = parts.hostname or ""
    if parts.port is not None:
        host += f":{parts.port}"
    return urlunsplit((parts.scheme, f"***@{host}", parts.path, parts.query, parts.fragment))


def _status_code(exc: BaseException) -> int | None:
    code = getattr(exc, "status_code", None)
    return code if isinstance(code, int) else None


def _blocked_cause(exc: BaseException) -> NetworkBlockedError | None:
    """The guard's error, if it is anywhere in the cause/context chain (HTTP clients wrap it)."""
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        if isinstance(current, NetworkBlockedError):
            return current
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None


class LiteLLMBackend(Backend):
    """Generate through ``litellm.completion`` (OpenAI, Anthropic, Ollama, vLLM, ...).

    Args:
        model: LiteLLM model string ``"<provider>/<model>"``, e.g. ``"openai/gpt-4o-mini"``,
            ``"ollama/llama3"``.
        api_base: endpoint URL, for self-hosted or OpenAI-compatible servers
            (e.g. ``"http://127.0.0.1:8000/v1"``); ``None`` uses the provider default.
        api_key: the key itself. Prefer ``api_key_env`` or the provider's usual variable
            (``OPENAI_API_KEY``, ...), which LiteLLM reads when neither is given.
        api_key_env: name of an environment variable holding the key; read at construction.
        timeout_s: per-attempt request timeout, in seconds.
        max_retries: transient failures retried before giving up (0 = try once).
        backoff_s: sleep before the first retry, in seconds; doubles each retry, capped at
            :data:`MAX_BACKOFF_S`.
        temperature: sampling temperature, or ``None`` for the provider default.
        extra_params: further keyword arguments for ``litellm.completion`` (e.g. ``top_p``,
            ``seed``); may not override the ones this backend sets.

    :attr:`name` is ``"litellm:<model>"``; the endpoint and key are not part of it.

    Example:
        >>> backend = LiteLLMBackend("openai/gpt-4o-mini", api_key_env="OPENAI_API_KEY")  # doctest: +SKIP
        >>> backend.generate(request).text  # doctest: +SKIP
    """

    def __init__(
        self,
        model: str,
        *,
        api_base: str | None = None,
        api_key: str | None = None,
        api_key_env: str | None = None,
        timeout_s: float = 120.0,
        max_retries: int = 3,
        backoff_s: float = 1.0,
        temperature: float | None = None,
        extra_params: Mapping[str, Any] | None = None,
    ) -> None:
        if not isinstance(model, str) or not model.strip():
            raise UserInputError("model", f"must be a non-empty LiteLLM model string, got {model!r}.",
                                 "use e.g. 'openai/gpt-4o-mini' or 'ollama/llama3'.")
        if api_key is not None and api_key_env is not None:
            raise UserInputError("api_key", "both api_key and api_key_env were given.", "pass only one of them.")
        if api_key is not None and (not isinstance(api_key, str) or not api_key):
            raise UserInputError("api_key", "must be a non-empty string.")
        if api_key_env is not None:
            value = os.environ.get(api_key_env)
            if not value:
                raise UserInputError(
                    "api_key_env",
                    f"the environment variable {api_key_env!r} is not set or empty.",
                    f"export {api_key_env}=<your key>, or pass api_key_env=None to use the provider default.",
                )
            api_key = value
        if not (isinstance(timeout_s, (int, float)) and timeout_s > 0):
            raise UserInputError("timeout_s", f"must be a number of seconds > 0, got {timeout_s!r}.")
        if not (isinstance(max_retries, int) and not isinstance(max_retries, bool) and max_retries >= 0):
            raise UserInputError("max_retries", f"must be an integer >= 0, got {max_retries!r}.")
        if not (isinstance(backoff_s, (int, float)) and backoff_s >= 0):
            raise UserInputError("backoff_s", f"must be a number of seconds >= 0, got {backoff_s!r}.")
        extra = dict(extra_params or {})
        clash = sorted(_RESERVED_PARAMS.intersection(extra))
        if clash:
            raise UserInputError(
                "extra_params",
                f"may not set {', '.join(clash)}: the backend sets these itself.",
                "use the matching LiteLLMBackend argument instead.",
            )
        _check_available()

        self.model = model.strip()
        self.name = f"litellm:{self.model}"
        self.api_base = api_base
        self.api_key_env = api_key_env
        self.timeout_s = float(timeout_s)
        self.max_retries = max_retries
        self.backoff_s = float(backoff_s)
        self.temperature = temperature
        self.extra_params = extra
        self._api_key = _Secret(api_key) if api_key is not None else None

    # -- secrets ----------------------------------------------------------------------------------

    def _secrets(self) -> list[str]:
        secrets = [] if self._api_key is None else [self._api_key.reveal()]
        for variable, value in os.environ.items():
            if any(marker in variable.upper() for marker in _SECRET_ENV_MARKERS):
                secrets.append(value)
        # Longest first, so a key that contains another one is scrubbed whole.
        return sorted({s for s in secrets if len(s) >= _MIN_SCRUB_LENGTH}, key=len, reverse=True)

    def _scrub(self, text: str) -> str:
        for secret in self._secrets():
            text = text.replace(secret, "***")
        return text

    # -- the call ---------------------------------------------------------------------------------

    def _completion_kwargs(self, request: GenerationRequest) -> dict[str, Any]:
        messages = []
        if request.system_prompt:  # some providers reject an empty system message
            messages.append({"role": "system", "content": request.system_prompt})
        messages.append({"role": "user", "content": request.user_prompt})
        kwargs: dict[str, Any] = dict(self.extra_params)
        kwargs.update(
            model=self.model,
            messages=messages,
            max_tokens=request.max_output_tokens,
            timeout=self.timeout_s,
            # The provider SDK (e.g. openai) retries on its own by default; retries are ours only,
            # so they are counted, logged and bounded in one place.
            max_retries=0,
            # Skip every logging callback for our requests: nothing phones home with prompts.
            **{"no-log": True},
        )
        if self.api_base is not None:
            kwargs["api_base"] = self.api_base
        if self._api_key is not None:
            kwargs["api_key"] = self._api_key.reveal()
        if self.temperature is not None:
            kwargs["temperature"] = self.temperature
        return kwargs

    def _is_transient(self, litellm: ModuleType, exc: BaseException) -> bool:
        transient_types = tuple(
            cls
            for cls in (
                getattr(litellm, "Timeout", None),
                getattr(litellm, "APIConnectionError", None),
                getattr(litellm, "RateLimitError", None),
                getattr(litellm, "InternalServerError", None),
                getattr(litellm, "ServiceUnavailableError", None),
                getattr(litellm, "BadGatewayError", None),
            )
            if isinstance(cls, type)
        )
        if isinstance(exc, transient_types):
            return True
        code = _status_code(exc)
        return code is not None and (code in (408, 429) or code >= 500)

    def _describe(self, exc: BaseException) -> str:
        """A one-line, key-free description of a provider failure."""
        code = _status_code(exc)
        kind = type(exc).__name__ + (f" (HTTP {code})" if code is not None else "")
        detail = str(getattr(exc, "message", None) or exc).strip() or "no message"
        return self._scrub(f"{kind}: {detail}")

    def generate(self, request: GenerationRequest) -> GenerationResponse:
        """Ask the model once, retrying transient failures.

        Raises:
            BackendError: a permanent provider error, or transient ones past ``max_retries``.
            NetworkBlockedError: the network guard refused the connection (never retried).
            BackendUnavailable: LiteLLM is not installed.
        """
        litellm = _load_litellm()
        kwargs = self._completion_kwargs(request)
        started = time.perf_counter()
        for retry in range(self.max_retries + 1):
            blocked_before = len(network.blocked_attempts())
            try:
                response = litellm.completion(**kwargs)
            except Exception as exc:  # noqa: BLE001 - every failure is classified below
                blocked = _blocked_cause(exc)
                if blocked is None and len(network.blocked_attempts()) > blocked_before:
                    # LiteLLM re-raises the SDK's error without its cause; the guard's record
                    # still says what happened.
                    blocked = NetworkBlockedError(network.blocked_attempts()[-1] + " (network access blocked)")
                if blocked is not None:
                    raise NetworkBlockedError(f"{self.name}: {self._scrub(str(blocked))}") from None
                description = self._describe(exc)
                if not self._is_transient(litellm, exc):
                    raise BackendError(
                        f"{self.name}: the provider rejected the request for task {request.task_name!r} "
                        f"(not retried): {description}"
                    ) from None
                if retry == self.max_retries:
                    elapsed = time.perf_counter() - started
                    raise BackendError(
                        f"{self.name}: gave up on task {request.task_name!r} after {retry + 1} "
                        f"attempt(s) in {elapsed:.1f} s (timeout {self.timeout_s:g} s per attempt); "
                        f"last error: {description}"
                    ) from None
                delay_s = min(self.backoff_s * 2**retry, MAX_BACKOFF_S)
                log.warning("%s: transient failure (%s); retry %d/%d in %.2f s",
                            self.name, description, retry + 1, self.max_retries, delay_s)
                time.sleep(delay_s)
                continue
            return self._to_response(litellm, response, retries=retry, started=started)
        raise AssertionError("unreachable: the loop returns or raises")  # pragma: no cover

    def _to_response(self, litellm: ModuleType, response: Any, *, retries: int, started: float) -> GenerationResponse:
        try:
            choice = response.choices[0]
        except (AttributeError, IndexError, TypeError):
            raise BackendError(f"{self.name}: the provider answered without any choice.") from None
        message = getattr(choice, "message", None)
        # None content happens (e.g. a reasoning model that spent max_tokens thinking); it is
        # returned as "" with its finish_reason so the caller can tell why.
        text = getattr(message, "content", None) or ""
        usage = getattr(response, "usage", None)
        return GenerationResponse(
            text=text,
            backend=self.name,
            model=getattr(response, "model", None) or self.model,
            usage=TokenUsage(
                prompt_tokens=_int_or_none(getattr(usage, "prompt_tokens", None)),
                completion_tokens=_int_or_none(getattr(usage, "completion_tokens", None)),
                total_tokens=_int_or_none(getattr(usage, "total_tokens", None)),
                cost_usd=self._cost(litellm, response),
            ),
            wall_time_s=time.perf_counter() - started,
            finish_reason=getattr(choice, "finish_reason", None),
            retries=retries,
        )

    def _cost(self, litellm: ModuleType, response: Any) -> float | None:
        """Price in USD from LiteLLM's bundled price map; None for models it does not price."""
        try:
            cost = litellm.completion_cost(completion_response=response)
        except Exception:  # noqa: BLE001 - unknown models raise; cost is optional information
            return None
        return float(cost) if isinstance(cost, (int, float)) and cost >= 0 else None

    def __repr__(self) -> str:
        key = "None" if self._api_key is None else ("env:" + self.api_key_env if self.api_key_env else "'***'")
        return (
            f"LiteLLMBackend(model={self.model!r}, api_base={_redact_url(self.api_base)!r}, api_key={key}, "
            f"timeout_s={self.timeout_s:g}, max_retries={self.max_retries})"
        )


def _int_or_none(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) and value >= 0 else None
