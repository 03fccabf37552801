"""A backend that asks a real LLM, through LiteLLM (any provider it supports).

LiteLLM is imported lazily, on the first request, because it is heavy (seconds) and because the
first import must be preceded by environment settings that keep it offline: otherwise it downloads
a price map from the internet at import time, from native (Rust) code that the test-suite network
guard cannot see.

Transient failures (timeouts, connection errors, HTTP 429 and 5xx) are retried here by tenacity
with exponential backoff, or after the wait a ``Retry-After`` header asks for; permanent ones raise
at once: credentials refused (401, 403) as :class:`~autoctl.errors.BackendAuthenticationError`, an
unreadable answer (a malformed 200 body) as :class:`~autoctl.errors.BackendResponseError`, other
client errors (400, 404, 422, ...) as :class:`~autoctl.errors.BackendError`. A missing credential
is refused before the first request (:meth:`LiteLLMBackend.preflight`). API keys are held in a wrapper that never prints
and are scrubbed from every message this module produces.
"""

from __future__ import annotations

import contextvars
import importlib.util
import logging
import os
import threading
import time
from collections.abc import Mapping
from types import ModuleType
from typing import Any

from . import http_limits, network
from .credentials import MIN_SCRUB_LENGTH, Secret, is_secret_variable, key_hint, redact_url
from .provider_errors import (
    BodyTooLarge, DeadlinePassed, Transient, blocked_cause, retry_after_s, server_sent_status, status_code,
)
from .base import Backend, GenerationRequest, GenerationResponse, TokenUsage
from ..errors import (
    BackendAuthenticationError, BackendError, BackendResponseError, BackendUnavailable, NetworkBlockedError,
    UserInputError,
)
from ..text_safety import clean_text

__all__ = ["LiteLLMBackend"]

log = logging.getLogger(__name__)

MAX_BACKOFF_S = 60.0
"""Upper bound on one backoff sleep, in seconds, however many retries are configured."""
_MAX_ERROR_CHARS = 2000  # of a provider's error text kept in a message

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
        # The provider's HTTP body is cut at MAX_RESPONSE_BYTES and the try's deadline while it
        # is read, before LiteLLM or the SDK parses it (http_limits.py).
        http_limits.install(litellm)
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


def _types(litellm: ModuleType, *names: str) -> tuple[type, ...]:
    return tuple(cls for cls in (getattr(litellm, n, None) for n in names) if isinstance(cls, type))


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
        timeout_s: total deadline of one try, request sent to answer complete, in seconds (also the
            HTTP client's per-read timeout); a server that trickles its answer is cut there.
        max_retries: transient failures retried before giving up (0 = try once).
        backoff_s: sleep before the first retry, in seconds; doubles each retry, capped at
            :data:`MAX_BACKOFF_S`.
        temperature: sampling temperature, or ``None`` for the provider default.
        extra_params: further keyword arguments for ``litellm.completion`` (e.g. ``top_p``,
            ``seed``); may not override the ones this backend sets.
        max_response_bytes: largest HTTP body read from the provider, in bytes (default
            :data:`~autoctl.backends.http_limits.MAX_RESPONSE_BYTES`, 2 MiB); the body is cut
            there while it is read, before anything parses it, and the try fails (not retried).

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
        max_response_bytes: int = http_limits.MAX_RESPONSE_BYTES,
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
        if not (isinstance(max_response_bytes, int) and not isinstance(max_response_bytes, bool)
                and max_response_bytes >= 1024):
            raise UserInputError("max_response_bytes", f"must be an integer number of bytes >= 1024, got "
                                 f"{max_response_bytes!r}.", "leave it at the default (2 MiB) unless answers are larger.")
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
        self.max_response_bytes = max_response_bytes
        self._api_key = Secret(api_key) if api_key is not None else None
        self._preflight_done = False

    # -- secrets ----------------------------------------------------------------------------------

    def _secrets(self) -> list[str]:
        secrets = [] if self._api_key is None else [self._api_key.reveal()]
        for variable, value in os.environ.items():
            if is_secret_variable(variable):
                secrets.append(value)
        # Longest first, so a key that contains another one is scrubbed whole.
        return sorted({s for s in secrets if len(s) >= MIN_SCRUB_LENGTH}, key=len, reverse=True)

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

    # -- credentials ------------------------------------------------------------------------------

    def preflight(self) -> None:
        """Refuse a missing credential before any request, naming the variable to set.

        LiteLLM knows which environment variables each provider needs
        (``litellm.validate_environment``); without this check the provider SDK's "missing
        credentials" surfaces as an HTTP 500 after the request was prepared.

        Raises:
            UserInputError: no key was given and the provider's variable is not set.
            BackendUnavailable: LiteLLM is not installed.
        """
        if self._preflight_done:
            return
        litellm = _load_litellm()
        if self._api_key is None:
            # A variable set to "" (OPENAI_API_KEY="") counts as set for LiteLLM; for the provider it
            # is no key. So the check runs as if empty variables were unset, and names them so.
            empty = {k: v for k, v in os.environ.items() if not v.strip()}
            try:
                for k in empty:
                    del os.environ[k]
                found = litellm.validate_environment(model=self.model, api_base=self.api_base)
            except Exception:  # noqa: BLE001 - a provider LiteLLM cannot check is left to the request
                found = {"keys_in_environment": True}
            finally:
                os.environ.update(empty)
            missing = [str(k) for k in found.get("missing_keys", []) if k]
            if not found.get("keys_in_environment", True) and missing:
                variable = missing[0]
                state = ("set but empty" if all(k in empty for k in missing) else
                         "not set" if not any(k in empty for k in missing) else "not set or empty")
                raise UserInputError(
                    variable,
                    f"the {self.name} backend needs a credential, and {', '.join(missing)} "
                    f"{'is' if len(missing) == 1 else 'are'} {state}; no request was sent.",
                    f"export {variable}=<your key> (any non-empty value for a local server that takes no key), "
                    "or pass api_key_env='<VARIABLE>' in the backend options.",
                )
        self._preflight_done = True

    # -- classification ---------------------------------------------------------------------------

    def _classify(self, litellm: ModuleType, exc: BaseException, task_name: str) -> BaseException:
        """Turn a LiteLLM exception into ``Transient`` (retry) or the final error (raise)."""
        description = self._describe(exc)
        code = status_code(exc)
        auth_types = _types(litellm, "AuthenticationError", "PermissionDeniedError")
        if isinstance(exc, auth_types) or code in (401, 403):
            return BackendAuthenticationError(
                f"{self.name}: the provider refused the credentials for task {task_name!r} (not retried): "
                f"{description}. Fix: check the API key{key_hint(self.api_key_env)}."
            )
        if isinstance(exc, _types(litellm, "Timeout", "APIConnectionError")) or code == 408:
            return Transient(description, None)
        if isinstance(exc, _types(litellm, "RateLimitError")) or code == 429:
            return Transient(description, retry_after_s(exc))
        if code is not None and code >= 500:
            if server_sent_status(exc):
                return Transient(description, retry_after_s(exc))
            # LiteLLM reports a 200 answer it could not parse (truncated JSON, no 'choices') as
            # HTTP 500 without any HTTP error underneath; the server did answer, unreadably.
            return BackendResponseError(
                f"{self.name}: the provider's answer for task {task_name!r} is not a readable chat completion "
                f"(not retried): {description}"
            )
        return BackendError(
            f"{self.name}: the provider rejected the request for task {task_name!r} (not retried): {description}"
        )

    def _describe(self, exc: BaseException) -> str:
        """A one-line, key-free description of a provider failure."""
        code = status_code(exc)
        kind = type(exc).__name__ + (f" (HTTP {code})" if code is not None and server_sent_status(exc) else "")
        detail = str(getattr(exc, "message", None) or exc).strip() or "no message"
        # The provider's text is hostile too (escape sequences, rich markup, megabytes of body).
        return clean_text(self._scrub(f"{kind}: {detail}"), _MAX_ERROR_CHARS)

    def generate(self, request: GenerationRequest) -> GenerationResponse:
        """Ask the model once, retrying transient failures (timeouts, connection errors, 429, 5xx).

        The retry loop is tenacity's: exponential backoff from ``backoff_s``, except that a
        ``Retry-After`` header (seconds or an HTTP date) on a 429/503 is honoured as the wait.

        Raises:
            UserInputError: a missing credential (see :meth:`preflight`); nothing was sent.
            BackendAuthenticationError: HTTP 401/403 (not retried).
            BackendResponseError: an unreadable answer, e.g. HTTP 200 with a malformed body (not retried).
            BackendError: another permanent provider error, or transient ones past ``max_retries``.
            NetworkBlockedError: the network guard refused the connection (never retried).
            BackendUnavailable: LiteLLM is not installed.
        """
        from tenacity import RetryError, Retrying, retry_if_exception_type, stop_after_attempt

        self.preflight()
        litellm = _load_litellm()
        kwargs = self._completion_kwargs(request)
        started = time.perf_counter()
        failures: list[str] = []

        def one_try() -> Any:
            blocked_before = len(network.blocked_attempts())
            try:
                return self._complete_by_deadline(litellm, kwargs)
            except DeadlinePassed as exc:
                failures.append(str(exc))
                raise Transient(str(exc), None) from None
            except BodyTooLarge as exc:  # a hostile or broken provider: asking again costs as much
                raise BackendResponseError(
                    f"{self.name}: the provider's answer for task {request.task_name!r} was refused while it was "
                    f"read (not retried): {clean_text(str(exc), _MAX_ERROR_CHARS)}"
                ) from None
            except Exception as exc:  # noqa: BLE001 - every failure is classified below
                blocked = blocked_cause(exc)
                if blocked is None and len(network.blocked_attempts()) > blocked_before:
                    # LiteLLM re-raises the SDK's error without its cause; the guard's record
                    # still says what happened.
                    blocked = NetworkBlockedError(network.blocked_attempts()[-1] + " (network access blocked)")
                if blocked is not None:
                    raise NetworkBlockedError(f"{self.name}: {self._scrub(str(blocked))}") from None
                classified = self._classify(litellm, exc, request.task_name)
                if isinstance(classified, Transient):
                    failures.append(classified.description)
                    if classified.retry_after_s is not None and classified.retry_after_s > MAX_BACKOFF_S:
                        raise BackendError(
                            f"{self.name}: the provider asks to wait {classified.retry_after_s:.0f} s before retrying "
                            f"task {request.task_name!r} (Retry-After), more than the {MAX_BACKOFF_S:.0f} s this "
                            f"backend waits; last error: {classified.description}"
                        ) from None
                raise classified from None

        def wait_s(state) -> float:
            error = state.outcome.exception() if state.outcome is not None else None
            if isinstance(error, Transient) and error.retry_after_s is not None:
                return max(0.0, error.retry_after_s)
            return min(self.backoff_s * 2 ** (state.attempt_number - 1), MAX_BACKOFF_S)

        def before_sleep(state) -> None:
            log.warning("%s: task %s attempt %d: transient failure (%s); retry %d/%d in %.2f s",
                        self.name, request.task_name, request.attempt, failures[-1], state.attempt_number,
                        self.max_retries, state.next_action.sleep if state.next_action else 0.0)

        retrying = Retrying(stop=stop_after_attempt(self.max_retries + 1), wait=wait_s,
                            retry=retry_if_exception_type(Transient), before_sleep=before_sleep, reraise=False)
        try:
            response = retrying(one_try)
        except RetryError:
            elapsed = time.perf_counter() - started
            gave_up = BackendError(
                f"{self.name}: gave up on task {request.task_name!r} after {len(failures)} attempt(s) in "
                f"{elapsed:.1f} s (timeout {self.timeout_s:g} s per attempt); last error: {failures[-1]}"
            )
            gave_up.retries = len(failures) - 1  # the tries after the first (generation.json counts them)
            raise gave_up from None
        return self._to_response(litellm, response, retries=len(failures), started=started,
                                 transient_errors=tuple(failures))

    def _complete_by_deadline(self, litellm: ModuleType, kwargs: dict[str, Any]) -> Any:
        """``litellm.completion`` with a *total* deadline of ``timeout_s`` per try.

        The HTTP client's timeout is per read: a server trickling one byte every 2 s never trips
        it. The request runs in a daemon thread; at the deadline the try is abandoned (a transient
        failure, retried like a timeout) and whatever the thread receives later is discarded.
        """
        outcome: dict[str, Any] = {}
        done = threading.Event()
        context = contextvars.copy_context()
        # The same deadline and the body cap hold inside the HTTP client, so the abandoned thread
        # stops reading too (http_limits.py).
        limits = http_limits.RequestLimits(max_bytes=self.max_response_bytes, deadline=time.monotonic() + self.timeout_s)

        def request() -> None:
            try:
                outcome["response"] = context.run(http_limits.run_limited, limits, litellm.completion, **kwargs)
            except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread
                outcome["error"] = exc
            finally:
                done.set()

        threading.Thread(target=request, name="autoctl-litellm-request", daemon=True).start()
        if not done.wait(self.timeout_s):
            raise DeadlinePassed(f"Timeout: no complete answer within the {self.timeout_s:g} s deadline of one "
                                  "try (the server is too slow or trickles its answer)")
        if limits.exceeded is not None and "response" not in outcome:
            if limits.deadline_passed:
                raise DeadlinePassed(f"Timeout: {limits.exceeded} (deadline {self.timeout_s:g} s)")
            raise BodyTooLarge(limits.exceeded)
        if "error" in outcome:
            raise outcome["error"]
        return outcome["response"]

    def _to_response(self, litellm: ModuleType, response: Any, *, retries: int, started: float,
                     transient_errors: tuple[str, ...] = ()) -> GenerationResponse:
        try:
            choice = response.choices[0]
        except (AttributeError, IndexError, TypeError):
            raise BackendResponseError(f"{self.name}: the provider answered without any choice (not retried).") from None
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
            transient_errors=transient_errors,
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
            f"LiteLLMBackend(model={self.model!r}, api_base={redact_url(self.api_base)!r}, api_key={key}, "
            f"timeout_s={self.timeout_s:g}, max_retries={self.max_retries})"
        )


def _int_or_none(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) and value >= 0 else None
