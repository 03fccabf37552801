"""The plant contract: the formal, validated representation of a dynamic plant.

A :class:`PlantContract` holds the physics (a right-hand side ``f(t, x, u, d)`` and an output map
``h(t, x, u, d)``) and the metadata every later stage needs (named channels with roles, units,
nominal values, bounds and normalization rules). It is checked completely when it is built, so that
nothing downstream has to second-guess it; each violation raises one :class:`PlantContractError`
naming the field and the fix.

Coordinates, as the source model sees them:

* ``x``: the state in the model's own basis (physical = ``StateInfo.scale * x``);
* ``u``: MVs in physical units;
* ``d``: measured disturbances in the model's *source* coordinates (physical =
  ``Channel.source_map.to_physical(d)``), the identity unless the model takes them normalized;
* ``h`` returns the CVs in physical units.
"""

from __future__ import annotations

import inspect
import keyword
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Literal, Mapping

import casadi as ca
import numpy as np

from ..errors import PlantContractError
from .channels import Channel, StateInfo
from .tracing import NumericCallback, trace_function

#: Names the feedforward expression language reserves for its functions.
RESERVED_NAMES = frozenset({"sqrt", "exp", "log", "sin", "cos", "tanh", "abs", "min", "max", "clip", "t"})


@dataclass(frozen=True)
class PlantContract:
    """A validated plant.

    Attributes:
        name: short identifier of the plant.
        states, mvs, cvs, disturbances: the channels, in the order the model's vectors use.
        rhs: ``f(t, x, u, d) -> dx/dt`` (model state basis per time unit).
        outputs: ``h(t, x, u, d) -> y`` (CVs, physical units).
        measurements: secondary measurements: measured outputs with no loop or set-point of their own,
            which an inner (cascade) loop may close on (:mod:`autoctl.controller.laws.cascade`). The
            controlled part of a plant (:meth:`controlled_part`) keeps its monitored CVs here.
        measurement_outputs: ``m(t, x, u, d) -> m`` (the measurements, physical units); needed when
            ``measurements`` is not empty.
        constants: named plant constants (usable in feedforward expressions).
        time_unit: the model's time unit (``"s"``); all ``*_s`` quantities in autoctl use it.
        control: the set fields of ``MODEL_METADATA.control`` (overrides of derived design settings).
        symbolic: ``"auto"`` traces ``rhs``/``outputs`` with CasADi symbols; ``"callback"`` wraps a
            NumPy-only model in a CasADi callback (slower, no JIT).
        steady_state_tolerance: largest admissible ``|dx_i/dt| / max(|x_i|, 1)`` at the nominal point.
        source_path, source_sha256: where the model came from (for the evidence record).
    """

    name: str
    states: tuple[StateInfo, ...]
    mvs: tuple[Channel, ...]
    cvs: tuple[Channel, ...]
    disturbances: tuple[Channel, ...]
    rhs: Callable[..., Any]
    outputs: Callable[..., Any]
    constants: Mapping[str, float] = field(default_factory=dict)
    description: str = ""
    time_unit: str = "s"
    control: Mapping[str, Any] = field(default_factory=dict)  # MODEL_METADATA.control overrides (set fields only)
    symbolic: Literal["auto", "callback"] = "auto"
    steady_state_tolerance: float = 1e-6
    source_path: str | None = None
    source_sha256: str | None = None
    rhs_name: str = "rhs"
    outputs_name: str = "outputs"
    goals: Mapping[str, Any] | None = field(default=None, compare=False)  # MODEL_METADATA["goals"], raw
    measurements: tuple[Channel, ...] = ()
    measurement_outputs: Callable[..., Any] | None = field(default=None, compare=False)
    # Derived in __post_init__: CasADi functions (t, x, u, d) -> dx/dt and -> y.
    rhs_function: ca.Function = field(init=False, repr=False, compare=False)
    output_function: ca.Function = field(init=False, repr=False, compare=False)
    #: (t, x, u, d) -> m, physical; None without measurements
    measurement_function: ca.Function | None = field(init=False, repr=False, compare=False, default=None)
    _callbacks: tuple = field(init=False, repr=False, compare=False, default=())

    # ------------------------------------------------------------------ sizes and nominal values
    @property
    def n_states(self) -> int:
        return len(self.states)

    @property
    def n_mvs(self) -> int:
        return len(self.mvs)

    @property
    def n_cvs(self) -> int:
        return len(self.cvs)

    @property
    def n_measurements(self) -> int:
        return len(self.measurements)

    @property
    def n_disturbances(self) -> int:
        return len(self.disturbances)

    @property
    def is_traceable(self) -> bool:
        """True when the CasADi functions are symbolic expressions (JIT and SX compilation possible)."""
        return not self._callbacks

    @property
    def x_nominal(self) -> np.ndarray:
        """Nominal state in the model's basis, shape ``(n_states,)``."""
        return np.array([s.nominal / s.scale for s in self.states], dtype=float)

    @property
    def u_nominal(self) -> np.ndarray:
        """Nominal MVs, physical, shape ``(n_mvs,)``."""
        return np.array([c.nominal for c in self.mvs], dtype=float)

    @property
    def d_nominal(self) -> np.ndarray:
        """Nominal disturbances, physical, shape ``(n_disturbances,)``."""
        return np.array([c.nominal for c in self.disturbances], dtype=float)

    @property
    def d_nominal_source(self) -> np.ndarray:
        """Nominal disturbances in the model's source coordinates."""
        return self.disturbances_to_source(self.d_nominal)

    @property
    def y_nominal(self) -> np.ndarray:
        """Nominal CVs, physical, shape ``(n_cvs,)``."""
        return np.array([c.nominal for c in self.cvs], dtype=float)

    @property
    def channels(self) -> tuple[Channel, ...]:
        return self.mvs + self.cvs + self.disturbances

    def channel(self, name: str) -> Channel:
        """The channel called ``name`` (MV, CV or disturbance)."""
        for c in self.channels:
            if c.name == name:
                return c
        raise KeyError(f"plant {self.name!r} has no channel {name!r}; channels: {[c.name for c in self.channels]}")

    def disturbances_to_source(self, d_physical):
        return np.array(
            [c.source_map.to_source(v) for c, v in zip(self.disturbances, np.asarray(d_physical, float))], dtype=float
        )

    def disturbances_to_physical(self, d_source):
        return np.array(
            [c.source_map.to_physical(v) for c, v in zip(self.disturbances, np.asarray(d_source, float))], dtype=float
        )

    # ------------------------------------------------------------------ numeric evaluation
    def evaluate_rhs(self, x, u, d_source, t: float = 0.0) -> np.ndarray:
        """``f`` evaluated numerically through the user's function, shape ``(n_states,)``."""
        return _as_vector(self.rhs(t, np.asarray(x, float), np.asarray(u, float), np.asarray(d_source, float)))

    def evaluate_outputs(self, x, u, d_source, t: float = 0.0) -> np.ndarray:
        """``h`` evaluated numerically through the user's function, shape ``(n_cvs,)``."""
        return _as_vector(self.outputs(t, np.asarray(x, float), np.asarray(u, float), np.asarray(d_source, float)))

    def steady_state_residual(self) -> np.ndarray:
        """``|dx_i/dt| / max(|x_i|, 1)`` at the nominal point (the quantity the tolerance bounds)."""
        xdot = self.evaluate_rhs(self.x_nominal, self.u_nominal, self.d_nominal_source)
        return np.abs(xdot) / np.maximum(np.abs(self.x_nominal), 1.0)

    # ------------------------------------------------------------------ validation
    def __post_init__(self) -> None:
        object.__setattr__(self, "states", tuple(self.states))
        object.__setattr__(self, "mvs", tuple(self.mvs))
        object.__setattr__(self, "cvs", tuple(self.cvs))
        object.__setattr__(self, "disturbances", tuple(self.disturbances))
        object.__setattr__(self, "measurements", tuple(self.measurements))
        object.__setattr__(self, "constants", dict(self.constants))
        self._check_names()
        self._check_dimensions()
        self._check_states()
        self._check_channels()
        self._check_callables()
        self._check_nominal_point()
        self._build_casadi_functions()

    def _check_names(self) -> None:
        seen: dict[str, str] = {}
        groups = [("states", self.states), ("mvs", self.mvs), ("cvs", self.cvs), ("disturbances", self.disturbances),
                  ("measurements", self.measurements)]
        entries = [(f"{g}[{i}].name", item.name) for g, items in groups for i, item in enumerate(items)]
        entries += [(f"constants.{k}", k) for k in self.constants]
        for where, name in entries:
            if not isinstance(name, str) or not name.isidentifier() or keyword.iskeyword(name):
                raise PlantContractError(where, f"{name!r} is not a valid identifier.", "use letters, digits and '_'.")
            if name in RESERVED_NAMES or name.endswith("_sp") or name.endswith("_nom"):
                raise PlantContractError(
                    where,
                    f"{name!r} is reserved by the feedforward expression language.",
                    "rename it (names may not be a function name or end in '_sp'/'_nom').",
                )
            if where.startswith("states"):
                continue  # states live in their own namespace; they never appear in expressions
            if name in seen:
                raise PlantContractError(where, f"name {name!r} is already used by {seen[name]}.", "give it a unique name.")
            seen[name] = where

    @property
    def controlled_cvs(self) -> tuple[str, ...]:
        """The CVs that get a loop: every CV not listed in ``MODEL_METADATA.control.monitored_cvs``."""
        monitored = set(self.control.get("monitored_cvs") or ())
        return tuple(c.name for c in self.cvs if c.name not in monitored)

    def controlled_part(self) -> "PlantContract":
        """This plant with only its controlled CVs: the monitored ones (``control.monitored_cvs``) are
        removed from the outputs, listed under ``control["monitored"]`` and kept as secondary
        :attr:`measurements` (after any the plant had); ``self`` when none is.

        A design runs on this part: a monitored CV gets no loop, no set-point step and no share of
        the objective (it would otherwise pull the tuning towards holding it at its nominal value);
        an inner (cascade) loop may still close on it.
        """
        import dataclasses

        monitored = list(self.control.get("monitored_cvs") or ())
        if not monitored:
            return self
        keep = [k for k, c in enumerate(self.cvs) if c.name not in monitored]
        full_outputs = self.outputs

        watched = [k for k, c in enumerate(self.cvs) if c.name in monitored]
        full_measurements = self.measurement_outputs

        def controlled_outputs(t, x, u, d):
            y = full_outputs(t, x, u, d)
            return [y[k] for k in keep]

        def measured_outputs(t, x, u, d):
            y = full_outputs(t, x, u, d)
            earlier = list(full_measurements(t, x, u, d)) if full_measurements is not None else []
            return earlier[:len(self.measurements)] + [y[k] for k in watched]

        control = {k: v for k, v in self.control.items() if k != "monitored_cvs"} | {"monitored": monitored}
        return dataclasses.replace(self, cvs=tuple(self.cvs[k] for k in keep), outputs=controlled_outputs,
                                   control=control, measurements=self.measurements + tuple(self.cvs[k] for k in watched),
                                   measurement_outputs=measured_outputs)

    def _check_dimensions(self) -> None:
        # Non-square plants are accepted: spare MVs stay at their nominal (the pairing strategy chooses
        # which MV controls which CV), extra CVs are monitored. What cannot work is refused here.
        cvs, mvs = [c.name for c in self.cvs], [c.name for c in self.mvs]
        for name in self.control.get("monitored_cvs") or ():
            if name not in cvs:
                raise PlantContractError("control.monitored_cvs", f"{name!r} is not a CV; CVs are {cvs}.",
                                         "list CV names only.")
        for cv, mv in (self.control.get("pairing") or {}).items():
            if cv not in cvs or mv not in mvs:
                raise PlantContractError(f"control.pairing.{cv}", f"{cv!r} -> {mv!r} is not a CV -> MV pair of "
                                         f"this plant (CVs {cvs}, MVs {mvs}).", "pair a CV name with an MV name.")
        pinned = list((self.control.get("pairing") or {}).values())
        if len(set(pinned)) != len(pinned):
            raise PlantContractError("control.pairing", "an MV is pinned to more than one CV.",
                                     "pair each MV with at most one CV.")
        for cv, step in (self.control.get("setpoint_steps") or {}).items():
            if cv not in cvs or not (math.isfinite(step) and step != 0):
                raise PlantContractError(f"control.setpoint_steps.{cv}", f"{cv!r}: {step!r} is not a CV with a "
                                         "finite non-zero step.", "give a CV name and a normalized step such as 0.1.")
        self._check_operating_points()
        controlled = self.controlled_cvs
        if not controlled:
            raise PlantContractError("control.monitored_cvs", "every CV is monitored, so there is nothing to control.",
                                     "leave at least one CV controlled.")
        # More controlled CVs than MVs: a design chooses which to control (orchestration, from the
        # linearization), unless MODEL_METADATA.control.monitored_cvs says so.

    def _check_operating_points(self) -> None:
        """``control.operating_points``: named CVs and disturbances, values inside their ranges."""
        # (A monitored CV's set-point is named here and left where it is: the validation says so.)
        names = []
        for i, point in enumerate(self.control.get("operating_points") or ()):
            where = f"control.operating_points[{i}]"
            if point["name"] in names:
                raise PlantContractError(f"{where}.name", f"{point['name']!r} names two operating points.",
                                         "give each operating point its own name.")
            names.append(point["name"])
            if not point["setpoints"] and not point["disturbances"]:
                raise PlantContractError(where, "moves nothing from the nominal point.",
                                         "give set-points (CV: value) or disturbances (name: value).")
            for group, channels, entries in (("setpoints", self.cvs, point["setpoints"]),
                                             ("disturbances", self.disturbances, point["disturbances"])):
                known = {c.name: c for c in channels}
                for name, value in entries.items():
                    c = known.get(name)
                    if c is None:
                        raise PlantContractError(f"{where}.{group}.{name}", f"{name!r} is not a "
                                                 f"{'CV' if group == 'setpoints' else 'disturbance'} of "
                                                 f"{self.name}.", f"use one of {sorted(known)}.")
                    lo, hi = (-math.inf if c.lower is None else c.lower), (math.inf if c.upper is None else c.upper)
                    if not (math.isfinite(value) and lo <= value <= hi):
                        raise PlantContractError(f"{where}.{group}.{name}", f"{value!r} is outside {name}'s range "
                                                 f"[{c.lower}, {c.upper}] {c.unit}.", "give a value inside it.")

    def _check_states(self) -> None:
        for i, s in enumerate(self.states):
            where = f"states[{i}] ({s.name})"
            if not (math.isfinite(s.scale) and s.scale != 0):
                raise PlantContractError(f"{where}.scale", f"must be finite and non-zero, got {s.scale!r}.")
            _check_range(f"{where}", s.nominal, s.lower, s.upper, bounded=False)

    def _check_channels(self) -> None:
        for group, items in (("mvs", self.mvs), ("cvs", self.cvs), ("disturbances", self.disturbances),
                             ("measurements", self.measurements)):
            for i, c in enumerate(items):
                where = f"{group}[{i}] ({c.name})"
                _check_range(where, c.nominal, c.lower, c.upper, bounded=group == "mvs")
                if group == "disturbances" and not (math.isfinite(c.source_map.scale) and c.source_map.scale != 0):
                    raise PlantContractError(f"{where}.source_map.scale", "must be finite and non-zero.")

    def _check_callables(self) -> None:
        if self.measurements and not callable(self.measurement_outputs):
            raise PlantContractError("measurement_outputs", f"{len(self.measurements)} measurements are declared but "
                                     "no function computes them.", "give measurement_outputs(t, x, u, d) -> m, or "
                                     "declare the measurements as monitored CVs (control.monitored_cvs).")
        for label, fn in (("rhs", self.rhs), ("outputs", self.outputs)):
            name = self.rhs_name if label == "rhs" else self.outputs_name
            if not callable(fn):
                raise PlantContractError(f"functions.{label}", f"{name!r} is not callable.")
            try:
                inspect.signature(fn).bind(0.0, None, None, None)
            except TypeError:
                raise PlantContractError(
                    f"functions.{label}",
                    f"{name}{inspect.signature(fn)} does not accept the four arguments (t, x, u, d).",
                    f"define it as def {name}(t, x, u, d).",
                ) from None
            except ValueError:
                pass  # builtins without a signature: tried for real below

    def _check_nominal_point(self) -> None:
        x, u, d = self.x_nominal, self.u_nominal, self.d_nominal_source
        xdot = _evaluate_checked("functions.rhs", self.rhs_name, self.rhs, x, u, d, self.n_states, "states")
        y = _evaluate_checked("functions.outputs", self.outputs_name, self.outputs, x, u, d, self.n_cvs, "cvs")
        for i, c in enumerate(self.cvs):
            scale = max(abs(c.nominal), c.normalization.span or 0.0, 1e-12)
            if abs(y[i] - c.nominal) > 1e-6 * scale:
                raise PlantContractError(
                    f"cvs[{i}] ({c.name}).nominal",
                    f"declared {c.nominal!r} {c.unit} but {self.outputs_name} gives {float(y[i])!r} at the nominal point.",
                    "make the CV nominal equal the output at the nominal state and inputs.",
                )
        residual = np.abs(xdot) / np.maximum(np.abs(x), 1.0)
        worst = int(np.argmax(residual))
        if residual[worst] > self.steady_state_tolerance:
            raise PlantContractError(
                "states.nominal",
                f"the nominal point is not a steady state: d({self.states[worst].name})/dt = {xdot[worst]:.4g} "
                f"(relative {residual[worst]:.3g} > tolerance {self.steady_state_tolerance:g}).",
                "correct the nominal state/inputs, or load with solve_steady_state=True to solve for it.",
            )

    def _build_casadi_functions(self) -> None:
        nx, nu, nd = self.n_states, self.n_mvs, self.n_disturbances
        if self.symbolic == "auto":
            t, x, u, d = ca.SX.sym("t"), ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("d", nd)
            xdot = trace_function("functions.rhs", self.rhs_name, self.rhs, t, x, u, d, nx)
            y = trace_function("functions.outputs", self.outputs_name, self.outputs, t, x, u, d, self.n_cvs)
            rhs_fn = ca.Function("plant_rhs", [t, x, u, d], [xdot], ["t", "x", "u", "d"], ["xdot"])
            out_fn = ca.Function("plant_outputs", [t, x, u, d], [y], ["t", "x", "u", "d"], ["y"])
            meas_fn = None
            if self.measurements:
                m = trace_function("measurement_outputs", "measurement_outputs", self.measurement_outputs, t, x, u, d,
                           self.n_measurements)
                meas_fn = ca.Function("plant_measurements", [t, x, u, d], [m], ["t", "x", "u", "d"], ["m"])
            callbacks: tuple = ()
        else:
            rhs_cb = NumericCallback("plant_rhs_cb", self.rhs, (nx, nu, nd), nx)
            out_cb = NumericCallback("plant_outputs_cb", self.outputs, (nx, nu, nd), self.n_cvs)
            rhs_fn, out_fn, callbacks = rhs_cb, out_cb, (rhs_cb, out_cb)
            meas_fn = None
            if self.measurements:
                meas_fn = NumericCallback("plant_measurements_cb", self.measurement_outputs, (nx, nu, nd),
                                           self.n_measurements)
                callbacks = (*callbacks, meas_fn)
        object.__setattr__(self, "rhs_function", rhs_fn)
        object.__setattr__(self, "output_function", out_fn)
        object.__setattr__(self, "measurement_function", meas_fn)
        object.__setattr__(self, "_callbacks", callbacks)
        # The traced expressions must agree with the user's functions at the nominal point: CasADi
        # turns some untraceable code (in-place writes into float arrays, math.* or float() on a
        # symbol) into NaN silently, and Python branches on values trace only one side.
        args = (0.0, self.x_nominal, self.u_nominal, self.d_nominal_source)
        checks = (
            ("functions.rhs", self.rhs_name, rhs_fn, self.evaluate_rhs),
            ("functions.outputs", self.outputs_name, out_fn, self.evaluate_outputs),
        )
        for field_name, fn_name, fn, direct_fn in checks:
            traced = np.asarray(fn(*args), float).ravel()
            direct = direct_fn(self.x_nominal, self.u_nominal, self.d_nominal_source)
            if not np.allclose(traced, direct, rtol=1e-9, atol=1e-12):
                raise PlantContractError(
                    field_name,
                    f"the CasADi trace of {fn_name} differs from its numeric value at the nominal point "
                    f"({traced.tolist()} vs {direct.tolist()}).",
                    "typical causes: in-place writes into NumPy arrays, math.* or float() on inputs, Python branches "
                    "on values. Use arithmetic, NumPy ufuncs or autoctl.plant.symbolic_math.if_else, or set "
                    "MODEL_METADATA['symbolic'] = 'callback' for a NumPy-only model.",
                )


# ---------------------------------------------------------------------- helpers


def _check_range(where: str, nominal, lower, upper, *, bounded: bool) -> None:
    if not isinstance(nominal, (int, float)) or not math.isfinite(nominal):
        raise PlantContractError(f"{where}.nominal", f"must be a finite number, got {nominal!r}.")
    if bounded and (lower is None or upper is None):
        raise PlantContractError(f"{where}.bounds", "actuator bounds are required.", "give bounds: [lower, upper].")
    for label, value in (("lower", lower), ("upper", upper)):
        if value is not None and not math.isfinite(value):
            raise PlantContractError(f"{where}.bounds", f"{label} bound must be finite, got {value!r}.")
    if lower is not None and upper is not None and not lower < upper:
        raise PlantContractError(
            f"{where}.bounds", f"bounds are not ordered: lower {lower!r} >= upper {upper!r}.", "write them as [lower, upper]."
        )
    if (lower is not None and nominal < lower) or (upper is not None and nominal > upper):
        raise PlantContractError(
            f"{where}.nominal",
            f"nominal {nominal!r} lies outside the bounds [{lower}, {upper}].",
            "move the nominal inside the bounds or widen them.",
        )


def _as_vector(value) -> np.ndarray:
    if isinstance(value, (ca.DM,)):
        return np.asarray(value, dtype=float).ravel()
    return np.asarray(value, dtype=float).reshape(-1)


def _evaluate_checked(field_name, fn_name, fn, x, u, d, expected: int, what: str) -> np.ndarray:
    try:
        with np.errstate(all="ignore"):
            raw = fn(0.0, x.copy(), u.copy(), d.copy())
        value = np.asarray(raw, dtype=float)
    except Exception as exc:  # the user's model raised: report it as a contract violation
        raise PlantContractError(
            field_name, f"{fn_name} raised {type(exc).__name__}: {exc} at the nominal point."
        ) from exc
    if value.ndim > 1 and value.size == value.shape[0]:
        value = value.reshape(-1)
    if value.shape != (expected,):
        raise PlantContractError(
            field_name,
            f"{fn_name} returned shape {value.shape}, expected ({expected},) (one entry per declared {what}).",
            f"return a sequence of {expected} numbers in the order of MODEL_METADATA['{what}'].",
        )
    bad = np.flatnonzero(~np.isfinite(value))
    if bad.size:
        raise PlantContractError(
            field_name,
            f"{fn_name} returned a non-finite value ({value[bad[0]]}) at entry {int(bad[0])} at the nominal point.",
            "check the nominal values and the equations for divisions by zero or logs of negatives.",
        )
    return value
