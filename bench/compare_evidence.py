"""Compare two run folders' evidence bit for bit, ignoring what may legitimately differ.

    .venv/bin/python bench/compare_evidence.py BEFORE_RUN_DIR AFTER_RUN_DIR [--ignore-generated-text]
        [--upgrade-controller-spec]

What may differ is :mod:`autoctl.evidence.comparison`'s, the one definition the campaign check
uses too. Ignored always: timestamps, wall-clock durations, file paths, and the evaluation log's
``chain`` (each line's hash covers its record's wall time). With ``--ignore-generated-text`` also
the generated modules' text and everything hashed from it or from the prompts (module and prompt
hashes, the configuration hash, response texts, template and prompt versions): use it across a
change that rewords prompts or templates on purpose; every number (pairing evidence, controller spec,
scenario, every evaluation's θ and J, the comparison) must still be identical. Floats are compared
exactly (bit for bit, types too). Exit status 0 when identical, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from autoctl.evidence.comparison import TIMING_SUFFIX, comparable, differences, dropped_keys


def load(run_dir: Path, *, generated_text: bool = False) -> dict:
    """A run folder's evidence and evaluation log, without what may differ between two runs of one
    design (:mod:`autoctl.evidence.comparison`)."""
    evidence = json.loads((run_dir / "evidence.json").read_text())
    evaluations = [json.loads(line) for line in (run_dir / "evaluations.jsonl").read_text().splitlines() if line]
    return comparable({"evidence": evidence, "evaluations.jsonl": evaluations}, generated_text=generated_text)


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
    ignored = sorted(dropped_keys(generated_text=args.ignore_generated_text)) + [f"*{TIMING_SUFFIX}"]
    before = load(args.before, generated_text=args.ignore_generated_text)
    after = load(args.after, generated_text=args.ignore_generated_text)
    if args.upgrade_controller_spec:
        from autoctl.controller.spec import ControllerSpec

        for side in (before, after):
            raw = side["evidence"].get("controller_spec")
            if raw is not None:
                side["evidence"]["controller_spec"] = ControllerSpec.model_validate(raw).model_dump(mode="json")
    diffs = differences(before, after, names=("before", "after"))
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
    print(f"identical: evidence.json and {n_eval} evaluations (ignored keys: {', '.join(ignored)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
