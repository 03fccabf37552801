"""Overhead of the sandbox's OS isolation: per sandboxed run and per template design.

Per run: a trivial module (``return 1``) and the template pairing module (real plant probes) through
:func:`run_in_sandbox`, with the full confinement (bubblewrap) and with the degraded launcher
(the confinement autoctl had before issue 9), alternating, in one process.

Per design: the README's main job (``autoctl design examples/gas_preheater/... --backend template``,
fresh output folder, no artifact cache) with this checkout's ``.venv`` and with a reference
checkout's (default ``/work/main``), alternating, so both see the same machine load. The result is
the median wall time of each and their ratio.

With ``--reference degraded`` the reference is this same checkout with the degraded launcher
(no bubblewrap, namespaces, seccomp allow list or minimal view; the confinement before issue 9),
so the ratio is the whole OS layer's cost on a template design, nothing else differing.

Per strategy (``--strategies N``): the generate stage alone (``run_design_generation`` on the gas
preheater with the template backend, no artifact cache), each run in a fresh interpreter, this
checkout's and the reference's alternating; per strategy the time of its validation (policy, the
sandboxed job, the strategy's checks) from the generation records, and the stage's wall time. The
records of this checkout also say how long each job waited for the worker and which worker ran it.

Usage (repository root): ``.venv/bin/python bench/bench_sandbox.py [--reference /work/main | degraded]
[--reference-python PATH] [--runs 10] [--designs 3] [--strategies 5]``. To compare with a commit before the OS
layer, unpack it (``git archive <commit> | tar -x -C /tmp/base``) and give an interpreter whose
``sys.path`` puts ``/tmp/base/src`` first (a venv with a ``.pth`` listing it and this ``.venv``'s
site-packages).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MODEL = "examples/gas_preheater/gas_preheater_model.py"


def per_run(runs: int) -> dict[str, dict[str, float]]:
    from autoctl.generation import isolation
    from autoctl.generation.sandbox import SandboxLimits, run_in_sandbox

    sys.path.insert(0, str(REPO / "tests"))
    from support.modules import template_module_text  # noqa: E402 - test support, bench only

    pairing = template_module_text("gas_preheater", "pairing")
    plant = {"plant_path": str(REPO / MODEL), "dt_control_s": 0.25, "solve_steady_state": False}
    modules = {"trivial": ("def f(ctx):\n    return 1\n", "f", {}), "template pairing": (pairing, "select_pairing", plant)}
    full = isolation.host_support()
    degraded = isolation.HostSupport(None, False, False, ("benchmark: degraded launcher",))
    limits = SandboxLimits(timeout_s=60.0)
    times: dict[str, dict[str, list[float]]] = {name: {"full": [], "degraded": []} for name in modules}
    original = isolation.host_support
    try:
        for name, (source, entry, spec) in modules.items():
            for mode in ("full", "degraded"):  # warm-up: caches, page cache
                isolation.host_support = (lambda s=full if mode == "full" else degraded: s)
                run_in_sandbox(source, entry=entry, context_spec=spec, limits=limits)
            for _ in range(runs):
                for mode, support in (("full", full), ("degraded", degraded)):
                    isolation.host_support = lambda s=support: s
                    start = time.perf_counter()
                    run_in_sandbox(source, entry=entry, context_spec=spec, limits=limits)
                    times[name][mode].append(time.perf_counter() - start)
    finally:
        isolation.host_support = original
    return {name: {mode: statistics.median(values) for mode, values in by_mode.items()} for name, by_mode in times.items()}


# The CLI with the degraded launcher forced (what the tier-2 suite's AUTOCTL_TIER2_DEGRADED does).
_DEGRADED_CLI = ("import sys; from autoctl.generation import isolation; "
                 "forced = isolation.HostSupport(None, False, False, ('benchmark: degraded launcher',)); "
                 "isolation.host_support = lambda: forced; from autoctl.cli import main; sys.exit(main())")


def per_design(reference: Path | None, reference_python: Path, designs: int) -> dict[str, dict[str, float]]:
    """Median wall time of the whole CLI run and of its generate stage (from evidence.json).

    ``reference=None``: the reference is this checkout with the degraded launcher.
    """
    python = REPO / ".venv/bin/python"
    if not python.exists():  # a git worktree without its own venv: the shared one, this src first
        python = Path(sys.executable)
    if reference is None:
        runs = (("this checkout", REPO, python), ("reference", REPO, python))
    else:
        runs = (("this checkout", REPO, python), ("reference", reference, reference_python))
    times: dict[str, dict[str, list[float]]] = {label: {"total": [], "generate": []} for label, _, _ in runs}
    launchers: dict[str, set[str]] = {}
    for _ in range(designs):
        for label, root, python in runs:
            with tempfile.TemporaryDirectory() as out:
                start = time.perf_counter()
                degraded = reference is None and label == "reference"
                entry = ["-c", _DEGRADED_CLI] if degraded else ["-m", "autoctl.cli"]
                proc = subprocess.run([str(python), *entry, "design", MODEL, "--backend", "template", "--out",
                                       out, "--quiet", "--no-cache"], cwd=root,
                                      capture_output=True, text=True,
                                      env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "PYTHONPATH": str(root / "src")})
                if proc.returncode != 0:
                    raise SystemExit(f"{label}: the design failed ({proc.returncode}): {proc.stderr[-1500:]}")
                times[label]["total"].append(time.perf_counter() - start)
                evidence = json.loads((Path(out) / "evidence.json").read_text())
                stages = evidence["stages"]
                for attempt in evidence.get("generation_attempts") or []:
                    for fact in attempt.get("isolation") or []:
                        if fact.startswith("launcher: "):
                            launchers.setdefault(label, set()).add(fact)
                times[label]["generate"].append(next(s["wall_time_s"] for s in stages if s["name"] == "generate"))
    for label, facts in launchers.items():
        print(f"{label}: {'; '.join(sorted(facts))}")
    return {label: {k: statistics.median(v) for k, v in by.items()} for label, by in times.items()}


def generation_child() -> None:
    """One generate stage in this interpreter (whichever autoctl it imports); its records as JSON on stdout."""
    t0 = time.perf_counter()
    from autoctl.backends.template import TemplateBackend
    from autoctl.generation.pipeline import run_design_generation
    from autoctl.orchestration.stages import plant_description
    from autoctl.plant import load_plant

    plant = load_plant(str(REPO / MODEL))
    t_loaded = time.perf_counter()
    with tempfile.TemporaryDirectory() as work:
        outcome = run_design_generation(plant, TemplateBackend(), workdir=work, metadata=plant_description(plant))
    t_done = time.perf_counter()
    attempts = [{key: record.as_dict().get(key) for key in ("task", "validation_time_s", "sandbox_startup_time_s",
                                                             "sandbox_job_time_s", "sandbox_worker")}
                for record in outcome.attempts]
    print(json.dumps({"import_and_load_s": t_loaded - t0, "generation_s": t_done - t_loaded, "attempts": attempts}))


def per_strategy(reference_python: Path, runs: int) -> dict[str, dict[str, list[float]]]:
    """Per strategy and in total, the validation times of this checkout and the reference, alternating."""
    pythons = (("this checkout", Path(sys.executable)), ("reference", reference_python))
    times: dict[str, dict[str, list[float]]] = {label: {} for label, _ in pythons}
    for _ in range(runs):
        for label, python in pythons:
            proc = subprocess.run([str(python), str(Path(__file__).resolve()), "--generation-child"], cwd=REPO,
                                  capture_output=True, text=True, env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"})
            if proc.returncode != 0:
                raise SystemExit(f"{label}: the generate stage failed ({proc.returncode}): {proc.stderr[-1500:]}")
            row = json.loads(proc.stdout.strip().splitlines()[-1])
            by = times[label]
            by.setdefault("generate stage", []).append(row["generation_s"])
            for attempt in row["attempts"]:
                by.setdefault(attempt["task"], []).append(attempt["validation_time_s"])
                if attempt.get("sandbox_job_time_s") is not None:
                    by.setdefault(attempt["task"] + " (sandboxed job)", []).append(attempt["sandbox_job_time_s"])
                    by.setdefault(attempt["task"] + " (waiting for the worker)", []).append(attempt["sandbox_startup_time_s"])
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", default="/work/main",
                        help="checkout to compare with, or 'degraded' (this checkout, degraded launcher)")
    parser.add_argument("--reference-python", type=Path, default=None,
                        help="interpreter whose `import autoctl` is the reference's (default <reference>/.venv/bin/python)")
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--designs", type=int, default=3)
    parser.add_argument("--strategies", type=int, default=0, help="runs of the generate stage alone, per tree")
    parser.add_argument("--generation-child", action="store_true", help=argparse.SUPPRESS)
    options = parser.parse_args()
    if options.generation_child:
        generation_child()
        return
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if options.strategies:
        python = options.reference_python or Path(options.reference) / ".venv/bin/python"
        times = per_strategy(python, options.strategies)
        ours, theirs = times["this checkout"], times["reference"]
        print(f"per strategy, median of {options.strategies} generate stages (fresh interpreter each, alternating):")
        for name in ours:
            line = f"  {name:45s} this checkout {statistics.median(ours[name]):7.3f} s"
            if name in theirs:
                reference = statistics.median(theirs[name])
                line += f"  reference {reference:7.3f} s  ratio {statistics.median(ours[name]) / reference:.3f}"
            print(line)
        print(f"load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        if not options.runs and not options.designs:
            return
    for name, by_mode in (per_run(options.runs) if options.runs else {}).items():
        print(f"per run, {name}: full {by_mode['full'] * 1e3:.0f} ms, degraded {by_mode['degraded'] * 1e3:.0f} ms, "
              f"overhead {(by_mode['full'] - by_mode['degraded']) * 1e3:+.0f} ms")
    if options.designs:
        reference = None if options.reference == "degraded" else Path(options.reference)
        python = options.reference_python or (reference or REPO) / ".venv/bin/python"
        design = per_design(reference, python, options.designs)
        for part in ("total", "generate"):
            ours, theirs = design["this checkout"][part], design["reference"][part]
            print(f"template design, {part}: this checkout {ours:.2f} s, reference {theirs:.2f} s, ratio {ours / theirs:.3f}")


if __name__ == "__main__":
    main()
