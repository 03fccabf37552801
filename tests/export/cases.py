"""Controllers the export tests run without tuning: a PID loop and saturating feedforward designs.

Each case is a plant, a spec with fixed parameters, a short scenario and the engine's own
simulation of it (the reference every export must reproduce).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autoctl.controller import ControllerSpec
from autoctl.export import ControllerLaw
from autoctl.plant import load_plant
from autoctl.simulation import ClosedLoopEngine, Scenario, ScenarioEvent
from autoctl.simulation.engine import EngineSettings
from support.plants import write_state_space


@dataclass
class Case:
    plant: object
    law: ControllerLaw
    settings: EngineSettings
    reference: object  # the engine's SimulationResult


def _case(plant, spec, theta, scenario, settings) -> Case:
    reference = ClosedLoopEngine(plant, spec, scenario, settings).simulate(np.asarray(theta, float))
    assert not reference.failed, reference.failure_reason
    return Case(plant, ControllerLaw.from_design(plant, spec, theta, settings.dt_control_s), settings, reference)


def pid_case(tmp_path) -> Case:
    """A PID loop with set-point weights (b 0.7, c 0.3) on a lightly damped plant, a set-point step."""
    plant = load_plant(write_state_space(tmp_path, [[0.0, 1.0], [-1.0, -0.4]], [[0.0], [1.0]], [[1.0, 0.0]],
                                         u_half_range=2.0, span=1.0))
    spec = ControllerSpec(
        loops=[{"cv": "y0", "mv": "u0", "sign": 1, "derivative_filter_s": 0.2, "setpoint_weight_b": 0.7,
                "setpoint_weight_c": 0.3}],
        parameters=[{"name": "Kp_y0", "loop": 0, "kind": "kp", "initial": 0.5, "lower": 0.0, "upper": 100.0},
                    {"name": "Ki_y0", "loop": 0, "kind": "ki", "initial": 0.2, "lower": 0.0, "upper": 100.0},
                    {"name": "Kd_y0", "loop": 0, "kind": "kd", "initial": 0.4, "lower": 0.0, "upper": 100.0}],
        anti_windup={"kind": "none"})
    scenario = Scenario(duration_s=20.0, events=[ScenarioEvent(time_s=1.0, signal="setpoint", channel="y0",
                                                               value_n=plant.cvs[0].nominal_n + 0.05)])
    return _case(plant, spec, spec.theta_initial, scenario, EngineSettings(dt_control_s=0.05, rk4_substeps=4, jit=False))


def saturating_case(gas_run, anti_windup: dict) -> Case:
    """The gas run's feedforward PI design with ``anti_windup``, held against an MV limit.

    Inlet flow to its maximum and inlet temperature to its minimum (the feedforward rules move both
    MVs), then a temperature set-point the heater cannot reach: Q sits at its upper limit for over
    100 s, until the set-point returns; 1200 control intervals (300 s).
    """
    plant = gas_run.plant
    spec = ControllerSpec.model_validate({**gas_run.controller_spec.model_dump(), "anti_windup": anti_windup})
    scenario = Scenario(duration_s=300.0, events=[
        ScenarioEvent(time_s=10.0, signal="disturbance", channel="m_in", value_n=1.0),
        ScenarioEvent(time_s=10.0, signal="disturbance", channel="T_in", value_n=0.0),
        ScenarioEvent(time_s=60.0, signal="setpoint", channel="T", value_n=1.0),
        ScenarioEvent(time_s=200.0, signal="setpoint", channel="T", value_n=0.5),
    ])
    settings = EngineSettings(dt_control_s=gas_run.engine.settings.dt_control_s,
                              rk4_substeps=gas_run.engine.settings.rk4_substeps, jit=False)
    case = _case(plant, spec, gas_run.best_theta, scenario, settings)
    saturated = np.abs(case.reference.u_cmd_n - case.reference.u_n) > 1e-9
    assert saturated.sum() > 400, "the scenario must hold an MV at its limit for a while"
    return case


def decoupled_case(tmp_path, anti_windup: str = "clamping") -> Case:
    """PI on the interacting 2x2 through its static decoupler, set-point steps that saturate an MV.

    ``G(s) = B / (s + 1)`` (:func:`support.plants.write_interacting_2x2`), ``D = B^-1 diag(B)``; the
    y0 step asks for more than u0 can give for a while, so the anti-windup through ``D`` acts.
    """
    from autoctl.controller.decoupler import inverse_decoupler
    from support.plants import INTERACTING_B, two_loop_pi_spec, write_interacting_2x2

    plant = load_plant(write_interacting_2x2(tmp_path, u_half_range=0.6, span=1.0))
    spec = ControllerSpec.model_validate(two_loop_pi_spec(kp=(4.0, 2.0), ki=(2.0, 1.5), anti_windup=anti_windup,
                                                          decoupler=inverse_decoupler(INTERACTING_B)))
    scenario = Scenario(duration_s=16.0, events=[
        ScenarioEvent(time_s=1.0, signal="setpoint", channel="y0", value_n=plant.cvs[0].nominal_n + 0.2),
        ScenarioEvent(time_s=8.0, signal="setpoint", channel="y1", value_n=plant.cvs[1].nominal_n + 0.1)])
    case = _case(plant, spec, spec.theta_initial, scenario, EngineSettings(dt_control_s=0.05, rk4_substeps=4, jit=False))
    saturated = np.abs(case.reference.u_cmd_n - case.reference.u_n) > 1e-9
    assert saturated.sum() > 20, "the scenario must hold an MV at its limit for a while"
    return case


def mid_ranging_case(anti_windup: str = "clamping") -> Case:
    """The trim heater (examples/trim_heater) under mid-ranging: T <- trim heater, a VPC on the steam valve.

    A 3 K set-point step asks for more than the trim heater's range (about +-1.7 K), so it saturates
    (the loop's anti-windup acts) until the VPC has opened the steam valve enough; 400 control intervals.
    """
    from support.plants import TRIM_HEATER, mid_ranging_spec

    plant = load_plant(TRIM_HEATER)
    spec = ControllerSpec.model_validate(mid_ranging_spec(kp_v=0.05, ki_v=0.01, anti_windup=anti_windup))
    scenario = Scenario(duration_s=40.0, events=[
        ScenarioEvent(time_s=1.0, signal="setpoint", channel="T_tank", value_n=plant.cvs[0].nominal_n + 0.3),
        ScenarioEvent(time_s=25.0, signal="disturbance", channel="T_in", value_n=plant.disturbances[0].nominal_n - 0.1)])
    case = _case(plant, spec, spec.theta_initial, scenario, EngineSettings(dt_control_s=0.1, rk4_substeps=4, jit=False))
    saturated = np.abs(case.reference.u_cmd_n - case.reference.u_n) > 1e-9
    assert saturated[:, 0].sum() > 10, "the scenario must hold the fast MV at its limit for a while"
    assert np.ptp(case.reference.u_n[:, 1]) > 0.01, "the VPC must move the slow MV"
    return case


def cascade_case(anti_windup: str = "clamping") -> Case:
    """The jacketed reactor (examples/jacketed_reactor) under cascade control: T_reactor's PI sets the set-point
    of an inner PI on the jacket temperature, which moves the coolant flow. A 2.5 K set-point step saturates
    the coolant valve for a while (both integrators held), then the unmeasured coolant temperature rises."""
    from support.plants import EXAMPLES

    plant = load_plant(EXAMPLES / "jacketed_reactor" / "jacketed_reactor_model.py").controlled_part()
    gains = {"kp": 3.0, "ki": 0.6, "kp_inner": 2.0, "ki_inner": 20.0}
    spec = ControllerSpec.model_validate({
        "loops": [{"cv": "T_reactor", "mv": "F_j", "sign": -1, "structure": "cascade", "secondary": "T_jacket",
                   "inner_sign": -1, "secondary_gain": -3.5, "secondary_disturbance_gains": {"T_0": 1.0}}],
        "parameters": [{"name": f"{k}_T", "loop": 0, "kind": k, "initial": v, "lower": v / 10, "upper": v * 10}
                       for k, v in gains.items()],
        "feedforward": [{"mv": "F_j", "expression": "F_j_nom + 1.3 * (T_0 - T_0_nom)", "coordinates": "normalized"}],
        "anti_windup": {"kind": anti_windup}})
    scenario = Scenario(duration_s=20.0, events=[
        ScenarioEvent(time_s=0.5, signal="setpoint", channel="T_reactor", value_n=plant.cvs[0].nominal_n + 0.5),
        ScenarioEvent(time_s=8.0, signal="disturbance", channel="T_j0", value_n=plant.disturbances[0].nominal_n + 0.1),
        ScenarioEvent(time_s=14.0, signal="disturbance", channel="T_0", value_n=plant.disturbances[1].nominal_n - 0.1)])
    case = _case(plant, spec, spec.theta_initial, scenario, EngineSettings(dt_control_s=0.05, rk4_substeps=4, jit=False))
    saturated = np.abs(case.reference.u_cmd_n - case.reference.u_n) > 1e-9
    assert saturated[:, 0].sum() > 10, "the scenario must hold the coolant valve at a limit for a while"
    return case
