"""Validation beyond the tuning scenario: designs with and without the tuner's validation penalty.

For each plant, the default ``auto`` design twice, alternating, in one process: with the validation
penalty (the default) and with ``penalize_validation_failures=False``. Per design: J and its change,
the margins of the optimized controller, both controllers' verdicts on the validation steps, how
many candidates the penalty refused, and the tuning stage's wall time (the penalty's cost is one
trajectory simulation of the validation scenario per candidate that the margin screen passed).

    PYTHONPATH=src .venv/bin/python bench/bench_validation.py
    PYTHONPATH=src .venv/bin/python bench/bench_validation.py --plants examples/gas_preheater/gas_preheater_model.py
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

DEFAULT_PLANTS = [
    "examples/plantwide/ph_buffer_model.py",
    "examples/gas_preheater/gas_preheater_model.py",
    "examples/quadruple_tank/quadruple_tank_model.py",
    "examples/wood_berry/wood_berry_model.py",
]


def run(path: str, out: Path, penalize: bool, seed: int) -> dict:
    import autoctl

    res = autoctl.design(path, "template", out_dir=out, resume=False, seed=seed, penalize_validation_failures=penalize)
    ev = res.evidence
    tuning = next(s for s in ev.stages if s.name == "optimize")
    checked = ev.validation or {"steps": []}
    verdicts = {k: ", ".join(row[k]["verdict"] for row in checked["steps"]) for k in ("initial", "optimized")}
    refused = sum(1 for r in ev.tuning.evaluations if (r.failure_reason or "").startswith("validation:"))
    rob = res.robustness.get("optimized")
    return {"J0": res.baseline_metrics.objective, "J": res.best_metrics.objective, "change": res.improvement_percent,
            "margins": "—" if rob is None else f"PM {rob.min_phase_margin_deg:.0f}, GM {rob.min_gain_margin:.3g}",
            "initial": verdicts["initial"], "optimized": verdicts["optimized"], "refused": refused,
            "tuning_s": float(tuning.wall_time_s)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", nargs="+", default=DEFAULT_PLANTS)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=1, help="designs per setting (alternating); tuning times are medians")
    args = ap.parse_args(argv)
    print("| plant | tuner penalty | J0 → J* (change) | optimized margins | validation verdicts, initial | "
          "validation verdicts, optimized | candidates refused by validation | tuning stage [s] |")
    print("|" + " --- |" * 8)
    with tempfile.TemporaryDirectory() as tmp:
        for path in args.plants:
            results: dict[bool, list[dict]] = {True: [], False: []}
            for k in range(args.repeat):
                for penalize in (True, False):
                    results[penalize].append(run(path, Path(tmp) / f"{Path(path).stem}-{penalize}-{k}", penalize,
                                                 args.seed))
            for penalize in (True, False):
                rows = results[penalize]
                r = rows[0]
                times = sorted(x["tuning_s"] for x in rows)
                print(f"| {Path(path).stem} | {'on' if penalize else 'off'} | {r['J0']:.3e} → {r['J']:.3e} "
                      f"({r['change']:+.1f} %) | {r['margins']} | {r['initial']} | {r['optimized']} | {r['refused']} | "
                      f"{times[len(times) // 2]:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
