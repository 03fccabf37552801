"""Compile a :class:`ControllerSpec` into one CasADi step function.

The controller is called once per control interval by the closed-loop engine::

    controller_step(theta, c, y_n, r_n, d_n, t) -> (u_n, c_next, u_cmd_n)

``theta`` is the parameter vector (layout from the spec), ``c`` the controller state (one error
integrator per loop, then one derivative-filter state per PID loop, see
:mod:`autoctl.controller.spec`), ``y_n``/``r_n``/``d_n`` the measured CVs, set-points and measured disturbances
(normalized), ``t`` the time in the model's unit; ``u_n`` is the applied (saturated) MV vector and
``u_cmd_n`` the unsaturated command (used for saturation metrics). An *open-loop* controller with the
same signature passes a manual MV signal through; it is how probes share the one simulation path.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..plant.normalized import NormalizedPlant
from .expressions import parse_expression, to_casadi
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
    """The decentralized PI(D) law of ``spec`` as a CasADi SX function (see module docstring)."""
    p = nplant.plant
    spec.check_against(p)
    n_loops, n_theta = len(spec.loops), spec.n_parameters
    pid_loops = spec.pid_loops
    theta, c = ca.SX.sym("theta", n_theta), ca.SX.sym("c", spec.n_controller_states)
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
    c_next = []
    loop_terms = []
    filter_next = []
    for i, lp in enumerate(spec.loops):
        kp = theta[spec.parameter_index(i, "kp")]
        ki = theta[spec.parameter_index(i, "ki")]
        e = r_n[cv_index[lp.cv]] - y_n[cv_index[lp.cv]]
        j = mv_index[lp.mv]
        if i in pid_loops:
            # ISA form: set-point weights b (proportional) and c (derivative; 0 = on the measurement),
            # the derivative through the ZOH-discretized first-order filter.
            kd = theta[spec.parameter_index(i, "kd")]
            tf = float(lp.derivative_filter_s)
            f = c[n_loops + pid_loops.index(i)]
            y, r = y_n[cv_index[lp.cv]], r_n[cv_index[lp.cv]]
            v = y - lp.setpoint_weight_c * r
            # b weighs set-point moves from the CV's nominal (no proportional offset at the operating point).
            r_nom = p.cvs[cv_index[lp.cv]].nominal_n
            r_b = r_nom + lp.setpoint_weight_b * (r - r_nom)
            u_cmd[j] = u_ff[j] + lp.sign * (kp * (r_b - y) + ki * c[i] - kd * (v - f) / tf)
            filter_next.append(f + (1.0 - np.exp(-dt_control_s / tf)) * (v - f))
        else:
            u_cmd[j] = u_ff[j] + lp.sign * (kp * e + ki * c[i])
        loop_terms.append((i, j, e, kp, ki))

    u_cmd_vec = ca.vertcat(*u_cmd)
    u_sat = ca.fmin(ca.fmax(u_cmd_vec, ca.DM(lower_n)), ca.DM(upper_n))
    aw = spec.anti_windup
    for i, j, e, kp, ki in loop_terms:
        sign = spec.loops[i].sign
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
                gain = 1.0 / ca.fmax(ki * aw.tracking_time_s, 1e-12)
            else:
                gain = 1.0 / ca.fmax(kp, 1e-12)
            de = e + sign * gain * (u_sat[j] - u_cmd_vec[j])
        c_next.append(c[i] + dt_control_s * de)

    return ca.Function(
        "controller_step",
        [theta, c, y_n, r_n, d_n, t],
        [u_sat, ca.vertcat(*c_next, *filter_next), u_cmd_vec],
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
    """Integrators at zero; each PID loop's filter state at its first ``v = y - c r`` (``y0_n``, ``r0_n``).

    Starting the filter at ``v`` means the derivative term starts at zero (no kick from the filter's
    own transient). ``y0_n`` and ``cv_names`` are needed only for a spec with PID loops; ``r0_n``
    (the first set-point, default ``y0_n``) only where a loop's ``setpoint_weight_c`` is not 0.
    """
    if spec is None:
        return np.zeros(0)
    pid_loops = spec.pid_loops
    if not pid_loops:
        return np.zeros(len(spec.loops))
    if y0_n is None or cv_names is None:
        raise ValueError("initial_controller_state: a PID spec needs the first measurement y0_n and cv_names")
    y0 = np.asarray(y0_n, float).ravel()
    r0 = y0 if r0_n is None else np.asarray(r0_n, float).ravel()
    index = list(cv_names).index
    filters = [y0[index(spec.loops[i].cv)] - spec.loops[i].setpoint_weight_c * r0[index(spec.loops[i].cv)]
               for i in pid_loops]
    return np.concatenate([np.zeros(len(spec.loops)), filters])
