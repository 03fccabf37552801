"""Two finished designs of one plant (e.g. ``--preset paper`` and ``--preset auto``), evaluated side by side
on common scenarios.

A J from one scenario is not comparable with a J from another: the presets build different scenarios
(segment length, settling rule), so each run's own J0 -> J* says nothing about the other's. This script
replays both runs' *final* controllers (their own controller spec and best θ) on each run's scenario,
so each row of the table compares the two controllers on one and the same scenario.

    .venv/bin/python bench/compare_presets.py RUN_A RUN_B

Prints a Markdown table: per scenario, per controller, J, MAE per CV, and the largest end-of-segment
set-point offset (% of the step).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from autoctl import load_plant
from autoctl.analysis.settling import setpoint_offsets
from autoctl.controller.spec import ControllerSpec
from autoctl.evidence.record import EvidenceRecord
from autoctl.simulation.engine import ClosedLoopEngine, EngineSettings
from autoctl.simulation.metrics import compute_metrics
from autoctl.simulation.scenario import Scenario


def _run(folder):
    ev = EvidenceRecord.read(folder)
    engine = ev.configuration["engine"]
    return {
        "label": ev.configuration["preset"],
        "spec": ControllerSpec.model_validate(ev.controller_spec),
        "scenario": Scenario.model_validate(ev.scenario),
        "theta": np.asarray(ev.tuning.best_theta, float),
        "settings": EngineSettings(dt_control_s=engine["dt_control_s"], rk4_substeps=engine["rk4_substeps"]),
        "plant": ev.plant["source_path"],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs=2)
    args = ap.parse_args(argv)
    a, b = (_run(r) for r in args.runs)
    plant = load_plant(a["plant"])
    print("| scenario (from) | T_block | controller | J | " + " | ".join(f"MAE {c.name}" for c in plant.cvs)
          + " | max end-of-segment offset [% step] |")
    print("| --- | ---: | --- | ---: |" + " ---: |" * plant.n_cvs + " ---: |")
    for sc_run in (a, b):
        sc = sc_run["scenario"]
        for ctl in (a, b):
            # The scenario's own control interval (the two runs use the same one on the gas preheater).
            engine = ClosedLoopEngine(plant, ctl["spec"], sc, sc_run["settings"])
            res = engine.simulate(ctl["theta"])
            m = compute_metrics(res)
            off = setpoint_offsets(res, sc)["max"] * 100
            mae = " | ".join(f"{m.per_cv[c.name].mae:.4g}" for c in plant.cvs)
            print(f"| {sc_run['label']} | {sc.t_block_s:g} {plant.time_unit} | {ctl['label']} final | "
                  f"{m.objective:.4e} | {mae} | {off:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
