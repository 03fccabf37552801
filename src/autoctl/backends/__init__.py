"""Backends: where generated modules come from (an LLM via LiteLLM, offline templates, a script).

Everything here is light to import; provider modules (and LiteLLM) load only when a backend that
needs them is resolved or used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .base import Backend, GenerationRequest, GenerationResponse, TokenUsage
from .network import block_network, install_guard, uninstall_guard
from .registry import resolve_backend
from .scripted import ScriptedBackend
from ..errors import BackendAuthenticationError, BackendError, BackendResponseError

# The backend errors are re-exported here because a backend's author and caller meet them here.

if TYPE_CHECKING:
    from .litellm_backend import LiteLLMBackend

__all__ = [
    "Backend",
    "BackendAuthenticationError",
    "BackendError",
    "BackendResponseError",
    "GenerationRequest",
    "GenerationResponse",
    "LiteLLMBackend",
    "ScriptedBackend",
    "TokenUsage",
    "block_network",
    "install_guard",
    "resolve_backend",
    "uninstall_guard",
]


def __getattr__(name: str) -> Any:
    # LiteLLMBackend's module is itself light (LiteLLM loads on first request), but keeping it
    # lazy here means `import autoctl.backends` touches no provider module at all.
    if name == "LiteLLMBackend":
        from .litellm_backend import LiteLLMBackend

        return LiteLLMBackend
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
