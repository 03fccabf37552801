"""Prompt rendering: the paper's three layers, from versioned templates shipped in the package.

Every prompt is ``global rules`` (system message) + ``task rules`` + ``embedded upstream context``
(the source model file, its validated metadata, the strategy API reference, earlier validated
modules and their results). Repairs append the validation error and the failed module in full. The
generic templates live in ``autoctl/generation/prompts/*.md.j2``, each piece's task rules next to
its strategy (``autoctl/strategies/templates/<piece>.md.j2``); :data:`PROMPT_VERSION` and the hash
of every rendered prompt are recorded in the evidence.
"""

from __future__ import annotations

import hashlib
import inspect
import json
from functools import lru_cache
from importlib import resources

from ..strategies.base import Strategy
from .policy import ALLOWED_IMPORTS

PROMPT_VERSION = "2026.12-2"


@lru_cache(maxsize=None)
def _environment():
    import jinja2

    return jinja2.Environment(undefined=jinja2.StrictUndefined, keep_trailing_newline=True, autoescape=False)


@lru_cache(maxsize=None)
def template_text(name: str) -> str:
    return resources.files("autoctl.generation").joinpath("prompts", name).read_text(encoding="utf-8")


def render(name: str, **values) -> str:
    return _environment().from_string(template_text(name)).render(**values)


def templates_hash(strategies=()) -> str:
    """Hash of every generic prompt template, the strategies' task rules and the version."""
    h = hashlib.sha256(PROMPT_VERSION.encode())
    for name in sorted(p.name for p in resources.files("autoctl.generation").joinpath("prompts").iterdir()):
        if name.endswith(".j2"):
            h.update(name.encode())
            h.update(template_text(name).encode())
    for strategy in strategies:
        if not strategy.hand_written:
            h.update(strategy.name.encode())
            h.update(strategy.prompt_text().encode())
    return h.hexdigest()


def sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


@lru_cache(maxsize=1)
def api_reference() -> str:
    """The strategy API, as the docstrings and signatures of :class:`StrategyContext`."""
    from ..strategies.context import StrategyContext

    lines = [inspect.getdoc(StrategyContext) or ""]
    for name, member in inspect.getmembers(StrategyContext):
        if name.startswith("_") or name == "from_plant":
            continue
        if isinstance(member, property):
            lines.append(f"ctx.{name}  (property) {inspect.getdoc(member) or ''}".rstrip())
        elif callable(member):
            sig = str(inspect.signature(member, eval_str=True)).replace("(self, ", "(").replace("(self)", "()")
            lines.append(f"ctx.{name}{sig}: {inspect.getdoc(member) or ''}")
    return "\n".join(lines)


def system_prompt() -> str:
    return render("global_rules.md.j2", allowed_imports=", ".join(sorted(ALLOWED_IMPORTS)))


def task_prompt(strategy: Strategy, context: dict) -> str:
    """Task rules + embedded context for a first attempt."""
    task = strategy.task
    rules = _environment().from_string(strategy.prompt_text()).render(task=task, **context.get("task_values", {}))
    embedded = render(
        "context.md.j2",
        model_filename=context["model_filename"],
        model_source=context["model_source"],
        metadata_json=json.dumps(context["metadata"], indent=1, default=str),
        api_reference=api_reference(),
        upstream_modules={k: v for k, v in context.get("upstream_modules", {}).items() if k in task.reads},
        upstream_results={
            k: json.dumps(v, indent=1) for k, v in context.get("upstream_results", {}).items() if k in task.reads
        },
    )
    return rules + "\n" + embedded


def repair_prompt(strategy: Strategy, context: dict, *, stage: str, reason: str, failed_source: str) -> str:
    """The original task, the validation error and the failed file in full."""
    return task_prompt(strategy, context) + "\n" + render(
        "repair.md.j2", task=strategy.task, stage=stage, reason=reason, failed_source=failed_source
    )
