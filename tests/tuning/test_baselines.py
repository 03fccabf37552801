"""Baseline optimizers: exact budgets, determinism, the initial point first."""

from __future__ import annotations

import numpy as np
import pytest

from autoctl.errors import UserInputError
from autoctl.tuning import ParameterBox, differential_evolution_reference, nelder_mead, random_search

BOX = ParameterBox(("Kp", "Ki"), (0.5, 2.5e-4), (1.5, 4e-3), (1.0, 1e-3), (False, True))


def bowl(thetas: np.ndarray) -> np.ndarray:
    """q x 2 -> q; minimum 1e-4 at (1.3, 6e-4)."""
    return 1e-4 * (1 + (thetas[:, 0] - 1.3) ** 2 + np.log(thetas[:, 1] / 6e-4) ** 2)


@pytest.mark.parametrize(
    ("method", "budget"),
    [(random_search, 30), (nelder_mead, 40), (differential_evolution_reference, 100)],
)
def test_exact_budget_deterministic_and_starts_at_initial(method, budget):
    a = method(bowl, BOX, n_evaluations=budget, seed=1)
    b = method(bowl, BOX, n_evaluations=budget, seed=1)
    assert a.J.shape == (budget,) and a.thetas.shape == (budget, 2)
    np.testing.assert_array_equal(a.thetas, b.thetas)
    np.testing.assert_allclose(a.thetas[0], BOX.initial, rtol=1e-12)
    assert np.all(a.thetas >= np.array(BOX.lower)) and np.all(a.thetas <= np.array(BOX.upper))
    assert a.best_J == a.J.min() <= a.J[0]
    assert a.incumbent_trace[-1] == a.best_J


def test_nelder_mead_converges_on_a_bowl():
    res = nelder_mead(bowl, BOX, n_evaluations=120)
    assert res.best_J < 1.001e-4


def test_random_search_seed_matters():
    a = random_search(bowl, BOX, 10, seed=1)
    b = random_search(bowl, BOX, 10, seed=2)
    assert not np.array_equal(a.thetas[1:], b.thetas[1:])


def test_bad_budget_names_the_field():
    with pytest.raises(UserInputError) as err:
        random_search(bowl, BOX, 0)
    assert err.value.field == "n_evaluations"
