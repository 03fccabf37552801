"""What may legitimately differ between two runs of one design, defined once.

Two runs of the same design (twice in a row; serially and on a campaign worker; uninterrupted and
resumed after a kill) must give the same evidence: the same generated modules, pairing,
controller spec, scenario, configuration, every evaluation's θ and J, and the same comparison.
What may differ, and is dropped before comparing:

* **timings**: every ``*_time_s`` field and ``created_utc``;
* **locations**: the run folder's paths (``source_path``, ``module_path``, ``modules``);
* **timed hashes**: the evaluation log's ``chain`` (each line's hash covers its record, wall time
  included, so two runs' chains differ whenever their times do);
* **run history**, across a resume only (``across_resume=True``): whether an artifact came from the
  cache (``cached``), how many evaluations a run resumed from (``resumed_from``), the notices of a
  log it repaired (``log_notices``), and the attempt list, reduced to its successful attempts'
  ``(task, response hash)``: a resumed run replays from its own cache what the first run generated;
* **generated text**, on request only (``generated_text=True``, across a change that rewords prompts
  or templates on purpose): the generated modules' text and everything hashed from it or from the
  prompts. Every number must still be identical.

Used by the campaign's serial-against-distributed check (:mod:`autoctl.campaign.compare`), the
evidence comparison of a refactor (``bench/compare_evidence.py``) and the fault-injection bench.
Comparison is exact: floats bit for bit, and ``1`` is not ``1.0``.
"""

from __future__ import annotations

from typing import Any

TIMINGS = frozenset({"created_utc"})  # and every key ending in TIMING_SUFFIX
TIMING_SUFFIX = "_time_s"
LOCATIONS = frozenset({"source_path", "module_path", "modules"})
TIMED_HASHES = frozenset({"chain"})
RUN_HISTORY = frozenset({"cached", "resumed_from", "log_notices"})
GENERATED_TEXT = frozenset({"module_hashes", "configuration_sha256", "response_text", "response_sha256",
                            "prompt_sha256", "task_prompt_sha256", "templates_sha256", "version", "model"})


def dropped_keys(*, across_resume: bool = False, generated_text: bool = False) -> frozenset[str]:
    """The keys :func:`comparable` drops (besides every ``*_time_s``)."""
    return (TIMINGS | LOCATIONS | TIMED_HASHES | (RUN_HISTORY if across_resume else frozenset())
            | (GENERATED_TEXT if generated_text else frozenset()))


def comparable(tree: Any, *, across_resume: bool = False, generated_text: bool = False) -> Any:
    """``tree`` (parsed evidence JSON, an evaluation log, or a dict of both) without what may differ
    (see the module docstring)."""
    dropped = dropped_keys(across_resume=across_resume, generated_text=generated_text)

    def strip(node: Any) -> Any:
        if isinstance(node, dict):
            out = {}
            for key, value in node.items():
                if key in dropped or key.endswith(TIMING_SUFFIX):
                    continue
                if key == "generation_attempts" and across_resume and isinstance(value, list):
                    value = [[a.get("task"), a.get("response_sha256")] for a in value
                             if isinstance(a, dict) and a.get("ok")]
                out[key] = strip(value)
            return out
        if isinstance(node, (list, tuple)):
            return [strip(v) for v in node]
        return node

    return strip(tree)


def differences(a: Any, b: Any, *, limit: int | None = None, names: tuple[str, str] = ("a", "b")) -> list[str]:
    """Dotted paths where ``a`` and ``b`` differ, exactly (floats bit for bit, types too); a key in one
    only is ``"<path>: only in <name>"``. At most ``limit`` (None: all)."""
    found: list[str] = []

    def walk(x: Any, y: Any, path: str) -> None:
        if limit is not None and len(found) >= limit:
            return
        if isinstance(x, dict) and isinstance(y, dict):
            for key in sorted(set(x) | set(y)):
                where = f"{path}.{key}" if path else str(key)
                if key not in x or key not in y:
                    found.append(f"{where}: only in {names[1] if key not in x else names[0]}")
                else:
                    walk(x[key], y[key], where)
        elif isinstance(x, list) and isinstance(y, list):
            if len(x) != len(y):
                found.append(f"{path}: length {len(x)} != {len(y)}")
                return
            for i, (u, v) in enumerate(zip(x, y)):
                walk(u, v, f"{path}[{i}]")
        elif not (x == y and type(x) is type(y)):
            found.append(f"{path}: {str(x)[:80]} != {str(y)[:80]}")

    walk(a, b, "")
    return found[:limit] if limit is not None else found
