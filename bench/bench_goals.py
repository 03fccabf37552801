"""Design to goals on a seeded SISO suite, through ``autoctl.design()``: the share of tasks met, per class.

Every task (bench/goal_suite.py: first order fast/moderate/slow windows, first order unstable,
FOPDT via Padé, second order stable and unstable, higher order, the PID classes
second_order_unstable_pair and lightly_damped, and issue 20's pade_canonical (a 5th-order Padé in
controllable canonical form), unstable_with_lags and third_order_unstable_pair) is a source-model file whose ``MODEL_METADATA``
holds its goals (PM minimum, settling window, steady-state-error maximum; overshoot for
lightly_damped). Each is designed by the product itself::

    autoctl.design(model, backend="template", out_dir=..., seed=seed)

i.e. the whole pipeline with the ``auto`` preset: pairing, controller spec (PI or PID per loop,
the choice recorded in the evidence), the goal-aware scenario and control interval, constrained
tuning, replay and report. The tuned controller is then judged *independently*: its gains in
physical units (``goal_suite.physical_controller``), python-control ``step_info``,
``stability_margins`` and ``dcgain`` on the task's transfer function (``goal_suite.verify``), not
autoctl's numbers. A second python-control check judges the digital loop autoctl runs (the plant
under zero-order hold at the design's control interval, the engine's difference equations):
where the two disagree, the design depends on its sampling (e.g. a PID whose crossover is not
slow against the control interval). A design that raises counts as a failed task (its exception
recorded), never stops the bench.

Plus the multi-loop examples (gas preheater, quadruple tank) through ``design()`` with per-CV
goals (MULTI_LOOP below), judged by autoctl's own verdicts.

Per task: met (python-control) and autoctl's own verdict, evaluations, wall and CPU time of the
design (CPU of the worker plus its finished children: the sandbox runs generated code in child
processes), the structure per loop. ``--workers N`` runs N designs at once in "spawn" worker
processes, each with one thread for torch/BLAS (so every task runs alike for any N: the results
are ordered and the same whatever N; only the times change, and the table says how many ran at once).

    .venv/bin/python bench/bench_goals.py [--tasks 5] [--classes first_order_fast,...] [--seed0 0]
        [--multi-loop gas_preheater,quadruple_tank] [--workers 1] [--json FILE] [--runs DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import resource
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import goal_suite  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
#: A worker's thread caps: one design per core, and the same arithmetic in every worker.
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: A class passes when this share of its tasks meets every goal (the issue's target).
TARGET_SHARE = 0.95

#: Per-CV goals of the multi-loop examples (design() with the template backend, default preset).
MULTI_LOOP = {
    "gas_preheater": ("examples/gas_preheater/gas_preheater_model.py", {
        "all_cvs": {"phase_margin_min_deg": 45, "overshoot_max_percent": 20, "steady_state_error_max_percent": 5},
        "cvs": {"P": {"settling_time_max": 2.0}}}),
    "quadruple_tank": ("examples/quadruple_tank/quadruple_tank_model.py", {
        "all_cvs": {"phase_margin_min_deg": 45, "overshoot_max_percent": 20, "steady_state_error_max_percent": 5}}),
}


def _cpu_s() -> float:
    """CPU seconds (user + system) of this process and of its children that have finished."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _structures(result) -> tuple[list[str], list[str]]:
    """Per loop ``pi``/``pid`` (from the spec) and the reason the generate stage recorded."""
    spec = result.controller_spec
    structure = ["pid" if i in spec.pid_loops else "pi" for i in range(len(spec.loops))]
    generate = next((s for s in result.evidence.stages if s.name == "generate"), None)
    records = (generate.summary.get("controller_structure") or []) if generate is not None else []
    return structure, [f"{r['cv']}: {r['reason']}" for r in records]


def _timed_design(model: Path, out_dir: Path, seed: int, **options):
    """``(result or None, error or None, wall_s, cpu_s)`` of one ``autoctl.design`` call."""
    import autoctl

    t0, c0 = time.perf_counter(), _cpu_s()
    try:
        result, error = autoctl.design(model, backend="template", out_dir=out_dir, seed=seed, **options), None
    except Exception as exc:  # a failed design is a failed task, recorded, never the bench's end
        result, error = None, {"class": type(exc).__name__, "message": str(exc)}
    return result, error, time.perf_counter() - t0, _cpu_s() - c0


def design_task(klass: str, seed: int, workdir: Path, **options) -> dict:
    """One SISO task: generated, designed by ``autoctl.design`` (with ``options``), judged by python-control."""
    task = goal_suite.generate(klass, seed)
    model = goal_suite.write_model(task, workdir)
    row = {"task": task.name, "class": klass, "seed": seed, "goals": task.goals["cvs"]["y"],
           "met_python_control": False, "met_autoctl": None, "evaluations": 0, "structure": [], "error": None}
    result, error, wall, cpu = _timed_design(model, workdir / task.name, seed, **options)
    row.update(wall_time_s=wall, cpu_time_s=cpu, error=error)
    if result is None:
        row["missed"] = [f"design raised {error['class']}"]
        return row
    structure, reasons = _structures(result)
    controller = goal_suite.physical_controller(result.plant, result.controller_spec, result.best_theta)
    dt = float(result.engine.settings.dt_control_s)
    check, sampled = (_verified(task, controller, dt=d) for d in (None, dt))
    row.update(met_python_control=bool(check["met"]), missed=check["missed"], met_autoctl=result.goals_met,
               autoctl_missed=[v.describe() for v in result.goal_verdicts or [] if not v.met],
               evaluations=len(result.tuning.records), structure=structure, structure_reasons=reasons,
               J_baseline=result.baseline_metrics.objective, J_best=result.best_metrics.objective,
               feasible_evaluations=(result.evidence.goals or {}).get("feasible_evaluations"),
               best_theta=[float(v) for v in result.best_theta], physical=controller._asdict(),
               figures={k: check.get(k) for k in ("settling_time", "phase_margin_deg", "overshoot_percent",
                                                  "steady_state_error_percent")},
               # autoctl's own figures (the sampled loop, the simulated steps) beside python-control's
               met_python_control_sampled=bool(sampled["met"]), missed_sampled=sampled["missed"],
               figures_sampled={k: sampled.get(k) for k in ("settling_time", "phase_margin_deg", "overshoot_percent",
                                                            "steady_state_error_percent")},
               autoctl_measured={f"{v.goal} ({v.where})": v.measured for v in result.goal_verdicts or []},
               dt_control_s=dt,
               # the linear check cannot see MV saturation: the share of the best replay's samples that hit a bound
               mv_saturated_share=float(np.mean(np.abs(result.best.u_cmd_n - result.best.u_n) > 1e-9)))
    return row


def _verified(task, controller, *, dt) -> dict:
    try:
        return goal_suite.verify(task, controller.kp, controller.ki, controller.kd, controller.tf, b=controller.b,
                                 c=controller.c, dt=dt)
    except Exception as exc:  # python-control could not judge it: not met, and said why
        return {"met": False, "missed": [f"verify raised {type(exc).__name__}: {exc}"]}


def design_multi_loop(name: str, workdir: Path, seed: int, **options) -> dict:
    """A multi-loop example through design(); verdicts are autoctl's own (time and frequency domain)."""
    model, goals = MULTI_LOOP[name]
    row = {"task": name, "met_autoctl": False, "evaluations": 0, "structure": []}
    result, error, wall, cpu = _timed_design(REPO / model, workdir / name, seed, goals=goals, **options)
    row.update(wall_time_s=wall, cpu_time_s=cpu, error=error)
    if result is None:
        return row
    structure, reasons = _structures(result)
    row.update(met_autoctl=bool(result.goals_met), evaluations=len(result.tuning.records), structure=structure,
               structure_reasons=reasons, J_change_percent=result.improvement_percent,
               verdicts=[v.describe() for v in result.goal_verdicts],
               baseline_met=bool(result.evidence.goals["baseline_all_met"]))
    return row


def run_job(job: tuple, workdir: str) -> dict:
    """A worker's entry: one job (``("siso", class, seed, options)`` or ``("multi", name, seed, options)``) in its
    own folder; ``options`` are further ``design()`` options (``--design-option``)."""
    kind, name, seed, options = job
    folder = Path(workdir) / (f"{name}_{seed}" if kind == "siso" else name)
    folder.mkdir(parents=True, exist_ok=True)
    if kind == "siso":
        return design_task(name, seed, folder, **options)
    return design_multi_loop(name, folder, seed, **options)


def _init_worker() -> None:
    os.environ.update(THREAD_ENV)
    import torch  # the design imports it anyway; one thread, as in every other worker

    torch.set_num_threads(1)


def run_jobs(jobs: list[tuple], workdir: Path, workers: int, on_row) -> list[dict]:
    """Every job in ``workers`` spawned processes; rows in job order (``on_row`` as each finishes).

    A worker that dies (memory, a crash) breaks the pool for every job in flight: those jobs are
    run again one at a time, each in a fresh process, so only the one that kills its process again
    is recorded as failed.
    """
    os.environ.update(THREAD_ENV)  # read by BLAS when a spawned worker imports NumPy, before its initializer
    rows: list[dict | None] = [None] * len(jobs)
    broken = _run_pool(jobs, range(len(jobs)), workdir, workers, rows, on_row)
    for i in broken:
        _run_pool(jobs, [i], workdir, 1, rows, on_row, last_try=True)
    return rows


def _run_pool(jobs, indices, workdir: Path, workers: int, rows: list, on_row, *, last_try: bool = False) -> list[int]:
    """Run ``jobs[indices]`` in one pool; fill ``rows``; return the indices a broken pool left undone."""
    broken = []
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker) as pool:
        futures = {pool.submit(run_job, jobs[i], str(workdir)): i for i in indices}
        for future in as_completed(futures):
            i = futures[future]
            try:
                rows[i] = future.result()
            except BrokenProcessPool as exc:
                if not last_try:
                    broken.append(i)
                    continue
                rows[i] = _failed_row(jobs[i], exc)
            except Exception as exc:  # the job raised outside the design (generation, writing the model)
                rows[i] = _failed_row(jobs[i], exc)
            on_row(jobs[i], rows[i])
    return sorted(broken)


def _failed_row(job: tuple, exc: BaseException) -> dict:
    kind, name, seed, _ = job
    return {"task": f"{name}_{seed}" if kind == "siso" else name, "class": name, "seed": seed,
            "met_python_control": False, "met_autoctl": False, "evaluations": 0, "structure": [],
            "wall_time_s": math.nan, "cpu_time_s": math.nan, "missed": ["job failed"],
            "error": {"class": type(exc).__name__, "message": str(exc)}}


def _print_row(job: tuple, row: dict) -> None:
    error = f"  ERROR {row['error']['class']}: {row['error']['message'][:160]}" if row.get("error") else ""
    times = f"{row['wall_time_s']:5.1f} s wall {row['cpu_time_s']:5.1f} s CPU"
    structure = "/".join(row["structure"]) or "-"
    if job[0] == "multi":
        change = f"J {row['J_change_percent']:+.1f} %" if "J_change_percent" in row else ""
        print(f"{row['task']:<30} met(autoctl)={row['met_autoctl']!s:<5} {structure:<8} {change} "
              f"{row['evaluations']} evals {times}{error}", flush=True)
        for line in row.get("verdicts", []):
            print(f"    {line}")
        return
    print(f"{row['task']:<30} met(python-control)={row['met_python_control']!s:<5} "
          f"sampled={row.get('met_python_control_sampled', False)!s:<5} "
          f"met(autoctl)={row['met_autoctl']!s:<5} {structure:<4} {row['evaluations']:3d} evals {times}  "
          f"missed={row.get('missed', [])}{error}", flush=True)


def _median_max(values, unit: str = "", digits: int = 1) -> str:
    values = [v for v in values if v is not None and math.isfinite(v)]
    if not values:
        return "—"
    return f"{np.median(values):.{digits}f}{unit} / {max(values):.{digits}f}{unit}"


def _class_line(label: str, rs: list[dict]) -> str:
    n = len(rs)
    met = sum(r["met_python_control"] for r in rs)
    sampled = sum(bool(r.get("met_python_control_sampled")) for r in rs)
    own = sum(bool(r["met_autoctl"]) for r in rs)
    agree = sum(bool(r["met_autoctl"]) == r["met_python_control"] for r in rs if r.get("error") is None)
    loops = [s for r in rs for s in r["structure"]]
    failures = sum(r.get("error") is not None for r in rs)
    done = [r for r in rs if r.get("error") is None]
    share = met / n if n else 0.0
    return (f"| {label} | {n} | {met}/{n} ({100 * share:.0f} %) | {'yes' if share >= TARGET_SHARE else 'no'} | "
            f"{sampled}/{n} | {own}/{n} | {agree}/{len(done)} | {loops.count('pi')} / {loops.count('pid')} | "
            f"{_median_max([r['evaluations'] for r in done], digits=0)} | "
            f"{_median_max([r['wall_time_s'] for r in done], ' s')} | "
            f"{_median_max([r['cpu_time_s'] for r in done], ' s')} | {failures} |")


def print_tables(siso: list[dict], multi: list[dict], classes: list[str], workers: int) -> None:
    print(f"\n{workers} design(s) ran concurrently ({workers} spawned worker process(es), one torch/BLAS thread "
          f"each) on a machine with {os.cpu_count()} CPU cores; times are per design.")
    if siso:
        print("\n| class | tasks | all goals met (python-control) | >= 95 % | met, sampled loop (python-control) | "
              "autoctl's own verdict | verdicts agree | structure (PI / PID) | evaluations (median / max) | "
              "wall time (median / max) | CPU time (median / max) | failures |")
        print("| --- | ---: | ---: | :---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
        for klass in classes:
            print(_class_line(klass, [r for r in siso if r["class"] == klass]))
        print(_class_line("**all SISO**", siso))
        print("\nall goals met: python-control on the continuous PI/PID in physical units (the headline); sampled "
              "loop: python-control on the digital loop autoctl runs (zero-order hold, the design's control "
              "interval); verdicts agree: autoctl's own verdict equals the headline.")
    if multi:
        print("\n| multi-loop example | goals met (autoctl) | structure | evaluations | wall time | CPU time | "
              "J change | failure |")
        print("| --- | :---: | --- | ---: | ---: | ---: | ---: | --- |")
        for r in multi:
            change = f"{r['J_change_percent']:+.1f} %" if "J_change_percent" in r else "—"
            failure = f"{r['error']['class']}" if r.get("error") else ""
            print(f"| {r['task']} | {'yes' if r['met_autoctl'] else 'no'} | {'/'.join(r['structure']) or '—'} | "
                  f"{r['evaluations']} | {r['wall_time_s']:.1f} s | {r['cpu_time_s']:.1f} s | {change} | {failure} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", type=int, default=5, help="tasks per class")
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument("--classes", default=",".join(goal_suite.CLASSES))
    ap.add_argument("--json", default=None, help="write every task's result to this file")
    ap.add_argument("--multi-loop", default=",".join(MULTI_LOOP), help="multi-loop examples ('' for none)")
    ap.add_argument("--workers", type=int, default=1, help="designs run at once, each in its own process")
    ap.add_argument("--design-option", action="append", default=[], metavar="KEY=JSON",
                    help="a further design() option for every design, e.g. q=4 (repeatable)")
    ap.add_argument("--runs", default=None, help="keep every design's run folder under this folder "
                                                 "(default: a temporary folder, removed at the end)")
    args = ap.parse_args()
    classes = [c for c in args.classes.split(",") if c]
    unknown = [c for c in classes if c not in goal_suite.CLASSES]
    multi_names = [n for n in args.multi_loop.split(",") if n]
    unknown += [n for n in multi_names if n not in MULTI_LOOP]
    if unknown:
        ap.error(f"unknown class or example {', '.join(unknown)}; classes: {', '.join(goal_suite.CLASSES)}; "
                 f"examples: {', '.join(MULTI_LOOP)}")
    if args.workers < 1:
        ap.error("--workers must be at least 1")
    options = {}
    for item in args.design_option:
        key, sep, value = item.partition("=")
        if not sep:
            ap.error(f"--design-option {item!r}: expected KEY=JSON, e.g. q=4")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError as exc:
            ap.error(f"--design-option {item!r}: the value is not JSON ({exc})")
    jobs = [("multi", name, args.seed0, options) for name in multi_names]
    jobs += [("siso", klass, seed, options) for klass in classes for seed in range(args.seed0, args.seed0 + args.tasks)]
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(args.runs) if args.runs else Path(tmp)
        rows = run_jobs(jobs, workdir, args.workers, _print_row)
    multi = [r for job, r in zip(jobs, rows) if job[0] == "multi"]
    siso = [r for job, r in zip(jobs, rows) if job[0] == "siso"]
    if args.json:
        Path(args.json).write_text(json.dumps({"workers": args.workers, "cpu_count": os.cpu_count(), "siso": siso,
                                               "multi_loop": multi}, indent=1, default=float))
    print_tables(siso, multi, classes, args.workers)


if __name__ == "__main__":
    main()
