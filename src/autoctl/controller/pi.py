"""Compile a :class:`ControllerSpec` into one CasADi step function.

The controller is called once per control interval by the closed-loop engine::

    controller_step(theta, c, y_n, r_n, d_n, t) -> (u_n, c_next, u_cmd_n)

``theta`` is the parameter vector (layout from the spec), ``c`` the controller state (each loop
law's states by slot: one error integrator per loop, then one derivative-filter state per PID loop,
see :func:`autoctl.controller.laws.state_layout`), ``y_n``/``r_n``/``d_n`` the measurements (the CVs,
then the plant's secondary measurements, which inner cascade loops close on), the CVs' set-points and
the measured disturbances (normalized), ``t`` the time in the model's unit; ``u_n`` is the applied (saturated) MV vector and
``u_cmd_n`` the unsaturated command (used for saturation metrics). An *open-loop* controller with the
same signature passes a manual MV signal through; it is how probes share the one simulation path.

Each loop's law is the spec's :mod:`autoctl.controller.laws` object (``spec.laws``); this module only
composes them: feedforward plus each law's output (through the spec's static decoupler ``D`` where it
has one: ``u = u_ff + D v``, :mod:`autoctl.controller.decoupler`), the valve-position loop on a spare
MV where it has one (:mod:`autoctl.controller.valve_position`: the PI law on the fast MV's command,
its integrator the last state), saturation, and the anti-windup scheme, which modifies each law's
integrand (through ``D`` with a decoupler; the VPC's as a loop on the slow MV).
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
    theta, c = ca.SX.sym("theta", n_theta), ca.SX.sym("c", spec.n_controller_states)
    # y_n: the CVs, then the secondary measurements (which inner cascade loops close on).
    y_n, r_n = ca.SX.sym("y_n", p.n_cvs + p.n_measurements), ca.SX.sym("r_n", p.n_cvs)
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
    measurements = {m.name: y_n[p.n_cvs + k] for k, m in enumerate(p.measurements)}
    measurement_nominals = {m.name: m.nominal_n for m in p.measurements}
    steps = []
    decoupler = None if spec.decoupler is None else spec.decoupler.array
    for i, (lp, law) in enumerate(zip(spec.loops, laws)):
        gains = {kind: theta[spec.parameter_index(i, kind)] for kind in law.parameter_kinds()}
        k = cv_index[lp.cv]
        j = mv_index[lp.mv]
        signals = LoopSignals(y_n[k], r_n[k], p.cvs[k].nominal_n, disturbances, disturbance_nominals,
                              measurements, measurement_nominals, feedforward=u_ff[j] - float(nplant.u_nominal_n[j]))
        step = law.casadi_step(gains, [c[position[(i, slot)]] for slot in range(law.n_states)], signals, dt_control_s)
        if decoupler is None:
            u_cmd[j] = u_ff[j] + step.u
        steps.append((i, j, step, gains if step.integrand_gains is None else step.integrand_gains,
                      lp.sign if step.integrand_sign is None else step.integrand_sign))
    if decoupler is not None:
        # u[mv of loop r] = u_ff + sum_c D[r, c] v_c (controller/decoupler.py); zero entries add nothing.
        for r, (_, j, _, _, _) in enumerate(steps):
            mixed = [float(decoupler[r, c]) * step.u for c, (_, _, step, _, _) in enumerate(steps) if decoupler[r, c] != 0]
            u_cmd[j] = u_ff[j] + ca.sum1(ca.vertcat(*mixed)) if mixed else u_ff[j]
    vp = spec.valve_position
    if vp is not None:
        # The VPC: the PI law with y = the fast MV's command, r = its resting value, on the slow MV.
        fast, slow = mv_index[vp.fast_mv], mv_index[vp.slow_mv]
        rest = float(nplant.u_nominal_n[fast]) if vp.resting_value_n is None else float(vp.resting_value_n)
        gains = _vpc_gains(spec, theta)
        # The fast MV's position: its command clipped to its bounds (a command past a limit is a number
        # no valve reaches; a tight fast loop's is many times the range and would throw the VPC about).
        fast_position = ca.fmin(ca.fmax(u_cmd[fast], float(lower_n[fast])), float(upper_n[fast]))
        step = vp.law().casadi_step(gains, [c[len(layout)]], LoopSignals(fast_position, ca.SX(rest), rest), dt_control_s)
        u_cmd[slow] = u_ff[slow] + step.u
        steps.append((len(spec.loops), slow, step, gains, vp.sign))

    u_cmd_vec = ca.vertcat(*u_cmd)
    u_sat = ca.fmin(ca.fmax(u_cmd_vec, ca.DM(lower_n)), ca.DM(upper_n))
    integrand = _anti_windup(spec, steps, decoupler, u_cmd_vec, u_sat, lower_n, upper_n, dt_control_s)
    c_next = [None] * spec.n_controller_states
    for c_loop, (i, _, step, _, _) in enumerate(steps):
        for slot, value in enumerate(step.next_state(integrand(c_loop))):
            c_next[len(layout) if i == len(spec.loops) else position[(i, slot)]] = value

    return ca.Function(
        "controller_step",
        [theta, c, y_n, r_n, d_n, t],
        [u_sat, ca.vertcat(*c_next), u_cmd_vec],
        ["theta", "c", "y_n", "r_n", "d_n", "t"],
        ["u_n", "c_next", "u_cmd_n"],
    )


def _anti_windup(spec: ControllerSpec, steps, decoupler, u_cmd_vec, u_sat, lower_n, upper_n, dt_control_s: float):
    """``integrand(c)``: loop ``c``'s integrand after the spec's anti-windup scheme (``steps``: ``(loop,
    mv index, law step, gains, sign)`` in loop order, the valve-position loop last, as a loop on its slow
    MV); with a ``decoupler`` ``D`` the rules of :mod:`.decoupler` (never together with a VPC).
    (Built loop by loop, interleaved with each law's next state, so a decentralized spec's CasADi
    function is the same graph, node for node, as before decouplers existed.)"""
    aw = spec.anti_windup
    excess_v = None
    if decoupler is not None and aw.kind == "back_calculation":
        # The saturation excess of the paired MVs, carried back to the loops' outputs through D^-1.
        excess = ca.vertcat(*[u_sat[j] - u_cmd_vec[j] for _, j, _, _, _ in steps])
        excess_v = ca.mtimes(ca.DM(np.linalg.inv(decoupler)), excess)

    def integrand(c: int):
        i, j, step, gains, sign = steps[c]
        e = step.integrand
        if aw.kind == "none":
            return e
        if aw.kind == "clamping":
            # Conditional integration: freeze the integrator while an MV it drives is saturated and the
            # error would push it further into saturation (with a decoupler: every MV its column reaches).
            reached = [(j, None)] if decoupler is None else [
                (steps[r][1], float(decoupler[r, c])) for r in range(len(steps)) if decoupler[r, c] != 0]
            frozen = None
            for jr, weight in reached:
                # sign * e, or its share D[r, c] * sign * e in MV r; one product per comparison, as before.
                pushing_up = ca.logic_and(u_cmd_vec[jr] > upper_n[jr], _push(sign, e, weight) > 0)
                pushing_down = ca.logic_and(u_cmd_vec[jr] < lower_n[jr], _push(sign, e, weight) < 0)
                either = ca.logic_or(pushing_up, pushing_down)
                frozen = either if frozen is None else ca.logic_or(frozen, either)
            return ca.if_else(frozen, 0.0, e)
        # Back-calculation: bleed the integrator by the saturation excess, tracking time Tt.
        # With Tt = Ti = Kp/Ki the correction gain 1/(Ki*Tt) is 1/Kp (guarded for Kp -> 0).
        if aw.tracking_time_s is not None:
            gain = 1.0 / ca.fmax(gains["ki"] * aw.tracking_time_s, 1e-12)
        elif i == len(spec.loops):
            # The VPC may be integral-only (Kp = 0): track in Tt = max(Ti, one control interval).
            gain = 1.0 / ca.fmax(ca.fmax(gains["kp"], gains["ki"] * dt_control_s), 1e-12)
        else:
            gain = 1.0 / ca.fmax(gains["kp"], 1e-12)
        return e + sign * gain * (u_sat[j] - u_cmd_vec[j] if excess_v is None else excess_v[c])

    return integrand


def _vpc_gains(spec: ControllerSpec, theta) -> dict:
    """The VPC's gains as θ's symbols (``kp`` 0.0 for an integral-only VPC)."""
    index = len(spec.loops)
    kinds = {p.kind for p in spec.parameters if p.loop == index}
    return {"kp": theta[spec.parameter_index(index, "kp")] if "kp" in kinds else 0.0,
            "ki": theta[spec.parameter_index(index, "ki")]}


def _push(sign: int, e, weight: float | None):
    """The direction in which loop's integrator moves an MV: ``sign * e``, times ``D[r, c]`` with a decoupler."""
    return sign * e if weight is None else weight * sign * e


def build_open_loop_step(nplant: NormalizedPlant) -> ca.Function:
    """A 'controller' that applies the manual MV signal (clipped to the actuator bounds)."""
    p = nplant.plant
    theta, c = ca.SX.sym("theta", 0), ca.SX.sym("c", 0)
    y_n, r_n = ca.SX.sym("y_n", p.n_cvs + p.n_measurements), ca.SX.sym("r_n", p.n_cvs)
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
        return np.zeros(spec.n_controller_states)  # the valve-position integrator, too, starts at zero
    if y0_n is None or cv_names is None:
        raise ValueError("initial_controller_state: a PID spec needs the first measurement y0_n and cv_names")
    y0 = np.asarray(y0_n, float).ravel()
    r0 = y0 if r0_n is None else np.asarray(r0_n, float).ravel()
    index = list(cv_names).index
    starts = [law.initial_state(y0[index(lp.cv)], r0[index(lp.cv)]) for lp, law in zip(spec.loops, laws)]
    vpc = [0.0] if spec.valve_position is not None else []
    return np.array([starts[i][slot] for i, slot in layout] + vpc, float)
