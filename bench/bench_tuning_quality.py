"""Tuning quality on the gas preheater's fixed scenario.

Our BO (the paper's 55-evaluation schedule) against random search and Nelder-Mead at the same
budget (median over 5 seeds), and against a reference optimum from differential evolution with
3,000 evaluations in the same box. Targets: BO within 2 % of the reference J, ahead of both baselines.

    .venv/bin/python bench/bench_tuning_quality.py [--seeds 5] [--de-evaluations 3000]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from gas_preheater_objective import make_problem  # noqa: E402

from autoctl.tuning import TuningConfig, differential_evolution_reference, nelder_mead, random_search, tune  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--de-evaluations", type=int, default=3000)
    args = ap.parse_args()
    objective, box, spec = make_problem()
    budget = 55
    J0 = float(objective(spec.theta_initial[None, :])[0])
    rows = {}
    for name, run in (
        ("BO (ours)", lambda s: tune(objective, box, TuningConfig(seed=s))),
        ("random search", lambda s: random_search(objective, box, budget, seed=s)),
        ("Nelder-Mead", lambda s: nelder_mead(objective, box, budget, seed=s)),
    ):
        values, times = [], []
        for seed in range(args.seeds):
            t0 = time.perf_counter()
            res = run(seed)
            times.append(time.perf_counter() - t0)
            values.append(float(res.best_J))
            assert len(getattr(res, "records", getattr(res, "J", []))) == budget
        rows[name] = (statistics.median(values), min(values), max(values), statistics.median(times))
        print(f"{name}: median J {rows[name][0]:.6e}", flush=True)
    t0 = time.perf_counter()
    de = differential_evolution_reference(objective, box, args.de_evaluations, seed=0)
    de_time = time.perf_counter() - t0
    ref = float(de.best_J)
    print()
    print(f"initial J = {J0:.6e}; reference (DE, {args.de_evaluations} evaluations, {de_time:.1f} s) J = {ref:.6e}")
    print(f"reference theta = {dict(zip(spec.parameter_names, map(float, de.best_theta)))}")
    print()
    print(f"| method ({budget} evaluations, {args.seeds} seeds) | median best J | min | max | vs reference | vs initial | median wall time |")
    print("|---|---|---|---|---|---|---|")
    for name, (med, lo, hi, tm) in rows.items():
        print(f"| {name} | {med:.5e} | {lo:.5e} | {hi:.5e} | {100 * (med / ref - 1):+.2f}% | "
              f"{100 * (med / J0 - 1):+.2f}% | {tm:.1f} s |")
    print(f"| DE reference ({args.de_evaluations} evaluations) | {ref:.5e} | | | 0 | {100 * (ref / J0 - 1):+.2f}% | {de_time:.1f} s |")


if __name__ == "__main__":
    main()
