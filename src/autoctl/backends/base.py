"""The backend interface: one request in, one text answer out.

A *backend* turns a :class:`GenerationRequest` (prompts plus structured context) into a
:class:`GenerationResponse` (the generated module's source text plus accounting). Everything a
backend returns goes through the same validation and sandboxing, whether it came from a real LLM,
the offline template renderer or a test script, so backends never validate anything themselves.

Backends are deliberately synchronous and stateless between requests: retries of *transient*
transport failures happen inside :meth:`Backend.generate`; *repairs* of bad output are new
requests (``attempt`` 2, 3, ...) issued by the generation layer.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..errors import UserInputError

__all__ = ["Backend", "GenerationRequest", "GenerationResponse", "TokenUsage"]


def _require(condition: bool, field_name: str, problem: str, fix: str | None = None) -> None:
    if not condition:
        raise UserInputError(field_name, problem, fix)


@dataclass(frozen=True)
class GenerationRequest:
    """What a generation task asks a backend for.

    Attributes:
        task_name: which artifact is wanted, e.g. ``"pairing"``, ``"controller_spec"``,
            ``"scenario"``.
        system_prompt: the fixed instructions for this task (may be empty).
        user_prompt: the task-specific prompt, including repair feedback on later attempts.
        max_output_tokens: upper bound on the answer length, in tokens (> 0).
        attempt: 1-based attempt number; repairs are attempts 2, 3, ...
        context: structured upstream context. The template backend renders from it; LLM backends
            ignore it. A shallow copy is taken, so later changes to the caller's mapping do not
            leak into a recorded request.
    """

    task_name: str
    system_prompt: str
    user_prompt: str
    max_output_tokens: int
    attempt: int
    context: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _require(
            isinstance(self.task_name, str) and bool(self.task_name.strip()),
            "GenerationRequest.task_name",
            f"must be a non-empty string, got {self.task_name!r}.",
        )
        for name in ("system_prompt", "user_prompt"):
            value = getattr(self, name)
            _require(
                isinstance(value, str),
                f"GenerationRequest.{name}",
                f"must be a string, got {type(value).__name__}.",
            )
        for name in ("max_output_tokens", "attempt"):
            value = getattr(self, name)
            _require(
                isinstance(value, int) and not isinstance(value, bool) and value >= 1,
                f"GenerationRequest.{name}",
                f"must be an integer >= 1, got {value!r}.",
            )
        _require(
            isinstance(self.context, Mapping),
            "GenerationRequest.context",
            f"must be a mapping, got {type(self.context).__name__}.",
        )
        object.__setattr__(self, "context", dict(self.context))


@dataclass(frozen=True)
class TokenUsage:
    """Token accounting for one answer; ``None`` means the backend does not know.

    Attributes:
        prompt_tokens: tokens sent (system + user prompt), as counted by the provider.
        completion_tokens: tokens generated.
        total_tokens: their sum; filled in automatically when both parts are known.
        cost_usd: price of the call in US dollars, if the backend can tell.
    """

    prompt_tokens: int | None = None
    completion_tokens: int | None = None
    total_tokens: int | None = None
    cost_usd: float | None = None

    def __post_init__(self) -> None:
        for name in ("prompt_tokens", "completion_tokens", "total_tokens"):
            value = getattr(self, name)
            _require(
                value is None or (isinstance(value, int) and not isinstance(value, bool) and value >= 0),
                f"TokenUsage.{name}",
                f"must be None or an integer >= 0, got {value!r}.",
            )
        _require(
            self.cost_usd is None or (isinstance(self.cost_usd, (int, float)) and self.cost_usd >= 0),
            "TokenUsage.cost_usd",
            f"must be None or a number >= 0, got {self.cost_usd!r}.",
        )
        if self.total_tokens is None and self.prompt_tokens is not None and self.completion_tokens is not None:
            object.__setattr__(self, "total_tokens", self.prompt_tokens + self.completion_tokens)

    def __add__(self, other: TokenUsage) -> TokenUsage:
        """Sum two usages (e.g. over repair attempts); unknown stays unknown only if both are."""
        if not isinstance(other, TokenUsage):
            return NotImplemented

        def plus(a: Any, b: Any) -> Any:
            if a is None:
                return b
            if b is None:
                return a
            return a + b

        return TokenUsage(
            prompt_tokens=plus(self.prompt_tokens, other.prompt_tokens),
            completion_tokens=plus(self.completion_tokens, other.completion_tokens),
            total_tokens=plus(self.total_tokens, other.total_tokens),
            cost_usd=plus(self.cost_usd, other.cost_usd),
        )


@dataclass(frozen=True)
class GenerationResponse:
    """One backend answer.

    Attributes:
        text: the generated text (normally a Python module's source), unvalidated.
        backend: :attr:`Backend.name` of the backend that answered.
        model: the model that produced it, as the provider reports it (``None`` if not a model).
        usage: token accounting.
        wall_time_s: seconds spent in :meth:`Backend.generate`, including retries and backoff.
        finish_reason: the provider's stop reason (``"stop"``, ``"length"``, ...), if known.
        retries: transient failures that were retried before this answer (0 = first try).
        transient_errors: one line per retried failure (key-free), oldest first.
    """

    text: str
    backend: str
    model: str | None
    usage: TokenUsage
    wall_time_s: float
    finish_reason: str | None = None
    retries: int = 0
    transient_errors: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        _require(isinstance(self.text, str), "GenerationResponse.text", f"must be a string, got {type(self.text).__name__}.")
        _require(
            isinstance(self.wall_time_s, (int, float)) and self.wall_time_s >= 0,
            "GenerationResponse.wall_time_s",
            f"must be a number of seconds >= 0, got {self.wall_time_s!r}.",
        )
        _require(
            isinstance(self.retries, int) and self.retries >= 0,
            "GenerationResponse.retries",
            f"must be an integer >= 0, got {self.retries!r}.",
        )


class Backend(abc.ABC):
    """Something that answers :class:`GenerationRequest` s.

    Subclasses set :attr:`name` (class or instance attribute) and implement :meth:`generate`.

    Attributes:
        name: stable identity of the backend *and its configuration that changes answers*; it is
            part of artifact-cache keys. Examples: ``"template"``,
            ``"litellm:openai/gpt-4o-mini"``, ``"scripted"``. Never put secrets in it.
    """

    name: str

    def preflight(self) -> None:
        """Check the configuration (e.g. credentials) without sending anything; raise if it cannot work.

        Called by :func:`autoctl.design` before generation starts, so a missing key costs nothing.
        The default checks nothing.

        Raises:
            UserInputError: a setting the user must change, naming it.
        """

    @abc.abstractmethod
    def generate(self, request: GenerationRequest) -> GenerationResponse:
        """Answer one request.

        Raises:
            BackendError: the backend could not produce an answer (after its own retries of
                transient failures). Bad *content* is not an error here; it is judged later.
        """

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={getattr(self, 'name', '?')!r})"
