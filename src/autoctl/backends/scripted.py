"""A backend that answers from a script: the test double that is still a real backend.

Like pydantic-ai's ``TestModel``/``FunctionModel``, :class:`ScriptedBackend` goes through exactly
the same path as an LLM backend (same request, same response type, same validation downstream);
it only replaces the model with a list of answers or a function, and it records every request so a
test can assert on the prompts it produced.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import Union

from .base import Backend, GenerationRequest, GenerationResponse, TokenUsage
from ..errors import BackendError, UserInputError

__all__ = ["ScriptedBackend", "ScriptedFunction", "ScriptedItem"]

ScriptedItem = Union[str, BaseException]
"""One scripted answer: the text to return, or an exception instance to raise at that turn."""

ScriptedFunction = Callable[[GenerationRequest], str]
"""``f(request) -> text``, called once per request."""


def _word_count(*texts: str) -> int:
    return sum(len(text.split()) for text in texts)


class ScriptedBackend(Backend):
    """Answer requests from a fixed script or a function, recording every request.

    Args:
        responses: either a sequence answered in turn (each item a string, or an exception
            instance that is raised at that turn, e.g. ``BackendError("provider down")``), or a
            callable ``f(request) -> str``.
        name: backend identity used in cache keys (default ``"scripted"``).

    Usage is fake but deterministic: tokens are whitespace-separated words (prompt = system +
    user prompt, completion = answer), and the cost is 0 USD.

    Example:
        >>> from autoctl.backends import GenerationRequest, ScriptedBackend
        >>> backend = ScriptedBackend(["PAIRING = {}"])
        >>> req = GenerationRequest("pairing", "sys", "pair them", max_output_tokens=100, attempt=1)
        >>> backend.generate(req).text
        'PAIRING = {}'
        >>> backend.requests[0].user_prompt
        'pair them'
    """

    def __init__(self, responses: Sequence[ScriptedItem] | ScriptedFunction, *, name: str = "scripted") -> None:
        if isinstance(responses, (str, bytes)):
            raise UserInputError(
                "responses",
                "a single string was given where a sequence of answers is expected.",
                "wrap it in a list: ScriptedBackend([text]).",
            )
        if callable(responses):
            self._function: ScriptedFunction | None = responses
            self._script: tuple[ScriptedItem, ...] = ()
        elif isinstance(responses, Sequence):
            for index, item in enumerate(responses):
                if not isinstance(item, (str, BaseException)):
                    raise UserInputError(
                        f"responses[{index}]",
                        f"must be a string or an exception instance, got {type(item).__name__}.",
                    )
            self._function = None
            self._script = tuple(responses)
        else:
            raise UserInputError(
                "responses",
                f"must be a sequence of strings or a callable, got {type(responses).__name__}.",
            )
        self.name = name
        self.requests: list[GenerationRequest] = []
        self._next = 0
        # Generation may run tasks from worker threads; the turn counter must not skip or repeat.
        self._lock = threading.Lock()

    @property
    def last_request(self) -> GenerationRequest | None:
        """The most recent request, or ``None`` before the first one."""
        return self.requests[-1] if self.requests else None

    @property
    def remaining(self) -> int | None:
        """Scripted answers not yet given (``None`` for a function-driven backend)."""
        return None if self._function is not None else len(self._script) - self._next

    def generate(self, request: GenerationRequest) -> GenerationResponse:
        started = time.perf_counter()
        with self._lock:
            self.requests.append(request)
            if self._function is None:
                if self._next >= len(self._script):
                    raise BackendError(
                        f"scripted backend {self.name!r} ran out of responses: it was given "
                        f"{len(self._script)} and this is request {len(self.requests)} "
                        f"(task {request.task_name!r}, attempt {request.attempt})."
                    )
                item = self._script[self._next]
                self._next += 1
            else:
                item = None
        if item is None:
            item = self._function(request)  # type: ignore[misc]  # outside the lock: may be slow
            if not isinstance(item, str):
                raise BackendError(
                    f"scripted function of backend {self.name!r} returned {type(item).__name__}, expected str."
                )
        if isinstance(item, BaseException):
            raise item
        return GenerationResponse(
            text=item,
            backend=self.name,
            model=None,
            usage=TokenUsage(
                prompt_tokens=_word_count(request.system_prompt, request.user_prompt),
                completion_tokens=_word_count(item),
                cost_usd=0.0,
            ),
            wall_time_s=time.perf_counter() - started,
            finish_reason="stop",
        )

    def __repr__(self) -> str:
        script = "function" if self._function is not None else f"{self.remaining}/{len(self._script)} left"
        return f"ScriptedBackend(name={self.name!r}, {script}, requests={len(self.requests)})"
