"""Bayesian-optimization tuning on a cheap stand-in shaped like the preheater problem."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from autoctl.errors import UserInputError
from autoctl.tuning import EvaluationRecord, TuningConfig, local_box, tune

PENALTY = 1e3

#: Small schedule for tests: 1 initial + 8 seed + 2 mesh + 4 BO = 15 evaluations.
SMALL = TuningConfig(n_mesh=2, n_bo_evaluations=4, seed=7)


@pytest.fixture
def box():
    return local_box((1.0, 0.001, 1.0, 0.001), ("kp", "ki", "kp", "ki"), (0, 0, 0, 0), (10, 1, 10, 1),
                     names=("p.Kp", "p.Ki", "T.Kp", "T.Ki"))


def two_loop_J(thetas: np.ndarray) -> np.ndarray:
    """q x 4 -> q: a product of error-like factors, optimum inside the box at
    (1.3, 6e-4, 1.1, 1e-3); Ki2 near its upper bound "destabilizes" the loop (penalty)."""
    kp1, ki1, kp2, ki2 = thetas.T
    mae = 3e-3 * (1 + 2.0 * (kp1 - 1.3) ** 2 + 0.3 * np.log(ki1 / 6e-4) ** 2) \
        * (1 + 0.5 * (kp2 - 1.1) ** 2 + 0.2 * np.log(ki2 / 1e-3) ** 2)
    peak = 0.1 * (1 + 0.1 * np.abs(kp1 - 1.3))
    return np.where(ki2 >= 3.9e-3, PENALTY, mae * peak)


class Counting:
    """An objective that logs the row count of every call and can stop after k evaluations."""

    def __init__(self, stop_after: int | None = None) -> None:
        self.calls: list[int] = []
        self.stop_after = stop_after

    def __call__(self, thetas: np.ndarray) -> np.ndarray:
        if self.stop_after is not None and sum(self.calls) + len(thetas) > self.stop_after:
            raise KeyboardInterrupt
        self.calls.append(len(thetas))
        return two_loop_J(thetas)


def sequence(records):
    return [(r.index, r.phase, r.theta, r.J, r.z, r.incumbent_J) for r in records]


def test_improves_on_initial_and_keeps_penalties_in_the_record(box):
    result = tune(two_loop_J, box, SMALL)
    assert len(result.records) == 15
    assert [r.phase for r in result.records].count("bo") == 4
    J0 = result.records[0].J
    assert result.best_J < J0
    penalized = [r for r in result.records if r.J >= PENALTY]
    assert penalized and all(r.J == PENALTY for r in penalized)  # stored as returned
    assert result.best_J < PENALTY and result.records[result.best_index].J == result.best_J
    assert np.all(np.diff(result.incumbent_trace) <= 0)
    assert result.incumbent_trace[-1] == result.best_J
    bo_J = [r.J for r in result.records if r.phase == "bo"]
    assert min(bo_J) < J0  # the surrogate steps themselves find better points
    assert all(np.all((np.array(r.z) >= 0) & (np.array(r.z) <= 1)) for r in result.records)
    assert result.fit_time_s > 0 and result.wall_time_s >= result.fit_time_s


def test_bitwise_deterministic_and_leaves_global_rng_alone(box):
    import torch

    torch_state, np_state = torch.random.get_rng_state(), np.random.get_state()[1].copy()
    a = tune(two_loop_J, box, SMALL)
    assert torch.equal(torch.random.get_rng_state(), torch_state)
    assert np.array_equal(np.random.get_state()[1], np_state)
    torch.manual_seed(12345)  # a different global state must not matter
    np.random.seed(999)
    b = tune(two_loop_J, box, SMALL)
    assert sequence(a.records) == sequence(b.records)
    c = tune(two_loop_J, box, dataclasses.replace(SMALL, seed=8))
    assert sequence(c.records) != sequence(a.records)


def test_interrupted_then_resumed_equals_uninterrupted(box):
    full = tune(two_loop_J, box, SMALL)
    seen: list[EvaluationRecord] = []
    stopping = Counting(stop_after=12)  # interrupted during the BO phase
    with pytest.raises(KeyboardInterrupt):
        tune(stopping, box, SMALL, on_evaluation=seen.append)
    assert len(seen) == 12
    resumed_calls = Counting()
    reported: list[EvaluationRecord] = []
    resumed = tune(resumed_calls, box, SMALL, history=seen, on_evaluation=reported.append)
    assert sequence(resumed.records) == sequence(full.records)
    assert sum(resumed_calls.calls) == 3  # only the missing evaluations were run
    assert [r.index for r in reported] == [12, 13, 14]
    assert all(r.replayed for r in resumed.records[:12])
    # Plain (theta, J) pairs work as well.
    pairs = [(r.theta, r.J) for r in seen]
    assert sequence(tune(two_loop_J, box, SMALL, history=pairs).records) == sequence(full.records)


def test_foreign_history_is_rejected(box):
    full = tune(two_loop_J, box, SMALL)
    history = [(r.theta, r.J) for r in full.records[:12]]
    with pytest.raises(UserInputError, match="does not belong to this configuration") as err:
        tune(two_loop_J, box, dataclasses.replace(SMALL, seed=8), history=history)
    assert err.value.field.startswith("history[")
    too_long = [(r.theta, r.J) for r in full.records] * 2
    with pytest.raises(UserInputError) as err:
        tune(two_loop_J, box, SMALL, history=too_long)
    assert err.value.field == "history"


def test_batch_mode_calls_the_objective_with_q_rows(box):
    counting = Counting()
    cfg = dataclasses.replace(SMALL, q=3, n_bo_evaluations=6, mc_samples=64)
    result = tune(counting, box, cfg)
    assert len(result.records) == cfg.total_evaluations(4) == 17
    assert max(counting.calls) == 3 and sum(counting.calls) == 17
    assert counting.calls[-2:] == [3, 3]  # two qLogEI batches
    bo = [r for r in result.records if r.phase == "bo"]
    assert len({r.theta for r in bo}) == 6  # distinct candidates within and across batches


def test_bad_arguments_name_the_field(box):
    with pytest.raises(UserInputError) as err:
        tune(two_loop_J, "box", SMALL)
    assert err.value.field == "box"
    with pytest.raises(UserInputError) as err:
        tune(two_loop_J, box, {"q": 1})
    assert err.value.field == "config"
    with pytest.raises(UserInputError) as err:
        tune(42, box, SMALL)
    assert err.value.field == "objective"
    with pytest.raises(UserInputError) as err:
        tune(lambda t: np.zeros(len(t) + 1), box, SMALL)
    assert err.value.field == "objective"
    with pytest.raises(UserInputError) as err:
        tune(lambda t: -np.ones(len(t)), box, SMALL)
    assert err.value.field == "objective"
    with pytest.raises(UserInputError) as err:
        tune(two_loop_J, box, SMALL, history=[((1.0, 2.0), 0.1)])
    assert err.value.field == "history[0].theta"


def test_importing_the_package_does_not_import_torch():
    code = "import sys, autoctl, autoctl.tuning; assert 'torch' not in sys.modules and 'botorch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
