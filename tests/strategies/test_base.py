"""Strategy objects: merging with the built-ins, dependency order, budgets, hand-written detection."""

from __future__ import annotations

import pytest

from autoctl.errors import UserInputError
from autoctl.strategies import (
    ControllerSpecStrategy, PairingStrategy, ScenarioStrategy, Strategy, TaskSpec, default_strategies,
    merge_strategies,
)
from autoctl.strategies.base import ordered


class Extra(Strategy):
    task = TaskSpec("extra", "extra.py", "build_extra", ("build_extra",), ("pairing",))

    def run(self, ctx, pairing):
        return {}


def names(strategies) -> list[str]:
    return [s.name for s in strategies]


def test_the_built_ins_are_generated_and_carry_their_templates():
    for strategy in default_strategies():
        assert not strategy.hand_written
        assert strategy.prompt_text().startswith("Task: {{ task.name }}")
        assert f"def {strategy.task.entry}(ctx" in strategy.offline_text()
    assert names(default_strategies()) == ["pairing", "controller_spec", "scenario"]


def test_overrides_replace_by_name_and_new_pieces_run_before_their_readers():
    spec = ControllerSpecStrategy(reads=("pairing", "extra"))
    merged = merge_strategies(default_strategies(), [spec, Extra()])
    assert names(merged) == ["pairing", "extra", "controller_spec", "scenario"]
    assert merged[2] is spec and merged[1].hand_written
    assert merge_strategies(default_strategies(), None)[0].name == "pairing"


def test_functions_by_name_are_the_older_form_of_a_hand_written_strategy():
    def select_pairing(ctx):
        return {}

    merged = merge_strategies(default_strategies(), {"pairing": select_pairing})
    assert merged[0].hand_written and isinstance(merged[0], Strategy)
    assert "def select_pairing(ctx)" in merged[0].source_text()
    with pytest.raises(UserInputError, match="unknown task names"):
        merge_strategies(default_strategies(), {"tuning": select_pairing})


def test_reads_that_cannot_be_satisfied_or_cycle_are_refused():
    class A(Extra):
        task = TaskSpec("a", "a.py", "build_extra", ("build_extra",), ("b",))

    class B(Extra):
        task = TaskSpec("b", "b.py", "build_extra", ("build_extra",), ("a",))

    with pytest.raises(UserInputError, match="form a cycle"):
        ordered([A(), B()])
    with pytest.raises(UserInputError, match=r"reads \['b'\]"):
        ordered([A()])
    with pytest.raises(UserInputError, match="must read 'pairing'"):
        ControllerSpecStrategy(reads=("extra",))


def test_with_budget_changes_a_copy():
    original = PairingStrategy()
    cheap = original.with_budget(max_attempts=2)
    assert (cheap.task.max_attempts, original.task.max_attempts) == (2, 6)
    assert type(cheap) is PairingStrategy and ScenarioStrategy().reads == ("pairing", "controller_spec")
