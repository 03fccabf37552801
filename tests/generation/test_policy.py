"""Static policy checks: what is allowed, what is rejected, and how the feedback reads."""

from __future__ import annotations

import keyword
import textwrap

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autoctl.errors import ArtifactRejected
from autoctl.generation.policy import (
    ALLOWED_IMPORTS,
    DENIED_ATTRIBUTES,
    DENIED_NAMES,
    MAX_SOURCE_CHARS,
    check_policy,
    denied_attribute_reason,
)

EXPORTS = ["select_pairing"]

# What a well-behaved generated module looks like: every construct here must stay allowed.
WELL_BEHAVED = '''\
"""Pair each CV with the MV of largest relative gain."""
from __future__ import annotations

import itertools
import math
import statistics

from autoctl.strategies.context import StrategyContext

TOLERANCE = 1e-9
LIMITS: tuple[float, float] = (0.0, 2.0 * math.pi)
NAMES = {"a": [1, 2], "b": (3, -4)}


def label(mv: str, cv: str) -> str:
    """One loop."""
    return f"{mv}->{cv}"


def factorial(n: int) -> int:
    return 1 if n <= 1 else n * factorial(n - 1)


def select_pairing(plant: StrategyContext, *, scale: float = 1.0, names: tuple[str, ...] = ("x",)) -> dict:
    gains = [[1.0 * scale, 0.2], [0.3, 1.0 * scale]]
    rga = plant.relative_gain_array(gains) if hasattr(plant, "relative_gain_array") else gains
    best = max(itertools.permutations(range(2)), key=lambda p: sum(rga[i][j] for i, j in enumerate(p)))
    for _ in range(2):
        gains[0][0] = gains[0][0] + 1
    total = 0
    total += 1
    try:
        statistics.mean([])
    except statistics.StatisticsError as error:
        total += len(str(error)) > 0
    print("rga:", rga)
    first = getattr(plant, "name", None)
    return {"pairs": [list(map(int, best))], "first": first, "total": total, "label": label("F", "T")}
'''


def rejection(source: str, required_exports=EXPORTS) -> ArtifactRejected:
    with pytest.raises(ArtifactRejected) as caught:
        check_policy(textwrap.dedent(source), filename="gen.py", required_exports=required_exports)
    return caught.value


def test_well_behaved_module_passes():
    check_policy(WELL_BEHAVED, filename="gen.py", required_exports=EXPORTS)


def test_syntax_error_names_line_column_and_text():
    error = rejection("def select_pairing(plant):\n    return [1, 2\n\nx = (\n")
    assert error.stage == "syntax"
    assert error.reason.startswith("gen.py, line ")
    assert "column" in error.reason


def test_syntax_error_shows_the_offending_line():
    error = rejection("def select_pairing(plant):\n    return 1 +* 2\n")
    assert error.stage == "syntax"
    assert "line 2" in error.reason and "return 1 +* 2" in error.reason


@pytest.mark.parametrize("source", ["x = 1\0\n", "x" * (MAX_SOURCE_CHARS + 1)])
def test_unparseable_or_oversized_text_is_a_syntax_rejection(source):
    assert rejection(source).stage == "syntax"


def test_every_violation_is_reported_in_line_order_with_its_source():
    error = rejection(
        """\
        import os
        from numpy import load

        def select_pairing(plant):
            g = getattr
            return ().__class__
        """
    )
    assert error.stage == "policy"
    reason = error.reason
    assert reason.index("line 1 (`import os`)") < reason.index("line 2") < reason.index("line 5") < reason.index("line 6")
    assert "`getattr` may only be called directly" in reason
    assert "attribute `__class__`" in reason


@pytest.mark.parametrize(
    "module",
    ["os", "sys", "subprocess", "numpy.ctypeslib", "numpy.lib", "numpy.testing", "collections", "autoctl", "autoctl.errors"],
)
def test_imports_outside_the_allowlist_are_rejected(module):
    for statement in (f"import {module}", f"from {module} import x"):
        error = rejection(f"{statement}\ndef select_pairing(plant):\n    return 1\n")
        assert error.stage == "policy"
        assert f"module `{module}` is not allowed" in error.reason


@pytest.mark.parametrize("module", sorted(ALLOWED_IMPORTS - {"__future__", "autoctl.strategies.context"}))
def test_allowlisted_imports_pass(module):
    check_policy(f"import {module}\ndef select_pairing(plant):\n    return 1\n", filename="gen.py", required_exports=EXPORTS)


def test_strategy_api_offers_the_context_class_only():
    check_policy("from autoctl.strategies.context import StrategyContext\ndef select_pairing(plant):\n    return 1\n",
                 filename="gen.py", required_exports=EXPORTS)
    for line in ["import autoctl.strategies.context as api", "from autoctl.strategies.context import ControllerSpec",
                 "from autoctl.strategies.context import make_context", "from autoctl.strategies.context import np"]:
        error = rejection(line + "\ndef select_pairing(plant):\n    return 1\n")
        assert "strategies.context" in error.reason


@pytest.mark.parametrize("module", ["numpy", "numpy.linalg", "dataclasses", "functools", "typing", "pydantic"])
def test_library_modules_with_escape_hatches_are_not_importable(module):
    assert "is not allowed" in rejection(f"import {module}\ndef select_pairing(plant):\n    return 1\n").reason


@pytest.mark.parametrize("name", sorted(DENIED_NAMES))
def test_denied_names_are_rejected_even_when_not_called(name):
    error = rejection(f"def select_pairing(plant):\n    handle = {name}\n    return 1\n")
    assert f"name `{name}` is not allowed" in error.reason


@pytest.mark.parametrize("name", sorted(DENIED_ATTRIBUTES))
def test_denied_attributes_are_rejected_on_any_object(name):
    error = rejection(f"def select_pairing(plant):\n    return plant.{name}\n")
    assert f"attribute `{name}` is not allowed" in error.reason


@pytest.mark.parametrize(
    "call, message",
    [
        ("setattr(plant, '__class__', 1)", "setattr(..., '__class__') is not allowed"),
        ("delattr(plant, name)", "delattr() needs a literal string attribute name"),
        ("hasattr(plant, '_private')", "hasattr(..., '_private') is not allowed"),
        ("type(plant)(1)", None),
        ("type('X', (), {})", "type() may only be called with one argument"),
        ("type(plant, bases=())", "type() may only be called with one argument"),
    ],
)
def test_attribute_builtins_and_type(call, message):
    source = f"def select_pairing(plant, name='x'):\n    return {call}\n"
    if message is None:
        check_policy(source, filename="gen.py", required_exports=EXPORTS)
    else:
        assert message in rejection(source).reason


@pytest.mark.parametrize(
    "top_level",
    [
        "print('hello')",
        "TABLE = [i * i for i in range(3)]",
        "START = len('abc')",
        "for i in range(3):\n    pass",
        "if True:\n    X = 1",
        "try:\n    import os\nexcept ImportError:\n    pass",
        "with_value = (lambda: 1)",
    ],
)
def test_nothing_may_run_at_import_time(top_level):
    error = rejection(f"{top_level}\ndef select_pairing(plant):\n    return 1\n")
    assert error.stage == "policy"
    assert "top level" in error.reason or "import time" in error.reason


def test_class_bodies_follow_the_top_level_rule():
    error = rejection("class Rule:\n    X = print('side effect')\ndef select_pairing(plant):\n    return 1\n")
    assert "the body of class `Rule`" in error.reason


def test_defaults_and_decorators_may_not_call_code():
    assert "default value of a parameter of `select_pairing`" in rejection("def select_pairing(plant, x=len('a')):\n    return x\n").reason
    error = rejection("@(lambda f: f)\ndef select_pairing(plant):\n    return 1\n")
    assert "decorator of `select_pairing`" in error.reason


@pytest.mark.parametrize(
    "statement, message",
    [
        ("global COUNT", "`global` statements are not allowed"),
        ("nonlocal COUNT", "`nonlocal` statements are not allowed"),
    ],
)
def test_scope_rebinding_statements(statement, message):
    source = f"COUNT = 0\ndef select_pairing(plant):\n    def inner():\n        {statement}\n        COUNT = 1\n    return 1\n"
    assert message in rejection(source).reason


def test_async_code_is_rejected():
    assert "async functions are not allowed" in rejection("async def select_pairing(plant):\n    return 1\n").reason


def test_restricted_python_is_a_second_layer():
    # Our checker allows augmented assignment; RestrictedPython refuses it on items, and says so.
    error = rejection("def select_pairing(plant):\n    a = [1]\n    a[0] += 1\n    return a\n")
    assert error.stage == "policy"
    assert "RestrictedPython: Line 3: Augmented assignment of object items" in error.reason


def test_annotated_assignment_to_attribute_is_rejected_by_the_second_layer():
    error = rejection("def select_pairing(plant):\n    plant.x: int = 1\n    return 1\n")
    assert "Annotated assignment to attributes" in error.reason


def test_missing_exports_are_listed_with_what_was_found():
    error = rejection("def helper(plant):\n    return 1\n", required_exports=["select_pairing", "tune"])
    assert error.stage == "exports"
    assert "missing required top-level function(s): select_pairing, tune" in error.reason
    assert "top-level functions found: helper" in error.reason


@pytest.mark.parametrize(
    "source, what",
    [
        ("select_pairing = 3\n", "assigned a value (line 1)"),
        ("class select_pairing:\n    pass\n", "a class (line 1)"),
    ],
)
def test_export_that_is_not_a_function(source, what):
    error = rejection(source)
    assert error.stage == "exports"
    assert f"`select_pairing` must be a top-level function defined with `def`, but it is not a function: it is {what}" in error.reason


def test_nested_function_does_not_count_as_export():
    error = rejection("def outer(plant):\n    def select_pairing(plant):\n        return 1\n    return 1\n")
    assert error.stage == "exports"


def test_policy_runs_before_exports():
    assert rejection("import os\n").stage == "policy"


def test_feedback_is_bounded_for_many_violations():
    source = "def select_pairing(plant):\n" + "".join(f"    x{i} = eval('1')\n" for i in range(40)) + "    return 1\n"
    reason = rejection(source).reason
    assert "... and 28 more" in reason


identifiers = st.from_regex(r"[a-z][a-z0-9_]{0,12}", fullmatch=True).filter(lambda name: not keyword.iskeyword(name))


@settings(max_examples=60, deadline=None)
@given(module=identifiers)
def test_any_module_outside_the_allowlist_is_rejected(module):
    if module in ALLOWED_IMPORTS:
        return
    error = rejection(f"import {module}\ndef select_pairing(plant):\n    return 1\n")
    assert f"module `{module}`" in error.reason


@settings(max_examples=60, deadline=None)
@given(suffix=st.from_regex(r"[A-Za-z0-9_]{1,12}", fullmatch=True))
def test_any_underscore_attribute_is_rejected(suffix):
    name = "_" + suffix
    assert denied_attribute_reason(name) is not None
    assert f"attribute `{name}` is not allowed" in rejection(f"def select_pairing(plant):\n    return plant.{name}\n").reason


@pytest.mark.parametrize("broken", ["def select_pairing(plant):\n    return 1 +* 2\n", "x = 1\n  y = 2\n",
                                    "def select_pairing(plant):\n    s = 'unterminated\n"])
def test_syntax_feedback_quotes_the_module_never_a_file_of_the_same_name(broken, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "gen.py").write_text("LOCAL SECRET LINE 1\nLOCAL SECRET LINE 2\nLOCAL SECRET LINE 3\n")
    error = rejection(broken)
    assert error.stage == "syntax"
    assert "SECRET" not in error.reason
    line = int(error.reason.split("line ")[1].split(",")[0])
    assert broken.splitlines()[line - 1].strip() in error.reason
