"""Export every example plant's design, and time an FMU plant against its Python model.

For each example model: a short design (template backend), then

* the C export compiled with gcc (-Wall -Wextra -pedantic -Werror on the wrapper), its undefined
  symbols (only the math library may be needed), and the compiled step against the runtime
  controller on the replayed measurements (max relative difference of u);
* the Structured Text export parsed by blark (a real IEC 61131-3 parser), and its parse time;
* result.to_control(): the margins recomputed from the exported systems against the evidence's
  (equal = every loop's GM, PM, Ms and crossover identical, and the eigenvalues).

Then the gas preheater as an FMU (built from tests/plant/fmu_gas_preheater, as the tests build it)
against the Python model: one closed-loop simulation of the design scenario on each (the engine,
no JIT on either), the wall-time ratio and the largest relative trajectory difference.

    PYTHONPATH=src .venv/bin/python bench/bench_export.py [--budget 14] [--out bench/results/export]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "export"))
sys.path.insert(0, str(REPO / "tests" / "plant"))
EXAMPLES = ["gas_preheater/gas_preheater_model.py", "quadruple_tank/quadruple_tank_model.py",
            "quadruple_tank_nmp/quadruple_tank_nmp_model.py", "three_tank/three_tank_model.py",
            "wood_berry/wood_berry_model.py", "cstr_unstable/cstr_model.py"]


def export_checks(model: Path, out: Path, budget: int) -> dict:
    import autoctl
    from autoctl.evidence.record import load_trajectories
    from autoctl.export.c_code import write_c
    from autoctl.export.structured_text import write_st
    from blark import parse_source_code
    from compiled import CompiledController, compile_export, undefined_symbols

    row: dict = {"plant": model.stem}
    t0 = time.perf_counter()
    try:
        result = autoctl.design(model, backend="template", out_dir=out / model.stem, budget=budget, n_mesh=0,
                                resume=False)
    except Exception as exc:  # a design that fails is reported, not exported
        return {**row, "design": f"failed: {type(exc).__name__}: {str(exc)[:120]}"}
    row["design_s"] = round(time.perf_counter() - t0, 1)
    law = result.controller.law
    row["loops"] = ", ".join(f"{lp.cv}<-{lp.mv} ({'PID' if i in law.spec.pid_loops else 'PI'})"
                             for i, lp in enumerate(law.spec.loops))
    export = write_c(law, out / model.stem / "c", name="ctrl")
    library = compile_export(export, out / model.stem / "c" / "build")
    row["c_externals"] = sorted(undefined_symbols(library) - {"_ITM_deregisterTMCloneTable", "_ITM_registerTMCloneTable",
                                                              "__cxa_finalize", "__gmon_start__"})
    compiled, runtime = CompiledController(library, "ctrl", n_u=len(law.mvs)), result.controller
    replay = load_trajectories(result.out_dir / "trajectories.npz")["optimized"]
    diffs = []
    for k in range(0, min(len(replay["t"]), 4000)):
        a = compiled.step(replay["y"][k], replay["r"][k], replay["d"][k])
        b = runtime.step(replay["y"][k], replay["r"][k], replay["d"][k])
        diffs.append(np.abs(a - b) / np.maximum(np.abs(replay["u"]).max(axis=0), 1e-300))
    row["c_vs_runtime_u_rel"] = float(np.max(diffs))
    st = write_st(law, out / model.stem / "st", name="ctrl")
    t0 = time.perf_counter()
    parsed = parse_source_code(st.structured_text.read_text())
    row["st_parses"] = parsed.exception is None
    row["st_parse_s"] = round(time.perf_counter() - t0, 1)
    row["st_statements"] = len(parsed.transform().items[0].body.statements)
    recorded = json.loads((result.out_dir / "evidence.json").read_text())["robustness"]
    if recorded is None:
        row["margins_equal"] = "no linearization"
    else:
        again = result.to_control().robustness().to_dict()
        row["margins_equal"] = all(again[k] == recorded["optimized"][k] for k in ("loops", "eigenvalues"))
    return row


def fmu_ratio(out: Path) -> dict:
    import autoctl
    from autoctl.controller import ControllerSpec
    from autoctl.simulation import ClosedLoopEngine, Scenario
    from autoctl.simulation.engine import EngineSettings
    from fmu_build import GAS_SIDE_FILE, build_fmu

    run = out / "gas_preheater_model"
    evidence = json.loads((run / "evidence.json").read_text())
    spec = ControllerSpec.model_validate(evidence["controller_spec"])
    scenario = Scenario.model_validate(evidence["scenario"])
    theta = np.array(evidence["tuning"]["best_theta"])
    engine = evidence["configuration"]["engine"]
    fmu = build_fmu(out)
    (out / "gas_preheater.fmu.toml").write_text(GAS_SIDE_FILE)
    settings = EngineSettings(dt_control_s=engine["dt_control_s"], rk4_substeps=engine["rk4_substeps"], jit=False)
    times, results = {}, {}
    for label, source in (("python", REPO / "examples/gas_preheater/gas_preheater_model.py"), ("fmu", fmu)):
        plant = autoctl.load_plant(source)
        closed = ClosedLoopEngine(plant, spec, scenario, settings)
        closed.simulate(theta)  # build once
        t0 = time.perf_counter()
        results[label] = closed.simulate(theta)
        times[label] = time.perf_counter() - t0
    a, b = results["fmu"], results["python"]
    rel = max(float(np.max(np.abs(getattr(a, f) - getattr(b, f)) / np.max(np.abs(getattr(b, f)), axis=0)))
              for f in ("y", "u"))
    from autoctl.simulation.metrics import compute_metrics

    j_fmu, j_py = compute_metrics(a).objective, compute_metrics(b).objective
    return {"steps": len(a.t), "python_s": round(times["python"], 3), "fmu_s": round(times["fmu"], 3),
            "ratio_fmu_over_python": round(times["fmu"] / times["python"], 2), "max_rel_trajectory_diff": rel,
            "J_python": j_py, "J_fmu": j_fmu, "J_rel_diff": abs(j_fmu - j_py) / abs(j_py)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=14)
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results" / "export")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rows = [export_checks(REPO / "examples" / name, args.out, args.budget) for name in EXAMPLES]
    for row in rows:
        print(json.dumps(row))
    print(json.dumps({"fmu": fmu_ratio(args.out)}))


if __name__ == "__main__":
    main()
