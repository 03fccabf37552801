"""Wall time of :func:`autoctl.tuning.tune` against a plain BoTorch loop, same schedule and seed.

Both runs evaluate the paper's 55-point schedule for ``d = 4`` (initial point, 8 seed points,
6 mesh points, 40 EI steps) on the objective returned by :func:`make_objective`, with the same
fixed design and the same ``-log J`` surrogate targets. They differ only in the surrogate and
acquisition machinery:

* plain: a fresh ``SingleTaskGP`` each step fitted by ``fit_gpytorch_mll`` with its defaults,
  ``optimize_acqf(num_restarts=10, raw_samples=512)``, torch's default thread count;
* ours: ``tune`` with its default :class:`TuningConfig` (warm-started, capped fits; fewer
  restarts; one thread).

Run from the repository root::

    .venv/bin/python bench/bench_tuning_speed.py            # both, default seed
    .venv/bin/python bench/bench_tuning_speed.py --seeds 0 1 2

To time the real problem, replace :func:`make_objective` (keep its return contract).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time

import numpy as np

from autoctl.tuning import ParameterBox, TuningConfig, design_points, tune


def make_objective() -> tuple[callable, ParameterBox]:
    """The gas preheater's fixed tuning problem: ``thetas (q x d) -> J (q,)`` and the paper's local box.

    Template backend, paper preset, the fixed scenario, JIT-compiled closed loop (see
    ``bench/gas_preheater_objective.py``); compiled before anything is timed.
    """
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from gas_preheater_objective import make_problem

    objective, box, _spec = make_problem()
    return objective, box


def plain_botorch_loop(objective, box: ParameterBox, config: TuningConfig) -> tuple[float, float, float]:
    """A textbook BoTorch loop on the same schedule. Returns (wall_s, fit_s, best_J)."""
    import torch
    from botorch.acquisition import LogExpectedImprovement
    from botorch.fit import fit_gpytorch_mll
    from botorch.models import SingleTaskGP
    from botorch.models.transforms.input import Normalize
    from botorch.models.transforms.outcome import Standardize
    from botorch.optim import optimize_acqf
    from gpytorch.mlls import ExactMarginalLogLikelihood

    t_start = time.perf_counter()
    fit_s = 0.0
    d = box.dim
    unit = torch.stack([torch.zeros(d), torch.ones(d)]).double()
    design = design_points(box, config)
    Z = list(design.z)
    J = [float(objective(theta[None])[0]) for theta in design.thetas]
    torch.manual_seed(config.seed)
    for _ in range(config.n_bo_evaluations):
        Jarr = np.array(J)
        ok = Jarr < config.penalty_threshold
        y = -np.log(np.where(ok, Jarr, 1.0))
        y = np.where(ok, y, y[ok].min() - 0.5 * np.ptp(y[ok])) if ok.any() and not ok.all() else y
        t0 = time.perf_counter()
        gp = SingleTaskGP(
            torch.tensor(np.array(Z)), torch.tensor(y)[:, None],
            input_transform=Normalize(d, bounds=unit), outcome_transform=Standardize(m=1),
        )
        fit_gpytorch_mll(ExactMarginalLogLikelihood(gp.likelihood, gp))
        fit_s += time.perf_counter() - t0
        acq = LogExpectedImprovement(gp, best_f=float(y.max()))
        cand, _ = optimize_acqf(acq, bounds=unit, q=1, num_restarts=10, raw_samples=512)
        z = cand.detach().numpy()[0]
        Z.append(z)
        J.append(float(objective(box.from_unit(z)[None])[0]))
    return time.perf_counter() - t_start, fit_s, float(np.min(J))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--skip-plain", action="store_true", help="time only our tune")
    args = parser.parse_args()

    objective, box = make_objective()
    # Pay the one-off costs (torch/botorch imports, first-call initialization) outside both timings.
    import botorch.acquisition, botorch.fit, botorch.models, botorch.optim  # noqa: F401, E401
    tune(objective, box, TuningConfig(n_mesh=1, n_bo_evaluations=2))
    J0 = float(objective(np.asarray(box.initial)[None])[0])
    print(f"d = {box.dim}, J(initial) = {J0:.6g}")
    for seed in args.seeds:
        config = TuningConfig(seed=seed)
        t0, c0 = time.perf_counter(), time.process_time()
        ours = tune(objective, box, config)
        ours_s, ours_cpu = time.perf_counter() - t0, time.process_time() - c0
        print(f"seed {seed}: tune   {len(ours.records)} evals  wall {ours_s:6.2f} s  cpu {ours_cpu:6.2f} s  "
              f"(fit {ours.fit_time_s:5.2f} s, acq {ours.acquisition_time_s:5.2f} s, "
              f"objective {ours.objective_time_s:5.2f} s)  best J {ours.best_J:.6g}")
        if args.skip_plain:
            continue
        c0 = time.process_time()
        plain_s, plain_fit_s, plain_J = plain_botorch_loop(objective, box, config)
        plain_cpu = time.process_time() - c0
        print(f"seed {seed}: plain  {config.total_evaluations(box.dim)} evals  wall {plain_s:6.2f} s  cpu {plain_cpu:6.2f} s  "
              f"(fit {plain_fit_s:5.2f} s)  best J {plain_J:.6g}")
        print(f"seed {seed}: speed-up wall {plain_s / ours_s:4.1f}x, cpu {plain_cpu / ours_cpu:4.1f}x, "
              f"best J ours/plain {ours.best_J / plain_J:.4f}")


if __name__ == "__main__":
    main()
