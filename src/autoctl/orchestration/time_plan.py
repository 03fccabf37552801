"""Which time scales, settling rule and box a design uses, and what the evidence records about the plant.

``paper`` keeps the paper's fixed settings (control interval 0.25, probe horizon 600, settling
windows 50 to 2000, all in the model's unit; the final-level settling rule; ``T_block`` = the slowest
settling time), so the gas-preheater comparison reproduces. ``auto`` and ``simc`` derive the time
scales from the linearization (:mod:`autoctl.analysis.timescales`), judge settling against the
set-point, and make each segment :data:`AUTO_T_BLOCK_FACTOR` times the slowest settling time, so that
segments end well inside the band and show what integral action does. Every value can be
overridden by a ``design()`` argument or ``MODEL_METADATA["control"]`` (arguments win).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..analysis.timescales import TimeScales, analyze_dynamics, choose_time_scales
from ..evidence.jsonable import jsonable
from ..tuning.box import PAPER_KI_FACTORS, PAPER_KP_FACTORS

#: Segment length of the auto preset's scenario, in slowest set-point settling times.
AUTO_T_BLOCK_FACTOR = 3.0



@dataclass(frozen=True)
class TimePlan:
    time_scales: TimeScales
    settling_rule: str
    settling_band: float
    t_block_factor: float
    kp_factors: tuple[float, float]
    ki_factors: tuple[float, float]
    dynamics: object | None  # LinearDynamics (None when the paper preset skipped the analysis)


def plan_time_scales(contract, preset: str, options: dict) -> TimePlan:
    """Resolve time scales, settling rule and box for ``preset`` (see module doc)."""
    control = dict(getattr(contract, "control", {}) or {})
    overrides = {
        "dt_control": options.get("dt_control_s"),
        "rk4_substeps": options.get("rk4_substeps"),
        "probe_horizon": options.get("probe_horizon"),
        "settling_max_horizon": options.get("max_horizon"),
    }
    meta = {
        "dt_control": control.get("dt"),
        "rk4_substeps": control.get("rk4_substeps"),
        "probe_horizon": control.get("probe_horizon"),
        "settling_max_horizon": control.get("max_horizon"),
    }
    paper = preset == "paper"
    try:
        dynamics = analyze_dynamics(contract)
    except Exception:  # a callback model that CasADi cannot differentiate: the paper path still works
        if not paper:
            raise
        dynamics = None
    ts = choose_time_scales(dynamics, mode="paper" if paper else "plant", overrides=overrides, metadata_control=meta,
                            time_unit=contract.time_unit)
    band = options.get("settling_band") or control.get("settling_band") or 0.02

    def box(name, key, default):
        value = options.get(name) or control.get(key) or default
        return (float(value[0]), float(value[1]))

    return TimePlan(
        time_scales=ts,
        settling_rule="final_level" if paper else "setpoint",
        settling_band=float(band),
        t_block_factor=1.0 if paper else AUTO_T_BLOCK_FACTOR,
        kp_factors=box("kp_factors", "kp_box", PAPER_KP_FACTORS),
        ki_factors=box("ki_factors", "ki_box", PAPER_KI_FACTORS),
        dynamics=dynamics,
    )


def plant_analysis(contract, plan: TimePlan, spec, scenario, replays: dict, *, step_n: float) -> dict:
    """The evidence record's ``plant_analysis``: linearization, time scales, settling rule, and per
    replay the linearized closed loop's stability and the end-of-segment set-point offsets."""
    from ..analysis.loop_stability import spec_stability
    from ..analysis.settling import setpoint_offsets

    out = {
        "time_unit": contract.time_unit,
        "settling_rule": plan.settling_rule,
        "settling_band": plan.settling_band,
        "t_block_factor": plan.t_block_factor,
        "time_scales": plan.time_scales.as_dict(),
        "linearization": None if plan.dynamics is None else plan.dynamics.as_dict(),
        "closed_loop": {},
        "setpoint_offsets": {},
    }
    if (getattr(contract, "control", None) or {}).get("monitored"):  # CVs measured, not controlled
        out["monitored_cvs"] = list(contract.control["monitored"])
        if contract.control.get("output_selection"):
            out["output_selection"] = contract.control["output_selection"]
    for label, result in replays.items():
        if plan.dynamics is not None:
            stab = spec_stability(contract, spec, result.theta, plan.time_scales.dt_control, lin=plan.dynamics.linear)
            out["closed_loop"][label] = stab.as_dict()
        out["setpoint_offsets"][label] = setpoint_offsets(result, scenario, step_n=step_n)
    return jsonable(out)
