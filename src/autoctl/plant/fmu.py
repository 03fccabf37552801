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

The FMU's binary is plant code, like a model file: its first load and evaluation run in a child
process (:mod:`.load_probe`), so a binary that crashes or exits is a named error, never the
caller's fate. The unzipped FMU lives in a folder of its own (readable by the sandbox's
unprivileged user, removed with the plant); a design's sandbox child gets that folder bound
read-only into its view and loads the FMU there through :meth:`FmuFunctions.from_data`
(:mod:`.description`), so the generated code's probes run on the FMU itself, inside the sandbox.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
import tomllib
import types
import weakref
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import PlantContractError
from .contract import PlantContract

__all__ = ["FMU_SIDE_SUFFIX", "FmuFunctions", "FmuPlantContract", "fmu_contract", "fmu_description",
           "fmu_plant_from_description", "fmu_source_module", "plant_folders", "probe_fmu_binary"]

#: The side file of ``plant.fmu`` is ``plant.fmu.toml`` (or ``.json``) unless one is given.
FMU_SIDE_SUFFIX = ".toml"
#: Variables listed in an FMU's prompt summary (a large FMU has thousands; the rest are counted).
_PROMPT_VARIABLES = 80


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


def _check_kind(path: Path, md) -> None:
    """FMI 2.0, model exchange, with continuous states: what autoctl can integrate and control."""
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


def _side_file(path: Path, side_file) -> tuple[dict, Path, str]:
    """The side file's table, its path and its text."""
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
            return data, candidate.resolve(), text
    _refuse("side_file", f"no side file for {path.name} (looked for {', '.join(str(c) for c in candidates)}).",
            "write one naming the MVs, CVs and measured disturbances with their ranges (docs/fmu-plants.md).")


def _extract(path: Path) -> str:
    """The FMU unzipped into a folder of its own that the sandbox's unprivileged user may read (not write).

    ``zipfile`` (through FMPy) refuses absolute and ``..`` member names. The folder is removed when
    the :class:`FmuFunctions` that loaded it is collected (CasADi keeps the library mapped).
    """
    from fmpy import extract

    folder = tempfile.mkdtemp(prefix="autoctl-fmu-")
    try:
        extract(str(path), unzipdir=folder)
        for root, dirs, files in os.walk(folder):
            for name in dirs:
                os.chmod(os.path.join(root, name), 0o755)
            for name in files:
                os.chmod(os.path.join(root, name), 0o644)
        os.chmod(folder, 0o755)
    except Exception as exc:
        shutil.rmtree(folder, ignore_errors=True)
        _refuse("source", f"{path.name} cannot be unzipped ({type(exc).__name__}: {str(exc)[:200]}).",
                "export the FMU again from its tool.")
    return os.path.realpath(folder)


class FmuFunctions:
    """The FMU's dynamics through CasADi's FMU import: ``(t, x, u, d) -> dx/dt`` and ``-> y`` as MX functions.

    CasADi loads the FMU's binary from the unzipped ``folder`` and calls its model-exchange interface
    from compiled code, so the engine's closed loop (``mapaccum`` over the horizon) calls the FMU
    without Python in between. FMU inputs that are neither MVs nor disturbances stay at
    ``fixed_inputs`` (their start values). :meth:`as_data` / :meth:`from_data` carry the binding (not
    the binary) to a sandbox child that sees ``folder`` read-only.
    """

    def __init__(self, folder: str, model_identifier: str, mv_inputs: list[str], d_inputs: list[str],
                 cv_outputs: list[str], cv_names: list[str], fixed_inputs: Mapping[str, float],
                 state_names: list[str] | None = None) -> None:
        import casadi as ca

        dae = ca.DaeBuilder(f"autoctl_{model_identifier}", folder)
        fmu = dae.create("fmu", ["t", "x", "u"], ["ode", "y"])
        fmu_inputs, fmu_outputs = list(dae.u()), list(dae.y())
        if state_names is not None and list(dae.x()) != list(state_names):
            raise ValueError(f"the FMU in {folder} has states {list(dae.x())}, expected {list(state_names)}")
        t, x = ca.MX.sym("t"), ca.MX.sym("x", len(dae.x()))
        u, d = ca.MX.sym("u", len(mv_inputs)), ca.MX.sym("d", len(d_inputs))
        given = {name: u[i] for i, name in enumerate(mv_inputs)} | {name: d[i] for i, name in enumerate(d_inputs)}
        u_all = ca.vertcat(*[given.get(name, float(fixed_inputs.get(name, 0.0))) for name in fmu_inputs])
        xdot, y_all = fmu(t, x, u_all)
        y = ca.vertcat(*[y_all[fmu_outputs.index(name)] for name in cv_outputs])
        names = ["t", "x", "u", "d"]
        self.rhs = ca.Function("fmu_rhs", [t, x, u, d], [xdot], names, ["xdot"])
        self.outputs = ca.Function("fmu_outputs", [t, x, u, d], [y], names, ["y"])
        self.state_names = list(dae.x())
        self.folder, self.model_identifier = folder, model_identifier
        self.mv_inputs, self.d_inputs, self.cv_outputs = list(mv_inputs), list(d_inputs), list(cv_outputs)
        self.cv_names = list(cv_names)
        self.fixed_inputs = {name: float(fixed_inputs.get(name, 0.0)) for name in fmu_inputs if name not in given}
        self._keep = (dae, fmu)

    def own_folder(self) -> None:
        """Remove the unzipped folder when this object is collected (the parent's extraction only)."""
        weakref.finalize(self, shutil.rmtree, self.folder, True)

    def outputs_for(self, cv_names: list[str]):
        """The output function restricted to ``cv_names`` (a design's controlled part drops monitored CVs)."""
        if list(cv_names) == self.cv_names:
            return self.outputs
        import casadi as ca

        rows = [self.cv_names.index(name) for name in cv_names]
        args = [ca.MX.sym(n, self.outputs.sparsity_in(i)) for i, n in enumerate(["t", "x", "u", "d"])]
        y = self.outputs(*args)
        return ca.Function("fmu_outputs", args, [ca.vertcat(*[y[k] for k in rows])], ["t", "x", "u", "d"], ["y"])

    def as_data(self, cv_names: list[str]) -> dict[str, Any]:
        """The binding as JSON data, for the CVs ``cv_names``."""
        by_name = dict(zip(self.cv_names, self.cv_outputs))
        return {"folder": self.folder, "model_identifier": self.model_identifier, "mv_inputs": self.mv_inputs,
                "d_inputs": self.d_inputs, "cv_outputs": [by_name[n] for n in cv_names], "cv_names": list(cv_names),
                "fixed_inputs": dict(self.fixed_inputs), "state_names": self.state_names}

    @classmethod
    def from_data(cls, data: Mapping[str, Any]) -> "FmuFunctions":
        """Load the FMU from the folder :meth:`as_data` named (inside the sandbox: bound read-only)."""
        return cls(str(data["folder"]), str(data["model_identifier"]), [str(n) for n in data["mv_inputs"]],
                   [str(n) for n in data["d_inputs"]], [str(n) for n in data["cv_outputs"]],
                   [str(n) for n in data["cv_names"]], {str(k): float(v) for k, v in data["fixed_inputs"].items()},
                   [str(n) for n in data["state_names"]])

    @staticmethod
    def numeric(fn):
        def evaluate(t, x, u, d):
            return np.asarray(fn(float(t), np.ravel(x), np.ravel(u), np.ravel(d)), float).ravel()
        return evaluate


@dataclasses.dataclass(frozen=True)
class FmuPlantContract(PlantContract):
    """A :class:`PlantContract` whose CasADi functions call the FMU (CasADi's FMU import), not Python.

    ``fmu_facts`` (FMI version, GUID, model identifier, generation tool, side file and its SHA-256)
    go into the evidence; ``fmu_summary`` is what a backend's prompt shows instead of a model text.
    """

    fmu_functions: Any = dataclasses.field(default=None, repr=False, compare=False)
    fmu_facts: Mapping[str, Any] = dataclasses.field(default_factory=dict, compare=False)
    fmu_summary: str = dataclasses.field(default="", repr=False, compare=False)

    def _build_casadi_functions(self) -> None:
        f = self.fmu_functions
        object.__setattr__(self, "rhs_function", f.rhs)
        object.__setattr__(self, "output_function", f.outputs_for([c.name for c in self.cvs]))
        if self.measurements:  # the monitored CVs the controlled part keeps (the controller reads them after the CVs)
            object.__setattr__(self, "measurement_function", f.outputs_for([m.name for m in self.measurements]))
        object.__setattr__(self, "_callbacks", (f,))  # not traceable as SX: the engine builds MX, no JIT


def fmu_source_module(path: str | Path, side_file: str | Path | None = None):
    """An FMI 2.0 model-exchange FMU as a source-model module (see the module docstring).

    Returns ``(module, functions, path)``: ``module`` carries ``MODEL_METADATA``, ``rhs`` and
    ``outputs`` like a hand-written model file, plus ``FMU_FACTS`` and ``FMU_SUMMARY``;
    :func:`fmu_contract` turns the contract that ``load_plant`` builds from it into an
    :class:`FmuPlantContract`. (``load_plant`` does both, so this module never imports the adapter.)
    """
    path = Path(path).expanduser().resolve()
    if not path.is_file():
        _refuse("source", f"no such file: {path}.", "pass the path of an .fmu file.")
    md = _read_description(path)
    _check_kind(path, md)
    side, side_path, side_text = _side_file(path, side_file)
    by_name = {v.name: v for v in md.modelVariables}
    metadata, (mv_inputs, d_inputs, cv_outputs) = _metadata(md, side, by_name)
    # The binary's first load and evaluation in a child process: a crash there is a named error.
    from .load_probe import MODEL_LOAD_TIMEOUT_S, probe_model_file

    probe_model_file(path, MODEL_LOAD_TIMEOUT_S)
    folder = _extract(path)
    starts = {v.name: float(v.start) for v in md.modelVariables if v.causality == "input" and v.start is not None}
    try:
        functions = FmuFunctions(folder, md.modelExchange.modelIdentifier, mv_inputs, d_inputs, cv_outputs,
                                 [c["name"] for c in metadata["cvs"]], starts)
    except Exception as exc:  # CasADi's FMU import: a missing binary for this platform, a bad library
        shutil.rmtree(folder, ignore_errors=True)
        _refuse("source", f"{path.name} cannot be loaded for simulation ({type(exc).__name__}: {str(exc)[:300]}).",
                "export the FMU with a binary for this platform (binaries/linux64 here).")
    functions.own_folder()
    # CV nominals the side file leaves out: the outputs at the start point.
    start_x = [s["nominal"] for s in metadata["states"]]
    y0 = functions.numeric(functions.outputs)(0.0, start_x, [c["nominal"] for c in metadata["mvs"]],
                                              [c["nominal"] for c in metadata["disturbances"]])
    for i, cv in enumerate(metadata["cvs"]):
        cv.setdefault("nominal", float(y0[i]))
    module = types.ModuleType(f"autoctl_fmu_{md.modelName}")
    module.MODEL_METADATA = metadata
    module.rhs, module.outputs = functions.numeric(functions.rhs), functions.numeric(functions.outputs)
    module.FMU_FACTS = {
        "fmi_version": str(md.fmiVersion), "guid": str(md.guid), "model_name": str(md.modelName),
        "model_identifier": str(md.modelExchange.modelIdentifier), "generation_tool": md.generationTool,
        "fmu_sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "side_file": side_path.name, "side_file_sha256": hashlib.sha256(side_text.encode("utf-8")).hexdigest(),
    }
    module.FMU_SUMMARY = _summary(path, md, side_path.name, side_text)
    return module, functions, path


def fmu_contract(contract: PlantContract, functions, path: Path, module) -> "FmuPlantContract":
    """The contract built from :func:`fmu_source_module`'s module, running the FMU's own functions.

    Its ``source_sha256`` covers the ``.fmu`` *and* its side file (a changed side file is another
    plant: a resumed run or a cached artifact must not take it for the same); ``fmu_facts`` holds
    each one's own SHA-256.
    """
    facts = dict(module.FMU_FACTS)
    init = {f.name: getattr(contract, f.name) for f in dataclasses.fields(PlantContract) if f.init}
    both = f"fmu {facts['fmu_sha256']}\nside_file {facts['side_file_sha256']}\n"
    init.update(source_path=str(path), source_sha256=hashlib.sha256(both.encode()).hexdigest())
    return FmuPlantContract(**init, fmu_functions=functions, fmu_facts=facts, fmu_summary=module.FMU_SUMMARY)


def plant_folders(plant: PlantContract) -> tuple[str, ...]:
    """The folders a plant's functions load from at run time (an FMU's unzipped folder; none for a
    model file): what a sandbox worker started for this plant binds read-only."""
    return (plant.fmu_functions.folder,) if isinstance(plant, FmuPlantContract) else ()


def fmu_description(plant: FmuPlantContract) -> dict[str, Any]:
    """What :func:`autoctl.plant.description.describe_plant` adds for an FMU plant: the binding, and the
    folder the sandbox child must see (read-only) to load the FMU itself."""
    functions = plant.fmu_functions
    return {"fmu": functions.as_data([c.name for c in plant.cvs]), "folders": [functions.folder]}


def fmu_plant_from_description(data: Mapping[str, Any], fields: Mapping[str, Any]) -> FmuPlantContract:
    """The FMU plant rebuilt from :func:`fmu_description`'s data and the contract's ``fields`` (the
    sandbox child's side of :func:`autoctl.plant.description.plant_from_description`)."""
    functions = FmuFunctions.from_data(data)
    return FmuPlantContract(**fields, rhs=functions.numeric(functions.rhs), outputs=functions.numeric(functions.outputs),
                            symbolic="callback", fmu_functions=functions)


def probe_fmu_binary(path: str) -> dict[str, Any]:
    """Load the FMU's binary and evaluate it once at its start values (run by the load probe's child).

    Everything that can be checked without the binary was checked before; what is left is whether
    the library loads, instantiates and computes on this platform.
    """
    md = _read_description(Path(path))
    folder = _extract(Path(path))
    try:
        starts = {v.name: float(v.start) for v in md.modelVariables if v.causality == "input" and v.start is not None}
        outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        functions = FmuFunctions(folder, md.modelExchange.modelIdentifier, [], [], outputs, outputs, starts)
        x0 = [float(u.variable.derivative.start or 0.0) for u in md.derivatives]
        values = [FmuFunctions.numeric(f)(0.0, x0, [], []) for f in (functions.rhs, functions.outputs)]
        finite = bool(all(np.all(np.isfinite(v)) for v in values))
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return {"metadata": {"name": str(md.modelName), "states": functions.state_names, "mvs": [], "cvs": outputs,
                         "disturbances": []}, "finite_at_start": finite}


def _summary(path: Path, md, side_name: str, side_text: str) -> str:
    """The FMU as a backend's prompt shows it: its description, variables and the side file (no binary)."""
    lines = [f"An FMI {md.fmiVersion} model-exchange FMU `{path.name}` (a compiled binary: its equations are not "
             "visible; learn the dynamics through the ctx tools).",
             f"- model: {md.modelName}; description: {md.description or '-'}; generated by {md.generationTool or '-'}",
             f"- continuous states: {len(md.derivatives)}; event indicators: {md.numberOfEventIndicators or 0}",
             "", "Variables (name, causality, variability, unit, start, description):"]
    variables = [v for v in md.modelVariables if v.causality in ("input", "output", "parameter")
                 or any(u.variable.derivative is v for u in md.derivatives)]
    for v in variables[:_PROMPT_VARIABLES]:
        lines.append(f"- {v.name}: {v.causality}, {v.variability}, {v.unit or '-'}, "
                     f"{v.start if v.start is not None else '-'}, {v.description or '-'}")
    if len(variables) > _PROMPT_VARIABLES:
        lines.append(f"- ... and {len(variables) - _PROMPT_VARIABLES} more")
    lines += ["", f"Side file `{side_name}` (the user's channel choices):", "```toml", side_text.rstrip(), "```"]
    return "\n".join(lines) + "\n"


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
