"""A small interpreter of the IEC 61131-3 subset the Structured Text export uses, over blark's parse.

No ST runtime exists on this machine, so the tests execute the exported function block here: the
source is parsed by blark (a real IEC 61131-3 grammar), and the parse tree -- not the exporter's own
description -- is compiled into Python closures. ``LREAL`` arithmetic is Python's float, the same
IEEE 754 double a PLC's ``LREAL`` is; ``LINT`` is Python's int, ``BOOL`` Python's bool. What is not in
the subset (other statements, functions or types) raises, so an export that strays fails the test.
"""

from __future__ import annotations

import functools
import math
import operator

from blark import parse_source_code
from blark import transform as tf


class _Return(Exception):
    pass


def _divide(a, b):
    if isinstance(a, int) and isinstance(b, int):
        return int(a / b)
    if b == 0:
        return math.nan if a == 0 or math.isnan(a) else math.copysign(math.inf, a) * math.copysign(1.0, b)
    return a / b


_BINARY = {"+": operator.add, "-": operator.sub, "*": operator.mul, "/": _divide, "<": operator.lt,
           "<=": operator.le, ">": operator.gt, ">=": operator.ge, "=": operator.eq, "<>": operator.ne,
           "AND": lambda a, b: bool(a) and bool(b), "OR": lambda a, b: bool(a) or bool(b),
           "XOR": lambda a, b: bool(a) != bool(b)}
_FUNCTIONS = {"MIN": min, "MAX": max, "EXP": math.exp, "LN": math.log, "SQRT": math.sqrt, "ABS": abs,
              "EXPT": math.pow, "SIN": math.sin, "COS": math.cos, "TAN": math.tan,
              "BOOL_TO_LREAL": lambda b: 1.0 if b else 0.0, "LINT_TO_LREAL": float}
_DEFAULTS = {"LREAL": 0.0, "BOOL": False, "LINT": 0}


@functools.lru_cache(maxsize=8)
def _parse(source: str):
    """blark's parse of ``source`` (its Earley parser takes ~50 ms per statement: parse each export once)."""
    parsed = parse_source_code(source)
    if parsed.exception is not None:
        raise parsed.exception
    return parsed.transform()


class FunctionBlockInstance:
    """One instance of the (single) function block in ``source``: ``call(**inputs) -> outputs``."""

    def __init__(self, source: str) -> None:
        blocks = [item for item in _parse(source).items if isinstance(item, tf.FunctionBlock)]
        assert len(blocks) == 1, "the export holds one FUNCTION_BLOCK"
        self.block = blocks[0]
        self.name = str(self.block.name)
        self.memory: dict[str, object] = {}
        self.inputs, self.outputs = [], []
        for group in self.block.declarations:
            for decl in group.items:
                type_name = str(decl.init.spec.type).upper()
                assert type_name in _DEFAULTS, f"type {type_name} is outside the subset"
                value = _DEFAULTS[type_name] if decl.init.value is None else self._expression(decl.init.value)({})
                for var in decl.variables:
                    key = str(var.variable.name).upper()
                    self.memory[key] = value
                    if isinstance(group, tf.InputDeclarations):
                        self.inputs.append(key)
                    elif isinstance(group, tf.OutputDeclarations):
                        self.outputs.append(key)
        self._power_up = dict(self.memory)
        self._body = self._statements(self.block.body.statements)

    def power_up(self) -> None:
        """Every variable back to its declared initial value (a PLC's cold start)."""
        self.memory = dict(self._power_up)

    def call(self, **inputs) -> dict[str, object]:
        for name, value in inputs.items():
            key = name.upper()
            assert key in self.inputs, f"{name} is not an input of {self.name}"
            self.memory[key] = value
        try:
            self._body(self.memory)
        except _Return:
            pass
        return {k: self.memory[k] for k in self.outputs}

    # ----------------------------------------------------------------- compilation to closures
    def _statements(self, statements):
        compiled = [self._statement(s) for s in statements]

        def run(env):
            for statement in compiled:
                statement(env)
        return run

    def _statement(self, node):
        if isinstance(node, tf.AssignmentStatement):
            (target,) = node.variables
            key, value = str(target.name).upper(), self._expression(node.expression)
            assert key in self.memory, f"assignment to undeclared {key}"

            def assign(env):
                env[key] = value(env)
            return assign
        if isinstance(node, tf.IfStatement):
            branches = [(self._expression(node.if_expression), self._statements(node.statements.statements))]
            branches += [(self._expression(c.if_expression), self._statements(c.statements.statements))
                         for c in node.else_ifs]
            otherwise = self._statements(node.else_clause.statements.statements) if node.else_clause else None

            def if_(env):
                for condition, body in branches:
                    if condition(env):
                        body(env)
                        return
                if otherwise is not None:
                    otherwise(env)
            return if_
        if isinstance(node, tf.ReturnStatement):
            def return_(env):
                raise _Return()
            return return_
        raise AssertionError(f"statement {type(node).__name__} is outside the subset")

    def _expression(self, node):
        if isinstance(node, tf.Real):
            value = float(str(node.value))
            return lambda env: value
        if isinstance(node, tf.Integer):
            value = int(str(node.value))
            return lambda env: value
        if isinstance(node, tf.Boolean):
            value = str(node.value).upper() == "TRUE"
            return lambda env: value
        if isinstance(node, tf.SimpleVariable):
            key = str(node.name).upper()
            assert key in self.memory, f"undeclared {key}"
            return lambda env: env[key]
        if isinstance(node, tf.ParenthesizedExpression):
            return self._expression(node.expr)
        if isinstance(node, tf.UnaryOperation):
            inner, op = self._expression(node.expr), str(node.op).upper()
            if op == "-":
                return lambda env: -inner(env)
            if op == "NOT":
                return lambda env: not inner(env)
            raise AssertionError(f"unary {op} is outside the subset")
        if isinstance(node, tf.BinaryOperation):
            left, right, fn = self._expression(node.left), self._expression(node.right), _BINARY[str(node.op).upper()]
            return lambda env: fn(left(env), right(env))
        if isinstance(node, tf.FunctionCall):
            fn = _FUNCTIONS[str(node.name.name).upper()]
            args = [self._expression(p.value) for p in node.parameters]
            return lambda env: fn(*(a(env) for a in args))
        raise AssertionError(f"expression {type(node).__name__} is outside the subset")
