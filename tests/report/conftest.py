"""A synthetic run folder (evidence.json + trajectories.npz) shaped like the paper's gas preheater.

The trajectories are first-order responses to set-point and disturbance steps, not a simulation;
the metrics in the evidence are computed from them with :func:`autoctl.simulation.metrics.compute_metrics`
so that figures and tables describe the same runs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from autoctl.evidence.record import (
    Comparison, ControllerRun, EvaluationRecord, EvidenceRecord, SignalInfo, StageSummary, TuningRecord,
    save_trajectories,
)
from autoctl.simulation.metrics import compute_metrics
from autoctl.simulation.result import SimulationResult

DT_S = 1.0
T_BLOCK_S = 60.0
CHANNELS = {
    "P": {"role": "cv", "unit": "Pa", "description": "header pressure"},
    "T": {"role": "cv", "unit": "K", "description": "header temperature"},
    "m_out": {"role": "mv", "unit": "kg/s", "description": "outlet mass flow", "lower_n": 0.0, "upper_n": 1.0},
    "Q": {"role": "mv", "unit": "W", "description": "heat input", "lower_n": 0.0, "upper_n": 1.0},
    "m_in": {"role": "disturbance", "unit": "kg/s", "description": "inlet mass flow"},
    "T_in": {"role": "disturbance", "unit": "K", "description": "inlet temperature"},
}
PARAMETERS = ["Kp_P", "Ki_P", "Kp_T", "Ki_T"]
THETA_BASE = [1.0, 0.001, 1.0, 0.001]
THETA_OPT = [1.5, 0.00067, 1.092727, 0.001]
BOX_LOWER = [0.5, 0.0005, 0.5, 0.0005]
BOX_UPPER = [1.5, 0.002, 2.0, 0.002]


def _lag(target: np.ndarray, tau_s: float) -> np.ndarray:
    out = np.empty_like(target)
    out[0] = target[0]
    a = DT_S / tau_s
    for k in range(1, len(target)):
        out[k] = out[k - 1] + a * (target[k - 1] - out[k - 1])
    return out


def _simulate(tau_s: float, gain: float, n_d: int) -> SimulationResult:
    """Step tests after a nominal block: each CV set-point, then each disturbance, +0.1 then back."""
    channels = ["P", "T"] + ["m_in", "T_in"][:n_d]
    n_seg = 2 * len(channels) + 1
    n = int(n_seg * T_BLOCK_S / DT_S)
    t = np.arange(n) * DT_S
    r_n = np.full((n, 2), 0.5)
    d_n = np.full((n, n_d), 0.5)
    seg = (t // T_BLOCK_S).astype(int)
    for i, ch in enumerate(channels):
        on = seg == 2 * i + 1
        if i < 2:
            r_n[on, i] += 0.1
        else:
            d_n[on, i - 2] += 0.1
    target = r_n.copy()
    if n_d:
        target[:, 0] -= 0.02 * (d_n[:, 0] - 0.5) / gain  # disturbances leave a small bump
        target[:, 1] += 0.01 * (d_n[:, -1] - 0.5) / gain
    y_n = np.column_stack([_lag(target[:, 0], tau_s), _lag(target[:, 1], 1.5 * tau_s)])
    e_n = r_n - y_n
    # With gain 1.3 (the optimized run) Q's command overshoots its upper bound after the T step.
    u_cmd_n = np.column_stack([0.33 - 2.0 * gain * e_n[:, 0], 0.68 + 3.0 * gain * e_n[:, 1]])
    u_n = np.clip(u_cmd_n, 0.0, 1.0)
    return SimulationResult(
        t=t, state_names=("m", "T_gas"), cv_names=("P", "T"), mv_names=("m_out", "Q"),
        disturbance_names=tuple(["m_in", "T_in"][:n_d]), x=y_n.copy(), x_physical=y_n * [500.0, 573.15],
        y_n=y_n, r_n=r_n, u_n=u_n, u_cmd_n=u_cmd_n, d_n=d_n, y=y_n * [2e5, 50.0], r=r_n * [2e5, 50.0],
        u=u_n * [300.0, 4e8], d=d_n * [100.0, 20.0][:n_d], x_final=y_n[-1], u_lower_n=np.zeros(2),
        u_upper_n=np.ones(2), dt_control_s=DT_S,
    )


def _evaluations(j_base: float, j_opt: float, n_failed: int) -> list[EvaluationRecord]:
    rng = np.random.default_rng(7)
    phases = ["initial"] + ["seed"] * 8 + ["mesh"] * 6 + ["bo"] * 40
    values = j_base * np.exp(rng.uniform(-0.2, 0.9, len(phases)))
    values[0] = j_base
    values[30] = j_opt  # the best evaluation
    values[values < j_opt] = j_opt * 1.05
    failed = set(range(10, 10 + n_failed))
    records, best = [], np.inf
    for i, (phase, v) in enumerate(zip(phases, values)):
        objective = 1e3 if i in failed else float(v)
        best = min(best, objective)
        records.append(EvaluationRecord(
            index=i, phase=phase, theta=list(THETA_BASE), objective=objective, failed=i in failed,
            failure_reason="state left its domain" if i in failed else None, wall_time_s=0.1, incumbent=best,
        ))
    return records


def build_run(folder: Path, *, disturbances: bool = True, n_failed: int = 2) -> Path:
    """Write a synthetic run folder; returns it."""
    n_d = 2 if disturbances else 0
    base = _simulate(10.0, 1.0, n_d)
    opt = _simulate(6.0, 1.3, n_d)
    m_base, m_opt = compute_metrics(base).as_dict(), compute_metrics(opt).as_dict()
    # The baseline never saturates and the optimized run does: the saturation rows show a zero baseline.
    evals = _evaluations(m_base["objective"], m_opt["objective"], n_failed)
    channels = {k: v for k, v in CHANNELS.items() if disturbances or v["role"] != "disturbance"}
    segments = [{"label": f"seg{i}", "start_s": i * T_BLOCK_S, "end_s": (i + 1) * T_BLOCK_S}
                for i in range(int(len(base.t) * DT_S / T_BLOCK_S))]
    record = EvidenceRecord(
        autoctl_version="0.1.0", created_utc="2025-01-01T00:00:00Z",
        plant={"name": "gas_preheater", "description": "synthetic test plant", "channels": channels},
        configuration={}, prompts={},
        generation_attempts=[
            {"task": "pairing", "attempt": 1, "backend": "template", "ok": True, "error_stage": None,
             "error_reason": None, "prompt_tokens": 1200, "completion_tokens": 300, "cost_usd": 0.0, "cached": False},
            {"task": "controller_spec", "attempt": 1, "backend": "scripted", "ok": False, "error_stage": "semantics",
             "error_reason": "loops[0].sign is 1 but | the probed gain P/m_out is -0.4 " + "x" * 300,
             "prompt_tokens": 1500, "completion_tokens": 420, "cost_usd": 0.0123, "cached": False},
            {"task": "controller_spec", "attempt": 2, "backend": "scripted", "ok": True, "error_stage": None,
             "error_reason": None, "prompt_tokens": 1800, "completion_tokens": 410, "cost_usd": 0.0141, "cached": True},
        ],
        modules={}, module_hashes={},
        pairing={"pairs": [{"cv": "P", "mv": "m_out"}, {"cv": "T", "mv": "Q"}],
                 "gain_matrix": [[-0.41, 0.12], [0.0, 0.87]], "rga": [[1.0, 0.0], [0.0, 1.0]],
                 "niederlinski_index": 1.0, "probe": {"step_n": 0.05}, "probe_horizon_s": 600.0,
                 "rationale": "m_out acts on the inventory (pressure); Q on the energy balance."},
        controller_spec={
            "kind": "decentralized_pi",
            "loops": [{"cv": "P", "mv": "m_out", "sign": -1}, {"cv": "T", "mv": "Q", "sign": 1}],
            "parameters": [{"name": n, "loop": i // 2, "kind": "kp" if i % 2 == 0 else "ki", "initial": v,
                            "lower": 0.0, "upper": 10.0} for i, (n, v) in enumerate(zip(PARAMETERS, THETA_BASE))],
            "feedforward": [{"mv": "m_out", "expression": "m_in", "coordinates": "physical",
                             "description": "mass balance"}] if disturbances else [],
            "anti_windup": {"kind": "none", "tracking_time_s": None},
        },
        scenario={"t_block_s": T_BLOCK_S, "settling_times_s": {"P": 40.0, "T": 55.0}, "segments": segments,
                  "duration_s": float(len(base.t) * DT_S)},
        tuning=TuningRecord(
            parameter_names=PARAMETERS, box_lower=BOX_LOWER, box_upper=BOX_UPPER, log_scale=[False, True, False, True],
            config={}, evaluations=evals, incumbent_trace=[e.incumbent for e in evals], best_index=30,
            best_theta=THETA_OPT, best_objective=m_opt["objective"], status="completed", wall_time_s=183.4,
            surrogate_fit_time_s=12.5,
        ),
        comparison=Comparison(
            baseline=ControllerRun(label="baseline", theta=dict(zip(PARAMETERS, THETA_BASE)), metrics=m_base),
            optimized=ControllerRun(label="optimized", theta=dict(zip(PARAMETERS, THETA_OPT)), metrics=m_opt),
            objective_change_percent=(m_opt["objective"] - m_base["objective"]) / abs(m_base["objective"]) * 100,
        ),
        stages=[StageSummary(name="tuning", status="completed", wall_time_s=183.4)],
        signals=[SignalInfo(name=name, role=info["role"], unit=info["unit"], description=info["description"],
                            lower_n=info.get("lower_n"), upper_n=info.get("upper_n")) for name, info in channels.items()],
    )
    folder.mkdir(parents=True, exist_ok=True)
    record.write(folder)
    save_trajectories(folder / "trajectories.npz", {"baseline": base, "optimized": opt})
    return folder


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory) -> Path:
    return build_run(tmp_path_factory.mktemp("run") / "gas")


@pytest.fixture(scope="session")
def run_dir_no_disturbance(tmp_path_factory) -> Path:
    return build_run(tmp_path_factory.mktemp("run") / "nodist", disturbances=False, n_failed=0)


@pytest.fixture(scope="session")
def report(run_dir):
    """The full report of the synthetic run (drawn once: figures cost about half a second each)."""
    from autoctl.report import write_report

    return write_report(run_dir)


@pytest.fixture(scope="session")
def report_no_disturbance(run_dir_no_disturbance, tmp_path_factory):
    """The report of the run without disturbances, into a custom folder holding a stale disturbance PNG."""
    from autoctl.report import FIGURE_FILES, write_report

    out = tmp_path_factory.mktemp("report_nodist") / "out"
    (out / "figures").mkdir(parents=True)
    (out / "figures" / FIGURE_FILES["disturbance"]).write_bytes(b"stale")
    return write_report(run_dir_no_disturbance, out_dir=out)
