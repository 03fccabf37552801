"""The controller specification: the machine-readable form of a decentralized controller.

A :class:`ControllerSpec` is what the controller-spec strategy produces and what the engine compiles.
It fixes:

* the loops (CV–MV pairs), each with its structure (``"pi"``, ``"pid"``, ...: the discriminator that
  picks its law in :mod:`autoctl.controller.laws`), its sign convention and the law's settings,
* the parameter vector ``theta`` layout, with initial values and global admissible ranges (each
  loop has exactly the gains its law takes),
* the controller-state layout (each law's states, by slot: see
  :func:`autoctl.controller.laws.state_layout`),
* the feedforward rules (safe expressions, see :mod:`autoctl.controller.expressions`),
* the anti-windup scheme,
* optionally a static decoupler between the loops' outputs and the MVs (``decoupler``,
  :mod:`autoctl.controller.decoupler`; ``None``, the default, is the decentralized controller),
* optionally valve-position (mid-ranging) control of a spare MV (``valve_position``,
  :mod:`autoctl.controller.valve_position`; its gains are the parameters with ``loop ==
  len(loops)``, its integrator the last controller state).

The laws themselves (what ``u`` a loop computes) are documented in their modules:
:mod:`autoctl.controller.laws.pi` (``u = u_ff + sign * (Kp * e + Ki * I)``, ``Kp`` dimensionless,
``Ki`` in 1 / model time unit) and :mod:`autoctl.controller.laws.pid` (ISA form with a ZOH-filtered
derivative and set-point weights ``b``, ``c``). ``sign`` is the sign of the steady-state gain from
the loop's MV to its CV, so that positive gains act in the right direction; the engine adds the
feedforward, clips to the actuator bounds and applies the anti-windup to each law's integrator.

Versions: schema 2 names each loop's ``structure`` and the spec's ``kind`` is ``"decentralized"``.
Schema-1 specs (no ``structure``; ``kind: "decentralized_pi"`` even for PID loops; PI loops written
with ``derivative_filter_s: null`` and default weights) are read as before: a loop is PID where it
has a ``kd`` parameter or a derivative filter, PI otherwise.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, field_validator, model_serializer, model_validator

from ..errors import SpecError
from .decoupler import StaticDecoupler, input_mixing
from .expressions import parse_expression
from .laws import LAWS, ControlLaw, LoopSpec, state_layout
from .valve_position import ValvePositionControl

SCHEMA_VERSION = 2
#: The longest reason a structure choice may give (characters; the library's own are a few hundred).
MAX_REASON_CHARS = 4000

#: A spec's loop: one of the registered laws' loop models, by ``structure``.
AnyLoop = Annotated[Union[tuple(law.loop_spec for law in LAWS.values())], Field(discriminator="structure")]

#: Every gain kind a registered law takes (``kp``, ``ki``, ``kd``, ...).
PARAMETER_KINDS = tuple(dict.fromkeys(k for law in LAWS.values() for k in law.parameter_kinds()))


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _legacy_structure(index: int, loop: dict, has_kd: bool) -> dict:
    """A schema-1 loop dict with its ``structure`` (see the module docstring), or a clear error."""
    loop = dict(loop)
    pid = has_kd or loop.get("derivative_filter_s") is not None
    if pid and loop.get("derivative_filter_s") is None:
        raise ValueError(f"loops[{index}].derivative_filter_s: a loop with a kd parameter needs its derivative "
                         "filter time constant (e.g. Td / 10 with Td = Kd / Kp)")
    if not pid:
        if loop.get("setpoint_weight_b", 1.0) != 1.0 or loop.get("setpoint_weight_c", 0.0) != 0.0:
            raise ValueError(f"loops[{index}].setpoint_weight_b/c: set-point weights are for PID loops (a kd "
                             "parameter); a PI loop keeps b = 1, c = 0")
        for name in ("derivative_filter_s", "setpoint_weight_b", "setpoint_weight_c"):
            loop.pop(name, None)
    loop["structure"] = "pid" if pid else "pi"
    return loop


_LOOP = TypeAdapter(AnyLoop)


def Loop(**fields: Any) -> LoopSpec:  # noqa: N802 (the schema-1 class name, kept for callers)
    """A loop from schema-1 fields: PID where ``derivative_filter_s`` is given, else PI (or the
    structure named by ``structure``)."""
    if "structure" not in fields:
        fields = _legacy_structure(0, fields, has_kd=False)
    return _LOOP.validate_python(fields)


class ParameterSpec(_Model):
    """One entry of the parameter vector ``theta``."""

    name: str
    loop: int = Field(ge=0, description="index into ControllerSpec.loops")
    kind: str = Field(description="the gain kind, one the loop's law takes (PI: kp, ki; PID: kp, ki, kd)")
    initial: float
    lower: float = Field(description="global admissible lower bound")
    upper: float = Field(description="global admissible upper bound")

    @field_validator("kind")
    @classmethod
    def _known_kind(cls, kind: str) -> str:
        if kind not in PARAMETER_KINDS:
            raise ValueError(f"kind {kind!r} is no law's gain; use one of {list(PARAMETER_KINDS)}")
        return kind

    @model_validator(mode="after")
    def _ordered(self):
        values = (self.initial, self.lower, self.upper)
        if not all(np.isfinite(values)):
            raise ValueError(f"parameter {self.name}: initial and bounds must be finite")
        if not self.lower < self.upper:
            raise ValueError(f"parameter {self.name}: bounds not ordered ({self.lower} >= {self.upper})")
        if not self.lower <= self.initial <= self.upper:
            raise ValueError(f"parameter {self.name}: initial {self.initial} outside [{self.lower}, {self.upper}]")
        if self.lower < 0:
            raise ValueError(f"parameter {self.name}: gains are magnitudes (the loop sign carries direction); lower must be >= 0")
        return self


class FeedforwardRule(_Model):
    """``u_ff[mv] = expression``; signals in the given coordinates (constants always physical)."""

    mv: str
    expression: str
    coordinates: Literal["physical", "normalized"] = "physical"
    description: str = ""


class AntiWindup(_Model):
    """``none`` (the paper), ``clamping`` (conditional integration) or ``back_calculation``."""

    kind: Literal["none", "clamping", "back_calculation"] = "clamping"
    tracking_time_s: float | None = Field(
        default=None, gt=0, description="back-calculation tracking time; default Ti = Kp/Ki per loop"
    )


class StructureChoice(_Model):
    """Why one loop has the structure it has, as the controller-spec strategy chose it (the report's
    "why each structure"; written by ``ctx.loop_structures`` where a design has goals)."""

    cv: str
    mv: str
    structure: str = Field(description="the loop's structure, as in loops[i].structure")
    #: Text a backend may have written: bounded here, escaped where it is shown (report.md).
    reason: str = Field("", max_length=MAX_REASON_CHARS)


class ControllerSpec(_Model):
    """A multi-loop controller (one law per loop, optionally a static decoupler mixing their outputs)
    with feedforward, in normalized coordinates."""

    schema_version: Literal[2] = SCHEMA_VERSION
    kind: Literal["decentralized"] = "decentralized"
    loops: list[AnyLoop] = Field(min_length=1)
    parameters: list[ParameterSpec]
    feedforward: list[FeedforwardRule] = []
    anti_windup: AntiWindup = AntiWindup()
    #: None: decentralized (each loop moves its own MV only); else D mixes the loops' outputs.
    decoupler: StaticDecoupler | None = None
    #: None: no mid-ranging; else a VPC moves a spare MV so that a loop's fast MV returns to rest.
    valve_position: ValvePositionControl | None = None
    rationale: str = ""
    #: Per loop, in loop order, the structure chosen and why; empty where the strategy gave no reasons.
    structure_choices: list[StructureChoice] = []

    @model_serializer(mode="wrap")
    def _without_absent_structures(self, handler):
        """A decentralized spec is written as before the decoupler, mid-ranging and the recorded structure
        choices existed (no ``decoupler``, ``valve_position`` or ``structure_choices`` key), so its
        evidence, hashes and caches stay what they were."""
        data = handler(self)
        if isinstance(data, dict):
            for key in ("decoupler", "valve_position"):
                if data.get(key, 0) is None:
                    data.pop(key)
            if data.get("structure_choices", 0) == []:
                data.pop("structure_choices")
        return data

    @model_validator(mode="before")
    @classmethod
    def _read_schema_1(cls, data: Any) -> Any:
        """Schema-1 specs: ``kind`` and version upgraded, each loop's structure named (module doc)."""
        if not isinstance(data, dict):
            return data
        data = dict(data)
        if data.get("schema_version") == 1:
            data["schema_version"] = SCHEMA_VERSION
        if data.get("kind") == "decentralized_pi":
            data["kind"] = "decentralized"
        loops, params = data.get("loops"), data.get("parameters")
        if isinstance(loops, list):
            kd_loops = {(p.get("loop") if isinstance(p, dict) else getattr(p, "loop", None))
                        for p in (params if isinstance(params, list) else [])
                        if (p.get("kind") if isinstance(p, dict) else getattr(p, "kind", None)) == "kd"}
            data["loops"] = [_legacy_structure(i, lp, i in kd_loops) if isinstance(lp, dict) and "structure" not in lp
                             else lp for i, lp in enumerate(loops)]
        return data

    @model_validator(mode="after")
    def _layout(self):
        cvs = [lp.cv for lp in self.loops]
        mvs = [lp.mv for lp in self.loops]
        for label, names in (("cv", cvs), ("mv", mvs)):
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise ValueError(f"loops: {label} {dup} used by more than one loop; pairing must be one-to-one")
        seen = set()
        n_gain_owners = len(self.loops) + (self.valve_position is not None)
        for p in self.parameters:
            if p.loop >= n_gain_owners:
                raise ValueError(f"parameter {p.name}: loop {p.loop} does not exist ({len(self.loops)} loops"
                                 + (", and the valve-position loop at index " f"{len(self.loops)})"
                                    if self.valve_position is not None else ")"))
            if (p.loop, p.kind) in seen:
                raise ValueError(f"parameter {p.name}: loop {p.loop} already has a {p.kind}")
            seen.add((p.loop, p.kind))
        missing, hints = [], []
        for i, lp in enumerate(self.loops):
            kinds = LAWS[lp.structure].parameter_kinds()
            lacking = [k for k in kinds if (i, k) not in seen]
            missing += [f"{k} of loop {i}" for k in lacking]
            if lacking:
                hints.append(f"loop {i} is {lp.structure!r}, whose law takes {', '.join(kinds)}"
                             + (" (a loop with derivative_filter_s is PID)" if lp.structure == "pid" else ""))
            for p in self.parameters:
                if p.loop == i and p.kind not in kinds:
                    raise ValueError(f"parameter {p.name}: kind {p.kind!r} is not a gain of loop {i} "
                                     f"({lp.structure!r} takes {', '.join(kinds)}); change loops[{i}].structure "
                                     "or remove the parameter")
        if missing:
            raise ValueError(f"parameters: missing {missing}; " + "; ".join(hints))
        names = [p.name for p in self.parameters]
        if len(set(names)) != len(names):
            raise ValueError("parameters: names must be unique")
        if self.decoupler is not None and len(self.decoupler.matrix) != len(self.loops):
            raise ValueError(f"decoupler.matrix is {len(self.decoupler.matrix)} x {len(self.decoupler.matrix)} but "
                             f"the spec has {len(self.loops)} loops; D is loops x loops, rows and columns in loop order")
        ff_mvs = [r.mv for r in self.feedforward]
        if len(set(ff_mvs)) != len(ff_mvs):
            raise ValueError("feedforward: at most one rule per MV")
        if self.valve_position is not None:
            self._check_valve_position(mvs, seen)
        chosen = [(c.cv, c.mv, c.structure) for c in self.structure_choices]
        if chosen and chosen != [(lp.cv, lp.mv, lp.structure) for lp in self.loops]:
            raise ValueError("structure_choices: one entry per loop, in loop order, with the loop's cv, mv and "
                             "structure; leave it empty or write it from the loops")
        return self

    def _check_valve_position(self, loop_mvs: list[str], seen: set) -> None:
        vp, index = self.valve_position, len(self.loops)
        if vp.fast_mv not in loop_mvs:
            raise ValueError(f"valve_position.fast_mv: {vp.fast_mv!r} is no loop's MV ({loop_mvs}); the fast MV is "
                             "the one a CV loop moves")
        if vp.slow_mv in loop_mvs:
            raise ValueError(f"valve_position.slow_mv: {vp.slow_mv!r} is already a loop's MV; the VPC moves a spare "
                             "MV (one no loop uses)")
        if self.decoupler is not None:
            raise ValueError("valve_position: mid-ranging together with a static decoupler is not supported yet; "
                             "drop one of decoupler or valve_position")
        if (index, "ki") not in seen:
            raise ValueError(f"parameters: the valve-position loop needs its integral gain (kind 'ki', loop {index}); "
                             "the VPC must integrate to bring the fast MV back to rest")
        for p in self.parameters:
            if p.loop == index and p.kind not in ("kp", "ki"):
                raise ValueError(f"parameter {p.name}: the valve-position loop is PI (kp, ki) or I only (ki), "
                                 f"not {p.kind!r}")

    # --------------------------------------------------------------- layout helpers
    @property
    def n_parameters(self) -> int:
        return len(self.parameters)

    @property
    def parameter_names(self) -> list[str]:
        return [p.name for p in self.parameters]

    @property
    def theta_initial(self) -> np.ndarray:
        return np.array([p.initial for p in self.parameters], float)

    @property
    def theta_lower(self) -> np.ndarray:
        return np.array([p.lower for p in self.parameters], float)

    @property
    def theta_upper(self) -> np.ndarray:
        return np.array([p.upper for p in self.parameters], float)

    @property
    def pid_loops(self) -> list[int]:
        """Indices of the PID loops (``structure == "pid"``), in loop order."""
        return [i for i, lp in enumerate(self.loops) if lp.structure == "pid"]

    @property
    def structures(self) -> list[str]:
        """Each loop's structure (``"pi"``, ``"pid"``, ...), in loop order."""
        return [lp.structure for lp in self.loops]

    @property
    def laws(self) -> list[ControlLaw]:
        """Each loop's control law (:mod:`autoctl.controller.laws`), in loop order."""
        return [lp.law() for lp in self.loops]

    def loop_gains(self, theta, loop: int) -> dict[str, float]:
        """Loop ``loop``'s gains by kind (``{"kp": ..., "ki": ...}``) at the parameter vector ``theta``."""
        theta = np.asarray(theta, float).ravel()
        kinds = sorted(p.kind for p in self.parameters if p.loop == loop)
        return {kind: float(theta[self.parameter_index(loop, kind)]) for kind in kinds}

    @property
    def n_controller_states(self) -> int:
        """Every law's states: one integrator per loop, then one derivative-filter state per PID loop;
        then the valve-position loop's integrator, where the spec has one."""
        return len(state_layout(self.laws)) + (self.valve_position is not None)

    @property
    def controller_state_names(self) -> list[str]:
        """One error integrator per loop (normalized error × s), then each PID loop's filter state, then
        the valve-position integrator (``I_vp_<slow mv>``) where there is one."""
        laws = self.laws
        names = [laws[i].state_names[slot] for i, slot in state_layout(laws)]
        return names + ([self.valve_position.state_name] if self.valve_position is not None else [])

    def valve_position_gains(self, theta) -> dict[str, float]:
        """The VPC's ``{"kp", "ki"}`` at ``theta`` (``kp`` 0 for an integral-only VPC); needs ``valve_position``."""
        gains = self.loop_gains(theta, len(self.loops))
        return {"kp": gains.get("kp", 0.0), "ki": gains["ki"]}

    def input_mixing(self, mv_names) -> np.ndarray | None:
        """The decoupler as a plant-input map (MVs x MVs, ``mv_names`` order), None when decentralized
        (:func:`autoctl.controller.decoupler.input_mixing`)."""
        return input_mixing(self.decoupler, [lp.mv for lp in self.loops], mv_names)

    def parameter_index(self, loop: int, kind: str) -> int:
        for j, p in enumerate(self.parameters):
            if p.loop == loop and p.kind == kind:
                return j
        raise KeyError((loop, kind))

    def with_theta(self, theta) -> "ControllerSpec":
        """A copy whose initial parameters are ``theta`` (clipped checks still apply)."""
        theta = np.asarray(theta, float).ravel()
        params = [p.model_copy(update={"initial": float(v)}) for p, v in zip(self.parameters, theta)]
        return self.model_copy(update={"parameters": params})

    # --------------------------------------------------------------- plant-dependent checks
    def check_against(self, plant) -> None:
        """Check the spec fits ``plant`` (a PlantContract); raises SpecError naming the field."""
        cv_names = [c.name for c in plant.cvs]
        mv_names = [c.name for c in plant.mvs]
        for i, lp in enumerate(self.loops):
            if lp.cv not in cv_names:
                raise SpecError(f"loops[{i}].cv", f"{lp.cv!r} is not a CV of {plant.name}.", f"use one of {cv_names}.")
            if lp.mv not in mv_names:
                raise SpecError(f"loops[{i}].mv", f"{lp.mv!r} is not an MV of {plant.name}.", f"use one of {mv_names}.")
        for i, lp in enumerate(self.loops):
            lp.check_against(plant, i)
        if self.valve_position is not None and self.valve_position.slow_mv not in mv_names:
            raise SpecError("valve_position.slow_mv", f"{self.valve_position.slow_mv!r} is not an MV of {plant.name}.",
                            f"use one of {mv_names}.")
        missing = sorted(set(cv_names) - {lp.cv for lp in self.loops})
        if missing:
            raise SpecError("loops", f"CVs {missing} have no loop.", "pair every CV with one MV.")
        allowed = feedforward_names(plant)
        for i, rule in enumerate(self.feedforward):
            if rule.mv not in mv_names:
                raise SpecError(f"feedforward[{i}].mv", f"{rule.mv!r} is not an MV of {plant.name}.")
            parse_expression(rule.expression, allowed, field=f"feedforward[{i}].expression")


def feedforward_names(plant) -> list[str]:
    """Names a feedforward expression may use for ``plant``.

    ``<disturbance>`` (a measured one) and ``<cv>`` are current measurements, ``<cv>_sp`` set-points,
    ``<channel>_nom`` nominal values of any channel, and the plant's named constants (physical units),
    plus ``t``.
    """
    names = [c.name for c in plant.disturbances if c.measured] + [c.name for c in plant.cvs]
    names += [f"{c.name}_sp" for c in plant.cvs]
    names += [f"{c.name}_nom" for c in plant.channels]
    names += list(plant.constants) + ["t"]
    return names
