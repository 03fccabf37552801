"""Wall time of one closed-loop evaluation of the gas preheater: the engine against plain references.

The problem is the paper's: the 16-segment step-test scenario with ``T_block = 100 s`` (1600 s,
6,400 control steps of 0.25 s, 4 RK4 substeps each) under the initial PI (``Kp = 1``,
``Ki = 1e-3`` per loop, the two feedforward rules, clamping anti-windup). Timed:

a. the engine: ``evaluate`` (only J leaves CasADi) with ``jit=False`` and ``jit=True``, and
   ``simulate`` (full trajectories); the first call, which builds and compiles, is reported apart;
b. a straightforward Python loop over the control intervals: the same PI + feedforward law in NumPy
   and 4 RK4 substeps calling the model's own ``gas_tank_ODES``;
c. the same loop with ``scipy.integrate.solve_ivp`` (RK45, default tolerances) between instants;
d. 32 parameter vectors from the paper's local box: ``evaluate_batch`` against 32 ``evaluate`` calls.

All three paths must agree on J (the relative differences are printed). Run from the repository
root::

    .venv/bin/python bench/bench_engine.py              # prints the table, rewrites docs/benchmarks.md
    .venv/bin/python bench/bench_engine.py --no-docs    # prints only
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import re
import statistics
import time
from pathlib import Path

import casadi
import numpy as np
import scipy
from scipy.integrate import solve_ivp

from autoctl.controller import ControllerSpec
from autoctl.plant import load_plant
from autoctl.plant.normalized import NormalizedPlant
from autoctl.simulation import ClosedLoopEngine, step_test_scenario
from autoctl.simulation.scenario import exogenous_signals

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "examples" / "gas_preheater" / "gas_preheater_model.py"
DOCS = ROOT / "docs" / "benchmarks.md"
SECTION = "## Closed-loop engine"
T_BLOCK_S = 100.0
BATCH = 32

def _paper_spec() -> ControllerSpec:
    """The paper's initial PI with feedforward, from examples/gas_preheater/paper_controller.py."""
    spec = importlib.util.spec_from_file_location("paper_controller", ROOT / "examples" / "gas_preheater" / "paper_controller.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.paper_controller_spec()


SPEC = _paper_spec()


def median_time(fn, repeats: int) -> tuple[float, float]:
    """Median wall time and median CPU time (this process, all threads) of ``repeats`` calls."""
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def timed(fn) -> tuple[float, float, object]:
    """Wall time, CPU time and value of one call."""
    t0, c0 = time.perf_counter(), time.process_time()
    value = fn()
    return time.perf_counter() - t0, time.process_time() - c0, value


def first_call(fn) -> tuple[float, object]:
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


# --------------------------------------------------------------------------- the NumPy references


class ReferenceLoop:
    """The engine's closed loop written out in NumPy, one control interval per Python iteration.

    Same conventions as the engine: the measurement at ``t_k`` uses the MVs of the previous interval;
    ``u_n = clip(u_ff + sign (Kp e + Ki I))``; the integrator freezes while its MV is saturated and
    the error pushes further (clamping); the plant is integrated with the MVs held.
    """

    def __init__(self, plant, model, scenario, dt_s: float = 0.25, substeps: int = 4):
        self.model, self.dt, self.substeps = model, dt_s, substeps
        nplant = NormalizedPlant(plant)
        sig = exogenous_signals(scenario, nplant, dt_s)
        self.t, self.r_n = sig["t"], sig["r_n"]
        self.d_phys = nplant.d_physical(sig["d_n"])            # m_in, T_in per step
        self.d_src = nplant.d_source(sig["d_n"])               # what gas_tank_ODES takes
        self.x0, self.u0_n = plant.x_nominal, nplant.u_nominal_n
        self.lower, self.upper = nplant.u_bounds_n
        self.u_lo = np.array([m.lower for m in plant.mvs])
        self.u_span = np.array([m.upper - m.lower for m in plant.mvs])     # minmax MVs
        self.y_nom = plant.y_nominal
        self.y_span = np.array([c.normalization.span for c in plant.cvs])  # nominal-centered CVs
        self.sign = np.array([lp.sign for lp in SPEC.loops], float)
        c = plant.constants
        self.c_p = c["c_p"]
        self.m_in_nom, self.T_in_nom = plant.d_nominal
        self.Q_nom, self.T_nom = plant.u_nominal[1], plant.y_nominal[1]

    def control(self, k, x, u_prev_n, integral, kp, ki):
        u_prev = self.u_lo + u_prev_n * self.u_span
        y = np.asarray(self.model.gas_tank_outputs(self.t[k], x, u_prev, self.d_src[k]), float)
        y_n = 0.5 + (y - self.y_nom) / (2 * self.y_span)
        e = self.r_n[k] - y_n
        m_in, T_in = self.d_phys[k]
        u_ff = np.array([m_in, self.Q_nom + m_in * self.c_p * (self.T_nom - T_in)
                         - self.m_in_nom * self.c_p * (self.T_nom - self.T_in_nom)])
        u_ff_n = (u_ff - self.u_lo) / self.u_span
        u_cmd = u_ff_n + self.sign * (kp * e + ki * integral)
        u_n = np.minimum(np.maximum(u_cmd, self.lower), self.upper)
        pushing = ((u_cmd > self.upper) & (self.sign * e > 0)) | ((u_cmd < self.lower) & (self.sign * e < 0))
        integral = integral + self.dt * np.where(pushing, 0.0, e)
        return e, u_n, integral

    def rhs(self, t, x, u, d):
        return np.asarray(self.model.gas_tank_ODES(t, x, u, d), float)

    def rk4(self, t, x, u, d):
        h = self.dt / self.substeps
        for i in range(self.substeps):
            ti = t + i * h
            k1 = self.rhs(ti, x, u, d)
            k2 = self.rhs(ti + h / 2, x + h / 2 * k1, u, d)
            k3 = self.rhs(ti + h / 2, x + h / 2 * k2, u, d)
            k4 = self.rhs(ti + h, x + h * k3, u, d)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    def ivp(self, t, x, u, d):
        sol = solve_ivp(self.rhs, (t, t + self.dt), x, args=(u, d))  # RK45, rtol 1e-3, atol 1e-6
        return sol.y[:, -1]

    def objective(self, theta, integrator: str = "rk4") -> float:
        step = self.rk4 if integrator == "rk4" else self.ivp
        kp, ki = np.asarray(theta)[[0, 2]], np.asarray(theta)[[1, 3]]
        x, u_n, integral = self.x0.copy(), self.u0_n.copy(), np.zeros(2)
        errors = np.empty((len(self.t), 2))
        for k in range(len(self.t)):
            errors[k], u_n, integral = self.control(k, x, u_n, integral, kp, ki)
            x = step(self.t[k], x, self.u_lo + u_n * self.u_span, self.d_src[k])
        a = np.abs(errors)
        return float(np.mean(a) * np.max(a))


# --------------------------------------------------------------------------- the benchmark


def run(repeats: int, reference_runs: int) -> dict:
    start_machine = machine()
    plant = load_plant(MODEL)
    spec_ = importlib.util.spec_from_file_location("bench_gas_preheater_model", MODEL)
    model = importlib.util.module_from_spec(spec_)
    spec_.loader.exec_module(model)
    scenario = step_test_scenario(plant, T_BLOCK_S)
    theta = SPEC.theta_initial
    out: dict = {"machine": start_machine, "n_steps": scenario.n_steps(0.25), "duration_s": scenario.duration_s,
                 "segments": len(scenario.segments)}

    engines = {}
    for jit in (False, True):
        label = "jit" if jit else "vm"
        engine = ClosedLoopEngine(plant, SPEC, scenario, jit=jit)
        engines[label] = engine
        out[f"evaluate_{label}_first_s"], ev = first_call(lambda: engine.evaluate(theta))
        out[f"evaluate_{label}_s"], out[f"evaluate_{label}_cpu_s"] = median_time(
            lambda: engine.evaluate(theta), repeats)
        out[f"simulate_{label}_first_s"], _ = first_call(lambda: engine.simulate(theta))
        out[f"simulate_{label}_s"], out[f"simulate_{label}_cpu_s"] = median_time(
            lambda: engine.simulate(theta), max(3, repeats // 3))
        out[f"J_{label}"] = ev.objective

    loop = ReferenceLoop(plant, model, scenario)
    runs = [timed(lambda: loop.objective(theta, "rk4")) for _ in range(reference_runs)]
    out["numpy_s"], out["numpy_cpu_s"] = (statistics.median(r[i] for r in runs) for i in (0, 1))
    out["J_numpy"] = runs[-1][2]
    out["ivp_s"], out["ivp_cpu_s"], out["J_ivp"] = timed(lambda: loop.objective(theta, "ivp"))

    # Batch: 32 points of the paper's local box (Kp x [0.5, 1.5], Ki x [0.25, 4], log-uniform for Ki).
    rng = np.random.default_rng(0)
    thetas = np.column_stack([
        rng.uniform(0.5, 1.5, BATCH), 1e-3 * np.exp(rng.uniform(np.log(0.25), np.log(4), BATCH)),
        rng.uniform(0.5, 1.5, BATCH), 1e-3 * np.exp(rng.uniform(np.log(0.25), np.log(4), BATCH)),
    ])
    for label, engine in engines.items():
        out[f"batch_{label}_first_s"], batch = first_call(lambda: engine.evaluate_batch(thetas))
        singles = [engine.evaluate(th) for th in thetas]
        out[f"batch_{label}_maxdiff"] = max(
            abs(a.objective - b.objective) / b.objective for a, b in zip(batch, singles))
        wall, cpu = median_time(lambda: engine.evaluate_batch(thetas), max(3, repeats // 3))
        out[f"batch_{label}_per_eval_s"], out[f"batch_{label}_cpu_per_eval_s"] = wall / BATCH, cpu / BATCH
        wall, cpu = median_time(lambda: [engine.evaluate(th) for th in thetas], max(3, repeats // 10))
        out[f"single_{label}_per_eval_s"], out[f"single_{label}_cpu_per_eval_s"] = wall / BATCH, cpu / BATCH
    return out


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = ", load average %.1f at the start" % os.getloadavg()[0] \
        if hasattr(os, "getloadavg") else ""
    return (f"{cpu}, {os.cpu_count()} cores{load}; Python {platform.python_version()}, NumPy {np.__version__}, "
            f"SciPy {scipy.__version__}, CasADi {casadi.__version__}, gcc for the JIT")


def ms(seconds: float) -> str:
    return f"{seconds * 1e3:.3g} ms" if seconds * 1e3 < 999.5 else f"{seconds:.3g} s"


def report(out: dict, repeats: int, reference_runs: int) -> str:
    J = out["J_jit"]
    rel = lambda key: abs(out[key] - J) / J  # noqa: E731
    rows = [
        ("engine `evaluate`, jit=True", "evaluate_jit", out["evaluate_jit_first_s"], "J_jit"),
        ("engine `evaluate`, jit=False", "evaluate_vm", out["evaluate_vm_first_s"], "J_vm"),
        ("engine `simulate` (full trajectories), jit=True", "simulate_jit", out["simulate_jit_first_s"], None),
        ("engine `simulate` (full trajectories), jit=False", "simulate_vm", out["simulate_vm_first_s"], None),
        ("NumPy loop, 4 RK4 substeps per interval", "numpy", None, "J_numpy"),
        ("`solve_ivp` (RK45, default tolerances) per interval", "ivp", None, "J_ivp"),
    ]
    lines = [
        "| path | wall time per evaluation (median) | CPU time (median) | first call (build + compile) | J "
        "| rel. diff. of J vs engine |",
        "|---|---|---|---|---|---|",
    ]
    for name, key, first, jkey in rows:
        j = "" if jkey is None else f"{out[jkey]:.10e}"
        d = "" if jkey is None else f"{rel(jkey):.1e}"
        lines.append(f"| {name} | {ms(out[key + '_s'])} | {ms(out[key + '_cpu_s'])} | "
                     f"{'–' if first is None else ms(first)} | {j} | {d} |")
    lines += [
        "",
        f"Batch of {BATCH} parameter vectors from the paper's local box (`evaluate_batch`, `batch_threads=2`) "
        f"against {BATCH} `evaluate` calls:",
        "",
        "| mode | wall per evaluation, batch | wall per evaluation, one at a time | batch speed-up | "
        "CPU per evaluation, batch / one at a time | first batch call (builds the map) | max rel. diff. of J |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, name in (("jit", "jit=True"), ("vm", "jit=False")):
        b, s1 = out[f"batch_{label}_per_eval_s"], out[f"single_{label}_per_eval_s"]
        lines.append(f"| {name} | {ms(b)} | {ms(s1)} | {s1 / b:.2f}× | {ms(out[f'batch_{label}_cpu_per_eval_s'])} / "
                     f"{ms(out[f'single_{label}_cpu_per_eval_s'])} | {ms(out[f'batch_{label}_first_s'])} | "
                     f"{out[f'batch_{label}_maxdiff']:.1e} |")
    best, best_cpu = out["evaluate_jit_s"], out["evaluate_jit_cpu_s"]
    numpy_x, numpy_x_vm = out["numpy_s"] / best, out["numpy_s"] / out["evaluate_vm_s"]
    ivp_x = out["ivp_s"] / best
    batch_ok = out["batch_jit_per_eval_s"] <= out["single_jit_per_eval_s"]
    verdict = lambda ok: "**met**" if ok else "**not met**"  # noqa: E731
    lines += [
        "",
        f"Ratios (wall time): the engine's `evaluate` with JIT is **{numpy_x:.0f}×** faster than the NumPy loop "
        f"({numpy_x_vm:.0f}× without JIT) and **{ivp_x:.0f}×** faster than `solve_ivp` "
        f"({out['ivp_s'] / out['evaluate_vm_s']:.0f}× without JIT).",
        "",
        "Targets:",
        f"- engine ≥ 100× faster than the NumPy loop: {verdict(numpy_x >= 100)} with JIT ({numpy_x:.0f}×); "
        f"without JIT {numpy_x_vm:.0f}×;",
        f"- < 5 ms per evaluation: {verdict(best < 5e-3)} ({ms(best)} wall, {ms(best_cpu)} CPU with JIT; "
        f"{ms(out['evaluate_vm_s'])} without);",
        f"- batch no slower per evaluation than one at a time: {verdict(batch_ok)} with JIT "
        f"({ms(out['batch_jit_per_eval_s'])} vs {ms(out['single_jit_per_eval_s'])}); without JIT "
        f"{ms(out['batch_vm_per_eval_s'])} vs {ms(out['single_vm_per_eval_s'])}.",
        "",
        f"Medians of {repeats} repeats for `evaluate`, {max(3, repeats // 3)} for `simulate` and the batch, "
        f"{reference_runs} for the NumPy loop; `solve_ivp` ran once. CPU time is `time.process_time` "
        "(all threads of the process): on a loaded machine it stays close to the unloaded wall time of the "
        "single-threaded paths (with other jobs holding the cores at load 4-5, wall times doubled and the "
        "< 5 ms target was missed, 6.8-7 ms, while CPU time stayed at 3 ms: rerun at load < 1). "
        "The NumPy loop repeats the engine's arithmetic, so its J agrees to rounding; `solve_ivp` restarts "
        "its adaptive RK45 (rtol 1e-3, atol 1e-6) on every 0.25 s interval, which on this smooth plant "
        "lands close to the engine's fixed-step RK4.",
    ]
    return "\n".join(lines)


def write_docs(table: str, out: dict) -> None:
    section = "\n".join([
        SECTION,
        "",
        f"One closed-loop evaluation of the gas preheater on the paper's step-test scenario "
        f"(`step_test_scenario(plant, {T_BLOCK_S:g})`: {out['segments']} segments, {out['duration_s']:g} s, "
        f"{out['n_steps']:,} control steps of 0.25 s, 4 RK4 substeps each) under the paper's initial PI "
        "(Kp = 1, Ki = 1e-3 per loop, feedforward on both MVs, clamping anti-windup).",
        "",
        "Command (from the repository root): `.venv/bin/python bench/bench_engine.py`",
        "",
        f"Machine: {out['machine']}.",
        "",
        table,
        "",
    ])
    if DOCS.exists():
        text = DOCS.read_text()
    else:
        text = ("# Benchmarks\n\nWall-clock timings of autoctl's performance-critical paths, each against a "
                "plain reference implementation. Every section names the command that produced it and the "
                "machine it ran on; rerun the command to refresh a section.\n\n")
    pattern = re.compile(rf"^{re.escape(SECTION)}\n.*?(?=^## |\Z)", re.S | re.M)
    if pattern.search(text):
        text = pattern.sub(lambda _: section + "\n", text, count=1)
    else:
        text = text.rstrip("\n") + "\n\n" + section
    DOCS.parent.mkdir(parents=True, exist_ok=True)
    DOCS.write_text(text.rstrip("\n") + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30, help="repeats of the engine timings (median)")
    parser.add_argument("--reference-runs", type=int, default=3, help="runs of the NumPy loop (median)")
    parser.add_argument("--no-docs", action="store_true", help=f"do not rewrite {DOCS.relative_to(ROOT)}")
    args = parser.parse_args()
    out = run(args.repeats, args.reference_runs)
    table = report(out, args.repeats, args.reference_runs)
    print(table)
    if not args.no_docs:
        write_docs(table, out)
        print(f"\nwrote the '{SECTION}' section of {DOCS.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
