"""Child side of the sandbox: execute one generated module under RestrictedPython guards.

:func:`run_job` runs one job in the process it is called in: the fork server of
:mod:`autoctl.generation._sandbox_server` calls it in a fresh forked child per job, inside a process
that the parent has already limited (rlimits, namespaces, unprivileged user, scrubbed environment).

Protocol (the server's; see :mod:`autoctl.generation._sandbox_server`):

* stdin: length-framed messages (``<decimal length>\n<JSON>``): first the plant (what
  :func:`autoctl.strategies.context.make_context` needs, or ``null``), then one job after another
  (``{"source", "filename", "entry", "args", "max_result_bytes", "cpu_s", "channel_cap"}``);
* fd ``N`` (the *result channel*, never stdout, because generated code may print): newline-
  terminated JSON events from the server: ``{"event": "ready"}`` once the worker is initialised and
  before any generated code runs, then ``plant-loaded`` (or ``plant-failed`` with a reason), then per
  job ``{"event": "end", "exit" | "signal": N, "overflow", "clean", "bytes": L}`` followed by exactly
  ``L`` bytes: what the job's own child wrote on its private pipe, relayed unparsed: ``loaded``
  (generated code is about to run), then ``{"event": "done", "status": "ok", "result_json": ...}``,
  ``{"event": "done", "status": "rejected", "stage": ..., "reason": ...}`` or
  ``{"event": "done", "status": "internal", "reason": ...}`` (a fault of ours, not of the module);
* stdout/stderr: whatever the module prints; the parent keeps a tail.

The guards here are the *runtime* half of the policy; the process limits are the wall behind them.
Nothing in this file trusts the module: every object it returns is re-checked by exact type.
"""

from __future__ import annotations

import builtins
import json
import math
import operator
import os
import sys
import traceback
from collections.abc import Callable
from types import ModuleType
from typing import Any

import numpy as np
from RestrictedPython.Guards import guarded_iter_unpack_sequence, guarded_unpack_sequence

from autoctl.errors import ArtifactRejected
from autoctl.generation.policy import (
    ALLOWED_IMPORTS,
    REACHABLE_MODULES,
    STRATEGY_API_EXPORTS,
    STRATEGY_API_MODULE,
    check_policy,
    denied_attribute_reason,
    restricted_compile,
)

# Exact types the result may be built from (subclasses are refused: their methods are generated
# code and would run while we encode).
_NDARRAY = np.ndarray
_NUMPY_SCALAR = np.generic
_MAX_RESULT_DEPTH = 64
_MAX_REASON_CHARS = 3000


class _ResultError(Exception):
    """The entry function's return value cannot be turned into finite JSON."""


# --- runtime guards ---------------------------------------------------------------------------


def guarded_getattr(obj: Any, name: str, *default: Any) -> Any:
    """``getattr`` that refuses the names the static policy refuses, and foreign modules.

    The module check catches what no name list can: ``numpy.version`` or any module an allowed
    module happens to hold is not reachable unless it is itself allowed.
    """
    if not isinstance(name, str):
        raise TypeError("attribute name must be a string")
    reason = denied_attribute_reason(name)
    if reason:
        raise AttributeError(f"attribute {name!r} is not allowed in generated code: {reason}")
    value = getattr(obj, name, *default)
    if isinstance(value, ModuleType) and value.__name__ not in REACHABLE_MODULES:
        raise AttributeError(f"module {value.__name__!r} is not reachable from generated code")
    return value


def guarded_hasattr(obj: Any, name: str) -> bool:
    try:
        guarded_getattr(obj, name)
    except AttributeError:
        return False
    return True


def make_write_guard(module_name: str) -> Callable[[Any], Any]:
    """``_write_``: which objects generated code may assign attributes or items on.

    Containers and arrays it builds itself, and instances of classes it defined; never modules,
    classes, functions or the context (a module must not patch ``numpy`` or ``math`` under the
    worker's own feet).
    """
    writable = (dict, list, set, _NDARRAY)

    def guard(obj: Any) -> Any:
        kind = type(obj)
        if kind in writable or (getattr(kind, "__module__", None) == module_name and not isinstance(obj, type)):
            return obj
        raise TypeError(f"generated code may not modify attributes or items of a {kind.__name__} object")

    return guard


def make_attribute_writers(write_guard: Callable[[Any], Any]) -> tuple[Callable[..., None], Callable[..., None]]:
    """The ``setattr``/``delattr`` builtins: the same name check as reads, the same write guard as ``x.a = v``."""

    def checked(name: Any, verb: str) -> None:
        reason = denied_attribute_reason(name) if isinstance(name, str) else "the name must be a string"
        if reason:
            raise AttributeError(f"{verb} attribute {name!r} is not allowed in generated code: {reason}")

    def guarded_setattr(obj: Any, name: str, value: Any) -> None:
        checked(name, "setting")
        setattr(write_guard(obj), name, value)

    def guarded_delattr(obj: Any, name: str) -> None:
        checked(name, "deleting")
        delattr(write_guard(obj), name)

    return guarded_setattr, guarded_delattr


def guarded_type(*args: Any, **kwargs: Any) -> type:
    """``type(x)`` of a value only.

    The three-argument form builds classes from a dict of dunders, and so does the real ``type``
    handed back by ``type(SomeClass)``; metaclasses are therefore never returned.
    """
    if len(args) != 1 or kwargs:
        raise TypeError("type() takes exactly one argument in generated code")
    kind = type(args[0])
    if issubclass(kind, type):
        raise TypeError("type() of a class is not available in generated code")
    return kind


def guarded_import(
    name: str, globals: Any = None, locals: Any = None, fromlist: Any = (), level: int = 0
) -> ModuleType:
    """``__import__`` honouring the allowlist, also for what ``from m import x`` pulls out of ``m``."""
    if level != 0:
        raise ImportError("relative imports are not allowed in generated code")
    if name not in ALLOWED_IMPORTS:
        raise ImportError(f"import of module {name!r} is not allowed in generated code")
    module = builtins.__import__(name, None, None, fromlist or (), 0)
    for item in fromlist or ():
        if item == "*":
            raise ImportError("star imports are not allowed in generated code")
        guarded_getattr(module, item)
    if name == STRATEGY_API_MODULE:
        # Only StrategyContext: the module also holds ControllerSpec (pydantic), numpy, make_context.
        if not fromlist or set(fromlist) - STRATEGY_API_EXPORTS:
            raise ImportError(f"only {sorted(STRATEGY_API_EXPORTS)} may be imported from {name}")
        facade = ModuleType(name)
        for item in STRATEGY_API_EXPORTS:
            setattr(facade, item, getattr(module, item))
        return facade
    return module


_INPLACE_OPERATORS: dict[str, Callable[[Any, Any], Any]] = {
    "+=": operator.iadd, "-=": operator.isub, "*=": operator.imul, "/=": operator.itruediv,
    "//=": operator.ifloordiv, "%=": operator.imod, "**=": operator.ipow, "@=": operator.imatmul,
    "<<=": operator.ilshift, ">>=": operator.irshift, "&=": operator.iand, "|=": operator.ior,
    "^=": operator.ixor,
}


def inplace_var(op: str, target: Any, value: Any) -> Any:
    """``_inplacevar_``: RestrictedPython rewrites ``x += y`` into ``x = _inplacevar_("+=", x, y)``."""
    return _INPLACE_OPERATORS[op](target, value)


class _StdoutPrinter:
    """``_print_`` target: ``print`` in generated code goes to the real stdout (the parent keeps a tail).

    Only ``sep`` and ``end`` are honoured; ``file=`` is ignored so output cannot be pointed at an
    object of the module's choosing. (RestrictedPython instantiates this once per function.)
    """

    def __init__(self, _getattr_: Any = None) -> None:
        pass

    def _call_print(self, *objects: Any, sep: str | None = " ", end: str | None = "\n", **_ignored: Any) -> None:
        print(*objects, sep=sep, end=end, file=sys.stdout)

    def __call__(self) -> str:
        # RestrictedPython's ``printed`` (text printed so far) calls this; the policy forbids that
        # name and output is streamed, so there is nothing to give back.
        return ""


_CURATED_BUILTINS = (
    "abs", "all", "any", "bool", "callable", "chr", "classmethod", "complex", "dict", "divmod",
    "enumerate", "filter", "float", "frozenset", "hex", "int", "isinstance", "issubclass",
    "iter", "len", "list", "map", "max", "min", "next", "object", "oct", "ord", "pow", "property",
    "range", "repr", "reversed", "round", "set", "slice", "sorted", "staticmethod", "str", "sum",
    "super", "tuple", "zip", "None", "True", "False", "Ellipsis", "NotImplemented",
    "__build_class__",
    # Exceptions a strategy may raise or catch.
    "ArithmeticError", "AssertionError", "AttributeError", "Exception", "FloatingPointError",
    "IndexError", "KeyError", "LookupError", "MemoryError", "NameError", "NotImplementedError",
    "OverflowError", "RecursionError", "RuntimeError", "RuntimeWarning", "StopIteration",
    "TypeError", "UserWarning", "ValueError", "Warning", "ZeroDivisionError", "ImportError",
)


def build_globals(module_name: str) -> dict[str, Any]:
    """The global namespace a generated module executes in: curated builtins plus RestrictedPython hooks."""
    write_guard = make_write_guard(module_name)
    guarded_setattr, guarded_delattr = make_attribute_writers(write_guard)
    safe = {name: getattr(builtins, name) for name in _CURATED_BUILTINS}
    safe.update(
        getattr=guarded_getattr,
        hasattr=guarded_hasattr,
        setattr=guarded_setattr,
        delattr=guarded_delattr,
        type=guarded_type,
        __import__=guarded_import,
    )
    return {
        "__builtins__": safe,
        "__name__": module_name,
        "__metaclass__": type,
        "_getattr_": guarded_getattr,
        "_getitem_": lambda obj, key: obj[key],
        "_getiter_": iter,
        "_iter_unpack_sequence_": guarded_iter_unpack_sequence,
        "_unpack_sequence_": guarded_unpack_sequence,
        "_write_": write_guard,
        "_inplacevar_": inplace_var,
        "_apply_": lambda function, *args, **kwargs: function(*args, **kwargs),
        "_print_": _StdoutPrinter,
    }


# --- result conversion ------------------------------------------------------------------------


def to_json_compatible(value: Any, *, max_items: int | None = None) -> Any:
    """Plain JSON data from the entry's return value; numpy arrays/scalars become lists/numbers.

    Args:
        value: what the entry function returned.
        max_items: stop early once more leaves than this have been seen (every JSON value takes at
            least one byte, so a byte limit bounds the leaf count); ``None`` for no bound.

    Raises:
        _ResultError: naming the path of the first offending element, e.g.
            ``result['gain_matrix'][1][0] is NaN``.
    """
    path: list[str] = []  # built up and torn down as we descend; rendered only on error
    budget = [max_items if max_items is not None else math.inf]

    def fail(problem: str) -> None:
        raise _ResultError("result" + "".join(path) + " " + problem)

    def convert(item: Any) -> Any:
        if len(path) > _MAX_RESULT_DEPTH:
            fail(f"is nested deeper than {_MAX_RESULT_DEPTH} levels")
        budget[0] -= 1
        if budget[0] < 0:
            raise _ResultError(f"the result has more than {max_items} elements, which exceeds the result limit of {max_items} bytes; return less")
        kind = type(item)
        if item is None or kind in (bool, str, int):
            return item
        if kind is float:
            if math.isnan(item):
                fail("is NaN")
            if math.isinf(item):
                fail(f"is {'+' if item > 0 else '-'}inf")
            return item
        if isinstance(item, _NUMPY_SCALAR) and kind.__module__ == "numpy":
            budget[0] += 1  # the same leaf is counted again below
            return convert(item.item())
        if kind is _NDARRAY:
            return convert_array(item)
        if kind in (list, tuple):
            converted = []
            for index, element in enumerate(item):
                path.append(f"[{index}]")
                converted.append(convert(element))
                path.pop()
            return converted
        if kind is dict:
            mapping = {}
            for key, element in item.items():
                if type(key) is not str:
                    fail(f"has a key {key!r} of type {type(key).__name__}; keys must be str")
                path.append(f"[{key!r}]")
                mapping[key] = convert(element)
                path.pop()
            return mapping
        fail(
            f"has type {kind.__name__}, which is not JSON data; return dict/list/str/int/float/bool/None "
            "(numpy arrays and scalars are converted)"
        )

    def convert_array(array: Any) -> Any:
        if array.dtype.kind not in "biuf":
            fail(f"is a numpy array of dtype {array.dtype}; only bool/int/float arrays are allowed")
        budget[0] -= array.size - 1
        if budget[0] < 0:
            raise _ResultError(f"the result has more than {max_items} elements, which exceeds the result limit of {max_items} bytes; return less")
        if array.dtype.kind == "f" and not np.isfinite(array).all():
            index = tuple(int(i) for i in np.argwhere(~np.isfinite(array))[0])
            element = float(array[index])
            path.extend(f"[{i}]" for i in index)
            fail("is NaN" if math.isnan(element) else f"is {'+' if element > 0 else '-'}inf")
        return array.tolist()

    return convert(value)


# --- running the job --------------------------------------------------------------------------


def _module_name(filename: str) -> str:
    """A ``__name__`` that cannot shadow a real module (a file called ``numpy.py`` must not)."""
    stem = os.path.splitext(os.path.basename(filename))[0]
    return "autoctl_generated_" + "".join(ch if ch.isalnum() else "_" for ch in stem)


def _register_placeholder_module(module_name: str) -> None:
    """Put an *empty* module under the generated module's name in ``sys.modules``.

    ``dataclasses`` looks its class's module up there (for string annotations and as globals of
    the methods it writes). An empty placeholder satisfies it without handing the real, guarded
    namespace to code that runs outside RestrictedPython.
    """
    sys.modules[module_name] = ModuleType(module_name)


def _truncate(text: str, limit: int = _MAX_REASON_CHARS) -> str:
    return text if len(text) <= limit else text[: limit - 20] + " ...[truncated]"


def describe_exception(error: BaseException, filename: str, source_lines: list[str]) -> str:
    """``Type: message`` plus the traceback frames that lie in the generated file (ours are noise)."""
    try:
        message = str(error)
    except Exception:  # a module-defined exception with a broken __str__
        message = "<message could not be rendered>"
    header = f"{type(error).__name__}: {_truncate(message, 1000)}"
    frames = [frame for frame in traceback.extract_tb(error.__traceback__) if frame.filename == filename]
    lines: list[str] = []
    repeats = 0
    for frame in frames:
        text = source_lines[frame.lineno - 1].strip() if frame.lineno and 0 < frame.lineno <= len(source_lines) else ""
        line = f"  {filename}, line {frame.lineno}, in {frame.name}: {text}"
        if lines and line == lines[-1]:
            repeats += 1  # deep recursion: one line says it all
            continue
        if repeats:
            lines.append(f"  [previous line repeated {repeats} more times]")
            repeats = 0
        lines.append(line)
    if repeats:
        lines.append(f"  [previous line repeated {repeats} more times]")
    lines = lines[:4] + ["  ..."] + lines[-8:] if len(lines) > 12 else lines
    return header + ("\nTraceback (generated code only):\n" + "\n".join(lines) if lines else "")


def run_job(job: dict[str, Any], make_context: Callable[[Any], Any], announce_loaded: Callable[[], None] = lambda: None) -> dict[str, Any]:
    """Execute one job and return the ``done`` event (never raises for faults of the module).

    ``announce_loaded`` is called once the plant is built, just before generated code runs: from
    then on an ``internal`` failure can no longer be told apart from the module's doing.
    """
    source, filename, entry = job["source"], job["filename"], job["entry"]
    source_lines = source.splitlines()
    unrestricted = job.get("unrestricted") is True
    if not unrestricted:
        try:
            check_policy(source, filename=filename, required_exports=[entry])
        except ArtifactRejected as rejection:
            return _rejected(rejection.stage, rejection.reason)
        compiled = restricted_compile(source, filename)
        if compiled.errors or compiled.code is None:
            return _rejected("policy", "; ".join(compiled.errors) or "RestrictedPython produced no code")
        code = compiled.code
    else:  # TEST ONLY (sandbox.run_unrestricted_in_sandbox): stands in for a policy bypass
        code = compile(source, filename, "exec")

    try:
        context = make_context(job.get("plant"))
    except BaseException as error:  # the plant is ours (the user's), not the module's
        return {"event": "done", "status": "internal", "reason": f"building the plant context failed: {type(error).__name__}: {_truncate(str(error), 1500)}"}

    module_name = _module_name(filename)
    _register_placeholder_module(module_name)
    namespace = {"__name__": module_name, "__builtins__": builtins} if unrestricted else build_globals(module_name)
    stage_note = "while executing the module's top level"
    announce_loaded()
    try:
        exec(code, namespace)  # noqa: S102 - RestrictedPython-compiled, guarded namespace
        function = namespace.get(entry)
        if not callable(function):
            return _rejected("exports", f"`{entry}` is not a function after executing {filename}")
        stage_note = f"in {entry}()"
        result = function(context, **job["args"])
    except MemoryError:
        return _rejected("memory", f"{filename} ran out of memory {stage_note} (MemoryError)")
    except BaseException as error:  # SystemExit, KeyboardInterrupt... are the module's doing too
        return _rejected("sandbox", f"{filename} raised {stage_note}: " + describe_exception(error, filename, source_lines))

    try:
        limit = int(job["max_result_bytes"])
        text = json.dumps(to_json_compatible(result, max_items=limit), allow_nan=False, separators=(",", ":"))
    except _ResultError as error:
        return _rejected("result", str(error))
    except (RecursionError, ValueError, TypeError) as error:
        return _rejected("result", f"the result cannot be encoded as JSON: {type(error).__name__}: {error}")
    except MemoryError:
        return _rejected("memory", "ran out of memory while encoding the result")
    if len(text.encode()) > limit:
        return _rejected("result", f"the JSON result is {len(text.encode())} bytes, which exceeds the result limit of {limit} bytes; return less")
    return {"event": "done", "status": "ok", "result_json": text}


def _rejected(stage: str, reason: str) -> dict[str, Any]:
    return {"event": "done", "status": "rejected", "stage": stage, "reason": _truncate(reason)}
