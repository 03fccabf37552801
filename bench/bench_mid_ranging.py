"""Mid-ranging (valve-position control) against a single loop on either MV: the trim heater (issue 15, item 4).

The plant (``examples/trim_heater``): one temperature, a fast electric trim heater with a tenth of the
duty and a slow steam valve with the range. Three designs through ``autoctl.design`` with the template
backend and the default (``auto``) preset, same budget, seed and scenario:

* ``fast MV alone``: T <- trim heater (pinned by a derived model file's ``control.pairing``),
  ``mid_ranging="off"``: fast, but the trim heater saturates where a change needs more than its range;
* ``slow MV alone``: T <- steam valve (the pairing's own choice), ``mid_ranging="off"``: the range, slowly;
* ``mid-ranging``: the default strategy, whose rule (:mod:`autoctl.analysis.mid_ranging`) moves the
  loop to the trim heater and adds the VPC on the steam valve.

The scenario (the same for all three, so J compares): T's set-point +2 K then back, then the feed
temperature -3 K then back (each beyond the trim heater's +-1.7 K), 80 min each. Reported: J initial
and best, the trim heater's position at the end of each segment (the largest distance from its
mid-range, normalized: 0.5 is a limit) and the fraction of the time it spends at a limit, with the best gains.

    PYTHONPATH=src .venv/bin/python bench/bench_mid_ranging.py [--budget 30] [--out DIR]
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

MODEL = Path(__file__).resolve().parents[1] / "examples" / "trim_heater" / "trim_heater_model.py"
BLOCK_MIN = 80.0
#: The template design's measured settling time of T (its scenario strategy, default options): the
#: blocks are 3x longer, as the generated scenario's are.
SETTLING_MIN = 26.6



def scenario() -> dict:
    """Set-point +2 K (0.2 normalized) and back, feed temperature -3 K (-0.3) and back; 80 min each."""
    moves = [("setpoint", "T_tank", 0.7, 0.2), ("setpoint", "T_tank", 0.5, 0.0),
             ("disturbance", "T_in", 0.2, -0.3), ("disturbance", "T_in", 0.5, 0.0)]
    events, segments = [], []
    for k, (signal, channel, value, offset) in enumerate(moves):
        start = k * BLOCK_MIN
        events.append({"time_s": start, "signal": signal, "channel": channel, "value_n": value})
        segments.append({"label": f"{channel} {offset:+.1f}", "start_s": start, "end_s": start + BLOCK_MIN,
                         "channel": channel, "offset_n": offset})
    return {"name": "trim_heater_bench", "duration_s": len(moves) * BLOCK_MIN, "events": events, "segments": segments,
            "t_block_s": BLOCK_MIN, "settling_times_s": {"T_tank": SETTLING_MIN}, "rationale": "set-point and feed-temperature steps beyond the trim heater's range"}


def pinned_model(out: Path) -> Path:
    """The trim heater with its loop pinned to the trim heater (``MODEL_METADATA.control.pairing``)."""
    path = out / "trim_heater_fast_model.py"
    path.write_text(MODEL.read_text() + '\nMODEL_METADATA["control"] = {"pairing": {"T_tank": "Q_trim"}}\n')
    return path


def _row(label: str, result, seconds: float) -> dict:
    comparison = result.evidence.comparison
    best = result.best
    trim = best.u_n[:, 0]
    dt = result.engine.settings.dt_control_s
    ends = [min(int(round(s.end_s / dt)), len(trim)) - 1 for s in result.scenario.segments]
    spec = result.controller_spec
    return {"design": label, "loops": ", ".join(f"{lp.cv}<-{lp.mv}" for lp in spec.loops)
            + (f" + VPC on {spec.valve_position.slow_mv}" if spec.valve_position else ""),
            "j0": comparison.baseline.metrics["objective"], "j": comparison.optimized.metrics["objective"],
            "trim_end": float(np.max(np.abs(trim[ends] - 0.5))), "at_limit": float(np.mean((trim <= 1e-9) | (trim >= 1 - 1e-9))),
            "n": len(result.evidence.tuning.evaluations), "seconds": seconds}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=30)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="mid_ranging_"))
    out.mkdir(parents=True, exist_ok=True)
    print(f"load average {os.getloadavg()[0]:.2f}, budget {args.budget}, seed 0\n")
    fixed = FixedScenario(scenario())
    designs = [("fast MV alone", pinned_model(out), "off"), ("slow MV alone", MODEL, "off"), ("mid-ranging", MODEL, "auto")]
    rows = []
    for label, model, choice in designs:
        t0 = time.perf_counter()
        result = autoctl.design(model, backend="template", out_dir=out / label.replace(" ", "_"), budget=args.budget,
                                seed=0, resume=False, strategies=[ControllerSpecStrategy(mid_ranging=choice), fixed])
        rows.append(_row(label, result, time.perf_counter() - t0))
    ref = rows[-1]["j"]
    print("| design | loops | J initial | J best | J best / mid-ranging | trim heater at segment ends, max abs(u - mid) | "
          "time at a limit | evaluations | wall s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['design']} | {r['loops']} | {r['j0']:.4g} | {r['j']:.4g} | {r['j'] / ref:.2f} | {r['trim_end']:.3f} | "
              f"{100 * r['at_limit']:.0f} % | {r['n']} | {r['seconds']:.0f} |")
    print(f"\nrun folders: {out}; load average after {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
