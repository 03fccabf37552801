"""The safe feedforward expression language (autoctl.controller.expressions)."""

from __future__ import annotations

import math

import casadi as ca
import pytest

from autoctl.controller.expressions import (
    FUNCTIONS,
    MAX_EXPRESSION_LENGTH,
    names_used,
    parse_expression,
    to_casadi,
)
from autoctl.errors import ExpressionError, SpecError

NAMES = ("a", "b", "c")
VALUES = {"a": 2.0, "b": 3.0, "c": 0.5}


def evaluate(text: str, **values: float) -> float:
    """Parse ``text``, build it with CasADi symbols, and evaluate the CasADi function numerically."""
    values = {**VALUES, **values}
    symbols = {name: ca.SX.sym(name) for name in NAMES}
    expr = to_casadi(parse_expression(text, NAMES), symbols)
    fn = ca.Function("f", [symbols[n] for n in NAMES], [ca.SX(expr)])
    return float(fn(*[values[n] for n in NAMES]))


def rejection(text: str, allowed=NAMES) -> ExpressionError:
    with pytest.raises(ExpressionError) as info:
        parse_expression(text, allowed, field="feedforward[0].expression")
    assert info.value.field == "feedforward[0].expression"
    return info.value


# ---------------------------------------------------------------------- accepted
@pytest.mark.parametrize(
    "text, expected",
    [
        ("a + b * c", 2.0 + 3.0 * 0.5),
        ("(a + b) * c", (2.0 + 3.0) * 0.5),
        ("a - b - c", (2.0 - 3.0) - 0.5),
        ("a / b / c", (2.0 / 3.0) / 0.5),
        ("a ** 2", 4.0),
        ("a ** b ** c", 2.0 ** (3.0**0.5)),  # ** is right-associative
        ("-a ** 2", -4.0),  # ** binds tighter than unary minus
        ("-a + +b", 1.0),
        ("--a", 2.0),
        ("2 * a - 1.5e-1", 3.85),
        ("a * (b - c) / 4", 2.0 * 2.5 / 4.0),
        ("7", 7.0),
    ],
)
def test_arithmetic_follows_python_precedence(text, expected):
    assert evaluate(text) == pytest.approx(expected, rel=1e-15)


@pytest.mark.parametrize(
    "text, expected",
    [
        ("sqrt(b)", math.sqrt(3.0)),
        ("exp(c)", math.exp(0.5)),
        ("log(b)", math.log(3.0)),
        ("sin(a)", math.sin(2.0)),
        ("cos(a)", math.cos(2.0)),
        ("tanh(c)", math.tanh(0.5)),
        ("abs(c - b)", 2.5),
        ("min(a, b)", 2.0),
        ("max(a, b)", 3.0),
        ("clip(b, c, a)", 2.0),
        ("clip(c, a, b)", 2.0),
        ("clip(a, c, b)", 2.0),
        ("max(a, min(b, 2.5)) * sqrt(4)", 5.0),
    ],
)
def test_each_allowed_function_evaluates_through_casadi(text, expected):
    assert evaluate(text) == pytest.approx(expected, rel=1e-15)


def test_every_allowed_function_is_covered_above():
    assert set(FUNCTIONS) == {"sqrt", "exp", "log", "sin", "cos", "tanh", "abs", "min", "max", "clip"}


def test_surrounding_whitespace_is_ignored():
    assert evaluate("  a + b \n") == 5.0


def test_names_used_lists_signals_but_not_functions():
    assert names_used(parse_expression("sqrt(a) + max(b, 2)", NAMES)) == {"a", "b"}


# ---------------------------------------------------------------------- rejected
def test_expression_error_is_a_spec_error():
    assert issubclass(ExpressionError, SpecError)


@pytest.mark.parametrize(
    "text, construct",
    [
        ("a.__class__", "Attribute"),
        ("a[0]", "Subscript"),
        ("lambda: a", "Lambda"),
        ("[a for a in b]", "ListComp"),
        ("{a: b}", "Dict"),
        ("(a, b)", "Tuple"),
        ("a < b", "Compare"),
        ("a == b", "Compare"),
        ("a and b", "BoolOp"),
        ("a if b else c", "IfExp"),
        ("f'{a}'", "JoinedStr"),
    ],
)
def test_constructs_outside_the_language_are_rejected(text, construct):
    err = rejection(text)
    assert f"{construct} (" in str(err) and "is not allowed" in str(err)
    assert "use numbers, signal/constant names" in str(err)


@pytest.mark.parametrize("text", ["__import__('os')", "eval('a')", "open('/etc/passwd')", "exec('a')", "pow(a, 2)"])
def test_calls_of_unknown_functions_are_rejected(text):
    err = rejection(text)
    name = text.split("(")[0]
    assert f"call of {name!r} is not allowed" in str(err)
    assert "allowed functions: sqrt, exp, log" in str(err)


def test_call_through_an_attribute_is_rejected():
    assert "call of 'os.system' is not allowed" in str(rejection("os.system('ls')"))


@pytest.mark.parametrize("text", ["a % 2", "a // 2", "a @ b", "a << 1", "a | b"])
def test_other_binary_operators_are_rejected(text):
    assert "is not allowed" in str(rejection(text))


@pytest.mark.parametrize("text", ["~a", "not a"])
def test_other_unary_operators_are_rejected(text):
    assert "is not allowed" in str(rejection(text))


@pytest.mark.parametrize("text", ["'a'", "b'a'", "True", "False", "None", "1j", "..."])
def test_non_numeric_literals_are_rejected(text):
    assert "only numeric literals are allowed" in str(rejection(text))


def test_unknown_name_lists_the_allowed_names():
    err = rejection("a + m_in")
    assert "unknown name 'm_in'" in str(err)
    assert "use one of: a, b, c" in str(err)


def test_keyword_arguments_are_rejected():
    assert "min takes exactly 2 positional argument(s)" in str(rejection("min(a, b=1)"))


@pytest.mark.parametrize("text, function, arity", [("sqrt(a, b)", "sqrt", 1), ("clip(a, b)", "clip", 3), ("max(a)", "max", 2)])
def test_wrong_arity_is_rejected(text, function, arity):
    assert f"{function} takes exactly {arity} positional argument(s)" in str(rejection(text))


@pytest.mark.parametrize("text", ["", "   ", "\n"])
def test_empty_text_is_rejected(text):
    assert "must be a non-empty string" in str(rejection(text))


def test_non_string_is_rejected():
    assert "must be a non-empty string" in str(rejection(3.0))


def test_overlong_text_is_rejected():
    text = "a+" * (MAX_EXPRESSION_LENGTH // 2) + "a"
    err = rejection(text)
    assert f"is {len(text)} characters long; the limit is {MAX_EXPRESSION_LENGTH}" in str(err)


@pytest.mark.parametrize("text", ["a +", "a = 1", "a := 1", "*a", "import os"])
def test_syntax_errors_are_rejected(text):
    assert "is not a valid expression" in str(rejection(text))


def test_a_rejected_expression_never_runs(tmp_path):
    marker = tmp_path / "ran"
    rejection(f"open({str(marker)!r}, 'w')")
    assert not marker.exists()


def test_function_name_used_as_a_value_is_rejected():
    rejection("sqrt + a")


@pytest.mark.parametrize("text", ["a * (1 / 0)", "10 ** 10 ** 10"])
def test_constant_arithmetic_errors_are_expression_errors(text):
    rejection(text)


def test_deeply_nested_expression_is_rejected_or_translated():
    text = "a+" * 999 + "a"
    try:
        parse_expression(text, NAMES)
    except ExpressionError:
        return
    assert evaluate(text) == pytest.approx(2000.0)
