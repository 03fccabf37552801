"""The tuned controller against the best any controller can do on a set-point step (issue 20's NMPC comparison).

    .venv/bin/python bench/bench_optimal_iae.py [--plants gas_preheater,cstr_unstable,...] [--json FILE]

For each plant: ``autoctl.design`` with the template backend and its defaults (seed 0). Then, per
loop, one set-point step of the tuning scenario's size on that loop's CV, from the nominal point,
held for one scenario block (``t_block_s``), the other set-points at nominal:

* the tuned controller's IAE: the design's own closed-loop engine (same control interval, same RK4
  steps, the optimized θ) on that step; IAE = Σ_k Σ_cv |r_n − y_n| · dt, every CV counted
  (normalized units × model time unit), so interaction is paid for;
* the optimal IAE: the MV sequence, held over each control interval and within the MV bounds, that
  minimizes the same sum on the same discretized model (the engine's ``rk4_step`` of the plant's
  normalized right-hand side), solved by IPOPT over the whole block (multiple shooting, the L1 cost
  through slacks), moving each MV by no more in total (Σ|Δu|) than the tuned controller did. This is
  a perfect-model NMPC whose horizon covers the window, with the step known in advance and the same
  actuator travel: no causal controller that moves the MVs as little does better on this step, so
  IAE(tuned) / IAE(optimal) is at least 1 (up to solver tolerance) and says how far the tuned
  controller is from the best possible for the effort it spends;
* the free optimum: the same without the travel bound (on a plant fast against its MV range, a
  bang-bang sequence that reaches the set-point within a few intervals: the bound no actuator-aware
  controller is meant to approach).

Each row also gives the initial controller's ratio (what tuning gained). Costs: one design per plant
plus one NLP per loop (N = t_block_s / dt intervals); plants are chosen small enough to solve in
seconds to a minute.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PLANTS = {
    "gas_preheater": "examples/gas_preheater/gas_preheater_model.py",
    "cstr_unstable": "examples/cstr_unstable/cstr_model.py",
    "quadruple_tank": "examples/quadruple_tank/quadruple_tank_model.py",
    "quadruple_tank_nmp": "examples/quadruple_tank_nmp/quadruple_tank_nmp_model.py",
    "blending_tank": "examples/blending_tank/blending_tank_model.py",
    "three_tank": "examples/three_tank/three_tank_model.py",
    "interacting_tanks": "examples/interacting_tanks/interacting_tanks_model.py",
}
#: IPOPT's tolerance on the NLP (the ratio's own precision is about this relative to the optimal IAE).
IPOPT_TOL = 1e-8


def step_scenario(result, cv: str, step_n: float, duration_s: float):
    """One set-point step on ``cv`` at t = 0, held for ``duration_s``."""
    from autoctl.simulation.scenario import Scenario, ScenarioEvent, ScenarioSegment

    nominal = result.plant.channel(cv).nominal_n
    return Scenario(name=f"step {cv}", duration_s=duration_s,
                    events=[ScenarioEvent(time_s=0.0, signal="setpoint", channel=cv, value_n=nominal + step_n)],
                    segments=[ScenarioSegment(label=f"{cv} step", start_s=0.0, end_s=duration_s, channel=cv,
                                              offset_n=step_n)])


def controller_iae(engine, theta) -> tuple[float, object]:
    """IAE of ``engine``'s scenario under ``theta`` (normalized, every CV), and the run."""
    run = engine.simulate(theta)
    if run.failed:
        return float("inf"), run
    return float(np.sum(np.abs(run.e_n)) * run.dt_control_s), run


def mv_travel(run, u_nominal_n) -> np.ndarray:
    """Per MV, the run's total variation ``Σ_k |u_n[k] - u_n[k-1]|`` (from the nominal MV), normalized."""
    u = np.vstack([np.asarray(u_nominal_n, float)[None, :], run.u_n])
    return np.sum(np.abs(np.diff(u, axis=0)), axis=0)


def optimal_iae(engine, r_n: np.ndarray, start, travel: np.ndarray | None = None) -> tuple[float, str]:
    """The least IAE any MV sequence within the bounds reaches on ``engine``'s plant and grid for the
    set-point trajectory ``r_n`` (``n_steps x n_cvs``), and IPOPT's status; with ``travel``, among the
    sequences that move each MV by at most that total variation (normalized). IPOPT starts from the
    run ``start`` (the tuned controller's: feasible, inside the state bounds, within the travel), so
    it finds a local optimum at least as good as that run, up to tolerance."""
    import casadi as ca

    from autoctl.simulation.engine import rk4_step

    nplant, s = engine.nplant, engine.settings
    plant = engine.plant
    nx, nu, ny = plant.n_states, plant.n_mvs, plant.n_cvs
    n, dt = r_n.shape[0], s.dt_control_s
    d_n = np.asarray(nplant.d_nominal_n, float)
    x0 = np.asarray(engine._z0[:nx], float)
    u_prev0 = np.asarray(nplant.u_nominal_n, float)
    lower, upper = (np.asarray(b, float) for b in nplant.u_bounds_n)
    # One interval's map (x, u) -> x+, as the engine integrates it.
    xs, us, ts = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("t")
    step = ca.Function("step", [ts, xs, us], [rk4_step(nplant.rhs_function, ts, xs, us, d_n, dt, s.rk4_substeps)])
    out = ca.Function("out", [ts, xs, us], [nplant.output_function(ts, xs, us, d_n)])
    opti = ca.Opti()
    X = opti.variable(nx, n)
    U = opti.variable(nu, n)
    E = opti.variable(ny, n)  # slacks: E >= |r - y|
    opti.subject_to(X[:, 0] == x0)
    # The states stay in their declared physical domain (the engine fails a run that leaves it), in the
    # engine's state coordinates (physical / scale); it also keeps IPOPT off, e.g., a negative level's sqrt.
    for i, state in enumerate(plant.states):
        scale = float(state.scale)
        low, high = (state.lower, state.upper) if scale > 0 else (state.upper, state.lower)
        if low is not None:
            opti.subject_to(X[i, :] >= low / scale)
        if high is not None:
            opti.subject_to(X[i, :] <= high / scale)
    cost = 0
    for k in range(n):
        u_seen = u_prev0 if k == 0 else U[:, k - 1]  # the engine measures y with the MV held so far
        y = out(k * dt, X[:, k], u_seen)
        opti.subject_to(E[:, k] >= r_n[k] - y)
        opti.subject_to(E[:, k] >= y - r_n[k])
        cost += ca.sum1(E[:, k])
        if k + 1 < n:
            opti.subject_to(X[:, k + 1] == step(k * dt, X[:, k], U[:, k]))
        opti.subject_to(opti.bounded(lower, U[:, k], upper))
    if travel is not None:
        V = opti.variable(nu, n)  # slacks: V >= |U[k] - U[k-1]|
        moves = ca.horzcat(U[:, 0] - u_prev0, U[:, 1:] - U[:, :-1])
        opti.set_initial(V, np.abs(np.diff(np.vstack([u_prev0[None, :], start.u_n]), axis=0)).T)
        opti.subject_to(ca.vec(V - moves) >= 0)  # element-wise (Opti reads a matrix >= as a matrix inequality)
        opti.subject_to(ca.vec(V + moves) >= 0)
        opti.subject_to(ca.sum2(V) <= ca.DM(np.asarray(travel, float).reshape(-1, 1)))
    opti.minimize(cost * dt)
    opti.set_initial(X, np.asarray(start.x, float).T)
    opti.set_initial(U, np.asarray(start.u_n, float).T)
    opti.set_initial(E, np.abs(np.asarray(start.e_n, float)).T)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "tol": IPOPT_TOL, "max_iter": 3000,
                                                  "sb": "yes"})
    try:
        solution = opti.solve()
        return float(solution.value(cost * dt)), "solved"
    except RuntimeError:  # no optimum: no figure (the row keeps IPOPT's status)
        return float("nan"), str(opti.return_status())


def bench_plant(name: str, model: Path, workdir: Path) -> list[dict]:
    import autoctl

    t0 = time.perf_counter()
    result = autoctl.design(model, backend="template", out_dir=workdir / name, seed=0)
    design_s = time.perf_counter() - t0
    scenario = result.scenario
    first = next((seg for seg in scenario.segments if seg.offset_n), None)
    step_n = abs(first.offset_n) if first is not None else 0.1
    duration = float(scenario.t_block_s or scenario.duration_s / 4)
    rows = []
    for loop in result.controller_spec.loops:
        engine = result.engine.with_scenario(step_scenario(result, loop.cv, step_n, duration))
        tuned, run = controller_iae(engine, result.best_theta)
        initial, _ = controller_iae(engine, result.controller_spec.theta_initial)
        travel = mv_travel(run, engine.nplant.u_nominal_n)
        t1 = time.perf_counter()
        best, status = optimal_iae(engine, run.r_n, run, travel)
        free, free_status = optimal_iae(engine, run.r_n, run)
        rows.append({"plant": name, "cv": loop.cv, "step_n": step_n, "window": duration,
                     "time_unit": result.plant.time_unit, "n_intervals": int(run.r_n.shape[0]),
                     "mv_travel": travel.tolist(), "iae_optimal": best, "iae_optimal_free": free,
                     "iae_tuned": tuned, "iae_initial": initial, "ratio_tuned": tuned / best,
                     "ratio_tuned_free": tuned / free, "ratio_initial": initial / best,
                     "ipopt": [status, free_status], "design_s": design_s, "nlp_s": time.perf_counter() - t1})
        print(f"{name:20s} {loop.cv:8s} tuned {tuned:.4g}: x{tuned / best:.3f} the optimum with its MV travel "
              f"({best:.4g}), x{tuned / free:.2f} the free optimum ({free:.4g}); initial x{initial / best:.3f}  "
              f"{status}/{free_status}  N {run.r_n.shape[0]}  NLP {rows[-1]['nlp_s']:.1f} s", flush=True)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plants", default=",".join(PLANTS))
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in [p for p in args.plants.split(",") if p]:
            if name not in PLANTS:
                print(f"unknown plant {name!r}; choose from {', '.join(PLANTS)}", file=sys.stderr)
                return 2
            rows += bench_plant(name, REPO / PLANTS[name], Path(tmp))
    for key, what in (("ratio_tuned", "the optimum with the tuned run's MV travel"),
                      ("ratio_tuned_free", "the free optimum")):
        ratios = [r[key] for r in rows if np.isfinite(r[key])]
        if ratios:
            print(f"tuned IAE / {what}: median {np.median(ratios):.3f}, range {min(ratios):.3f}-{max(ratios):.3f} "
                  f"over {len(ratios)} loops")
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
