"""FMI 2.0 model-exchange FMUs as plants: states from the FMU, channels from a small side file.

``load_plant("plant.fmu")`` (and ``autoctl design plant.fmu``) reads ``plant.fmu.toml`` next to it
(or the ``side_file`` given to :func:`fmu_source_module`): which FMU inputs are MVs and measured
disturbances, which outputs are CVs, with their ranges and normalization, in the same form as a
source model's ``MODEL_METADATA`` (docs/fmu-plants.md)::

    name = "gas_preheater_fmu"
    time_unit = "s"
    [[mvs]]
    name = "m_out"
    bounds = [0.0, 300.0]
    normalization = { kind = "minmax" }
    [[cvs]]
    name = "P"
    normalization = { kind = "nominal_centered", span = 2e5 }

A channel's ``variable`` (default: its ``name``) is the FMU variable; nominal values default to the
FMU's start values (inputs) and to the outputs at the start point (CVs); units and descriptions to
the FMU's. The states are the FMU's continuous states (``ModelStructure/Derivatives``), nominal at
their start values; a side-file ``[[states]]`` entry may set ``lower``/``upper``/``scale`` by name.

FMPy (``fmpy``) reads and validates the FMU; CasADi's FMU import (``casadi.DaeBuilder``) calls its
model-exchange interface from compiled code, as MX functions on the engine's one path, so the FMU
plant runs unchanged through pairing, tuning and replay (no JIT; derivatives for the
linearization by CasADi's finite differences unless the FMU provides directional derivatives).
Co-simulation-only FMUs are refused: autoctl integrates the plant itself (RK4 on its control grid).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tomllib
import types
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import PlantContractError
from .contract import PlantContract

__all__ = ["FMU_SIDE_SUFFIX", "FmuPlantContract", "fmu_contract", "fmu_source_module", "refuse_fmu_design"]

#: The side file of ``plant.fmu`` is ``plant.fmu.toml`` (or ``.json``) unless one is given.
FMU_SIDE_SUFFIX = ".toml"


def _refuse(field: str, problem: str, fix: str):
    raise PlantContractError(field, problem, fix)


def _read_description(path: Path):
    try:
        import fmpy
    except ImportError:  # pragma: no cover - a dependency
        _refuse("source", "reading an FMU needs FMPy, which is not installed.", "pip install 'fmpy==0.3.32'.")
    try:
        return fmpy.read_model_description(str(path), validate=True)
    except Exception as exc:  # FMPy raises zipfile, XML and its own validation errors
        _refuse("source", f"{path} is not a readable FMU ({type(exc).__name__}: {str(exc)[:200]}).",
                "pass an FMI 2.0 .fmu file (a zip with modelDescription.xml and binaries), exported again from "
                "its tool if it was damaged.")


def _side_file(path: Path, side_file) -> dict:
    candidates = [Path(side_file)] if side_file is not None else [path.with_name(path.name + ".toml"),
                                                                 path.with_name(path.name + ".json")]
    for candidate in candidates:
        if candidate.is_file():
            try:
                text = candidate.read_text(encoding="utf-8")
                data = tomllib.loads(text) if candidate.suffix == ".toml" else json.loads(text)
            except (ValueError, OSError) as exc:
                _refuse("side_file", f"{candidate} cannot be read ({exc}).", "write it as TOML (or JSON).")
            if not isinstance(data, dict):
                _refuse("side_file", f"{candidate} holds no table.", "see docs/fmu-plants.md.")
            return data
    _refuse("side_file", f"no side file for {path.name} (looked for {', '.join(str(c) for c in candidates)}).",
            "write one naming the MVs, CVs and measured disturbances with their ranges (docs/fmu-plants.md).")


class _FmuFunctions:
    """The FMU's dynamics through CasADi's FMU import: ``(t, x, u, d) -> dx/dt`` and ``-> y`` as MX functions.

    CasADi loads the FMU's binary and calls its model-exchange interface from compiled code, so the
    engine's closed loop (``mapaccum`` over the horizon) calls the FMU without Python in between.
    FMU inputs that are neither MVs nor disturbances stay at their start values.
    """

    def __init__(self, unzipped: str, md, mv_inputs: list[str], d_inputs: list[str], cv_outputs: list[str]) -> None:
        import casadi as ca

        dae = ca.DaeBuilder(f"autoctl_{md.modelExchange.modelIdentifier}", unzipped)
        fmu = dae.create("fmu", ["t", "x", "u"], ["ode", "y"])
        fmu_inputs, fmu_outputs = list(dae.u()), list(dae.y())
        starts = {v.name: float(v.start) if v.start is not None else 0.0 for v in md.modelVariables}
        t, x = ca.MX.sym("t"), ca.MX.sym("x", len(dae.x()))
        u, d = ca.MX.sym("u", len(mv_inputs)), ca.MX.sym("d", len(d_inputs))
        given = {name: u[i] for i, name in enumerate(mv_inputs)} | {name: d[i] for i, name in enumerate(d_inputs)}
        u_all = ca.vertcat(*[given.get(name, starts.get(name, 0.0)) for name in fmu_inputs])
        xdot, y_all = fmu(t, x, u_all)
        y = ca.vertcat(*[y_all[fmu_outputs.index(name)] for name in cv_outputs])
        names = ["t", "x", "u", "d"]
        self.rhs = ca.Function("fmu_rhs", [t, x, u, d], [xdot], names, ["xdot"])
        self.outputs = ca.Function("fmu_outputs", [t, x, u, d], [y], names, ["y"])
        self.state_names = list(dae.x())
        self._keep = (dae, fmu, unzipped)

    def numeric(self, fn):
        def evaluate(t, x, u, d):
            return np.asarray(fn(float(t), np.ravel(x), np.ravel(u), np.ravel(d)), float).ravel()
        return evaluate


@dataclasses.dataclass(frozen=True)
class FmuPlantContract(PlantContract):
    """A :class:`PlantContract` whose CasADi functions call the FMU (CasADi's FMU import), not Python."""

    fmu_functions: Any = dataclasses.field(default=None, repr=False, compare=False)

    def _build_casadi_functions(self) -> None:
        f = self.fmu_functions
        object.__setattr__(self, "rhs_function", f.rhs)
        object.__setattr__(self, "output_function", f.outputs)
        object.__setattr__(self, "_callbacks", (f,))  # not traceable as SX: the engine builds MX, no JIT


def fmu_source_module(path: str | Path, side_file: str | Path | None = None):
    """An FMI 2.0 model-exchange FMU as a source-model module (see the module docstring).

    Returns ``(module, functions, path)``: ``module`` carries ``MODEL_METADATA``, ``rhs`` and
    ``outputs`` like a hand-written model file; :func:`fmu_contract` turns the contract that
    ``load_plant`` builds from it into an :class:`FmuPlantContract`. (``load_plant`` does both, so
    this module never imports the adapter.)
    """
    path = Path(path).expanduser().resolve()
    if not path.is_file():
        _refuse("source", f"no such file: {path}.", "pass the path of an .fmu file.")
    md = _read_description(path)
    if not str(md.fmiVersion).startswith("2."):
        _refuse("source", f"{path.name} is an FMI {md.fmiVersion} FMU; this version reads FMI 2.0 model exchange.",
                "export the model as an FMI 2.0 model-exchange FMU.")
    if md.modelExchange is None:
        _refuse("source", f"{path.name} is a co-simulation-only FMU: it integrates itself, while autoctl needs the "
                "model-exchange interface (derivatives) to run the plant on its own control grid with RK4.",
                "export the model as an FMI 2.0 model-exchange FMU (most tools offer both).")
    if not md.derivatives:
        _refuse("source", f"{path.name} has no continuous states (ModelStructure/Derivatives is empty): there is "
                "no dynamics to control.", "export the dynamic model (with its states), not a static one.")
    side = _side_file(path, side_file)
    by_name = {v.name: v for v in md.modelVariables}
    metadata, names = _metadata(md, side, by_name)
    from fmpy import extract

    try:
        functions = _FmuFunctions(str(extract(str(path))), md, *names)
    except Exception as exc:  # CasADi's FMU import: a missing binary for this platform, a bad library
        _refuse("source", f"{path.name} cannot be loaded for simulation ({type(exc).__name__}: {str(exc)[:300]}).",
                "export the FMU with a binary for this platform (binaries/linux64 here).")
    # CV nominals the side file leaves out: the outputs at the start point.
    start_x = [s["nominal"] for s in metadata["states"]]
    y0 = functions.numeric(functions.outputs)(0.0, start_x, [c["nominal"] for c in metadata["mvs"]],
                                              [c["nominal"] for c in metadata["disturbances"]])
    for i, cv in enumerate(metadata["cvs"]):
        cv.setdefault("nominal", float(y0[i]))
    module = types.ModuleType(f"autoctl_fmu_{md.modelName}")
    module.MODEL_METADATA = metadata
    module.rhs, module.outputs = functions.numeric(functions.rhs), functions.numeric(functions.outputs)
    return module, functions, path


def fmu_contract(contract: PlantContract, functions, path: Path) -> "FmuPlantContract":
    """The contract built from :func:`fmu_source_module`'s module, running the FMU's own functions."""
    init = {f.name: getattr(contract, f.name) for f in dataclasses.fields(PlantContract) if f.init}
    init.update(source_path=str(path), source_sha256=hashlib.sha256(path.read_bytes()).hexdigest())
    return FmuPlantContract(**init, fmu_functions=functions)


def refuse_fmu_design(plant) -> None:
    """``PlantContractError`` for an FMU plant given to ``design()``: not supported yet (see docs/fmu-plants.md).

    The generated pairing, controller and scenario code runs in a sandbox process that rebuilds the
    plant from the model's text or its serialized CasADi functions; an FMU is a binary library that
    the sandbox's read-only view does not hold, and its CasADi import cannot be serialized across.
    """
    if isinstance(plant, FmuPlantContract):
        _refuse("plant", f"{Path(plant.source_path or 'the FMU').name}: designing from an FMU is not supported yet "
                "(the sandbox that runs the generated design pieces cannot load an FMU's binary).",
                "simulate, analyse and export with load_plant('plant.fmu') and ClosedLoopEngine, or design from a "
                "Python source model of the plant (docs/fmu-plants.md).")


def _metadata(md, side: dict, by_name: dict) -> tuple[dict[str, Any], tuple[list[str], list[str], list[str]]]:
    """``MODEL_METADATA`` of the FMU plant, and the FMU variables of its MVs, disturbances and CVs."""
    allowed = {"name", "description", "time_unit", "mvs", "cvs", "disturbances", "states", "constants", "control",
               "goals", "steady_state_tolerance"}
    unknown = sorted(set(side) - allowed)
    if unknown:
        _refuse(f"side_file.{unknown[0]}", "is not a side-file key.", f"use {', '.join(sorted(allowed))}.")
    inputs = sorted(v.name for v in md.modelVariables if v.causality == "input")
    outputs = sorted(v.name for v in md.modelVariables if v.causality == "output")
    variables: dict[str, list[str]] = {"mvs": [], "disturbances": [], "cvs": []}

    def channel(group: str, i: int, entry: Any, causality: str) -> dict:
        where = f"side_file.{group}[{i}]"
        if not isinstance(entry, dict) or "name" not in entry:
            _refuse(where, "must be a table with at least a name.", f"write [[{group}]] name = \"...\".")
        entry = dict(entry)
        variable_name = entry.pop("variable", entry["name"])
        variable = by_name.get(variable_name)
        available = inputs if causality == "input" else outputs
        if variable is None or variable.causality != causality:
            article = "an" if variable is not None and variable.causality[0] in "aeiou" else "a"
            what = ("is not a variable of the FMU" if variable is None
                    else f"is {article} {variable.causality}, not an {causality}")
            _refuse(f"{where}.variable", f"{variable_name!r} {what}.",
                    f"name one of the FMU's {causality}s: {', '.join(available) or 'none'}.")
        if variable.type != "Real":
            _refuse(f"{where}.variable", f"{variable_name!r} is a {variable.type}; channels are Real.",
                    "name a Real variable.")
        variables[group].append(variable.name)
        if causality == "input" and "nominal" not in entry:
            if variable.start is None:
                _refuse(f"{where}.nominal", f"the FMU gives {variable_name!r} no start value.", "set nominal.")
            entry["nominal"] = float(variable.start)
        if variable.unit and "unit" not in entry:
            entry["unit"] = str(variable.unit)
        if variable.description and "description" not in entry:
            entry["description"] = str(variable.description)
        return entry

    states_side = {s.get("name"): s for s in side.get("states", []) if isinstance(s, dict)}
    known_states = []
    states = []
    for unknown_ in md.derivatives:
        state = unknown_.variable.derivative
        known_states.append(state.name)
        entry = {"name": state.name, "nominal": float(state.start if state.start is not None else 0.0)}
        if state.unit:
            entry["unit"] = str(state.unit)
        if state.description:
            entry["description"] = str(state.description)
        extra = dict(states_side.get(state.name, {}))
        extra.pop("name", None)
        entry.update(extra)
        states.append(entry)
    for name in states_side:
        if name not in known_states:
            _refuse("side_file.states", f"{name!r} is not a continuous state of the FMU.",
                    f"use one of {', '.join(known_states)}.")
    for group in ("mvs", "cvs"):
        if not side.get(group):
            _refuse(f"side_file.{group}", "is missing or empty: a design needs at least one MV and one CV.",
                    f"add [[{group}]] entries naming FMU {'inputs' if group == 'mvs' else 'outputs'}.")
    mvs = [channel("mvs", i, e, "input") for i, e in enumerate(side["mvs"])]
    disturbances = [channel("disturbances", i, e, "input") for i, e in enumerate(side.get("disturbances", []))]
    cvs = [channel("cvs", i, e, "output") for i, e in enumerate(side["cvs"])]
    metadata = {
        "name": side.get("name", md.modelName),
        "description": side.get("description", md.description or ""),
        "functions": {"rhs": "rhs", "outputs": "outputs"},
        "time_unit": side.get("time_unit", "s"),
        "symbolic": "callback",
        "states": states, "mvs": mvs, "cvs": cvs, "disturbances": disturbances,
        "constants": dict(side.get("constants", {})),
    }
    for key in ("control", "goals", "steady_state_tolerance"):
        if key in side:
            metadata[key] = side[key]
    return metadata, (variables["mvs"], variables["disturbances"], variables["cvs"])
