"""Wall time per design and per stage, peak RSS and J at equal evaluations, against a baseline revision.

Each design runs in a fresh child process (``python bench_design_time.py --child SPEC``), so its
timings include the interpreter start and the imports a user pays, and its peak resident memory is
its own: the child reports ``getrusage(RUSAGE_SELF)`` and ``getrusage(RUSAGE_CHILDREN)`` (the
sandbox workers) at exit, and the figure is the larger of the two. Stage times come from the
design's own :class:`~autoctl.progress.ProgressSink` events (load, generate, probes, scenario,
tuning, replay) plus the report that the CLI writes; the tuner's own split (surrogate fits,
acquisition, objective) from the returned :class:`~autoctl.tuning.TuningResult`.

Cases (``--cases``, comma-separated; default all):

* ``readme``: the README main job, ``autoctl design examples/gas_preheater/gas_preheater_model.py
  --backend template`` (default preset ``auto``, report written), run twice in the same folder's
  cache so the second run is warm (compiled loop, generated modules, OS file cache);
* ``cli``: the same job as the README writes it, through the CLI (``python -m autoctl.cli design ...
  --quiet``), each run into a fresh folder: cold (an empty compile cache of its own) then warm (that
  cache filled by the cold run; the generated modules are generated again, as for a new user's
  second design); stage times from the run's ``evidence.json``;
* ``paper``: the same plant with ``--preset paper`` (its J sequence must not change);
* ``goals``: the gas preheater with a settling goal on P (``bench_goals.MULTI_LOOP``);
* ``example:<dir>`` for every other ``examples/<dir>/*_model.py`` (``examples`` expands to all);
* ``siso``: a sample of design-to-goals tasks from ``bench/goal_suite.py`` (``--siso-classes``);
* ``resume``: a finished README job whose log is cut to all but the last evaluation, resumed.

``--baseline-ref REV`` unpacks REV (``git archive``) into the run's folder and runs every design from it
too (``--baseline-python``: an interpreter whose isolated ``python -I`` imports REV's autoctl, for
its sandbox worker), interleaved with the current tree's (same machine, same load), and prints the ratios
current / baseline; on a shared, noisy machine those ratios are the figures that count.
``--seeds 0,1,2`` repeats every design per seed, for the seed-to-seed spread of J.

Usage::

    PYTHONPATH=src python bench/bench_design_time.py --cases readme,resume --baseline-ref main
    PYTHONPATH=src python bench/bench_design_time.py --cases examples --seeds 0,1,2 --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BENCH = Path(__file__).resolve().parent
GAS_PREHEATER = REPO / "examples/gas_preheater/gas_preheater_model.py"
#: J is compared at these shares of the evaluation budget.
J_CHECKPOINTS = (0.5, 1.0)
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
SISO_CLASSES = ("first_order_moderate", "fopdt_pade", "second_order_unstable")


# ------------------------------------------------------------------------------------- the child
def _child(spec: dict) -> dict:
    """Run one design as ``spec`` says and return its figures (runs in the child process)."""
    t_start = time.perf_counter()
    import autoctl
    from autoctl.progress import ProgressSink

    t_import = time.perf_counter() - t_start

    class StageTimes(ProgressSink):
        def __init__(self) -> None:
            self.stages: dict[str, float] = {}

        def stage_finished(self, name: str, wall_time_s: float, detail: str = "") -> None:
            self.stages[name] = self.stages.get(name, 0.0) + float(wall_time_s)

    out_dir = Path(spec["out_dir"])
    if spec.get("cut_log"):  # an interrupted run: every evaluation but the last on file
        _cut_log(out_dir / "evaluations.jsonl", keep_from_end=1)
    sink = StageTimes()
    options = dict(spec.get("options", {}))
    t0 = time.perf_counter()
    result = autoctl.design(spec["model"], backend="template", out_dir=out_dir, progress=sink, **options)
    if spec.get("report"):
        t_report = time.perf_counter()
        result.write_report()
        sink.stages["report"] = time.perf_counter() - t_report
    t_design = time.perf_counter() - t0
    tr = result.tuning
    trace = [float(v) for v in tr.incumbent_trace]
    self_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    child_rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    return {
        "import_s": t_import, "design_s": t_design, "stages_s": sink.stages,
        "tuner_s": {"wall": tr.wall_time_s, "fit": tr.fit_time_s, "acquisition": tr.acquisition_time_s,
                    "objective": tr.objective_time_s},
        "evaluations": len(tr.records), "replayed": sum(bool(r.replayed) for r in tr.records),
        "J_at": {f"{share:g}": trace[max(0, int(round(share * len(trace))) - 1)] for share in J_CHECKPOINTS},
        "J_trace": trace, "best_J": float(tr.best_J),
        "J_sequence": [float(r.J) for r in tr.records],
        "goals_met": result.goals_met,
        "peak_rss_mib": max(self_rss, child_rss), "self_rss_mib": self_rss, "sandbox_rss_mib": child_rss,
    }


def run_cli(spec: dict, src: Path, timeout_s: float, python: str = sys.executable) -> dict:
    """The README command in a fresh interpreter: wall time, peak RSS (``wait4``) and the run's figures."""
    out_dir = Path(spec["out_dir"])
    env = {**os.environ, **THREAD_ENV, "PYTHONPATH": str(src), "AUTOCTL_COMPILE_CACHE": spec["compile_cache"]}
    cmd = [python, "-m", "autoctl.cli", "design", spec["model"], "--backend", "template", "--out", str(out_dir),
           "--quiet", *spec.get("cli_args", [])]
    with tempfile.TemporaryFile() as log:  # a file, not a pipe: wait4 reads nothing while it waits
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        except BaseException:
            proc.kill()
            raise
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        log.seek(0)
        output = log.read().decode(errors="replace")
    if proc.returncode != 0 or not (out_dir / "evidence.json").exists():
        return {"error": output[-2000:] or f"exit {proc.returncode}", "wall_s": wall}
    evidence = json.loads((out_dir / "evidence.json").read_text())
    names = {"generate": "generate", "scenario": "scenario", "optimize": "tuning", "replay": "replay"}
    stages = {names[s["name"]]: float(s["wall_time_s"]) for s in evidence["stages"] if s["name"] in names}
    evaluations = evidence["tuning"]["evaluations"]
    trace = [float(e["incumbent"]) for e in evaluations]
    return {
        "wall_s": wall, "import_s": float("nan"), "design_s": wall, "stages_s": stages,
        "cpu_s": usage.ru_utime + usage.ru_stime,
        "tuner_s": {"wall": float(evidence["tuning"]["wall_time_s"]), "fit": float(evidence["tuning"]["surrogate_fit_time_s"]),
                    "acquisition": float("nan"), "objective": float("nan")},
        "evaluations": len(evaluations), "replayed": 0,
        "J_at": {f"{share:g}": trace[max(0, int(round(share * len(trace))) - 1)] for share in J_CHECKPOINTS},
        "J_trace": trace, "best_J": float(evidence["tuning"]["best_objective"]),
        "J_sequence": [float(e["objective"]) for e in evaluations], "goals_met": None,
        "peak_rss_mib": usage.ru_maxrss / 1024.0, "self_rss_mib": usage.ru_maxrss / 1024.0, "sandbox_rss_mib": float("nan"),
    }


def _cut_log(path: Path, keep_from_end: int) -> None:
    """Drop the last ``keep_from_end`` records of a finished run's log, as a kill would have."""
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:len(lines) - keep_from_end]))
    for name in ("evidence.json",):
        (path.parent / name).unlink(missing_ok=True)


# ------------------------------------------------------------------------------------ the parent
def run_child(spec: dict, src: Path, timeout_s: float, python: str = sys.executable) -> dict:
    """One design in a fresh interpreter with ``src`` first on the path; wall time as the user sees it."""
    env = {**os.environ, **THREAD_ENV, "PYTHONPATH": str(src)}
    t0 = time.perf_counter()
    proc = subprocess.run([python, __file__, "--child", json.dumps(spec)], env=env, capture_output=True,
                          text=True, timeout=timeout_s)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        return {"error": (proc.stderr or proc.stdout)[-2000:], "wall_s": wall}
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    row["wall_s"] = wall
    return row


def _siso_models(classes: list[str], seeds: list[int], workdir: Path) -> list[tuple[str, Path]]:
    sys.path.insert(0, str(BENCH))
    import goal_suite

    out = []
    for klass in classes:
        task = goal_suite.generate(klass, 0)
        out.append((f"siso:{task.name}", goal_suite.write_model(task, workdir)))
    return out


def build_jobs(cases: list[str], seeds: list[int], workdir: Path, siso_classes: list[str]) -> list[dict]:
    """Every design to run: ``{"case", "seed", "model", "options", "report", "then": [follow-ups]}``."""
    sys.path.insert(0, str(BENCH))
    jobs = []
    expanded = []
    for case in cases:
        if case == "examples":
            expanded += [f"example:{p.parent.name}" for p in sorted(REPO.glob("examples/*/*_model.py"))
                         if p.parent.name != "gas_preheater"]
        else:
            expanded.append(case)
    for case in expanded:
        for seed in seeds:
            base = {"case": case, "seed": seed, "options": {"seed": seed}}
            if case == "readme":
                jobs.append({**base, "model": str(GAS_PREHEATER), "report": True, "repeat_warm": True})
            elif case == "cli":
                jobs.append({**base, "model": str(GAS_PREHEATER), "cli": True,
                             "options": {"seed": seed}, "cli_args": ["--seed", str(seed)]})
            elif case == "paper":
                jobs.append({**base, "model": str(GAS_PREHEATER), "options": {"seed": seed, "preset": "paper"}})
            elif case == "goals":
                from bench_goals import MULTI_LOOP

                model, goals = MULTI_LOOP["gas_preheater"]
                jobs.append({**base, "model": str(REPO / model), "options": {"seed": seed, "goals": goals}})
            elif case == "resume":
                jobs.append({**base, "model": str(GAS_PREHEATER), "resume": True})
            elif case.startswith("example:"):
                model = next((REPO / "examples" / case.split(":", 1)[1]).glob("*_model.py"))
                jobs.append({**base, "model": str(model)})
            elif case == "siso":
                for name, model in _siso_models(siso_classes, seeds, workdir):
                    jobs.append({**base, "case": name, "model": str(model)})
            else:
                raise SystemExit(f"unknown case {case!r}")
    return jobs


def run_job(job: dict, src: Path, label: str, workdir: Path, timeout_s: float, python: str = sys.executable) -> list[dict]:
    """The rows of one job under one source tree (cold run, then the warm repeat or the resume)."""
    out_dir = workdir / label / f"{job['case'].replace(':', '_')}_s{job['seed']}"
    shutil.rmtree(out_dir, ignore_errors=True)
    if job.get("cli"):
        cache = workdir / label / f"compiled_s{job['seed']}"
        shutil.rmtree(cache, ignore_errors=True)
        rows = []
        for run in ("cold", "warm"):
            spec = {"model": job["model"], "out_dir": str(out_dir.with_name(f"{out_dir.name}_{run}")),
                    "compile_cache": str(cache), "cli_args": job["cli_args"]}
            shutil.rmtree(spec["out_dir"], ignore_errors=True)
            rows.append({"case": job["case"], "seed": job["seed"], "tree": label, "run": run,
                         **run_cli(spec, src, timeout_s, python)})
        return rows
    spec = {"model": job["model"], "out_dir": str(out_dir), "options": job["options"], "report": job.get("report")}
    rows = [{"case": job["case"], "seed": job["seed"], "tree": label, "run": "cold", **run_child(spec, src, timeout_s, python)}]
    if job.get("repeat_warm"):  # the same design again into a fresh folder, sharing the first one's cache
        warm_dir = out_dir.with_name(out_dir.name + "_warm")
        shutil.rmtree(warm_dir, ignore_errors=True)
        warm = {**spec, "out_dir": str(warm_dir), "options": {**job["options"], "cache_dir": str(out_dir / "cache")}}
        rows.append({"case": job["case"], "seed": job["seed"], "tree": label, "run": "warm",
                     **run_child(warm, src, timeout_s, python)})
    if job.get("resume"):
        rows.append({"case": job["case"], "seed": job["seed"], "tree": label, "run": "resume",
                     **run_child({**spec, "cut_log": True}, src, timeout_s, python)})
    return rows


def baseline_tree(ref: str, workdir: Path) -> Path:
    """``ref``'s files unpacked (``git archive``) into a folder of this run (removed at its end)."""
    path = workdir / "baseline-src"  # not "baseline": that is where the baseline tree's run folders go
    path.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(["git", "-C", str(REPO), "archive", ref], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(path)], input=archive, check=True, capture_output=True)
    return path


def _fmt(row: dict) -> str:
    if "error" in row:
        return f"ERROR after {row['wall_s']:.1f} s: {row['error'].strip().splitlines()[-1][:120]}"
    st = row["stages_s"]
    stages = " ".join(f"{k}={v:.1f}" for k, v in st.items())
    tu = row["tuner_s"]
    cpu = f", CPU {row['cpu_s']:.1f}" if "cpu_s" in row else ""
    return (f"wall {row['wall_s']:6.1f} s (import {row['import_s']:.1f}, design {row['design_s']:.1f}{cpu})  "
            f"[{stages}]  tuner fit {tu['fit']:.1f} acq {tu['acquisition']:.1f} obj {tu['objective']:.1f}  "
            f"evals {row['evaluations']} (replayed {row['replayed']})  J@50% {row['J_at']['0.5']:.4e} "
            f"J@100% {row['J_at']['1']:.4e}  RSS {row['peak_rss_mib']:.0f} MiB")


def print_ratios(rows: list[dict]) -> None:
    """Ratios current / baseline of the medians over repeats (``--repeat``), per case, seed and run."""
    import statistics

    by_key: dict = {}
    for r in rows:
        if "error" not in r:
            by_key.setdefault((r["case"], r["seed"], r["run"]), {}).setdefault(r["tree"], []).append(r)
    print("\nratios current / baseline (medians over repeats; same run, same machine):")
    for (case, seed, run), trees in by_key.items():
        cur, base = trees.get("current"), trees.get("baseline")
        if not cur or not base:
            continue

        def med(rs, get):
            return statistics.median(get(r) for r in rs)

        parts = [f"wall {med(cur, lambda r: r['wall_s']) / med(base, lambda r: r['wall_s']):.2f}"
                 f" ({med(cur, lambda r: r['wall_s']):.1f} / {med(base, lambda r: r['wall_s']):.1f} s)"]
        if all("cpu_s" in r for r in cur + base):
            parts.append(f"CPU {med(cur, lambda r: r['cpu_s']) / med(base, lambda r: r['cpu_s']):.2f}")
        parts += [f"tuning {med(cur, lambda r: r['stages_s'].get('tuning', 0)) / max(med(base, lambda r: r['stages_s'].get('tuning', 1e-9)), 1e-9):.2f}",
                  f"RSS {med(cur, lambda r: r['peak_rss_mib']) / med(base, lambda r: r['peak_rss_mib']):.2f}",
                  f"J@100% {cur[0]['J_at']['1'] / base[0]['J_at']['1']:.3f}",
                  "J sequence identical" if all(r["J_sequence"] == base[0]["J_sequence"] for r in cur + base)
                  else "J sequence differs"]
        print(f"  {case:34s} seed {seed} {run:6s} n={len(cur)}/{len(base)} " + "  ".join(parts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--cases", default="readme,paper,goals,examples,siso,resume")
    ap.add_argument("--repeat", type=int, default=1, help="run every job this many times (interleaved), for medians")
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--siso-classes", default=",".join(SISO_CLASSES))
    ap.add_argument("--baseline-ref", default=None, help="git revision to compare with (e.g. main, HEAD~3)")
    ap.add_argument("--baseline-python", default=None,
                    help="interpreter for the baseline's designs whose `python -I` imports the baseline's autoctl "
                         "(the sandbox worker runs `python -I`, which ignores PYTHONPATH): a venv whose .pth lists "
                         "the baseline's src and the shared site-packages; default: this interpreter")
    ap.add_argument("--timeout", type=float, default=900.0, help="per design [s]")
    ap.add_argument("--json", default=None, help="write every row to this file")
    ap.add_argument("--keep", default=None, help="keep the run folders under this folder")
    args = ap.parse_args()
    if args.child:
        print(json.dumps(_child(json.loads(args.child))))
        return
    workdir = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="autoctl-bench-time-"))
    workdir.mkdir(parents=True, exist_ok=True)
    seeds = [int(s) for s in args.seeds.split(",")]
    jobs = build_jobs(args.cases.split(","), seeds, workdir, args.siso_classes.split(","))
    trees = [("current", REPO / "src", sys.executable)]
    base_path = None
    if args.baseline_ref:
        base_path = baseline_tree(args.baseline_ref, workdir)
        trees.append(("baseline", base_path / "src", args.baseline_python or sys.executable))
        if not args.baseline_python:
            print("note: without --baseline-python the baseline's sandbox worker imports this tree's autoctl")
    load = os.getloadavg()
    print(f"{len(jobs)} design job(s); load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
          f"{os.cpu_count()} CPUs")
    rows = []
    try:
        for job in [j for j in jobs for _ in range(args.repeat)]:
            for label, src, python in trees:  # interleaved: both trees see the same load
                for row in run_job(job, src, label, workdir, args.timeout, python):
                    rows.append(row)
                    print(f"{row['case']:34s} s{row['seed']} {label:8s} {row['run']:6s} {_fmt(row)}", flush=True)
    finally:
        if base_path is not None:
            shutil.rmtree(base_path, ignore_errors=True)
    if args.baseline_ref:
        print_ratios(rows)
    for r in rows:
        if r["run"] == "resume" and "error" not in r:
            full = next((x for x in rows if x["case"] == r["case"] and x["seed"] == r["seed"]
                         and x["tree"] == r["tree"] and x["run"] == "cold" and "error" not in x), None)
            if full:
                print(f"resume / full ({r['tree']}): wall {r['wall_s'] / full['wall_s']:.2f}, "
                      f"tuning stage {r['stages_s'].get('tuning', 0) / full['stages_s'].get('tuning', 1):.3f}")
    load = os.getloadavg()
    print(f"load average at the end {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
