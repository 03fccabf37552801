"""Designs on plants nobody tuned the defaults for: every example plant, and a generated SISO suite.

Each plant goes through ``autoctl.design`` with the default preset (``auto``) and no options, as a
new user's ``autoctl design MODEL.py`` would. Per plant it records: success and wall time; the
pairing; T_block in the model's unit; J0 -> J*; the end-of-segment set-point offset (max over CVs
and set-point segments, % of the step) of the optimized controller; whether the sampled,
linearized closed loop is stable; the worst loop-at-a-time PM, GM and Ms (others closed,
python-control on the linearization); how many gains sit on a face of the final box; and the
per-CV MAE change. The SISO suite (``bench/siso_suite.py``) reports per class the rate of designs
that finish stable with offset <= 1 %.

Run from the repository root::

    .venv/bin/python bench/bench_generality.py examples            # the example plants
    .venv/bin/python bench/bench_generality.py plantwide --budget 12  # the plantwide classes
    .venv/bin/python bench/bench_generality.py columns              # the two distillation columns
    .venv/bin/python bench/bench_generality.py siso --n 20          # the SISO suite, 20 per class
    .venv/bin/python bench/bench_generality.py siso --n 20 --budget 12
    .venv/bin/python bench/bench_generality.py variants --n 20 --budget 16  # drawn plantwide variants

Results go to ``bench/results/generality_<what>.json`` and a Markdown table to stdout.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = [
    "examples/gas_preheater/gas_preheater_model.py",
    "examples/quadruple_tank/quadruple_tank_model.py",
    "examples/quadruple_tank_nmp/quadruple_tank_nmp_model.py",
    "examples/three_tank/three_tank_model.py",
    "examples/cstr_unstable/cstr_model.py",
    "examples/wood_berry/wood_berry_model.py",
]
#: Textbook plants of the plantwide classes (examples/plantwide, each documented with its source):
#: a conserved total, a double integrator, spare MVs, a monitored CV, a reactor near a yield maximum,
#: a buffered pH tank whose gain triples a pH unit away (the validation steps beyond the scenario).
PLANTWIDE = [
    "examples/plantwide/conserved_tanks_model.py",
    "examples/plantwide/surge_tank_rate_model.py",
    "examples/plantwide/reactor_four_inputs_model.py",
    "examples/plantwide/reactor_monitored_model.py",
    "examples/plantwide/van_de_vusse_model.py",
    "examples/plantwide/ph_buffer_model.py",
]
#: The large ones, run apart (minutes each): Skogestad's column A in LV configuration (41 states,
#: RGA 40) and with free condenser and reboiler holdups (43 states, 4x4, two level integrators).
COLUMNS = [
    "examples/plantwide/distillation_lv_model.py",
    "examples/plantwide/distillation_levels_model.py",
]


def margins_of(result) -> dict:
    """Stability and worst loop-at-a-time margins of the optimized controller on the sampled loop, from
    analysis.robustness: the definitions the tuner's margin screen and the report use (fixed modes
    judged apart, PID filters and a decoupler included; GM the factor up *or down*, 2026-12-25 on:
    before, PI designs were read by loop_design's python-control ``stability_margins``, GM up only)."""
    from autoctl.analysis.linear import linearize
    from autoctl.analysis.robustness import analyze_robustness, pi_loops_from_spec, spec_input_mixing

    plant, spec, theta = result.plant, result.controller_spec, result.best_theta
    r = analyze_robustness(linearize(plant), pi_loops_from_spec(spec, plant, theta),
                           sample_time_s=result.engine.settings.dt_control_s, mimo=False,
                           decoupler=spec_input_mixing(spec, plant))
    return {"stable": bool(r.stable), "pm_deg": r.min_phase_margin_deg, "gm": r.min_gain_margin,
            "ms": r.max_sensitivity_peak}


def gains_on_faces(result) -> int:
    box = result.evidence.tuning
    lo, hi, th = np.array(box.box_lower), np.array(box.box_upper), np.array(box.best_theta)
    return int(np.sum(np.isclose(th, lo, rtol=1e-6) | np.isclose(th, hi, rtol=1e-6)))


def _validation(checked) -> str:
    """'passed/steps' of the optimized controller on the validation steps beyond the scenario, with what failed."""
    if not checked or not checked.get("steps"):
        return "—"
    steps = checked["steps"]
    passed = sum(row["optimized"]["verdict"] == "passed" for row in steps)
    flagged = "; ".join(checked.get("optimized_flagged") or [])
    return f"{passed}/{len(steps)}" + (f" ({flagged})" if flagged else "")


def _all_passed(validation: str | None) -> bool:
    """A :func:`_validation` cell whose steps all passed ('4/4'); a design with nothing to validate counts."""
    if not validation or validation == "—":
        return True
    passed, _, total = validation.split(" ")[0].partition("/")
    return passed == total


def run_one(path: str, out_root: Path, **options) -> dict:
    import autoctl

    name = Path(path).stem
    row = {"plant": name, "path": str(path)}
    t0 = time.perf_counter()
    try:
        res = autoctl.design(path, "template", out_dir=out_root / name, resume=False, **options)
    except Exception as exc:  # a failed design is a result here, with its reason
        row.update(success=False, wall_time_s=time.perf_counter() - t0, error=f"{type(exc).__name__}: {exc}"[:400])
        return row
    row["wall_time_s"] = time.perf_counter() - t0
    ev = res.evidence
    pa = ev.plant_analysis
    per_cv = {}
    for cv, m0 in res.baseline_metrics.per_cv.items():
        m1 = res.best_metrics.per_cv[cv]
        per_cv[cv] = (m1.mae - m0.mae) / m0.mae * 100 if m0.mae else 0.0
    row.update(
        success=not (res.best.failed or res.baseline.failed),
        pairing=", ".join(f"{p.cv}-{p.mv}" for p in res.pairing.pairs),
        time_unit=res.plant.time_unit,
        t_block=res.scenario.t_block_s,
        dt=res.engine.settings.dt_control_s,
        open_loop_unstable=bool(pa["linearization"]["open_loop_unstable"]),
        J0=res.baseline_metrics.objective, J=res.best_metrics.objective,
        offset_percent=100 * pa["setpoint_offsets"]["optimized"]["max"],
        offset_baseline_percent=100 * pa["setpoint_offsets"]["baseline"]["max"],
        gains_on_faces=gains_on_faces(res), n_gains=len(res.best_theta),
        mae_change_percent=per_cv,
        initial_gains=(res.controller_spec.rationale or "")[-160:],
        validation=_validation(ev.validation),
    )
    try:
        row.update(margins_of(res))
    except Exception as exc:
        row.update(stable=bool(pa["closed_loop"]["optimized"]["stable"]), margin_error=str(exc)[:200])
    return row


def _fmt(v, spec=".3g"):
    return "—" if v is None else format(v, spec)


def examples_table(rows) -> str:
    head = ("| plant | ok | wall [s] | pairing | T_block | J0 → J* | offset [% step] | stable | PM [°] | GM | Ms | "
            "on faces | MAE change per CV [%] | validation steps passed |\n|" + " --- |" * 14)
    lines = [head]
    for r in rows:
        if not r["success"]:
            lines.append(f"| {r['plant']} | **no** | {r['wall_time_s']:.1f} | {r.get('error', '')[:120]} |" + " |" * 10)
            continue
        mae = ", ".join(f"{k} {v:+.1f}" for k, v in r["mae_change_percent"].items())
        lines.append(
            f"| {r['plant']} | yes | {r['wall_time_s']:.1f} | {r['pairing']} | {r['t_block']:.4g} {r['time_unit']} | "
            f"{r['J0']:.3e} → {r['J']:.3e} | {r['offset_percent']:.2f} | {'yes' if r.get('stable') else 'NO'} | "
            f"{_fmt(r.get('pm_deg'), '.0f')} | {_fmt(r.get('gm'), '.2f')} | {_fmt(r.get('ms'), '.2f')} | "
            f"{r['gains_on_faces']}/{r['n_gains']} | {mae} | {r.get('validation', '—')} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=("examples", "plantwide", "columns", "siso", "variants"))
    ap.add_argument("--n", type=int, default=20, help="SISO plants per class")
    ap.add_argument("--budget", type=int, default=None, help="tuning evaluations (default: design()'s default)")
    ap.add_argument("--seed", type=int, default=0, help="SISO suite seed")
    ap.add_argument("--classes", nargs="*", default=None)
    args = ap.parse_args(argv)
    options = {} if args.budget is None else {"budget": args.budget}
    results_dir = ROOT / "bench" / "results"
    results_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="autoctl-generality-") as tmp:
        tmp = Path(tmp)
        rows = []
        if args.what in ("examples", "plantwide", "columns"):
            for path in {"examples": EXAMPLES, "plantwide": PLANTWIDE, "columns": COLUMNS}[args.what]:
                row = run_one(str(ROOT / path), tmp / "runs", **options)
                rows.append(row)
                print(json.dumps(row, default=float), file=sys.stderr, flush=True)
            (results_dir / f"generality_{args.what}.json").write_text(json.dumps(rows, indent=1, default=float))
            print(examples_table(rows))
            return 0
        sys.path.insert(0, str(ROOT / "bench"))
        if args.what == "variants":
            from plantwide_variants import CLASSES, write_variants

            suite = [(cls, path) for cls, path, _ in write_variants(tmp / "models", n_per_class=args.n, seed=args.seed,
                                                                    classes=args.classes)]
            name = f"generality_variants_n{args.n}.json"
        else:
            from siso_suite import CLASSES, write_suite

            suite = write_suite(tmp / "models", n_per_class=args.n, seed=args.seed)
            name = f"generality_siso_n{args.n}.json"
        classes = args.classes or list(CLASSES)
        for cls, path in suite:
            if cls not in classes:
                continue
            try:
                row = run_one(str(path), tmp / "runs", **({"jit": False} if args.what == "siso" else {}), **options)
            except Exception:
                row = {"plant": path.stem, "success": False, "error": traceback.format_exc()[-300:]}
            row["class"] = cls
            rows.append(row)
            print(json.dumps({k: row.get(k) for k in ("plant", "success", "stable", "offset_percent", "wall_time_s",
                                                       "error")}, default=float), file=sys.stderr, flush=True)
        (results_dir / name).write_text(json.dumps(rows, indent=1, default=float))
        print("| class | plants | finished | stable, offset ≤ 1 % | rate | and every validation step passed | rate | "
              "median wall [s] |\n| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
        for cls in classes:
            rs = [r for r in rows if r["class"] == cls]
            done = [r for r in rs if r.get("success")]
            good = [r for r in done if r.get("stable") and r.get("offset_percent", 100) <= 1.0]
            validated = [r for r in good if _all_passed(r.get("validation"))]
            wall = np.median([r["wall_time_s"] for r in rs if "wall_time_s" in r]) if rs else float("nan")
            print(f"| {cls} | {len(rs)} | {len(done)} | {len(good)} | {100 * len(good) / max(len(rs), 1):.0f} % | "
                  f"{len(validated)} | {100 * len(validated) / max(len(rs), 1):.0f} % | {wall:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
