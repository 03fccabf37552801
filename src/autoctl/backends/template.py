"""The template backend: deterministic, offline answers rendered from module templates.

It answers each design task with a module rendered (Jinja2) from ``backends/templates/<task>.py.j2``
for the given plant and design options: probe-based RGA pairing; decentralized PI with static
disturbance feedforward by steady-state inversion of the probed gains and the paper's or a SIMC
initial preset; the paper's scenario. It reads only the structured request context, never the prompt
text, and its modules go through exactly the same validation path as an LLM's.
"""

from __future__ import annotations

import time
from functools import lru_cache
from importlib import resources

from ..errors import BackendError
from .base import Backend, GenerationRequest, GenerationResponse, TokenUsage

TEMPLATE_VERSION = "1"


@lru_cache(maxsize=None)
def _template(task: str):
    import jinja2

    try:
        text = resources.files("autoctl.backends").joinpath("templates", f"{task}.py.j2").read_text(encoding="utf-8")
    except FileNotFoundError:
        raise BackendError(f"the template backend has no template for task {task!r}") from None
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
        try:
            text = _template(request.task_name).render(**values)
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
