"""Load a source-model file (or module) into a validated :class:`PlantContract`.

The source model is the user's file: a derivative function, an output function and a
``MODEL_METADATA`` dict (docs/source-model.md). Loading a model **executes** it, like an import:
it is the user's own code and runs with the user's privileges (errors, ``sys.exit``, interrupts and
hangs at import become a :class:`PlantContractError`). A model *file* is executed first in a child
process (:mod:`.load_probe`), so that one ending the process at import (``os._exit(0)``, a crash)
is a named error too, never the caller's exit status. The module's objects are never modified (the
metadata is deep-copied before it is parsed), and its file is hashed so the evidence record can
tell which model a design belongs to.
"""

from __future__ import annotations

import copy
import hashlib
import importlib.util
import inspect
import itertools
import sys
from dataclasses import replace
from pathlib import Path
from types import ModuleType

import numpy as np

from ..errors import PlantContractError
from .channels import Channel, NormalizationMap, SourceMap, StateInfo
from .contract import PlantContract
from .load_probe import MODEL_LOAD_TIMEOUT_S, probe_model_file
from .metadata import ModelMetadata, NormalizationSpec, parse_metadata

_module_counter = itertools.count()


def load_plant(
    source: str | Path | ModuleType,
    *,
    solve_steady_state: bool = False,
    steady_state_tolerance: float | None = None,
) -> PlantContract:
    """Load a source model into a validated plant contract.

    Args:
        source: path of a Python source-model file, or an already imported module.
        solve_steady_state: if True, solve ``f(x, u_nom, d_nom) = 0`` for the state (starting from the
            declared nominal state) and use the solution, with the CV nominals recomputed from the
            output function, instead of requiring the declared nominal to be a steady state.
        steady_state_tolerance: overrides ``MODEL_METADATA['steady_state_tolerance']``.

    Raises:
        PlantContractError: naming the first field of the metadata or model that is wrong.

    Example:
        >>> plant = load_plant("examples/gas_preheater/gas_preheater_model.py")  # doctest: +SKIP
        >>> [c.name for c in plant.cvs]  # doctest: +SKIP
        ['P', 'T']
    """
    if not isinstance(source, ModuleType) and str(source).lower().endswith(".fmu"):
        from .fmu import fmu_contract, fmu_source_module  # an FMI model-exchange FMU and its side file (docs/fmu-plants.md)

        module, functions, fmu_path = fmu_source_module(source)
        return fmu_contract(load_plant(module, solve_steady_state=solve_steady_state,
                                       steady_state_tolerance=steady_state_tolerance), functions, fmu_path, module)
    module, path = _import_source(source)
    if not hasattr(module, "MODEL_METADATA"):
        raise PlantContractError(
            "MODEL_METADATA", f"{path or module.__name__} defines no MODEL_METADATA dict.", "see docs/source-model.md."
        )
    meta = parse_metadata(copy.deepcopy(module.MODEL_METADATA))
    if steady_state_tolerance is not None:
        meta = meta.model_copy(update={"steady_state_tolerance": float(steady_state_tolerance)})
    rhs = _function(module, meta.functions.rhs, "rhs")
    outputs = _function(module, meta.functions.outputs, "outputs")
    digest = hashlib.sha256(Path(path).read_bytes()).hexdigest() if path else _module_digest(module)
    states = tuple(_state(s) for s in meta.states)
    cvs = tuple(_channel("cvs", i, c, "cv", None, None) for i, c in enumerate(meta.cvs))
    if solve_steady_state:
        states, cvs = _solve_steady_state(meta, states, cvs, rhs, outputs)
    return PlantContract(
        name=meta.name,
        description=meta.description,
        states=states,
        mvs=tuple(_channel("mvs", i, m, "mv", *m.bounds) for i, m in enumerate(meta.mvs)),
        cvs=cvs,
        disturbances=tuple(_disturbance(i, d) for i, d in enumerate(meta.disturbances)),
        rhs=rhs,
        outputs=outputs,
        constants=dict(meta.constants),
        time_unit=meta.time_unit,
        control={k: v for k, v in meta.control.model_dump().items() if v is not None},
        symbolic=meta.symbolic,
        steady_state_tolerance=meta.steady_state_tolerance,
        source_path=str(path) if path else None,
        source_sha256=digest,
        rhs_name=meta.functions.rhs,
        outputs_name=meta.functions.outputs,
        goals=meta.goals,
    )


def _import_source(source) -> tuple[ModuleType, Path | None]:
    if isinstance(source, ModuleType):
        file = getattr(source, "__file__", None)
        return source, Path(file).resolve() if file else None
    path = Path(source).expanduser()
    if not path.is_file():
        raise PlantContractError("source", f"no such file: {path}.", "pass the path of a .py source-model file.")
    path = path.resolve()
    name = f"autoctl_source_model_{path.stem}_{next(_module_counter)}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise PlantContractError("source", f"{path} cannot be imported as a Python module.")
    module = importlib.util.module_from_spec(spec)
    # First in a child process: a top level that ends the process (os._exit, a crash) ends only that.
    probe_model_file(path, MODEL_LOAD_TIMEOUT_S)
    try:
        _execute_model(lambda: spec.loader.exec_module(module), path.name)
    finally:
        # Not kept in sys.modules: loading the same file twice gives two independent modules.
        sys.modules.pop(name, None)
    return module, path


def _execute_model(execute, filename: str) -> None:
    """Run a model file's top level like an import, turning every way out into a named error.

    Loading a model *executes* it, with the user's privileges (it is the user's own code). A model
    that calls ``sys.exit`` or raises ``KeyboardInterrupt`` at import must not end autoctl with
    that status (``sys.exit(0)`` would look like success to a CI job); one that hangs is stopped
    after :data:`MODEL_LOAD_TIMEOUT_S` (in the main thread, where a timer signal can interrupt it).
    """
    import signal
    import threading

    use_timer = threading.current_thread() is threading.main_thread() and hasattr(signal, "setitimer")

    class _LoadTimeout(BaseException):
        pass

    def on_timer(signum, frame):
        raise _LoadTimeout

    previous = signal.signal(signal.SIGALRM, on_timer) if use_timer else None
    if use_timer:
        signal.setitimer(signal.ITIMER_REAL, MODEL_LOAD_TIMEOUT_S)
    try:
        execute()
    except _LoadTimeout:
        raise PlantContractError("source", f"importing {filename} did not finish within {MODEL_LOAD_TIMEOUT_S:g} s.",
                                 "remove work or waiting from the model's top level.") from None
    except SystemExit as exc:
        raise PlantContractError("source", f"importing {filename} called sys.exit({exc.code!r}).",
                                 "a model file must not exit at import: remove the call.") from None
    except KeyboardInterrupt:
        raise PlantContractError("source", f"importing {filename} was interrupted (KeyboardInterrupt).") from None
    except Exception as exc:
        raise PlantContractError("source", f"importing {filename} failed: {type(exc).__name__}: {exc}") from exc
    finally:
        if use_timer:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)


def load_plant_text(source: str, filename: str, *, solve_steady_state: bool = False) -> PlantContract:
    """Load a plant from a model file's *text* (inside the sandbox: the parent read the file).

    The module is executed from the string, so nothing is read from disk; ``filename`` only
    names it in tracebacks and errors.
    """
    module = ModuleType(f"autoctl_source_model_{Path(filename).stem}_{next(_module_counter)}")
    code = compile(source, filename, "exec")
    _execute_model(lambda: exec(code, module.__dict__), filename)  # noqa: S102 - the user's own model
    return load_plant(module, solve_steady_state=solve_steady_state)


def _module_digest(module: ModuleType) -> str:
    try:
        text = inspect.getsource(module)
    except (OSError, TypeError):
        text = repr(sorted(vars(module)))
    return hashlib.sha256(text.encode()).hexdigest()


def _function(module: ModuleType, name: str, label: str):
    fn = getattr(module, name, None)
    if fn is None:
        raise PlantContractError(
            f"MODEL_METADATA.functions.{label}", f"the module defines no function {name!r}.", "check the name."
        )
    return fn


def _state(spec) -> StateInfo:
    return StateInfo(spec.name, spec.unit, spec.scale, spec.nominal, spec.lower, spec.upper, spec.description)


def _normalization(where: str, spec: NormalizationSpec, nominal: float, lower, upper) -> NormalizationMap:
    try:
        if spec.kind == "nominal_centered":
            if spec.span is None:
                raise PlantContractError(
                    f"{where}.normalization.span", "nominal_centered normalization needs a span.", "add 'span': s > 0."
                )
            return NormalizationMap.nominal_centered(nominal, spec.span)
        if spec.kind == "minmax":
            lo = spec.lower if spec.lower is not None else lower
            hi = spec.upper if spec.upper is not None else upper
            if lo is None or hi is None:
                raise PlantContractError(
                    f"{where}.normalization", "minmax normalization needs bounds.", "add 'bounds' or 'lower'/'upper'."
                )
            return NormalizationMap.minmax(lo, hi)
        return NormalizationMap.identity()
    except PlantContractError:
        raise
    except ValueError as exc:
        raise PlantContractError(f"{where}.normalization", f"{exc}.") from None


def _channel(group: str, index: int, spec, role: str, lower, upper) -> Channel:
    where = f"MODEL_METADATA.{group}[{index}]"
    if lower is not None and upper is not None and not lower < upper:
        raise PlantContractError(
            f"{where}.bounds", f"bounds are not ordered: lower {lower!r} >= upper {upper!r}.", "write them as [lower, upper]."
        )
    return Channel(
        name=spec.name,
        role=role,
        unit=spec.unit,
        nominal=spec.nominal,
        normalization=_normalization(where, spec.normalization, spec.nominal, lower, upper),
        lower=lower,
        upper=upper,
        description=spec.description,
    )


def _disturbance(index: int, spec) -> Channel:
    source_map = SourceMap(spec.source_map.offset, spec.source_map.scale)
    if spec.bounds is not None:
        lower, upper = spec.bounds
    elif (source_map.offset, source_map.scale) != (0.0, 1.0):
        ends = sorted((source_map.to_physical(0.0), source_map.to_physical(1.0)))
        lower, upper = ends
    else:
        lower = upper = None
    channel = _channel("disturbances", index, spec, "disturbance", lower, upper)
    return replace(channel, source_map=source_map, measured=spec.measured)


def _solve_steady_state(meta: ModelMetadata, states, cvs, rhs, outputs):
    from scipy.optimize import least_squares

    x0 = np.array([s.nominal / s.scale for s in states])
    u = np.array([m.nominal for m in meta.mvs], float)
    d = np.array(
        [(d.nominal - d.source_map.offset) / d.source_map.scale for d in meta.disturbances], float
    )

    def residual(x):
        with np.errstate(all="ignore"):
            return np.asarray(rhs(0.0, x, u, d), float).reshape(-1)

    try:
        r0 = residual(x0)
        if r0.shape != (len(states),):
            raise ValueError(f"returned shape {r0.shape}, expected ({len(states)},)")
        # Least squares, not a Newton-type root finder: with an integrating state (a mass inventory
        # whose derivative does not depend on it) the Jacobian is singular, and hybr may run that
        # state off to 1e127 where the other derivatives vanish; least squares takes minimal-norm
        # steps and leaves an undetermined state near its declared nominal.
        sol = least_squares(residual, x0, xtol=1e-15, ftol=1e-15, gtol=1e-15)
    except Exception as exc:  # the user's rhs: report it as a contract violation, not a traceback
        raise PlantContractError(
            "functions.rhs", f"{meta.functions.rhs} failed while solving for the steady state: {type(exc).__name__}: {exc}."
        ) from exc
    # hybr may report "xtol too small" at a machine-precision root: judge the residual instead.
    rel = np.abs(residual(sol.x)) / np.maximum(np.abs(sol.x), 1.0) if np.all(np.isfinite(sol.x)) else np.array([np.inf])
    if not np.all(np.isfinite(sol.x)) or rel.max() > meta.steady_state_tolerance:
        raise PlantContractError(
            "states.nominal",
            f"no steady state found near the declared nominal state ({sol.message}).",
            "give a nominal state closer to the steady state at the nominal inputs.",
        )
    states = tuple(replace(s, nominal=float(xi * s.scale)) for s, xi in zip(states, sol.x))
    y = np.asarray(outputs(0.0, sol.x, u, d), float).reshape(-1)
    new_cvs = []
    for i, (c, yi) in enumerate(zip(cvs, y)):
        spec = meta.cvs[i].normalization
        new_cvs.append(replace(c, nominal=float(yi), normalization=_normalization(f"MODEL_METADATA.cvs[{i}]", spec, float(yi), None, None)))
    return states, tuple(new_cvs)
