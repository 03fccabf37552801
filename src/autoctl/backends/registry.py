"""Turn a backend spec string (``"template"``, ``"litellm:openai/gpt-4o-mini"``) into a backend.

Providers are named by ``"module:Class"`` strings and imported only when asked for, so importing
this registry (or :mod:`autoctl`) never pulls in LiteLLM or any other provider's dependencies.
"""

from __future__ import annotations

import importlib
import inspect
from typing import Any

from .base import Backend
from ..errors import BackendError, BackendUnavailable, UserInputError

__all__ = ["ACCEPTED_FORMS", "resolve_backend"]

ACCEPTED_FORMS = (
    "a Backend instance",
    "'template' (offline, deterministic)",
    "'litellm:<provider>/<model>', e.g. 'litellm:openai/gpt-4o-mini' or 'litellm:ollama/llama3'",
)
"""Human-readable list of what :func:`resolve_backend` accepts, used in its error messages."""

# Lazy "module:attribute" paths; nothing here is imported until a spec names it.
_PROVIDERS = {
    "template": "autoctl.backends.template:TemplateBackend",
    "litellm": "autoctl.backends.litellm_backend:LiteLLMBackend",
}

# Third-party import names mapped to what the user should install.
_PIP_NAMES = {"litellm": "litellm", "jinja2": "jinja2", "yaml": "pyyaml"}


def _reject(spec: object, problem: str | None = None) -> UserInputError:
    return UserInputError(
        "backend",
        problem or f"unknown backend {spec!r}.",
        "use " + "; or ".join(ACCEPTED_FORMS) + ".",
    )


def _load_provider(kind: str) -> type[Backend]:
    """Import the class registered for ``kind``, turning import failures into clear errors."""
    module_name, _, attribute = _PROVIDERS[kind].partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        missing = (exc.name or "").split(".")[0]
        if missing and missing != "autoctl":
            package = _PIP_NAMES.get(missing, missing)
            raise BackendUnavailable(
                f"the {kind!r} backend needs the optional package {missing!r}, which is not installed: "
                f"pip install {package}"
            ) from exc
        raise BackendError(
            f"the {kind!r} backend could not be loaded: module {module_name} is missing ({exc}). "
            "This autoctl installation is incomplete."
        ) from exc
    except ImportError as exc:
        raise BackendError(f"the {kind!r} backend could not be loaded from {module_name}: {exc}") from exc
    cls = getattr(module, attribute, None)
    if not (isinstance(cls, type) and issubclass(cls, Backend)):
        raise BackendError(f"the {kind!r} backend could not be loaded: {module_name} defines no Backend {attribute}.")
    return cls


def _construct(kind: str, cls: type[Backend], args: tuple[Any, ...], options: dict[str, Any]) -> Backend:
    # Bind first so a misspelt option is the user's error, while a TypeError raised inside the
    # constructor itself still surfaces as the bug it is.
    try:
        inspect.signature(cls).bind(*args, **options)
    except TypeError as exc:
        accepted = [
            name for name, parameter in inspect.signature(cls).parameters.items()
            if parameter.kind is inspect.Parameter.KEYWORD_ONLY
        ]
        raise UserInputError(
            "backend options",
            f"{exc} (for the {kind!r} backend).",
            f"accepted options: {', '.join(accepted) or 'none'}.",
        ) from None
    return cls(*args, **options)


def resolve_backend(spec: str | Backend, **options: Any) -> Backend:
    """Return the backend that ``spec`` names.

    Args:
        spec: a :class:`Backend` instance (returned as is), ``"template"``, or
            ``"litellm:<provider>/<model>"``.
        **options: keyword arguments for the backend's constructor, e.g. ``api_base=...``,
            ``timeout_s=...`` for LiteLLM. Not allowed together with a Backend instance.

    Raises:
        UserInputError: (``field="backend"``) the spec is not one of the accepted forms, or
            options were given that the backend does not take.
        BackendUnavailable: the backend's optional dependency is not installed.
        BackendError: the backend's module cannot be loaded for another reason.

    Example:
        >>> from autoctl.backends import ScriptedBackend, resolve_backend
        >>> backend = ScriptedBackend(["x = 1"])
        >>> resolve_backend(backend) is backend
        True
    """
    if isinstance(spec, Backend):
        if options:
            raise UserInputError(
                "backend",
                f"options {sorted(options)} were given with an already-built backend object {spec!r}.",
                "pass them to the backend's constructor instead, or pass a spec string.",
            )
        return spec
    if not isinstance(spec, str):
        raise _reject(spec, f"must be a spec string or a Backend instance, got {type(spec).__name__}.")

    text = spec.strip()
    kind, colon, rest = text.partition(":")
    kind = kind.lower()
    if kind == "template" and not colon:
        return _construct(kind, _load_provider(kind), (), options)
    if kind == "litellm" and colon:
        model = rest.strip()
        provider, slash, name = model.partition("/")
        if not (slash and provider.strip() and name.strip()):
            raise _reject(spec, f"{spec!r} does not name a model as '<provider>/<model>'.")
        return _construct(kind, _load_provider(kind), (model,), options)
    raise _reject(spec)
