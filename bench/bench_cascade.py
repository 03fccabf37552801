"""Cascade control against a single PI loop on the jacketed reactor (issue 15, item 4).

The plant (``examples/jacketed_reactor``): the reactor temperature, the coolant flow as its only MV, the
jacket temperature measured but not controlled (a monitored CV: the secondary measurement), the coolant
inlet temperature an *unmeasured* disturbance (it enters the jacket) and the feed temperature a measured
one (it enters the reactor). Two designs through ``autoctl.design`` with the template backend and the
default (``auto``) preset, same budget, seeds and scenario:

* ``single PI``: ``ControllerSpecStrategy(cascade="off")``: T_reactor <- F_j, PI, static feedforward
  from the feed temperature;
* ``cascade``: the default strategy, whose rule (:mod:`autoctl.analysis.cascade`) closes an inner PI on
  the jacket temperature under the reactor temperature's PI (the feedforward on F_j, and the inner
  set-point moved with it).

The scenario (the same for both, so J compares): the reactor temperature's set-point +0.5 K (0.1
normalized) and back, the coolant inlet temperature +4 K (0.1) and back, the feed temperature +4 K and
back, 120 min each. Reported per design and seed: J initial and best, and with the best gains the IAE
(normalized x min) of the set-point segments, of the coolant segments and of the feed segments.

    PYTHONPATH=src .venv/bin/python bench/bench_cascade.py [--budget 55] [--seeds 0 1 2] [--out DIR]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import autoctl
from autoctl.strategies import ControllerSpecStrategy
from fixed_scenario import FixedScenario

MODEL = Path(__file__).resolve().parents[1] / "examples" / "jacketed_reactor" / "jacketed_reactor_model.py"
#: The single-PI design's own scenario measures T_reactor's settling time as 40.2 min and makes its
#: blocks 3x that (120.6 min); these blocks are as long.
SETTLING_MIN = 40.2
BLOCK_MIN = 120.0



def scenario() -> dict:
    """Nominals: T_reactor 0.5 (nominal-centered), T_j0 0.5 and T_0 0.5 (minmax over 280..320, 330..370 K)."""
    moves = [("setpoint", "T_reactor", 0.6), ("setpoint", "T_reactor", 0.5),
             ("disturbance", "T_j0", 0.6), ("disturbance", "T_j0", 0.5),
             ("disturbance", "T_0", 0.6), ("disturbance", "T_0", 0.5)]
    events, segments = [], []
    for k, (signal, channel, value) in enumerate(moves):
        start = k * BLOCK_MIN
        events.append({"time_s": start, "signal": signal, "channel": channel, "value_n": value})
        segments.append({"label": f"{channel} {value - 0.5:+.1f}", "start_s": start, "end_s": start + BLOCK_MIN,
                         "channel": channel, "offset_n": round(value - 0.5, 12) if signal == "setpoint" else 0.0})
    return {"name": "jacketed_reactor_bench", "duration_s": len(moves) * BLOCK_MIN, "events": events,
            "segments": segments, "t_block_s": BLOCK_MIN, "settling_times_s": {"T_reactor": SETTLING_MIN},
            "rationale": "set-point, unmeasured coolant-temperature and measured feed-temperature steps"}


def _row(label: str, seed: int, result, seconds: float) -> dict:
    comparison = result.evidence.comparison
    best = result.best
    dt = result.engine.settings.dt_control_s
    error = np.abs(best.r_n[:, 0] - best.y_n[:, 0])

    def iae(first_block: int) -> float:
        k0, k1 = int(round(first_block * BLOCK_MIN / dt)), int(round((first_block + 2) * BLOCK_MIN / dt))
        return float(np.sum(error[k0:k1]) * dt)

    return {"design": label, "seed": seed, "structure": result.controller_spec.structures[0],
            "j0": comparison.baseline.metrics["objective"], "j": comparison.optimized.metrics["objective"],
            "iae_sp": iae(0), "iae_coolant": iae(2), "iae_feed": iae(4),
            "n": len(result.evidence.tuning.evaluations), "seconds": seconds}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=55)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="cascade_"))
    out.mkdir(parents=True, exist_ok=True)
    print(f"load average {os.getloadavg()[0]:.2f}, budget {args.budget}, seeds {args.seeds}\n")
    fixed = FixedScenario(scenario())
    rows = []
    for seed in args.seeds:
        for label, choice in (("single PI", "off"), ("cascade", "auto")):
            t0 = time.perf_counter()
            result = autoctl.design(MODEL, backend="template", out_dir=out / f"{label.replace(' ', '_')}_{seed}",
                                    budget=args.budget, seed=seed, resume=False,
                                    strategies=[ControllerSpecStrategy(cascade=choice), fixed])
            rows.append(_row(label, seed, result, time.perf_counter() - t0))
    print("| design | seed | structure | J initial | J best | J best / single PI | IAE set-point | IAE coolant "
          "(unmeasured) | IAE feed (measured) | evaluations | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ref = next(x for x in rows if x["seed"] == r["seed"] and x["design"] == "single PI")["j"]
        print(f"| {r['design']} | {r['seed']} | {r['structure']} | {r['j0']:.4g} | {r['j']:.4g} | {r['j'] / ref:.2f} | "
              f"{r['iae_sp']:.4g} | {r['iae_coolant']:.4g} | {r['iae_feed']:.4g} | {r['n']} | {r['seconds']:.0f} |")
    for label in ("single PI", "cascade"):
        js = [r["j"] for r in rows if r["design"] == label]
        print(f"\n{label}: J best median {np.median(js):.4g} over seeds {args.seeds}", end="")
    print(f"\n\nrun folders: {out}; load average after {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
