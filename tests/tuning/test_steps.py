"""Recorded BO rounds: a resume takes them from the record and recomputes only a sample, which must match."""

from __future__ import annotations

import numpy as np
import pytest

from autoctl.errors import UserInputError
from autoctl.tuning import ParameterBox, TuningConfig, tune
from autoctl.tuning.bo import _Run
from autoctl.tuning.steps import TunerStep, rounds_to_verify

BOX = ParameterBox(("a", "b"), (0.0, 0.0), (1.0, 1.0), (0.2, 0.2), (False, False))
CONFIG = TuningConfig(n_mesh=3, n_bo_evaluations=6, seed=3)  # 1 + 4 + 3 design points, 6 rounds


def _J(th):
    return (th[:, 0] - 0.7) ** 2 + (th[:, 1] - 0.4) ** 2 + 1e-3


def _full():
    steps = []
    result = tune(_J, BOX, CONFIG, on_step=steps.append)
    return result, steps


def _count_fits(monkeypatch):
    calls = []
    original = _Run._fit

    def counted(self, fit):
        calls.append(fit)
        return original(self, fit)

    monkeypatch.setattr(_Run, "_fit", counted)
    return calls


def test_a_resume_recomputes_only_the_verified_rounds_and_ends_as_the_uninterrupted_run(monkeypatch):
    full, steps = _full()
    assert [s.index for s in steps] == list(range(6)) and all(s.intact() for s in steps)
    history = full.records[:-1]  # killed before the last evaluation
    calls = _count_fits(monkeypatch)
    resumed = tune(_J, BOX, CONFIG, history=history, steps=steps, verify=[4])
    assert [r.theta for r in resumed.records] == [r.theta for r in full.records]
    assert resumed.best_J == full.best_J
    # The history covers rounds 0-4: round 4 recomputed (verified), 0-3 taken from the record; round 5 is new.
    assert len(calls) == 2
    assert rounds_to_verify(5, "log") >= {4} and len(rounds_to_verify(16, "log")) == 5


def test_an_edited_round_is_refused_when_recomputed_or_when_its_hash_breaks():
    full, steps = _full()
    history = full.records[:-1]
    forged = steps[2].model_copy(update={"proposal": [[0.5, 0.5]]})
    rehashed = forged.model_copy(update={"sha256": TunerStep.digest(forged.hyperparameters, forged.shapes,
                                                                     forged.proposal)})
    with pytest.raises(UserInputError, match="hash"):  # not even recomputed: the hash alone refuses it
        tune(_J, BOX, CONFIG, history=history, steps=[*steps[:2], forged, *steps[3:]], verify=[])
    with pytest.raises(UserInputError, match="history"):  # a consistent forgery: recomputing round 2 refuses it
        tune(_J, BOX, CONFIG, history=history, steps=[*steps[:2], rehashed, *steps[3:]], verify=[2])
    hyper = dict(steps[1].hyperparameters)
    name = next(iter(hyper))
    hyper[name] = [v * 1.5 for v in hyper[name]]
    tampered = steps[1].model_copy(update={"hyperparameters": hyper, "sha256": TunerStep.digest(
        hyper, steps[1].shapes, steps[1].proposal)})
    with pytest.raises(UserInputError, match="recomputes"):
        tune(_J, BOX, CONFIG, history=history, steps=[steps[0], tampered, *steps[2:]], verify="all")


def test_without_recorded_rounds_a_resume_recomputes_them_all_and_records_them(monkeypatch):
    full, steps = _full()
    calls = _count_fits(monkeypatch)
    again = []
    resumed = tune(_J, BOX, CONFIG, history=full.records[:-1], on_step=again.append)
    assert [r.theta for r in resumed.records] == [r.theta for r in full.records]
    assert len(calls) == 6 and [s.sha256 for s in again] == [s.sha256 for s in steps]
