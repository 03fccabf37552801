"""J at equal evaluations and tuner wall time for batch settings, on every example plant's auto-preset problem.

For each example plant, the stages of :func:`autoctl.design` up to the compiled closed loop are run
once (template backend, default preset ``auto``: the plant's time scales, box, trust region and
margin screen), and the tuning stage's objective is rebuilt exactly as ``stages.tune`` builds it.
Then :func:`autoctl.tuning.tune` runs on it for each candidate setting and seed, with the same
evaluation budget, and the best J after 50 % and 100 % of the budget and the tuner's wall time are
printed. The seed-to-seed spread of the reference setting is the yardstick: a batch setting is
acceptable where its median J stays within that spread.

Usage::

    PYTHONPATH=src python bench/bench_tuner_batch.py --seeds 0,1,2 --settings q1,q4k1,q4k2,q8k1
    PYTHONPATH=src python bench/bench_tuner_batch.py --settings auto,it10 --variant 'it10={"acq_maxiter": 10}'

``--variant NAME=JSON`` adds a setting: the auto preset's overrides updated with ``JSON``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

#: name -> TuningConfig overrides. ``q1`` is the paper's per-evaluation schedule (the old auto default).
SETTINGS = {
    "q1": {},
    "auto": None,  # whatever the auto preset resolves to now (autoctl.tuning.schedule.batch_settings)
    "q4k1": {"q": 4, "refit_every": 1},
    "q4k2": {"q": 4, "refit_every": 2},
    "q5k1": {"q": 5, "refit_every": 1},
    "q8k1": {"q": 8, "refit_every": 1},
}


def problem(model: Path, workdir: Path):
    """``(objective, box, tuning_config, trust_region, global_bounds)`` of the auto-preset design of ``model``."""
    from autoctl.orchestration import assessment
    from autoctl.orchestration import stages as st
    from autoctl.orchestration.config import DesignConfig

    config = DesignConfig.from_options({"out_dir": workdir / model.stem})
    stages: list = []
    loaded = st.load(model, "template", config)
    linear, _ = assessment.linearize_plant(loaded.plant)
    generation = st.generate(loaded, config, stages)
    configured = st.configure(loaded, generation, config, stages, linear=linear)
    engine = st.scenario(loaded, generation, configured, stages)
    screen = configured.margin_screen

    def objective(thetas: np.ndarray) -> np.ndarray:  # the tuning stage's own evaluations
        return np.array([e.objective for e in st.screened_evaluations(engine, screen, thetas)])

    spec = generation.controller_spec
    return objective, configured.box, configured.tuning, configured.trust_region, (spec.theta_lower, spec.theta_upper)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--settings", default="q1,auto")
    ap.add_argument("--plants", default=",".join(p.parent.name for p in sorted(REPO.glob("examples/*/*_model.py"))))
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=JSON",
                    help="a setting of the auto preset's overrides updated with JSON (repeatable)")
    args = ap.parse_args()
    import json

    from autoctl.tuning import TuningConfig, tune
    from autoctl.tuning.schedule import batch_settings

    variants = {}
    for item in args.variant:
        name, _, text = item.partition("=")
        variants[name] = json.loads(text)

    seeds = [int(s) for s in args.seeds.split(",")]
    names = args.settings.split(",")
    work = Path(tempfile.mkdtemp(prefix="autoctl-tuner-batch-"))
    for plant in args.plants.split(","):
        model = next((REPO / "examples" / plant).glob("*_model.py"))
        objective, box, base, trust_region, bounds = problem(model, work)
        budget = base.total_evaluations(box.dim)
        print(f"\n{plant}: d = {box.dim}, {budget} evaluations")
        for name in names:
            if name in variants:
                over = {**batch_settings(box.dim), **variants[name]}
            else:
                over = batch_settings(box.dim) if SETTINGS[name] is None else SETTINGS[name]
            finals, halves, walls, cpus, fits, acqs = [], [], [], [], [], []
            for seed in seeds:
                cfg = dataclasses.replace(TuningConfig(), seed=seed, **over)
                t0, c0 = time.perf_counter(), time.process_time()
                res = tune(objective, box, cfg, trust_region=trust_region, global_bounds=bounds)
                walls.append(time.perf_counter() - t0)
                cpus.append(time.process_time() - c0)
                fits.append(res.fit_time_s)
                acqs.append(res.acquisition_time_s)
                trace = res.incumbent_trace
                finals.append(float(trace[-1]))
                halves.append(float(trace[len(trace) // 2 - 1]))
            med = np.median(finals)
            print(f"  {name:6s} {over}  J@100% median {med:.4e} (seeds {' '.join(f'{v:.3e}' for v in finals)}; "
                  f"spread {max(finals) / min(finals):.2f}x)  J@50% median {np.median(halves):.4e}  "
                  f"tuner wall median {np.median(walls):.1f} s, CPU median {np.median(cpus):.1f} s "
                  f"(fit {np.median(fits):.1f}, acquisition {np.median(acqs):.1f})", flush=True)


if __name__ == "__main__":
    sys.exit(main())
