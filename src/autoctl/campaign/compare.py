"""Compare two designs' evidence, ignoring what legitimately differs between two runs of one design.

Two runs of the same design (serially and on a worker; uninterrupted and resumed after a killed
worker) must give the same evidence: the same generated modules, pairing, controller spec,
scenario, configuration, every evaluation's θ and J, and the same comparison. What may differ,
and is dropped before comparing:

* timings: every ``*_time_s`` field and ``created_utc``;
* locations: the run folder's paths (``source_path``, ``module_path``, ``modules``);
* run history: whether an artifact came from the cache (``cached``, the attempt number 0 of a cache
  replay), how many evaluations a run resumed from (``resumed_from``), and the attempt list itself,
  reduced to its successful attempts' (task, response hash) -- a resumed run replays from its own
  cache what the first run generated.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

_DROPPED_KEYS = {"created_utc", "source_path", "module_path", "modules", "cached", "resumed_from"}


def comparable_evidence(evidence: Any) -> dict[str, Any]:
    """The evidence as a dict with timings, paths and run history removed (see the module docstring)."""
    raw = _as_dict(evidence)
    raw = dict(raw)
    raw["generation_attempts"] = [(a["task"], a.get("response_sha256")) for a in raw.get("generation_attempts", [])
                                  if a.get("ok")]
    # The configuration hash covers the plant file's path only through the file's hash; keep it.
    return _strip(raw)


def _as_dict(evidence: Any) -> dict[str, Any]:
    if isinstance(evidence, (str, Path)):
        path = Path(evidence)
        path = path / "evidence.json" if path.is_dir() else path
        return json.loads(path.read_text(encoding="utf-8"))
    if hasattr(evidence, "model_dump"):
        return evidence.model_dump(mode="json")
    return dict(evidence)


def _strip(tree: Any) -> Any:
    if isinstance(tree, dict):
        return {k: _strip(v) for k, v in tree.items() if k not in _DROPPED_KEYS and not k.endswith("_time_s")}
    if isinstance(tree, (list, tuple)):
        return [_strip(v) for v in tree]
    return tree


def evidence_differences(a: Any, b: Any, limit: int = 5) -> list[str]:
    """Dotted paths where two evidence records differ after :func:`comparable_evidence` (empty: equal)."""
    found: list[str] = []

    def walk(x, y, path):
        if len(found) >= limit:
            return
        if isinstance(x, dict) and isinstance(y, dict):
            for key in sorted(set(x) | set(y)):
                walk(x.get(key, "<missing>"), y.get(key, "<missing>"), f"{path}.{key}" if path else key)
        elif isinstance(x, list) and isinstance(y, list) and len(x) == len(y):
            for i, (u, v) in enumerate(zip(x, y)):
                walk(u, v, f"{path}[{i}]")
        elif x != y:
            found.append(f"{path}: {str(x)[:80]} != {str(y)[:80]}")

    walk(comparable_evidence(a), comparable_evidence(b), "")
    return found
