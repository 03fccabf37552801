"""Conformance checks for plug-ins: run them on your own strategy or backend before a design does.

In the spirit of scikit-learn's ``check_estimator``: each contract is a named function that raises a
:class:`~autoctl.errors.ConformanceError` naming the check and the broken contract;
:func:`check_strategy` and :func:`check_backend` run them all in order and return the names of
the checks that passed.

    >>> import autoctl
    >>> autoctl.check_strategy(autoctl.PairingStrategy())[:2]
    ['check_is_a_strategy', 'check_task']
    >>> from autoctl.backends.template import TemplateBackend
    >>> autoctl.check_backend(TemplateBackend())[-1]
    'check_usage_is_consistent'

The strategy checks are static (no plant is needed); pass ``plant=`` to also render the strategy's
prompt and offline templates with its task values and run the offline module through the
generation policy. The backend checks send one small request (:func:`conformance_request`): a
template backend renders its offline template, an LLM backend asks its server for it.
"""

from __future__ import annotations

import json
import keyword
from collections.abc import Callable, Sequence
from typing import Any

from .errors import ArtifactRejected, AutoctlError, ConformanceError, UserInputError

__all__ = ["BACKEND_CHECKS", "STRATEGY_CHECKS", "check_backend", "check_strategy", "conformance_request"]


def _require(condition: bool, check: str, problem: str) -> None:
    if not condition:
        raise ConformanceError(check, problem)


# ----------------------------------------------------------------------------- strategies
def check_is_a_strategy(strategy, plant=None) -> None:
    """It is an :class:`autoctl.Strategy` (subclass one, or a built-in such as PairingStrategy)."""
    from .strategies.base import Strategy

    _require(isinstance(strategy, Strategy), "check_is_a_strategy",
             f"got {type(strategy).__name__}; subclass autoctl.strategies.Strategy.")


def check_task(strategy, plant=None) -> None:
    """``task`` is a TaskSpec: an identifier name, a plain ``.py`` module, an exported identifier entry,
    reads that are other pieces' names."""
    from .strategies.base import TaskSpec

    task = getattr(strategy, "task", None)
    _require(isinstance(task, TaskSpec), "check_task", f"task is {type(task).__name__}, not a TaskSpec.")
    _require(isinstance(task.name, str) and task.name.isidentifier(), "check_task",
             f"task.name {task.name!r} must be an identifier (it names the piece everywhere).")
    module = task.target_module
    _require(isinstance(module, str) and module.endswith(".py") and "/" not in module and "\\" not in module
             and module[:-3].isidentifier(), "check_task",
             f"task.target_module {module!r} must be a plain module file name such as 'my_piece.py'.")
    _require(task.entry.isidentifier() and not keyword.iskeyword(task.entry), "check_task",
             f"task.entry {task.entry!r} must be a function name.")
    _require(isinstance(task.reads, tuple) and all(isinstance(r, str) for r in task.reads), "check_task",
             f"task.reads must be a tuple of piece names, got {task.reads!r}.")
    _require(task.name not in task.reads, "check_task", f"task {task.name!r} reads itself.")
    _require(strategy.name == task.name and tuple(strategy.reads) == task.reads, "check_task",
             "strategy.name and strategy.reads must be the task's (do not override them).")


def check_result_model(strategy, plant=None) -> None:
    """``result_model`` is a pydantic model class whose JSON schema builds (what validation and the
    LLM prompt rely on)."""
    from pydantic import BaseModel

    model = getattr(strategy, "result_model", None)
    _require(isinstance(model, type) and issubclass(model, BaseModel), "check_result_model",
             f"result_model is {model!r}; set it to a pydantic BaseModel subclass.")
    try:
        model.model_json_schema()
    except Exception as exc:  # noqa: BLE001 (any failure here breaks the contract)
        raise ConformanceError("check_result_model", f"{model.__name__}.model_json_schema() fails: {exc}") from None


def check_generated_or_hand_written(strategy, plant=None) -> None:
    """A hand-written strategy defines ``run``; a generated one ships its prompt rules (Jinja2 that
    parses), and its offline template, if any, parses too."""
    import jinja2

    if strategy.hand_written:
        _require(callable(getattr(strategy, "run", None)), "check_generated_or_hand_written", "run is not callable.")
        return
    try:
        texts = {"prompt_text()": strategy.prompt_text(), "offline_text()": strategy.offline_text()}
    except UserInputError as exc:
        raise ConformanceError("check_generated_or_hand_written", str(exc)) from None
    _require(isinstance(texts["prompt_text()"], str) and texts["prompt_text()"].strip() != "",
             "check_generated_or_hand_written", "prompt_text() must return the task's rules (non-empty text).")
    for label, text in texts.items():
        if text is None:
            continue
        try:
            jinja2.Environment().parse(text)
        except jinja2.TemplateSyntaxError as exc:
            raise ConformanceError("check_generated_or_hand_written",
                                   f"{label} is not a Jinja2 template: line {exc.lineno}: {exc.message}") from None


def check_validate_rejects_bad_input(strategy, plant=None) -> None:
    """``validate`` answers a result of the wrong shape with ArtifactRejected (repair feedback), never
    another exception."""
    for raw in (12345, "not a result", None):
        try:
            strategy.validate(raw, plant, {})
        except ArtifactRejected:
            continue
        except Exception as exc:  # noqa: BLE001
            raise ConformanceError("check_validate_rejects_bad_input",
                                   f"validate({raw!r}) raised {type(exc).__name__}: {exc}; raise ArtifactRejected "
                                   "(or let the schema reject it).") from None
        raise ConformanceError("check_validate_rejects_bad_input", f"validate({raw!r}) accepted it.")


def check_with_budget(strategy, plant=None) -> None:
    """``with_budget`` gives a copy with the new budget, the same piece, the original untouched."""
    before = strategy.task
    clone = strategy.with_budget(max_output_tokens=123, max_attempts=2)
    _require(clone.task.max_output_tokens == 123 and clone.task.max_attempts == 2 and clone.name == strategy.name,
             "check_with_budget", "with_budget(...) must return the same piece with the new budget.")
    _require(strategy.task == before, "check_with_budget", "with_budget(...) changed the original strategy.")


def check_fits_the_defaults(strategy, plant=None) -> None:
    """Swapped into the built-in pieces, every read is provided and nothing forms a cycle."""
    from .strategies import default_strategies, merge_strategies

    try:
        merge_strategies(default_strategies(), [strategy])
    except UserInputError as exc:
        raise ConformanceError("check_fits_the_defaults", str(exc)) from None


def check_templates_render(strategy, plant=None) -> None:
    """With a plant: the task values are JSON data, both templates render with them (every name
    defined), and the rendered offline module passes the generation policy."""
    if plant is None or strategy.hand_written:
        return
    import jinja2

    from .generation.policy import check_policy
    from .strategies.base import DesignOptions

    values = strategy.task_values(plant, DesignOptions())
    try:
        json.dumps(values)
    except (TypeError, ValueError) as exc:
        raise ConformanceError("check_templates_render", f"task_values(...) is not JSON data: {exc}") from None
    env = jinja2.Environment(undefined=jinja2.StrictUndefined, keep_trailing_newline=True)
    rendered = {}
    for label, text in (("prompt_text()", strategy.prompt_text()), ("offline_text()", strategy.offline_text())):
        if text is None:
            continue
        try:
            rendered[label] = env.from_string(text).render(task=strategy.task, **values)
        except jinja2.TemplateError as exc:
            raise ConformanceError("check_templates_render", f"{label} does not render: {exc}") from None
    if "offline_text()" in rendered:
        try:
            check_policy(rendered["offline_text()"], filename=strategy.task.target_module,
                         required_exports=strategy.task.exports)
        except AutoctlError as exc:
            raise ConformanceError("check_templates_render",
                                   f"the offline module breaks the generation policy: {exc}") from None


STRATEGY_CHECKS: tuple[Callable, ...] = (
    check_is_a_strategy, check_task, check_result_model, check_generated_or_hand_written,
    check_validate_rejects_bad_input, check_with_budget, check_fits_the_defaults, check_templates_render,
)


def check_strategy(strategy, *, plant=None, checks: Sequence[Callable] = STRATEGY_CHECKS) -> list[str]:
    """Run every strategy check (module docstring); the names of those that passed, in order.

    Raises:
        ConformanceError: the first broken contract, named by its check.
    """
    for check in checks:
        check(strategy, plant)
    return [check.__name__ for check in checks]


# ----------------------------------------------------------------------------- backends
CONFORMANCE_MODULE = "ANSWER = {{ answer }}\n"


def conformance_request():
    """The one small request the backend checks send (an offline template for a template backend)."""
    from .backends.base import GenerationRequest

    return GenerationRequest(
        task_name="conformance", system_prompt="You write small Python modules.",
        user_prompt="Return exactly this Python module and nothing else:\nANSWER = 42\n", max_output_tokens=64,
        attempt=1, context={"offline_template": CONFORMANCE_MODULE, "task_values": {"answer": 42}})


def check_is_a_backend(backend, request=None) -> None:
    """It is an :class:`autoctl.Backend` with a non-empty ``name`` (its identity in cache keys)."""
    from .backends.base import Backend

    _require(isinstance(backend, Backend), "check_is_a_backend",
             f"got {type(backend).__name__}; subclass autoctl.backends.Backend.")
    name = getattr(backend, "name", None)
    _require(isinstance(name, str) and name.strip() != "", "check_is_a_backend",
             f"name is {name!r}; set a stable, non-empty name (it is part of the artifact cache key).")


def check_preflight(backend, request=None) -> None:
    """``preflight()`` returns None or raises UserInputError naming the setting (nothing else)."""
    try:
        result = backend.preflight()
    except UserInputError:
        return
    except Exception as exc:  # noqa: BLE001
        raise ConformanceError("check_preflight", f"preflight() raised {type(exc).__name__}: {exc}; raise "
                               "UserInputError naming the setting.") from None
    _require(result is None, "check_preflight", f"preflight() returned {result!r}; return None.")


def _answer(backend, request):
    from .errors import BackendError

    try:
        return backend.generate(request)
    except BackendError as exc:
        raise ConformanceError("check_generate_answers", f"generate() raised BackendError on the conformance "
                               f"request: {exc}") from None
    except Exception as exc:  # noqa: BLE001
        raise ConformanceError("check_generate_answers", f"generate() raised {type(exc).__name__}: {exc}; a "
                               "backend raises BackendError when it cannot answer.") from None


def check_generate_answers(backend, request=None) -> None:
    """``generate(request)`` returns a GenerationResponse whose ``backend`` is this backend's name,
    and leaves the request as it was."""
    from .backends.base import GenerationResponse

    request = request or conformance_request()
    before = (request.user_prompt, dict(request.context))
    response = _answer(backend, request)
    _require(isinstance(response, GenerationResponse), "check_generate_answers",
             f"generate() returned {type(response).__name__}; return a GenerationResponse.")
    _require(response.backend == backend.name, "check_generate_answers",
             f"response.backend is {response.backend!r}, the backend's name is {backend.name!r}.")
    _require((request.user_prompt, dict(request.context)) == before, "check_generate_answers",
             "generate() changed the request.")


def check_usage_is_consistent(backend, request=None) -> None:
    """The answer's usage is a TokenUsage whose total is the sum of its known parts."""
    from .backends.base import TokenUsage

    usage = _answer(backend, request or conformance_request()).usage
    _require(isinstance(usage, TokenUsage), "check_usage_is_consistent",
             f"usage is {type(usage).__name__}; return a TokenUsage (None fields where unknown).")
    if None not in (usage.prompt_tokens, usage.completion_tokens, usage.total_tokens):
        _require(usage.total_tokens == usage.prompt_tokens + usage.completion_tokens, "check_usage_is_consistent",
                 f"total_tokens {usage.total_tokens} != prompt {usage.prompt_tokens} + completion "
                 f"{usage.completion_tokens}.")


BACKEND_CHECKS: tuple[Callable, ...] = (check_is_a_backend, check_preflight, check_generate_answers,
                                        check_usage_is_consistent)


def check_backend(backend, *, request: Any = None, checks: Sequence[Callable] = BACKEND_CHECKS) -> list[str]:
    """Run every backend check (module docstring); the names of those that passed, in order.

    ``request`` replaces :func:`conformance_request` (the backend answers it twice).

    Raises:
        ConformanceError: the first broken contract, named by its check.
    """
    for check in checks:
        check(backend, request)
    return [check.__name__ for check in checks]
