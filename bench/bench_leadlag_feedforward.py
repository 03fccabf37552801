"""Lead-lag versus static feedforward on a measured disturbance faster than the MV (issue 15).

The plant (written to a temporary folder): ``y = x_u + x_d`` with ``x_u`` lagging the MV ``u``
(time constant TAU_U) and ``x_d`` lagging the measured disturbance ``w`` (TAU_D = TAU_U / 5), unit
gains, everything nominal-centered with span 1. The ideal feedforward ``-G_d / G_u`` is
``-(TAU_U s + 1) / (TAU_D s + 1)``: a static inversion (``u_ff = u_nom - (w - w_nom)``) arrives late.

Two pairs of designs through ``autoctl.design`` with the template backend (same budget and seed):

* the paper preset with a hand-written controller spec each (same pairing, scenario and initial PI
  gains): PI + the static rule, and the ``pi_leadlag`` law (controller/laws/pi_leadlag.py) with
  ``T_lead = TAU_U``, ``T_lag = TAU_D`` and its gain ``Kff`` tuned with the PI gains;
* the ``auto`` preset with the template's own controller spec: its choice
  (``ControllerSpecStrategy(feedforward="auto")``: the lead-lag, from the linearization's time
  constants, analysis/feedforward.py) against the static rule it would otherwise write
  (``feedforward="static"``).

    PYTHONPATH=src .venv/bin/python bench/bench_leadlag_feedforward.py [--budget 20] [--out DIR]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import autoctl
from autoctl.strategies import ControllerSpecStrategy

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from support.plants import write_fast_disturbance  # noqa: E402

TAU_U, TAU_D = 5.0, 1.0
PI = [{"name": "Kp_y", "loop": 0, "kind": "kp", "initial": 1.0, "lower": 0.01, "upper": 100.0},
      {"name": "Ki_y", "loop": 0, "kind": "ki", "initial": 0.3, "lower": 0.003, "upper": 30.0}]


class StaticFeedforward(ControllerSpecStrategy):
    """PI plus the steady-state inversion of the disturbance (the template's kind of feedforward)."""

    def run(self, ctx, pairing):
        return {"loops": [{"cv": "y", "mv": "u", "sign": 1, "structure": "pi"}], "parameters": PI,
                "feedforward": [{"mv": "u", "expression": "u_nom - (w - w_nom)", "coordinates": "physical"}],
                "rationale": "PI with static feedforward"}


class LeadLagFeedforward(ControllerSpecStrategy):
    """PI plus the lead-lag law's dynamic inversion ``-(TAU_U s + 1) / (TAU_D s + 1)``."""

    def run(self, ctx, pairing):
        loop = {"cv": "y", "mv": "u", "sign": 1, "structure": "pi_leadlag", "disturbance": "w",
                "feedforward_sign": -1, "lead_time_s": TAU_U, "lag_time_s": TAU_D}
        kff = {"name": "Kff_y", "loop": 0, "kind": "kff", "initial": 1.0, "lower": 0.01, "upper": 100.0}
        return {"loops": [loop], "parameters": PI + [kff], "rationale": "PI with lead-lag feedforward"}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=20)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="leadlag_"))
    out.mkdir(parents=True, exist_ok=True)
    model = write_fast_disturbance(out, TAU_U, TAU_D)
    rows = []
    designs = (("paper, hand-written: static", "paper", StaticFeedforward()),
               ("paper, hand-written: lead-lag", "paper", LeadLagFeedforward()),
               ("auto, template: static forced", "auto", ControllerSpecStrategy(feedforward="static")),
               ("auto, template: its choice", "auto", ControllerSpecStrategy()))
    for k, (label, preset, strategy) in enumerate(designs):
        options = {"dt_control_s": 0.1} if preset == "paper" else {}
        result = autoctl.design(model, backend="template", out_dir=out / f"design{k}", preset=preset,
                                strategies=[strategy], budget=args.budget, seed=0, **options)
        comparison, tuning = result.evidence.comparison, result.evidence.tuning
        rows.append((label, result.controller_spec.structures[0], comparison.baseline.metrics["objective"],
                     comparison.optimized.metrics["objective"], len(tuning.evaluations)))
    print("| design | structure | J initial | J best | evaluations |")
    print("|---|---|---|---|---|")
    for label, structure, j0, j1, n in rows:
        print(f"| {label} | {structure} | {j0:.4g} | {j1:.4g} | {n} |")
    print(f"\nrun folders: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
