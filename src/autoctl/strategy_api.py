"""The API that generated strategy modules may call (imported inside the sandbox).

Placeholder: the lead engineer fills this in with the plant-analysis tools (held-step responses,
steady-state gains, RGA, closed-loop step probes, settling times). ``make_context`` turns the JSON
context spec sent to the sandbox worker into the object passed as the first argument of a strategy's
entry function.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, Mapping


def make_context(spec: Mapping[str, Any]) -> Any:
    """Build the strategy context from a JSON-compatible spec (placeholder)."""
    return SimpleNamespace(**dict(spec))
