"""Validation at the operating points a plant lists: the unstable CSTR example with and without them.

    PYTHONPATH=src .venv/bin/python bench/bench_operating_points.py [--repeat 2]

Each repeat designs the example twice in one process (default ``auto`` preset, template backend,
seed 0), alternating: once as written (``MODEL_METADATA.control.operating_points``: "hot feed",
"lean") and once with the points removed. Printed per design: J, the validation steps passed (and
each operating point's verdicts and settling times), the tuning stage's wall time and the design's.
The two must give the same J where no candidate fails at a point; the difference in time is the
cost of the longer validation scenario (compiled apart).
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import autoctl
from autoctl.plant import load_plant

CSTR = Path(__file__).resolve().parents[1] / "examples" / "cstr_unstable" / "cstr_model.py"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)
    listed = load_plant(CSTR)
    bare = dataclasses.replace(listed, control={k: v for k, v in listed.control.items() if k != "operating_points"})
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeat):
            for label, plant in (("without points", bare), ("with points", listed)):
                t0 = time.perf_counter()
                result = autoctl.design(plant, backend="template", out_dir=Path(tmp) / f"{rep}-{label[:4]}", seed=0)
                wall = time.perf_counter() - t0
                ev = result.evidence
                steps = ev.validation["steps"]
                stage = {s.name: s.wall_time_s for s in ev.stages}
                passed = sum(s["optimized"]["verdict"] == "passed" for s in steps)
                points = "; ".join(f"{s['channel']}: {s['initial']['verdict']} ({s['initial']['settling_time']:.3g}) / "
                                   f"{s['optimized']['verdict']} ({s['optimized']['settling_time']:.3g})"
                                   for s in steps if s["signal"] == "operating_point"
                                   and s["initial"]["settling_time"] is not None
                                   and s["optimized"]["settling_time"] is not None)
                print(f"{rep} {label:15s} J {ev.comparison.baseline.metrics['objective']:.4e} -> "
                      f"{ev.comparison.optimized.metrics['objective']:.4e}  validation {passed}/{len(steps)}  "
                      f"tuning {stage['optimize']:.2f} s  design {wall:.2f} s  {points}", flush=True)


if __name__ == "__main__":
    main()
