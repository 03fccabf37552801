"""A small, safe expression language for feedforward rules.

Feedforward rules are *data*: a string such as ``"m_in"`` or
``"m_in*c_p*(T_sp - T_in) + m_out_nom*R_s*T_sp - m_in*c_v*T_sp + Q_nom*0"`` over named signals and
plant constants. The string is parsed with Python's own parser (so precedence and literals are
standard) and every node is checked against a whitelist: numbers, names from the allowed set, the
operators ``+ - * / **`` (binary and unary) and calls of a fixed set of functions. Attribute access,
subscripts, comparisons, lambdas, comprehensions and any other call are rejected with an
:class:`ExpressionError` naming what is not allowed. The checked tree is then translated to a CasADi
expression, so a rule never executes as Python.
"""

from __future__ import annotations

import ast
from typing import Callable, Iterable, Mapping

import casadi as ca

from ..errors import ExpressionError

#: Functions an expression may call, with their arity and CasADi translation.
FUNCTIONS: Mapping[str, tuple[int, Callable]] = {
    "sqrt": (1, ca.sqrt),
    "exp": (1, ca.exp),
    "log": (1, ca.log),
    "sin": (1, ca.sin),
    "cos": (1, ca.cos),
    "tanh": (1, ca.tanh),
    "abs": (1, ca.fabs),
    "min": (2, ca.fmin),
    "max": (2, ca.fmax),
    "clip": (3, lambda v, lo, hi: ca.fmin(ca.fmax(v, lo), hi)),
}

_BINARY = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
           ast.Div: lambda a, b: a / b, ast.Pow: lambda a, b: a**b}
_UNARY = {ast.USub: lambda a: -a, ast.UAdd: lambda a: a}
MAX_EXPRESSION_LENGTH = 2000
MAX_NESTING = 100


def parse_expression(text: str, allowed_names: Iterable[str], *, field: str = "expression") -> ast.Expression:
    """Parse and check ``text``; returns the checked tree.

    Raises:
        ExpressionError: naming the construct or name that is not allowed, and the allowed ones.
    """
    if not isinstance(text, str) or not text.strip():
        raise ExpressionError(field, "must be a non-empty string.")
    if len(text) > MAX_EXPRESSION_LENGTH:
        raise ExpressionError(field, f"is {len(text)} characters long; the limit is {MAX_EXPRESSION_LENGTH}.")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(field, f"{text!r} is not a valid expression ({exc.msg}).") from None
    allowed = frozenset(allowed_names)
    if _depth(tree) > MAX_NESTING:
        raise ExpressionError(field, f"is nested too deeply (limit {MAX_NESTING} levels).", "simplify the expression.")
    callees = {id(n.func) for n in ast.walk(tree) if isinstance(n, ast.Call)}
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and node.id in FUNCTIONS and node.id not in allowed and id(node) not in callees:
            raise ExpressionError(field, f"function {node.id!r} must be called, e.g. {node.id}(x), in {text!r}.")
        _check_node(node, allowed, field, text)
    # A trial translation over symbols turns constant-arithmetic failures (1/0, 10**10**10) into a
    # clear error now rather than a crash when the controller is compiled.
    try:
        to_casadi(tree, {name: ca.SX.sym(name) for name in allowed})
    except (ZeroDivisionError, OverflowError, ValueError) as exc:
        raise ExpressionError(field, f"constant arithmetic in {text!r} fails ({exc}).") from None
    return tree


def _depth(node: ast.AST) -> int:
    """Nesting depth of the tree (iterative: a deep tree must not overflow our own recursion)."""
    deepest, stack = 0, [(node, 1)]
    while stack:
        current, depth = stack.pop()
        deepest = max(deepest, depth)
        stack.extend((child, depth + 1) for child in ast.iter_child_nodes(current))
    return deepest


def _check_node(node: ast.AST, allowed: frozenset[str], field: str, text: str) -> None:
    if isinstance(node, (ast.Expression, ast.Load, ast.operator, ast.unaryop)):
        if isinstance(node, ast.operator) and type(node) not in _BINARY:
            raise ExpressionError(field, f"operator {type(node).__name__} is not allowed in {text!r}.", "use + - * / **.")
        if isinstance(node, ast.unaryop) and type(node) not in _UNARY:
            raise ExpressionError(field, f"operator {type(node).__name__} is not allowed in {text!r}.")
        return
    if isinstance(node, (ast.BinOp, ast.UnaryOp)):
        return
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise ExpressionError(field, f"only numeric literals are allowed, found {node.value!r} in {text!r}.")
        return
    if isinstance(node, ast.Name):
        if node.id not in allowed and node.id not in FUNCTIONS:
            raise ExpressionError(
                field,
                f"unknown name {node.id!r} in {text!r}.",
                f"use one of: {', '.join(sorted(allowed))}.",
            )
        return
    if isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            name = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
            raise ExpressionError(
                field, f"call of {name!r} is not allowed in {text!r}.", f"allowed functions: {', '.join(FUNCTIONS)}."
            )
        arity = FUNCTIONS[node.func.id][0]
        if node.keywords or len(node.args) != arity:
            raise ExpressionError(field, f"{node.func.id} takes exactly {arity} positional argument(s) in {text!r}.")
        return
    raise ExpressionError(
        field,
        f"{type(node).__name__} ({ast.unparse(node)!r}) is not allowed in {text!r}.",
        "use numbers, signal/constant names, + - * / ** and the allowed functions only.",
    )


def to_casadi(tree: ast.Expression, env: Mapping[str, object]):
    """Translate a checked tree into a CasADi expression over the symbols in ``env``."""

    def build(node):
        if isinstance(node, ast.Expression):
            return build(node.body)
        if isinstance(node, ast.Constant):
            return float(node.value)
        if isinstance(node, ast.Name):
            return env[node.id]
        if isinstance(node, ast.BinOp):
            return _BINARY[type(node.op)](build(node.left), build(node.right))
        if isinstance(node, ast.UnaryOp):
            return _UNARY[type(node.op)](build(node.operand))
        if isinstance(node, ast.Call):
            return FUNCTIONS[node.func.id][1](*[build(a) for a in node.args])
        raise AssertionError(f"unchecked node {type(node).__name__}")  # parse_expression forbids it

    return build(tree)


def names_used(tree: ast.Expression) -> set[str]:
    """Signal and constant names referenced by a checked expression (function names excluded)."""
    return {n.id for n in ast.walk(tree) if isinstance(n, ast.Name) and n.id not in FUNCTIONS}
