"""The paper's default schedule and the validation of TuningConfig."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autoctl.errors import UserInputError
from autoctl.tuning.box import local_box
from autoctl.tuning.schedule import TuningConfig, design_points


@pytest.fixture
def paper_box():
    return local_box((1.0, 0.001, 1.0, 0.001), ("kp", "ki", "kp", "ki"), (0, 0, 0, 0), (10, 1, 10, 1),
                     names=("p.Kp", "p.Ki", "T.Kp", "T.Ki"))


def test_paper_schedule_has_55_evaluations(paper_box):
    cfg = TuningConfig()
    assert cfg.total_evaluations(4) == 55
    design = design_points(paper_box, cfg)
    assert design.z.shape == design.thetas.shape == (15, 4)
    assert design.phases == ("initial",) + ("seed",) * 8 + ("mesh",) * 6


def test_seed_points_are_the_eight_single_parameter_bounds(paper_box):
    design = design_points(paper_box, TuningConfig())
    thetas = design.thetas
    np.testing.assert_allclose(paper_box.from_unit(design.z), thetas, rtol=1e-12)
    assert thetas[0].tolist() == list(paper_box.initial)
    expected = []
    for i in range(4):
        for bound in (paper_box.lower[i], paper_box.upper[i]):
            point = list(paper_box.initial)
            point[i] = bound
            expected.append(point)
    assert thetas[1:9].tolist() == expected  # exact, bit for bit
    assert thetas[1].tolist() == [0.5, 0.001, 1.0, 0.001]
    assert thetas[4].tolist() == [1.0, 0.004, 1.0, 0.001]


def test_mesh_is_deterministic_inside_the_cube_and_seeded(paper_box):
    z_a = design_points(paper_box, TuningConfig(seed=3)).z
    z_b = design_points(paper_box, TuningConfig(seed=3)).z
    z_c = design_points(paper_box, TuningConfig(seed=4)).z
    np.testing.assert_array_equal(z_a, z_b)
    assert not np.array_equal(z_a[9:], z_c[9:])
    assert np.all((z_a[9:] >= 0) & (z_a[9:] <= 1))


def test_schedule_sizes_are_configurable(paper_box):
    cfg = TuningConfig(seed_points=False, n_mesh=3, n_bo_evaluations=5)
    assert cfg.total_evaluations(4) == 9
    assert design_points(paper_box, cfg).phases == ("initial", "mesh", "mesh", "mesh")


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (dict(q=0), "TuningConfig.q"),
        (dict(n_mesh=-1), "TuningConfig.n_mesh"),
        (dict(n_bo_evaluations=2.5), "TuningConfig.n_bo_evaluations"),
        (dict(seed_points="yes"), "TuningConfig.seed_points"),
        (dict(penalty_threshold=-1.0), "TuningConfig.penalty_threshold"),
        (dict(num_restarts=8, raw_samples=4), "TuningConfig.raw_samples"),
        (dict(include_initial=False, seed_points=False, n_mesh=0), "TuningConfig.n_mesh"),
    ],
)
def test_bad_config_names_the_field(change, field):
    with pytest.raises(UserInputError) as err:
        dataclasses.replace(TuningConfig(), **change)
    assert err.value.field == field
