"""Design to goals on a seeded SISO suite: share of tasks whose goals are all met, per class.

Every task (bench/goal_suite.py: first order fast/moderate/slow windows, first order unstable,
FOPDT via Padé, second order stable and unstable, higher order) is a source-model file with a
``goals`` section (PM minimum, settling window, steady-state-error maximum). For each, autoctl:

1. loads the model and its goals (``load_plant`` + ``resolve_goals``: the MODEL_METADATA path);
2. picks the control interval and the step-test segments from the settling goal
   (``goals.design_stage``) and an initial PI from the model's own linearization: crossover
   ``w_c = 4 / settling_time_max``, ``Kp = 1 / |G_n(j w_c)|``, ``Ki = Kp w_c / 4``, the loop sign
   from the first non-zero Markov parameter; box Kp x [0.1, 10], Ki x [0.01, 100], log scale;
3. tunes with the constrained LogEI tuner (51 evaluations: 1 + 4 seed + 6 mesh + 40 BO), the PM
   measured on the sampled linearized loop by ``autoctl.analysis.robustness`` (the design default);
4. is judged *independently*: the tuned gains in physical units, python-control ``step_info``,
   ``stability_margins`` and ``dcgain`` on the task's transfer function.

The pairing / controller-spec / scenario generation of ``design()`` is not used here: on plants
like these it belongs to issue 8 (plant-derived time scales, unstable plants).

Plus the multi-loop examples (gas preheater, quadruple tank) through ``design()`` with the
template backend and per-CV goals (MULTI_LOOP below), judged by autoctl's own verdicts.

    .venv/bin/python bench/bench_goals.py [--tasks 5] [--classes first_order_fast,...] [--seed0 0]
                                          [--multi-loop gas_preheater,quadruple_tank] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import goal_suite  # noqa: E402

from autoctl.controller.spec import ControllerSpec  # noqa: E402
from autoctl.goals import design_stage  # noqa: E402
from autoctl.goals.evaluation import GoalEvaluator  # noqa: E402
from autoctl.goals.frequency_domain import default_analyzer  # noqa: E402
from autoctl.goals.loading import resolve_goals  # noqa: E402
from autoctl.plant.adapter import load_plant  # noqa: E402
from autoctl.simulation.engine import ClosedLoopEngine, EngineSettings  # noqa: E402
from autoctl.simulation.scenario import step_test_scenario  # noqa: E402
from autoctl.tuning import TuningConfig, local_box  # noqa: E402


def initial_pi(plant, settling_time_max: float) -> tuple[int, float, float]:
    """Loop sign and normalized (Kp, Ki) from the linearization and the settling goal (see docstring)."""
    from autoctl.analysis.linear import linearize

    lin = linearize(plant)
    markov = [float((lin.C @ np.linalg.matrix_power(lin.A, k) @ lin.B)[0, 0]) for k in range(lin.A.shape[0])]
    first = next(m for m in markov if abs(m) > 1e-12 * max(1.0, max(abs(v) for v in markov)))
    sign = 1 if first > 0 else -1
    wc = 4.0 / settling_time_max
    G = (lin.C @ np.linalg.solve(1j * wc * np.eye(lin.A.shape[0]) - lin.A, lin.B) + lin.D)[0, 0]
    kp = 1.0 / abs(G)
    return sign, kp, kp * wc / 4.0


def design_task(task, workdir: Path, seed: int) -> dict:
    t0, c0 = time.perf_counter(), time.process_time()
    plant = load_plant(goal_suite.write_model(task, workdir))
    goals = resolve_goals(None, plant)
    ts_max = goals.for_cv("y").settling_time_max
    dt = design_stage.control_interval(goals, plant, 0.25)
    sign, kp, ki = initial_pi(plant, ts_max)
    spec = ControllerSpec.model_validate({
        "loops": [{"cv": "y", "mv": "u", "sign": sign}],
        "parameters": [
            {"name": "Kp_y", "loop": 0, "kind": "kp", "initial": kp, "lower": kp * 1e-3, "upper": kp * 1e3},
            {"name": "Ki_y", "loop": 0, "kind": "ki", "initial": ki, "lower": ki * 1e-3, "upper": ki * 1e3},
        ],
        "feedforward": [], "anti_windup": {"kind": "clamping"},
    })
    block = design_stage.SEGMENT_PER_SETTLING_TIME * ts_max
    scenario = step_test_scenario(plant, block, include_disturbances=False, dt_control_s=dt)
    engine = ClosedLoopEngine(plant, spec, scenario, EngineSettings(dt_control_s=dt, jit=False))
    analyzer = default_analyzer(plant, spec, dt)
    evaluator = GoalEvaluator(goals, engine, analyzer)
    box = local_box(spec.theta_initial, ["kp", "ki"], spec.theta_lower, spec.theta_upper, spec.parameter_names,
                    kp_factors=design_stage.GOAL_KP_FACTORS, ki_factors=design_stage.GOAL_KI_FACTORS)
    config = TuningConfig(n_mesh=6, n_bo_evaluations=40, seed=seed)
    result = design_stage.tune_to_goals(evaluator, box, config)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    own = evaluator.verdicts(result.best_theta)
    kp_phys, ki_phys = goal_suite.physical_pi(plant, spec, result.best_theta)
    check = goal_suite.verify(task, kp_phys, ki_phys)
    first_feasible = next((i for i, row in enumerate(result.slacks) if np.all(row <= 0)), None)
    return {"task": task.name, "class": task.klass, "goals": task.goals["cvs"]["y"], "met_python_control": check["met"],
            "missed": check.get("missed", [check.get("reason")]), "met_autoctl": all(v.met for v in own),
            "feasible_found": result.feasible, "first_feasible_evaluation": first_feasible,
            "evaluations": len(result.tuning.records), "wall_time_s": wall, "cpu_time_s": cpu, "kp": kp_phys, "ki": ki_phys,
            "figures": {k: check.get(k) for k in ("settling_time", "phase_margin_deg", "steady_state_error_percent")}}


#: Per-CV goals of the multi-loop examples (design() with the template backend, default preset).
MULTI_LOOP = {
    "gas_preheater": ("examples/gas_preheater/gas_preheater_model.py", {
        "all_cvs": {"phase_margin_min_deg": 45, "overshoot_max_percent": 20, "steady_state_error_max_percent": 5},
        "cvs": {"P": {"settling_time_max": 2.0}}}),
    "quadruple_tank": ("examples/quadruple_tank/quadruple_tank_model.py", {
        "all_cvs": {"phase_margin_min_deg": 45, "overshoot_max_percent": 20, "steady_state_error_max_percent": 5}}),
}


def design_multi_loop(name: str, workdir: Path, seed: int) -> dict:
    """A multi-loop example through design(); verdicts are autoctl's own (time and frequency domain)."""
    import autoctl

    repo = Path(__file__).resolve().parents[1]
    model, goals = MULTI_LOOP[name]
    t0, c0 = time.perf_counter(), time.process_time()
    result = autoctl.design(repo / model, goals=goals, out_dir=workdir / name, seed=seed)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"task": name, "met_autoctl": bool(result.goals_met), "evaluations": len(result.tuning.records),
            "wall_time_s": wall, "cpu_time_s": cpu, "J_change_percent": result.improvement_percent,
            "verdicts": [v.describe() for v in result.goal_verdicts],
            "baseline_met": bool(result.evidence.goals["baseline_all_met"])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", type=int, default=5, help="tasks per class")
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument("--classes", default=",".join(goal_suite.CLASSES))
    ap.add_argument("--json", default=None, help="write every task's result to this file")
    ap.add_argument("--multi-loop", default=",".join(MULTI_LOOP), help="multi-loop examples ('' for none)")
    args = ap.parse_args()
    rows = []
    classes = [c for c in args.classes.split(",") if c]
    multi = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in [n for n in args.multi_loop.split(",") if n]:
            row = design_multi_loop(name, Path(tmp), args.seed0)
            multi.append(row)
            print(f"{name:<28} met(autoctl)={row['met_autoctl']!s:<5} baseline met={row['baseline_met']!s:<5} "
                  f"J {row['J_change_percent']:+.1f} %  {row['wall_time_s']:5.1f} s wall {row['cpu_time_s']:5.1f} s CPU",
                  flush=True)
            for line in row["verdicts"]:
                print(f"    {line}")
        for klass in classes:
            for seed in range(args.seed0, args.seed0 + args.tasks):
                task = goal_suite.generate(klass, seed)
                row = design_task(task, Path(tmp), seed)
                rows.append(row)
                print(f"{row['task']:<28} met(python-control)={row['met_python_control']!s:<5} "
                      f"met(autoctl)={row['met_autoctl']!s:<5} first feasible #{row['first_feasible_evaluation']} "
                      f"{row['wall_time_s']:5.1f} s wall {row['cpu_time_s']:5.1f} s CPU  missed={row['missed']}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps({"siso": rows, "multi_loop": multi}, indent=1, default=float))
    print("\n| class | tasks | all goals met (python-control) | autoctl's own verdict | evaluations | "
          "first feasible (median) | wall time per design (median / max) | CPU time (median / max) |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for klass in classes:
        rs = [r for r in rows if r["class"] == klass]
        met = sum(r["met_python_control"] for r in rs)
        own = sum(r["met_autoctl"] for r in rs)
        ff = [r["first_feasible_evaluation"] for r in rs if r["first_feasible_evaluation"] is not None]
        walls = [r["wall_time_s"] for r in rs]
        cpus = [r["cpu_time_s"] for r in rs]
        print(f"| {klass} | {len(rs)} | {met}/{len(rs)} ({100 * met / len(rs):.0f} %) | {own}/{len(rs)} | "
              f"{rs[0]['evaluations']} | {np.median(ff) if ff else math.nan:.0f} | "
              f"{np.median(walls):.1f} s / {max(walls):.1f} s | {np.median(cpus):.1f} s / {max(cpus):.1f} s |")


if __name__ == "__main__":
    main()
