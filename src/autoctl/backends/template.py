"""The template backend: deterministic, offline answers rendered from module templates.

It answers each task with a module rendered (Jinja2) from the offline template the task's strategy
ships (``request.context["offline_template"]``, e.g. ``strategies/templates/pairing.py.j2``) with
the request's task values: probe-based RGA pairing; decentralized PI with static disturbance
feedforward by steady-state inversion of the probed gains and the paper's or a SIMC initial preset;
the paper's scenario. It reads only the structured request context, never the prompt text, and its
modules go through exactly the same validation path as an LLM's.
"""

from __future__ import annotations

import time
from functools import lru_cache

from ..errors import BackendError
from .base import Backend, GenerationRequest, GenerationResponse, TokenUsage

TEMPLATE_VERSION = "2"


@lru_cache(maxsize=None)
def _template(text: str):
    import jinja2

    env = jinja2.Environment(undefined=jinja2.StrictUndefined, keep_trailing_newline=True, autoescape=False)
    return env.from_string(text)


class TemplateBackend(Backend):
    """Deterministic offline backend (see module docstring)."""

    name = "template"

    def __init__(self) -> None:
        self.requests: list[GenerationRequest] = []

    def generate(self, request: GenerationRequest) -> GenerationResponse:
        t0 = time.perf_counter()
        self.requests.append(request)
        values = dict(request.context.get("task_values", {}))
        source = request.context.get("offline_template")
        if not source:
            raise BackendError(f"the template backend has no template for task {request.task_name!r}: its strategy "
                               "ships no offline_template; use an LLM backend or a hand-written strategy for it")
        try:
            text = _template(source).render(**values)
        except Exception as exc:  # jinja2 errors: a missing value is a bug in the caller's context
            if isinstance(exc, BackendError):
                raise
            raise BackendError(f"template for {request.task_name!r} could not be rendered: {exc}") from exc
        return GenerationResponse(
            text=text,
            backend=self.name,
            model=f"template-v{TEMPLATE_VERSION}",
            usage=TokenUsage(prompt_tokens=0, completion_tokens=0, total_tokens=0, cost_usd=0.0),
            wall_time_s=time.perf_counter() - t0,
            finish_reason="stop",
        )
