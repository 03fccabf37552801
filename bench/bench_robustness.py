"""Tuning past the local box, and what the margins say about the result.

For each example plant, three designs on the identical generated scenario (paper preset gains,
so the J values of one plant are comparable with each other, not across plants):

* ``fixed box``: the paper's local box and schedule (the paper preset's default);
* ``trust region``: the same budget, the box re-centred/expanded when the best gains lie on a face;
* ``trust region + margins``: as above, with candidates below PM 30 deg / GM 2 / Ms 2 penalized.

Reported per design: J0 -> J*, box moves, gains on a face of the final box, the best controller's
smallest PM / GM and largest Ms (sampled loop, other loops closed) and verdict, CVs whose MAE
grew, and wall time.

    .venv/bin/python bench/bench_robustness.py [--seeds 0 1 2] [--out /tmp/bench_robustness]
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import autoctl

REPO = Path(__file__).resolve().parents[1]
PLANTS = {
    "gas_preheater": REPO / "examples" / "gas_preheater" / "gas_preheater_model.py",
    "quadruple_tank": REPO / "examples" / "quadruple_tank" / "quadruple_tank_model.py",
}
SETTINGS = {
    "fixed box": {"trust_region": False, "penalize_fragile": False},
    "trust region": {"trust_region": True, "penalize_fragile": False},
    "trust region + margins": {"trust_region": True, "penalize_fragile": True},
}


def _fmt(value: float, digits: int = 3) -> str:
    return "∞" if not math.isfinite(value) else f"{value:.{digits}g}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    root = args.out or Path(tempfile.mkdtemp(prefix="bench_robustness_"))
    rows = []
    for plant, path in PLANTS.items():
        for label, options in SETTINGS.items():
            for seed in args.seeds:
                t0 = time.perf_counter()
                res = autoctl.design(path, backend="template", out_dir=root / f"{plant}-{label.replace(' ', '_')}-{seed}",
                                     cache_dir=root / "cache", preset="paper", seed=seed, **options)
                wall = time.perf_counter() - t0
                best = res.robustness["optimized"]
                tuning = res.evidence.tuning
                rows.append((plant, label, seed, res.baseline_metrics.objective, res.best_metrics.objective,
                             res.improvement_percent, len(tuning.box_history) - 1,
                             sum(not i for i in tuning.best_interior), len(tuning.best_interior),
                             best.min_phase_margin_deg, best.min_gain_margin, best.max_sensitivity_peak,
                             "met" if best.meets_requirements else ("unstable" if not best.stable else "below"),
                             ", ".join(res.worse_cvs) or "none",
                             sum(e.failed for e in tuning.evaluations), wall))
                print(f"{plant} / {label} / seed {seed}: J {rows[-1][3]:.4e} -> {rows[-1][4]:.4e} "
                      f"({rows[-1][5]:+.2f} %), {rows[-1][6]} moves, margins {rows[-1][12]}, {wall:.1f} s", flush=True)
    print()
    print("| plant | setting | seed | J0 | J* | change | box moves | gains on a face | best: min PM (deg) | "
          "min GM | max Ms | margins | worse CVs | penalized/failed evals | wall time |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.4e} | {r[4]:.4e} | {r[5]:+.2f} % | {r[6]} | {r[7]}/{r[8]} | "
              f"{_fmt(r[9])} | {_fmt(r[10])} | {_fmt(r[11])} | {r[12]} | {r[13]} | {r[14]} | {r[15]:.1f} s |")


if __name__ == "__main__":
    main()
