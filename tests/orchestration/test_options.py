"""Every design() option is checked before any work starts."""


import pytest

import autoctl
from autoctl.errors import UserInputError
from autoctl.orchestration.config import DesignConfig
from tests.support.plants import QUADRUPLE_TANK


@pytest.mark.parametrize("options, field", [
    ({"progress": False}, "progress"),
    ({"preset": "fast"}, "preset"),
    ({"seed": -1}, "seed"),
    ({"seed": 1.5}, "seed"),
    ({"jit": "yes"}, "jit"),
    ({"dt_control_s": 0}, "dt_control_s"),
    ({"max_horizon": -5.0}, "max_horizon"),
    ({"rk4_substeps": 2.5}, "rk4_substeps"),
    ({"kp_factors": (1.5, 0.5)}, "kp_factors"),
    ({"ki_factors": (0.0, 4.0)}, "ki_factors"),
    ({"settling_band": 1.5}, "settling_band"),
    ({"q": 0}, "q"),
    ({"tuning_options": [1]}, "tuning_options"),
    ({"strategies": {"pairng": lambda ctx: {}}}, "strategies"),
    ({"budgett": 3}, "design(budgett="),
])
def test_bad_options_are_refused_by_name(options, field):
    with pytest.raises(UserInputError) as info:
        DesignConfig.from_options(options)
    assert info.value.field.split(" ")[0].split(".")[0] == field


def test_progress_false_is_refused_before_any_work(tmp_path, monkeypatch):
    from autoctl.orchestration import stages

    loaded = []  # the event "work started" (the plant was loaded), not a share of the machine's time
    monkeypatch.setattr(stages, "load_plant", lambda *a, **k: loaded.append(a) or 1 / 0)
    with pytest.raises(UserInputError, match=r"progress"):
        autoctl.design(QUADRUPLE_TANK, out_dir=tmp_path / "run", progress=False)
    assert not loaded and not (tmp_path / "run").exists()


def test_too_small_a_budget_is_refused_before_generation(tmp_path):
    with pytest.raises(UserInputError, match="at least 16"):
        autoctl.design(QUADRUPLE_TANK, out_dir=tmp_path / "run", budget=10)
    assert not (tmp_path / "run").exists()


def test_good_options_pass():
    DesignConfig.from_options({"preset": "auto", "dt_control_s": 0.5, "kp_factors": (0.3, 3.0), "progress": None,
                               "max_horizon": 100.0, "settling_band": 0.01, "cache_dir": False})
