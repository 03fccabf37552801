"""Design the gas preheater from an FMU of itself and from its Python model: pairing, J, time.

The FMU is built as the tests build it (``tests/plant/fmu_build.py``: the C source in
``tests/plant/fmu_gas_preheater/``, gcc, FMPy's FMI 2.0 headers) with the test side file next to
it, twice: ``fmu_fd`` without directional derivatives (CasADi linearizes it by finite differences)
and ``fmu_exact`` declaring ``providesDirectionalDerivative`` (CasADi uses the FMU's exact forward
mode). A control, ``python_physical``: the Python model with its state scales set to 1 (the FMU's
physical states; the scaled and unscaled RK4 differ by rounding, as the FMU and the Python model
do), to tell what the tuner does with a 1e-14 difference from what the FMU does. Each design is
the README's command, ``autoctl design PLANT --backend template --out DIR
--quiet`` (default preset and budget unless ``--budget``), in a process of its own, the Python
model and the two FMUs in turn, ``--repeats`` times. Recorded per design: wall time, CPU time of the design's
process tree (steadier than wall time on a shared machine), the pairing, the evaluation count, the
baseline and best J; then the FMU/Python ratios of the medians and the largest relative J difference.

    PYTHONPATH=src .venv/bin/python bench/bench_fmu_design.py [--budget N] [--preset paper] [--repeats 1] [--out bench/results/fmu_design]
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "plant"))
PYTHON_MODEL = REPO / "examples" / "gas_preheater" / "gas_preheater_model.py"


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def design(plant: Path, out: Path, budget: int | None, preset: str | None = None) -> dict:
    """One ``autoctl design`` in its own process; its figures from the evidence it wrote."""
    shutil.rmtree(out, ignore_errors=True)
    command = [sys.executable, "-c", "from autoctl.cli import main; raise SystemExit(main())", "design", str(plant), "--backend", "template", "--out", str(out), "--quiet"]
    if budget is not None:
        command += ["--budget", str(budget)]
    if preset is not None:
        command += ["--preset", preset]
    cpu0, t0 = _children_cpu_s(), time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _children_cpu_s() - cpu0
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed ({done.returncode}):\n{done.stderr[-3000:]}")
    evidence = json.loads((out / "evidence.json").read_text())
    return {"plant": plant.name, "wall_s": round(wall, 1), "cpu_s": round(cpu, 1),
            "pairing": [f"{p['cv']}<-{p['mv']}" for p in evidence["pairing"]["pairs"]],
            "evaluations": len(evidence["tuning"]["evaluations"]),
            "J_baseline": evidence["comparison"]["baseline"]["metrics"]["objective"],
            "J_best": evidence["tuning"]["best_objective"],
            "stages_s": {s["name"]: round(s["wall_time_s"], 1) for s in evidence["stages"]},
            "fmu": evidence["plant"].get("fmu")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=None, help="BO evaluations (default: the README's, none given)")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--preset", default=None, help="the design preset (default: the README's, none given)")
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results" / "fmu_design")
    parser.add_argument("--plants", default="python,python_physical,fmu_fd,fmu_exact",
                        help="which designs to run (the summary compares each with 'python', run or on file)")
    args = parser.parse_args()
    from fmu_build import GAS_SIDE_FILE, build_fmu

    args.out.mkdir(parents=True, exist_ok=True)
    physical = args.out / "gas_preheater_physical_model.py"
    text = PYTHON_MODEL.read_text()
    for name in ("S_MASS", "S_TEMP"):
        text = text.replace(f"\n{name} = ", f"\n{name} = 1.0  # was ", 1)
    physical.write_text(text)
    plants = {"python": PYTHON_MODEL, "python_physical": physical}
    for label, exact in (("fmu_fd", False), ("fmu_exact", True)):
        plants[label] = build_fmu(args.out, name=f"gas_preheater_{label}", directional_derivatives=exact)
        (args.out / f"gas_preheater_{label}.fmu.toml").write_text(GAS_SIDE_FILE)
    chosen = args.plants.split(",")
    results = args.out / "rows.jsonl"
    rows = [json.loads(line) for line in results.read_text().splitlines()] if results.is_file() else []
    rows = [r for r in rows if r["label"] not in chosen]  # rows of other plants kept from earlier runs
    for repeat in range(args.repeats):
        for label in chosen:
            row = {"label": label, "repeat": repeat, **design(plants[label], args.out / f"run_{label}_{repeat}", args.budget, args.preset)}
            rows.append(row)
            print(json.dumps(row), flush=True)
    results.write_text("".join(json.dumps(r) + "\n" for r in rows))
    plants = {label: plants[label] for label in plants if any(r["label"] == label for r in rows)}
    by = {label: [r for r in rows if r["label"] == label] for label in plants}
    median = {label: {k: statistics.median(r[k] for r in by[label]) for k in ("wall_s", "cpu_s")} for label in by}
    python = by["python"][0]
    summary = {"budget": args.budget, "preset": args.preset, "repeats": args.repeats, "median": median}
    python_z = json.loads((args.out / "run_python_0" / "evidence.json").read_text())["tuning"]["evaluations"]
    for label in [name for name in plants if name != "python"]:
        z = json.loads((args.out / f"run_{label}_0" / "evidence.json").read_text())["tuning"]["evaluations"]
        apart = [k for k, (a, b) in enumerate(zip(python_z, z)) if max(abs(p - q) for p, q in zip(a["z"], b["z"])) > 1e-6]
        summary[label] = {
            "first_evaluation_apart_1e-6": apart[0] if apart else None,
            "same_pairing": all(r["pairing"] == python["pairing"] for r in by[label]),
            "J_best": by[label][0]["J_best"],
            "rel_J_best_diff": max(abs(r["J_best"] - python["J_best"]) / abs(python["J_best"]) for r in by[label]),
            "rel_J_baseline_diff": max(abs(r["J_baseline"] - python["J_baseline"]) / abs(python["J_baseline"])
                                       for r in by[label]),
            "wall_ratio_over_python": round(median[label]["wall_s"] / median["python"]["wall_s"], 2),
            "cpu_ratio_over_python": round(median[label]["cpu_s"] / median["python"]["cpu_s"], 2),
        }
    summary["J_python"] = python["J_best"]
    (args.out / "summary.json").write_text(json.dumps({"rows": rows, "summary": summary}, indent=1))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
