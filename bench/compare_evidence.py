"""Compare two run folders' evidence bit for bit, ignoring what may legitimately differ.

    .venv/bin/python bench/compare_evidence.py BEFORE_RUN_DIR AFTER_RUN_DIR [--ignore-generated-text]
        [--upgrade-controller-spec]

Ignored always: timestamps, wall-clock durations, file paths, and the evaluation log's ``chain`` (each
line's hash covers its record's wall time, so two runs' chains differ whenever their times do). With ``--ignore-generated-text`` also
the generated modules' text and everything hashed from it or from the prompts (module and prompt
hashes, the configuration hash, response texts, template and prompt versions): use it across a
change that rewords prompts or templates on purpose; every number (pairing evidence, controller spec,
scenario, every evaluation's θ and J, the comparison) must still be identical. Floats are compared
exactly (``==`` on the parsed JSON, so bit for bit). Exit status 0 when identical, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

TIME_KEYS = {"created_utc", "wall_time_s", "generation_time_s", "validation_time_s", "surrogate_fit_time_s",
             "tuning_wall_time_s", "sandbox_startup_time_s", "sandbox_job_time_s"}
PATH_KEYS = {"source_path", "module_path", "modules"}
TIMED_HASH_KEYS = {"chain"}  # the resume log's sha256 chain: over the configuration hash and each timed record
GENERATED_TEXT_KEYS = {"module_hashes", "configuration_sha256", "response_text", "response_sha256", "prompt_sha256",
                       "task_prompt_sha256", "templates_sha256", "version", "model"}


def _clean(value, ignored: set[str]):
    if isinstance(value, dict):
        return {k: _clean(v, ignored) for k, v in value.items() if k not in ignored}
    if isinstance(value, list):
        return [_clean(v, ignored) for v in value]
    return value


def differences(a, b, path: str = "") -> list[str]:
    """Human-readable paths where ``a`` and ``b`` differ (exact equality, floats included)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b)):
            if key not in a or key not in b:
                out.append(f"{path}.{key}: only in {'after' if key not in a else 'before'}")
            else:
                out += differences(a[key], b[key], f"{path}.{key}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, f"{path}[{i}]")]
    return [] if a == b and type(a) is type(b) else [f"{path}: {a!r} != {b!r}"]


def load(run_dir: Path, ignored: set[str]) -> dict:
    evidence = json.loads((run_dir / "evidence.json").read_text())
    evaluations = [json.loads(line) for line in (run_dir / "evaluations.jsonl").read_text().splitlines() if line]
    return _clean({"evidence": evidence, "evaluations.jsonl": evaluations}, ignored)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--ignore-generated-text", action="store_true")
    parser.add_argument("--allow-added", action="store_true",
                        help="accept fields only the after run has (a schema addition), listing them")
    parser.add_argument("--upgrade-controller-spec", action="store_true",
                        help="read both controller specs through ControllerSpec (an older schema is upgraded: "
                             "compare across a spec schema change by content)")
    parser.add_argument("--show", type=int, default=20, help="differences to print")
    args = parser.parse_args(argv)
    ignored = TIME_KEYS | PATH_KEYS | TIMED_HASH_KEYS | (GENERATED_TEXT_KEYS if args.ignore_generated_text else set())
    before, after = load(args.before, ignored), load(args.after, ignored)
    if args.upgrade_controller_spec:
        from autoctl.controller.spec import ControllerSpec

        for side in (before, after):
            raw = side["evidence"].get("controller_spec")
            if raw is not None:
                side["evidence"]["controller_spec"] = ControllerSpec.model_validate(raw).model_dump(mode="json")
    diffs = differences(before, after)
    if args.allow_added:
        added = [d for d in diffs if d.endswith(": only in after")]
        diffs = [d for d in diffs if d not in added]
        if added:
            print("added in after (accepted): " + ", ".join(d.split(":")[0] for d in added))
    n_eval = len(after["evaluations.jsonl"])
    if diffs:
        print(f"{len(diffs)} difference(s):")
        print("\n".join(diffs[: args.show]))
        return 1
    print(f"identical: evidence.json and {n_eval} evaluations (ignored keys: {', '.join(sorted(ignored))})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
