"""Compile a :class:`ControllerSpec` into one CasADi step function.

The controller is called once per control interval by the closed-loop engine::

    controller_step(theta, c, y_n, r_n, d_n, t) -> (u_n, c_next, u_cmd_n)

``theta`` is the parameter vector (layout from the spec), ``c`` the controller state (each loop
law's states by slot: one error integrator per loop, then one derivative-filter state per PID loop,
see :func:`autoctl.controller.laws.state_layout`), ``y_n``/``r_n``/``d_n`` the measured CVs, set-points and measured disturbances
(normalized), ``t`` the time in the model's unit; ``u_n`` is the applied (saturated) MV vector and
``u_cmd_n`` the unsaturated command (used for saturation metrics). An *open-loop* controller with the
same signature passes a manual MV signal through; it is how probes share the one simulation path.

Each loop's law is the spec's :mod:`autoctl.controller.laws` object (``spec.laws``); this module only
composes them: feedforward plus each law's output, saturation, and the anti-windup scheme, which
modifies each law's integrand.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..plant.normalized import NormalizedPlant
from .expressions import parse_expression, to_casadi
from .laws import LoopSignals, state_layout
from .spec import ControllerSpec, feedforward_names


def _feedforward_env(nplant: NormalizedPlant, y_n, r_n, d_n, t, coordinates: str) -> dict:
    p = nplant.plant
    physical = coordinates == "physical"
    y = nplant.y_physical(y_n) if physical else y_n
    r = nplant.y_physical(r_n) if physical else r_n
    d = nplant.d_physical(d_n) if physical else d_n
    env: dict = {"t": t}
    for i, c in enumerate(p.cvs):
        env[c.name] = y[i]
        env[f"{c.name}_sp"] = r[i]
    for i, c in enumerate(p.disturbances):
        env[c.name] = d[i]
    for c in p.channels:
        env[f"{c.name}_nom"] = c.nominal if physical else c.nominal_n
    env.update(p.constants)
    return env


def build_controller_step(spec: ControllerSpec, nplant: NormalizedPlant, dt_control_s: float) -> ca.Function:
    """The decentralized law of ``spec`` (one :mod:`autoctl.controller.laws` law per loop) as a CasADi
    SX function (see module docstring)."""
    p = nplant.plant
    spec.check_against(p)
    n_theta = spec.n_parameters
    laws = spec.laws
    layout = state_layout(laws)
    position = {slot: k for k, slot in enumerate(layout)}
    theta, c = ca.SX.sym("theta", n_theta), ca.SX.sym("c", len(layout))
    y_n, r_n = ca.SX.sym("y_n", p.n_cvs), ca.SX.sym("r_n", p.n_cvs)
    d_n, t = ca.SX.sym("d_n", p.n_disturbances), ca.SX.sym("t")
    mv_index = {m.name: j for j, m in enumerate(p.mvs)}
    cv_index = {m.name: j for j, m in enumerate(p.cvs)}
    lower_n, upper_n = nplant.u_bounds_n

    # Feedforward: nominal MV unless a rule says otherwise.
    u_ff = [ca.SX(float(v)) for v in nplant.u_nominal_n]
    allowed = feedforward_names(p)
    for i, rule in enumerate(spec.feedforward):
        tree = parse_expression(rule.expression, allowed, field=f"feedforward[{i}].expression")
        value = to_casadi(tree, _feedforward_env(nplant, y_n, r_n, d_n, t, rule.coordinates))
        j = mv_index[rule.mv]
        u_ff[j] = p.mvs[j].normalization.normalize(value) if rule.coordinates == "physical" else value * 1.0

    u_cmd = list(u_ff)
    disturbances = {dist.name: d_n[k] for k, dist in enumerate(p.disturbances)}
    disturbance_nominals = {dist.name: dist.nominal_n for dist in p.disturbances}
    steps = []
    for i, (lp, law) in enumerate(zip(spec.loops, laws)):
        gains = {kind: theta[spec.parameter_index(i, kind)] for kind in law.parameter_kinds()}
        k = cv_index[lp.cv]
        signals = LoopSignals(y_n[k], r_n[k], p.cvs[k].nominal_n, disturbances, disturbance_nominals)
        step = law.casadi_step(gains, [c[position[(i, slot)]] for slot in range(law.n_states)], signals, dt_control_s)
        j = mv_index[lp.mv]
        u_cmd[j] = u_ff[j] + step.u
        steps.append((i, j, step, gains))

    u_cmd_vec = ca.vertcat(*u_cmd)
    u_sat = ca.fmin(ca.fmax(u_cmd_vec, ca.DM(lower_n)), ca.DM(upper_n))
    aw = spec.anti_windup
    c_next = [None] * len(layout)
    for i, j, step, gains in steps:
        sign, e = spec.loops[i].sign, step.integrand
        if aw.kind == "none":
            de = e
        elif aw.kind == "clamping":
            # Conditional integration: freeze the integrator while the MV is saturated and the error
            # would push it further into saturation.
            pushing_up = ca.logic_and(u_cmd_vec[j] > upper_n[j], sign * e > 0)
            pushing_down = ca.logic_and(u_cmd_vec[j] < lower_n[j], sign * e < 0)
            de = ca.if_else(ca.logic_or(pushing_up, pushing_down), 0.0, e)
        else:
            # Back-calculation: bleed the integrator by the saturation excess, tracking time Tt.
            # With Tt = Ti = Kp/Ki the correction gain 1/(Ki*Tt) is 1/Kp (guarded for Kp -> 0).
            if aw.tracking_time_s is not None:
                gain = 1.0 / ca.fmax(gains["ki"] * aw.tracking_time_s, 1e-12)
            else:
                gain = 1.0 / ca.fmax(gains["kp"], 1e-12)
            de = e + sign * gain * (u_sat[j] - u_cmd_vec[j])
        for slot, value in enumerate(step.next_state(de)):
            c_next[position[(i, slot)]] = value

    return ca.Function(
        "controller_step",
        [theta, c, y_n, r_n, d_n, t],
        [u_sat, ca.vertcat(*c_next), u_cmd_vec],
        ["theta", "c", "y_n", "r_n", "d_n", "t"],
        ["u_n", "c_next", "u_cmd_n"],
    )


def build_open_loop_step(nplant: NormalizedPlant) -> ca.Function:
    """A 'controller' that applies the manual MV signal (clipped to the actuator bounds)."""
    p = nplant.plant
    theta, c = ca.SX.sym("theta", 0), ca.SX.sym("c", 0)
    y_n, r_n = ca.SX.sym("y_n", p.n_cvs), ca.SX.sym("r_n", p.n_cvs)
    d_n, t = ca.SX.sym("d_n", p.n_disturbances), ca.SX.sym("t")
    u_manual = ca.SX.sym("u_manual_n", p.n_mvs)
    lower_n, upper_n = nplant.u_bounds_n
    u_sat = ca.fmin(ca.fmax(u_manual, ca.DM(lower_n)), ca.DM(upper_n))
    return ca.Function(
        "open_loop_step",
        [theta, c, y_n, r_n, d_n, t, u_manual],
        [u_sat, c, u_manual],
        ["theta", "c", "y_n", "r_n", "d_n", "t", "u_manual_n"],
        ["u_n", "c_next", "u_cmd_n"],
    )


def initial_controller_state(spec: ControllerSpec | None, y0_n=None, cv_names=None, r0_n=None) -> np.ndarray:
    """Each law's start state (:meth:`~autoctl.controller.laws.ControlLaw.initial_state`) in the
    spec's state layout: integrators at zero; a PID loop's filter at its first ``v = y - c r``
    (``y0_n``, ``r0_n``), so the derivative term starts at zero (no kick from the filter's own
    transient). ``y0_n`` and ``cv_names`` are needed only where a law starts from the measurement
    (PID); ``r0_n`` (the first set-point, default ``y0_n``) only where a loop's ``setpoint_weight_c``
    is not 0.
    """
    if spec is None:
        return np.zeros(0)
    laws = spec.laws
    layout = state_layout(laws)
    if not any(law.starts_from_measurement for law in laws):
        return np.zeros(len(layout))
    if y0_n is None or cv_names is None:
        raise ValueError("initial_controller_state: a PID spec needs the first measurement y0_n and cv_names")
    y0 = np.asarray(y0_n, float).ravel()
    r0 = y0 if r0_n is None else np.asarray(r0_n, float).ravel()
    index = list(cv_names).index
    starts = [law.initial_state(y0[index(lp.cv)], r0[index(lp.cv)]) for lp, law in zip(spec.loops, laws)]
    return np.array([starts[i][slot] for i, slot in layout], float)
