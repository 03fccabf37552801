"""Static policy for generated strategy modules: what the source text may contain.

A generated module (a pairing rule, a controller spec, a scenario) is untrusted text. Before it runs
anywhere, :func:`check_policy` reads it without executing it and rejects anything outside a small,
boring subset of Python:

* imports only from :data:`ALLOWED_IMPORTS` (no relative or star imports);
* no dynamic-code or introspection builtins (``eval``, ``exec``, ``open``, ``globals``, ...);
* no names or attributes that start with ``_`` (that is where every known RestrictedPython and
  ``object.__subclasses__`` escape starts) and no attributes from :data:`DENIED_ATTRIBUTES`
  (frame/generator internals, ``str.format``, numpy file I/O and ctypes, module escape hatches);
* nothing runs at import time: the module's top level holds only imports, constants, function and
  class definitions and docstrings;
* the entry functions the task needs are top-level ``def`` statements.

Every violation is reported with its line and source text, because the reason goes back to the
backend as repair feedback. RestrictedPython's compiler then runs as a second, independent layer;
its complaints are reported too. This module only *reads* source: it never executes it. The runtime
guards in :mod:`autoctl.generation._sandbox_worker` reuse :func:`denied_attribute_reason` and
:data:`ALLOWED_IMPORTS` so that the static and dynamic layers cannot drift apart.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Iterator, Sequence

from RestrictedPython import CompileResult, RestrictingNodeTransformer, compile_restricted_exec

from ..errors import ArtifactRejected

__all__ = [
    "ALLOWED_IMPORTS",
    "STRATEGY_API_EXPORTS",
    "DENIED_ATTRIBUTES",
    "DENIED_NAMES",
    "MAX_SOURCE_CHARS",
    "REACHABLE_MODULES",
    "check_policy",
    "denied_attribute_reason",
    "restricted_compile",
]

#: Modules a generated module may import, by full dotted name. Strategy code works on plain data
#: (floats, lists, dicts) and the :class:`~autoctl.strategies.context.StrategyContext` tools; the
#: library objects that used to be importable carried deserializers (pydantic's ``parse_raw``/
#: ``parse_file``), evaluators (string annotations, ``dataclasses``' generated source), class
#: factories (``type``, ``make_dataclass``) and raw memory (NumPy buffers and
#: ``__array_interface__``), each a way around the guards (issue 9). None is offered any more.
ALLOWED_IMPORTS: frozenset[str] = frozenset(
    {"__future__", "autoctl.strategies.context", "itertools", "math", "statistics"}
)

#: The only names a module may import from the strategy API (``from ... import StrategyContext``).
STRATEGY_API_EXPORTS: frozenset[str] = frozenset({"StrategyContext"})
STRATEGY_API_MODULE = "autoctl.strategies.context"

#: Module objects that may be *reached* at runtime on top of the importable ones.
REACHABLE_MODULES: frozenset[str] = ALLOWED_IMPORTS

#: Maximum size of a generated module. Parsing happens in the library's own process, so the text
#: is bounded before the parser sees it; real strategy modules are a few kilobytes.
MAX_SOURCE_CHARS = 200_000

#: Builtins (and other bare names) that a generated module may not mention at all, with the reason
#: that goes into the feedback.
DENIED_NAMES: dict[str, str] = {
    **dict.fromkeys(("eval", "exec", "compile"), "dynamic code execution is not allowed"),
    **dict.fromkeys(("globals", "locals", "vars", "dir"), "namespace introspection is not allowed"),
    "open": "file access is not allowed",
    "input": "reading from the terminal is not allowed",
    "breakpoint": "the debugger is not available",
    "help": "interactive help is not available",
    "memoryview": "raw memory access is not allowed",
    **dict.fromkeys(("exit", "quit"), "leaving the interpreter is not allowed; raise an exception"),
    **dict.fromkeys(("copyright", "credits", "license"), "interactive helpers are not available"),
    "printed": "reserved by the sandbox's print capture",
}

_FRAME_INTERNALS = "interpreter frame/code internals give access to globals and builtins"
_NUMPY_IO = "numpy file I/O is not allowed; take data from the context argument instead"
_NUMPY_ESCAPE = "this part of numpy reaches native code, files or subprocesses"
_EVALUATES_STRINGS = "evaluates strings as code (annotations), which bypasses the restrictions"
_MODULE_ESCAPE = "reaching other modules through attributes is not allowed"

#: Attribute names that may not be used on *any* object, with the reason. Applied to the source
#: text (``x.name``, ``getattr(x, "name")``, ``from m import name``) and again at runtime by the
#: sandbox's ``getattr`` guard. Checking the name regardless of the object is deliberately coarse:
#: the type of ``x`` is unknown statically, and a false positive costs one repair round.
DENIED_ATTRIBUTES: dict[str, str] = {
    # Frames, generators, coroutines, tracebacks and code objects lead back to real globals.
    **dict.fromkeys(
        (
            "f_back", "f_builtins", "f_code", "f_globals", "f_locals", "f_trace", "f_generator",
            "gi_code", "gi_frame", "gi_yieldfrom", "cr_await", "cr_code", "cr_frame", "cr_origin",
            "ag_await", "ag_code", "ag_frame", "tb_frame", "tb_next", "co_code", "co_consts",
            "func_globals", "func_code", "im_func", "im_self", "im_class", "mro",
        ),
        _FRAME_INTERNALS,
    ),
    # str.format / format_map resolve "{0.__class__}" inside C code, behind every attribute guard.
    **dict.fromkeys(
        ("format", "format_map"),
        "str.format can read private attributes; use f-strings or the % operator",
    ),
    # numpy's file, pickle and memory-mapping surface.
    **dict.fromkeys(
        (
            "load", "loads", "save", "savez", "savez_compressed", "savetxt", "loadtxt",
            "genfromtxt", "fromfile", "tofile", "fromregex", "memmap", "open_memmap", "DataSource",
            "dump", "dumps", "npyio", "format_parser",
        ),
        _NUMPY_IO,
    ),
    **dict.fromkeys(
        (
            "ctypes", "ctypeslib", "lib", "f2py", "testing", "distutils", "test", "show_config",
            "show_runtime", "get_include", "info", "lookfor", "source",
        ),
        _NUMPY_ESCAPE,
    ),
    # Helpers that eval() annotation strings outside RestrictedPython.
    **dict.fromkeys(
        (
            "get_type_hints", "get_annotations", "ForwardRef", "evaluate_forward_ref",
            "singledispatch", "singledispatchmethod",
        ),
        _EVALUATES_STRINGS,
    ),
    # pydantic's and dataclasses' deserializers, evaluators and class factories, should a library
    # object ever be reachable again (issue 9, classes 1, 2 and 4).
    **dict.fromkeys(
        (
            "parse_raw", "parse_file", "parse_obj", "model_validate_json", "schema_json", "model_json_schema",
            "construct", "model_construct", "from_orm", "make_dataclass", "ref_template", "validate_json",
        ),
        "library deserializers, evaluators and class factories are not available to generated code",
    ),
    # Modules that allowed modules happen to import (``dataclasses.sys``, ``np.os``).
    **dict.fromkeys(
        (
            "os", "sys", "subprocess", "builtins", "importlib", "socket", "shutil", "pickle",
            "marshal", "pathlib", "inspect", "gc", "posix", "multiprocessing", "threading",
            "signal", "mmap", "pty", "resource", "sysconfig", "site", "casadi",
        ),
        _MODULE_ESCAPE,
    ),
}

# Builtins whose *name* argument must be a literal so that the attribute can be checked here.
_ATTRIBUTE_BUILTINS = frozenset({"getattr", "hasattr", "setattr", "delattr"})

# Statement types that RestrictedPython cannot run or that make a strategy's result depend on
# hidden state; each maps to the feedback given.
_DENIED_STATEMENTS: dict[type[ast.AST], str] = {
    ast.Global: "`global` statements are not allowed: return values instead of rebinding module names",
    ast.Nonlocal: "`nonlocal` statements are not allowed: return values or use a mutable container",
    ast.AsyncFunctionDef: "async functions are not allowed",
    ast.AsyncFor: "`async for` is not allowed",
    ast.AsyncWith: "`async with` is not allowed",
    ast.Await: "`await` is not allowed",
    # Class patterns read attributes by name inside the interpreter, behind every guard
    # (``case object(__class__=c)``); RestrictedPython refuses match statements altogether.
    ast.Match: "`match` statements are not supported in generated code; use if/elif",
}

# Expression nodes that may appear in a top-level constant, a default value, a decorator argument
# or an evaluated annotation: literals, names and arithmetic, but no calls (nothing may run code at
# import time) and no comprehensions or lambdas.
_CONSTANT_NODES: tuple[type[ast.AST], ...] = (
    ast.Constant, ast.Name, ast.Attribute, ast.Tuple, ast.List, ast.Set, ast.Dict, ast.UnaryOp,
    ast.BinOp, ast.BoolOp, ast.Compare, ast.Subscript, ast.Slice, ast.Load, ast.operator,
    ast.unaryop, ast.boolop, ast.cmpop,
)


def denied_attribute_reason(name: str) -> str | None:
    """Why attribute ``name`` may not be used by generated code, or ``None`` when it may.

    Shared by the static check and the sandbox's runtime ``getattr`` guard.
    """
    if name.startswith("_"):
        return "names starting with '_' are private or interpreter internals"
    return DENIED_ATTRIBUTES.get(name)


def check_policy(source: str, *, filename: str, required_exports: Sequence[str]) -> None:
    """Reject a generated module that is not valid, allowed, export-complete Python.

    Args:
        source: the module's source text.
        filename: the name used in messages and code objects (e.g. ``"pairing.py"``).
        required_exports: names that must be defined at top level as functions (``def``).

    Raises:
        ArtifactRejected: ``stage="syntax"`` when the text does not parse (with line, column and
            the offending line); ``stage="policy"`` listing every violation with its line;
            ``stage="exports"`` naming the missing or non-function exports.

    Example:
        >>> check_policy("def select_pairing(plant):\\n    return {}\\n",
        ...              filename="p.py", required_exports=["select_pairing"])
    """
    tree = _parse(source, filename)
    lines = source.splitlines()
    found = sorted(_find_violations(tree), key=lambda violation: violation[0])
    violations = [f"line {line} (`{_excerpt(lines, line)}`): {message}" for line, message in found]
    if violations:
        raise ArtifactRejected("policy", _join_violations(filename, violations))
    restricted_errors = _restricted_python_errors(source, filename)
    if restricted_errors:
        raise ArtifactRejected(
            "policy",
            _join_violations(filename, [f"RestrictedPython: {error}" for error in restricted_errors]),
        )
    _check_exports(tree, filename, required_exports)


# --- syntax -----------------------------------------------------------------------------------


def _parse(source: str, filename: str) -> ast.Module:
    if len(source) > MAX_SOURCE_CHARS:
        raise ArtifactRejected(
            "syntax", f"{filename} has {len(source)} characters; the limit is {MAX_SOURCE_CHARS}"
        )
    try:
        return ast.parse(source, filename=filename)
    except SyntaxError as error:
        where = f"line {error.lineno}, column {error.offset}" if error.lineno else "unknown position"
        # Quote the module's own text: ``error.text`` may come from a file on disk that happens to
        # have the module's name (CPython falls back to reading ``filename``), and it would reach
        # the user and the provider in the repair prompt.
        lines = source.splitlines()
        offending = lines[error.lineno - 1][:200] if error.lineno and 0 < error.lineno <= len(lines) else ""
        detail = f"\n    {offending}" if offending.strip() else ""
        raise ArtifactRejected("syntax", f"{filename}, {where}: {error.msg}{detail}") from None
    except (ValueError, RecursionError, MemoryError) as error:
        # ValueError: null bytes; RecursionError/MemoryError: pathologically nested expressions.
        raise ArtifactRejected("syntax", f"{filename} cannot be parsed: {type(error).__name__}: {error}") from None


# --- policy -----------------------------------------------------------------------------------


def _find_violations(tree: ast.Module) -> Iterator[tuple[int, str]]:
    """Every policy violation as ``(line, message)``, in no particular order."""
    yield from _top_level_violations(tree.body, where="module top level")
    # `getattr`, `type`, ... are checked at their call sites; any other use of them (``g = getattr``)
    # would dodge that check, so remember which Name nodes are direct callees.
    direct_callees = {
        id(node.func) for node in ast.walk(tree) if isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
    }
    for node in ast.walk(tree):
        yield from _node_violations(node, direct_callees)


def _node_violations(node: ast.AST, direct_callees: set[int]) -> Iterator[tuple[int, str]]:
    line = getattr(node, "lineno", 0)
    if type(node) in _DENIED_STATEMENTS:
        yield line, _DENIED_STATEMENTS[type(node)]
    elif isinstance(node, ast.Import):
        for alias in node.names:
            yield from _import_violations(line, alias.name, ())
            if alias.asname:
                yield from _name_violations(line, alias.asname)
    elif isinstance(node, ast.ImportFrom):
        if node.level:
            yield line, "relative imports are not allowed; import from the allowed modules by full name"
            return
        module = node.module or ""
        yield from _import_violations(line, module, [alias.name for alias in node.names])
        for alias in node.names:
            if alias.asname:
                yield from _name_violations(line, alias.asname)
    elif isinstance(node, ast.Name):
        yield from _name_violations(line, node.id)
        if (node.id in _ATTRIBUTE_BUILTINS or node.id == "type") and id(node) not in direct_callees:
            yield line, f"`{node.id}` may only be called directly, not passed around as a value"
    elif isinstance(node, ast.Attribute):
        reason = denied_attribute_reason(node.attr)
        if reason:
            yield line, f"attribute `{node.attr}` is not allowed: {reason}"
    elif isinstance(node, ast.Call):
        yield from _call_violations(line, node)
    elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
        yield from _name_violations(line, node.name)
        if isinstance(node, ast.FunctionDef):
            yield from _definition_time_violations(node)
    elif isinstance(node, ast.arg):
        yield from _name_violations(line, node.arg)
    elif isinstance(node, ast.ExceptHandler) and node.name:
        yield from _name_violations(line, node.name)
    elif isinstance(node, ast.keyword) and node.arg:
        yield from _name_violations(line, node.arg)
    elif isinstance(node, (ast.MatchAs, ast.MatchStar)) and node.name:
        yield from _name_violations(line, node.name)


def _name_violations(line: int, name: str) -> Iterator[tuple[int, str]]:
    if name.startswith("_") and name != "_":
        yield line, f"name `{name}` is not allowed: names starting with '_' are private or interpreter internals"
    elif name in DENIED_NAMES:
        yield line, f"name `{name}` is not allowed: {DENIED_NAMES[name]}"


def _import_violations(line: int, module: str, imported_names: Iterable[str]) -> Iterator[tuple[int, str]]:
    if module not in ALLOWED_IMPORTS:
        yield line, f"import of module `{module}` is not allowed; allowed modules: {', '.join(sorted(ALLOWED_IMPORTS))}"
        return
    if module == "__future__" and not imported_names:
        yield line, "`import __future__` is not allowed; use `from __future__ import annotations`"
    if module == STRATEGY_API_MODULE:
        if not imported_names:
            yield line, f"`import {module}` is not allowed; write `from {module} import StrategyContext`"
        for name in imported_names:
            if name not in STRATEGY_API_EXPORTS and name != "*":
                yield line, f"`{name}` is not part of the strategy API; only {sorted(STRATEGY_API_EXPORTS)} may be imported from `{module}`"
    for name in imported_names:
        if name == "*":
            yield line, f"`from {module} import *` is not allowed; import the names you use"
            continue
        reason = denied_attribute_reason(name)
        if reason:
            yield line, f"importing `{name}` from `{module}` is not allowed: {reason}"


def _call_violations(line: int, call: ast.Call) -> Iterator[tuple[int, str]]:
    func = call.func
    if not isinstance(func, ast.Name):
        return
    if func.id in _ATTRIBUTE_BUILTINS:
        if len(call.args) < 2 or not (isinstance(call.args[1], ast.Constant) and isinstance(call.args[1].value, str)):
            yield line, f"{func.id}() needs a literal string attribute name so it can be checked"
            return
        name = call.args[1].value
        reason = denied_attribute_reason(name)
        if reason:
            yield line, f"{func.id}(..., {name!r}) is not allowed: {reason}"
    elif func.id == "type":
        if len(call.args) != 1 or call.keywords:
            yield line, "type() may only be called with one argument; the three-argument form creates classes dynamically, use a class statement"


def _definition_time_violations(func: ast.FunctionDef) -> Iterator[tuple[int, str]]:
    """Defaults (and annotations, without ``from __future__ import annotations``) run at ``def`` time."""
    defaults = [*func.args.defaults, *(d for d in func.args.kw_defaults if d is not None)]
    for default in defaults:
        if not _is_constant_expression(default):
            yield default.lineno, f"default value of a parameter of `{func.name}` must be a constant (a call would run at import time); use None and compute it inside the function"


def _top_level_violations(body: list[ast.stmt], *, where: str) -> Iterator[tuple[int, str]]:
    """Statements that would run code when the module (or a class body) is executed."""
    for statement in body:
        line = statement.lineno
        if isinstance(statement, (ast.Import, ast.ImportFrom, ast.Pass)):
            continue
        if isinstance(statement, ast.Expr) and isinstance(statement.value, ast.Constant) and isinstance(statement.value.value, str):
            continue  # docstring
        if isinstance(statement, (ast.FunctionDef, ast.ClassDef)):
            yield from _decorator_violations(statement)
            if isinstance(statement, ast.ClassDef):
                for base in [*statement.bases, *(keyword.value for keyword in statement.keywords)]:
                    if not _is_constant_expression(base):
                        yield line, f"base classes of `{statement.name}` must be plain names"
                yield from _top_level_violations(statement.body, where=f"the body of class `{statement.name}`")
            continue
        in_class = where.startswith("the body of class")
        if isinstance(statement, ast.Assign) and _is_constant_expression(statement.value):
            continue
        if isinstance(statement, ast.AnnAssign) and (
            statement.value is None
            or _is_constant_expression(statement.value)
            or (in_class and _is_dataclass_field(statement.value))
        ):
            continue
        if isinstance(statement, (ast.Assign, ast.AnnAssign)):
            yield line, f"assignments at {where} must be constants (literals and arithmetic on them); a call or comprehension would run at import time, compute it inside a function"
            continue
        yield line, f"`{type(statement).__name__}` statement at {where} is not allowed: only imports, constants, function/class definitions and docstrings may appear there, so that nothing runs at import time"


def _decorator_violations(definition: ast.FunctionDef | ast.ClassDef) -> Iterator[tuple[int, str]]:
    for decorator in definition.decorator_list:
        target = decorator.func if isinstance(decorator, ast.Call) else decorator
        arguments = [*decorator.args, *(k.value for k in decorator.keywords)] if isinstance(decorator, ast.Call) else []
        simple = isinstance(target, (ast.Name, ast.Attribute)) and _is_constant_expression(target)
        if not simple or not all(_is_constant_expression(argument) for argument in arguments):
            yield decorator.lineno, f"decorator of `{definition.name}` must be a name (optionally called with constant arguments), e.g. `@dataclass(frozen=True)`"


def _is_dataclass_field(node: ast.AST) -> bool:
    """``field(default_factory=list)``: the one call a class body needs, with constant arguments."""
    if not isinstance(node, ast.Call):
        return False
    callee = node.func
    named_field = (isinstance(callee, ast.Name) and callee.id == "field") or (
        isinstance(callee, ast.Attribute) and callee.attr == "field" and isinstance(callee.value, ast.Name) and callee.value.id == "dataclasses"
    )
    arguments = [*node.args, *(keyword.value for keyword in node.keywords)]
    return named_field and all(_is_constant_expression(argument) for argument in arguments)


def _is_constant_expression(node: ast.AST) -> bool:
    return all(isinstance(child, _CONSTANT_NODES) for child in ast.walk(node))


# --- second layer -----------------------------------------------------------------------------


class _RestrictingTransformer(RestrictingNodeTransformer):
    """RestrictedPython's transformer, plus annotated assignments to plain names.

    RestrictedPython rejects every ``x: float = 1.0`` only because it has no visitor for it. Such
    statements are common in generated code and needed by ``@dataclass`` fields; with a plain name
    as target they bind a name exactly like ``x = 1.0``, and the annotation and value expressions
    get the same guarded rewriting as any other expression.
    """

    def visit_AnnAssign(self, node: ast.AnnAssign) -> ast.AST:
        if not isinstance(node.target, ast.Name):
            self.error(node, "Annotated assignment to attributes or items is not allowed; drop the annotation.")
            return node
        return self.node_contents_visit(node)


def restricted_compile(source: str, filename: str) -> CompileResult:
    """Compile ``source`` with RestrictedPython (the sandbox worker executes the resulting code).

    Returns RestrictedPython's ``CompileResult``: ``code`` is ``None`` when ``errors`` is non-empty.
    """
    return compile_restricted_exec(source, filename=filename, policy=_RestrictingTransformer)


def _restricted_python_errors(source: str, filename: str) -> list[str]:
    """RestrictedPython's own verdict; it catches constructs our checker does not know about."""
    try:
        result = restricted_compile(source, filename)
    except (RecursionError, MemoryError) as error:
        return [f"the module is too deeply nested to compile ({type(error).__name__})"]
    return list(result.errors)


# --- exports ----------------------------------------------------------------------------------


def _check_exports(tree: ast.Module, filename: str, required_exports: Sequence[str]) -> None:
    functions = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    other_bindings: dict[str, str] = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            other_bindings[node.name] = f"a class (line {node.lineno})"
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                for name_node in ast.walk(target):
                    if isinstance(name_node, ast.Name):
                        other_bindings[name_node.id] = f"assigned a value (line {node.lineno})"
    problems = []
    missing = [name for name in required_exports if name not in functions and name not in other_bindings]
    if missing:
        found = ", ".join(sorted(functions)) or "none"
        problems.append(f"missing required top-level function(s): {', '.join(missing)} (top-level functions found: {found})")
    for name in required_exports:
        if name not in functions and name in other_bindings:
            problems.append(f"`{name}` must be a top-level function defined with `def`, but it is not a function: it is {other_bindings[name]}")
    if problems:
        raise ArtifactRejected("exports", f"{filename}: " + "; ".join(problems))


# --- formatting -------------------------------------------------------------------------------

_MAX_REPORTED_VIOLATIONS = 12


def _excerpt(lines: list[str], line: int, width: int = 80) -> str:
    text = lines[line - 1].strip() if 0 < line <= len(lines) else ""
    return text if len(text) <= width else text[: width - 3] + "..."


def _join_violations(filename: str, violations: list[str]) -> str:
    unique = list(dict.fromkeys(violations))  # ast.walk can report one node twice via two routes
    shown = unique[:_MAX_REPORTED_VIOLATIONS]
    more = len(unique) - len(shown)
    tail = f"\n  ... and {more} more" if more > 0 else ""
    return f"{filename} violates the generated-code policy:\n  " + "\n  ".join(shown) + tail
