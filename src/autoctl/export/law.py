"""The tuned controller as one CasADi function in physical units: the single source of every export.

The engine runs :func:`autoctl.controller.pi.build_controller_step` in normalized coordinates with
the parameter vector ``theta`` as an input. An exported controller is that same function with
``theta`` fixed at the tuned values and the plant's normalization maps around it::

    step(c, y, r, d, t) -> (u, c_next, u_cmd)       start(y, r) -> c0

``y``, ``r``, ``d`` are the measured CVs, their set-points and the measured disturbances, ``u`` the
applied (saturated) MVs and ``u_cmd`` the unsaturated command, all in the plant's physical units;
``c`` is the controller state (one integrator per loop, then one derivative-filter state per PID
loop) and ``t`` the time since the controller started, ``k * dt_control_s`` at the ``k``-th call.
``start`` gives the state of the first call: integrators at zero, each PID filter at its first
``y - c_w r`` (what the engine starts from, so the derivative term starts at zero). A spec's static
decoupler is part of that function (``u = u_ff + D v`` and its anti-windup), so every export carries
``D`` exactly as the engine ran it.

The runtime controller evaluates these functions, the C export code-generates them and the
Structured Text export translates their instruction list: one law, one arithmetic, one order.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..controller.laws import state_layout
from ..controller.pi import build_controller_step
from ..controller.spec import ControllerSpec
from ..errors import ExportError
from ..plant.contract import PlantContract
from ..plant.normalized import NormalizedPlant

__all__ = ["ControllerLaw", "SignalPort", "c_identifier"]


@dataclass(frozen=True)
class SignalPort:
    """One input or output channel of the exported controller (physical units)."""

    name: str
    role: str  # "cv" (measurement), "measurement" (a secondary one: a cascade's), "setpoint", "disturbance", "mv"
    unit: str
    lower: float | None = None
    upper: float | None = None


def c_identifier(text: str, *, what: str = "name") -> str:
    """``text`` as a C / IEC 61131-3 identifier: letters, digits and single underscores, not leading
    with a digit (the plant's names are free text; a generated source must not carry them raw)."""
    ident = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9_]", "_", str(text))).strip("_")
    if not ident:
        raise ExportError(what, f"{text!r} has no letter or digit to build an identifier from.",
                          "give the export a plain name (letters, digits, underscores), e.g. --name gas_ctrl.")
    return ident if ident[0].isalpha() else f"x_{ident}"


@dataclass(frozen=True)
class ControllerLaw:
    """The discrete controller a design tuned, fixed at ``theta``, in physical units.

    Build it with :meth:`from_design` (a plant, a spec, the tuned parameters, the control interval);
    :func:`autoctl.export.load_law` builds it from a run folder.

    Attributes:
        name: the plant's name (exports derive identifiers from it).
        spec, theta: the controller spec and the parameter vector the law is fixed at.
        dt_control_s: the control interval (model time unit) the law was tuned for; it is part of
            the law (integrator step, derivative filter), so the law is valid only at this interval.
        time_unit: the model's time unit.
        measurements, setpoints, disturbances, mvs: the ports, in the plant's channel order.
        step, start: the CasADi functions of the module docstring (SX, physical units).
        plant: the plant the law was built for (its channels; the dynamics are not part of the law).
    """

    name: str
    spec: ControllerSpec
    theta: np.ndarray
    dt_control_s: float
    time_unit: str
    measurements: tuple[SignalPort, ...]
    setpoints: tuple[SignalPort, ...]
    disturbances: tuple[SignalPort, ...]
    mvs: tuple[SignalPort, ...]
    step: ca.Function = field(repr=False)
    start: ca.Function = field(repr=False)
    plant: PlantContract = field(repr=False)

    @property
    def n_states(self) -> int:
        return int(self.spec.n_controller_states)

    @property
    def state_names(self) -> list[str]:
        return list(self.spec.controller_state_names)

    @property
    def identifier(self) -> str:
        """The prefix of the CasADi functions (``<identifier>_law_step``), a C identifier."""
        return self.step.name().removesuffix("_law_step")

    def renamed(self, name: str) -> "ControllerLaw":
        """The same law with functions named ``<name>_law_step`` / ``<name>_law_start`` (for exports)."""
        return ControllerLaw.from_design(self.plant, self.spec, self.theta, self.dt_control_s, name=name)

    @classmethod
    def from_design(cls, plant: PlantContract | NormalizedPlant, spec: ControllerSpec, theta, dt_control_s: float,
                    *, name: str | None = None) -> "ControllerLaw":
        """The law of ``spec`` at ``theta`` for ``plant``, sampled at ``dt_control_s``; ``name`` (default
        the plant's) prefixes the CasADi functions and so every exported identifier."""
        nplant = plant if isinstance(plant, NormalizedPlant) else NormalizedPlant(plant)
        p = nplant.plant
        ident = c_identifier(p.name if name is None else name, what="name")
        theta_arr = np.asarray(theta, float).reshape(-1)
        if theta_arr.shape != (spec.n_parameters,):
            raise ExportError("theta", f"has {theta_arr.size} entries; the controller has {spec.n_parameters} "
                              f"({', '.join(spec.parameter_names)}).", "pass the design's best_theta.")
        if not np.all(np.isfinite(theta_arr)):
            raise ExportError("theta", "contains non-finite values.", "pass the design's best_theta.")
        dt = float(dt_control_s)
        if not (math.isfinite(dt) and dt > 0):
            raise ExportError("dt_control_s", f"must be a positive number, got {dt_control_s!r}.",
                              "pass the control interval the design tuned at.")
        normalized_step = build_controller_step(spec, nplant, dt)
        c = ca.SX.sym("c", spec.n_controller_states)
        # y: the CVs, then the secondary measurements where a loop reads them (a cascade); the controller
        # function takes the plant's every measurement, and those no loop reads are held at their nominal.
        secondary = p.measurements if any(law.measurement_inputs for law in spec.laws) else ()
        y, r = ca.SX.sym("y", p.n_cvs + len(secondary)), ca.SX.sym("r", p.n_cvs)
        d, t = ca.SX.sym("d", p.n_disturbances), ca.SX.sym("t")
        y_n, r_n, d_n = nplant.normalize_y(y[:p.n_cvs]), nplant.normalize_y(r), nplant.normalize_d(d)
        measured_n = (nplant.normalize_m(y[p.n_cvs:]) if secondary
                      else ca.DM([m.nominal_n for m in p.measurements]) if p.measurements else None)
        u_n, c_next, u_cmd_n = normalized_step(ca.DM(theta_arr), c,
                                               y_n if measured_n is None else ca.vertcat(y_n, measured_n), r_n, d_n, t)
        step = ca.Function(f"{ident}_law_step", [c, y, r, d, t],
                           [nplant.u_physical(u_n), c_next, nplant.u_physical(u_cmd_n)],
                           ["c", "y", "r", "d", "t"], ["u", "c_next", "u_cmd"])
        start = ca.Function(f"{ident}_law_start", [y, r], [_start_state(spec, p, y_n, r_n)],
                            ["y", "r"], ["c0"])
        port = SignalPort
        return cls(
            name=p.name, spec=spec, theta=theta_arr, dt_control_s=dt, time_unit=p.time_unit,
            measurements=tuple(port(ch.name, "cv", ch.unit, ch.lower, ch.upper) for ch in p.cvs)
            + tuple(port(ch.name, "measurement", ch.unit, ch.lower, ch.upper) for ch in secondary),
            setpoints=tuple(port(f"{ch.name}_sp", "setpoint", ch.unit, ch.lower, ch.upper) for ch in p.cvs),
            disturbances=tuple(port(ch.name, "disturbance", ch.unit, ch.lower, ch.upper) for ch in p.disturbances),
            mvs=tuple(port(ch.name, "mv", ch.unit, ch.lower, ch.upper) for ch in p.mvs),
            step=step, start=start, plant=p,
        )


def _start_state(spec: ControllerSpec, plant: PlantContract, y_n, r_n):
    """``c0`` as a CasADi expression: each loop law's :meth:`~autoctl.controller.laws.ControlLaw.initial_state`
    at the first measurement and set-point, in the spec's state layout.

    The engine evaluates the same laws in NumPy before its loop
    (:func:`autoctl.controller.pi.initial_controller_state`); an exported controller evaluates them at
    its first call, from the first measurement (the tests check the two agree).
    """
    laws = spec.laws
    index = [c.name for c in plant.cvs].index
    starts = [law.initial_state(y_n[index(lp.cv)], r_n[index(lp.cv)]) for lp, law in zip(spec.loops, laws)]
    vpc = [ca.SX(0.0)] if spec.valve_position is not None else []  # the valve-position integrator starts at zero
    return ca.vertcat(*[ca.SX(starts[i][slot]) for i, slot in state_layout(laws)], *vpc)
