"""The design's stages run and test alone: load, generate, configure, scenario (typed in, typed out)."""

from __future__ import annotations

import pytest

from autoctl.backends.template import TemplateBackend
from autoctl.controller.spec import ControllerSpec
from autoctl.errors import UserInputError
from autoctl.orchestration import stages
from autoctl.orchestration.config import DesignConfig
from autoctl.simulation.engine import ClosedLoopEngine
from support.plants import GAS_PREHEATER


@pytest.fixture(scope="module")
def loaded_and_generated(tmp_path_factory):
    config = DesignConfig(out_dir=tmp_path_factory.mktemp("stages"), budget=12, n_mesh=0, jit=False)
    loaded = stages.load(GAS_PREHEATER, "template", config)
    summaries = []
    generation = stages.generate(loaded, config, summaries)
    return config, loaded, generation, summaries


def test_load_resolves_plant_backend_and_folder(loaded_and_generated):
    config, loaded, _, _ = loaded_and_generated
    assert loaded.plant.name == "gas_preheater" and isinstance(loaded.backend, TemplateBackend)
    assert loaded.out_dir == config.out_dir and loaded.out_dir.is_dir()


def test_load_refuses_a_budget_too_small_for_the_plants_loops_before_generating(tmp_path):
    with pytest.raises(UserInputError, match="budget"):
        stages.load(GAS_PREHEATER, "template", DesignConfig(out_dir=tmp_path / "b", budget=9, n_mesh=0))
    assert not (tmp_path / "b").exists()


def test_generate_then_configure_then_scenario(loaded_and_generated):
    config, loaded, generation, summaries = loaded_and_generated
    assert isinstance(generation.controller_spec, ControllerSpec)
    configured = stages.configure(loaded, generation, config, summaries)
    assert configured.tuning.total_evaluations(configured.box.dim) == config.budget == 12
    assert configured.configuration["budget"] == 12 and len(configured.configuration_sha256) == 64
    assert list(configured.box.names) == generation.controller_spec.parameter_names
    engine = stages.scenario(loaded, generation, configured, summaries)
    assert isinstance(engine, ClosedLoopEngine)
    assert [s.name for s in summaries] == ["generate", "configure", "scenario"]
    assert all((loaded.out_dir / "stages" / f"{s.name}.json").is_file() for s in summaries)


def test_signal_info_holds_units_and_normalized_actuator_bounds(loaded_and_generated):
    _, loaded, _, _ = loaded_and_generated
    signals = {s.name: s for s in stages.signal_info(loaded.plant)}
    assert signals["m_out"].role == "mv" and signals["m_out"].unit == "kg/s"
    assert (signals["m_out"].lower_n, signals["m_out"].upper_n) == (0.0, 1.0)  # minmax over the actuator range
