"""The plant crossing into the sandbox: typed on the parent's side and again on the child's."""

from __future__ import annotations

import pytest

from autoctl.errors import SandboxUnavailable, UserInputError
from autoctl.plant import load_plant
from autoctl.plant.description import describe_plant
from autoctl.plant.transport import ChildPlant, PlantTransport
from autoctl.strategies.context import make_context
from support.plants import write_first_order


def test_a_field_spelt_wrong_or_missing_is_refused_by_name(tmp_path):
    path = write_first_order(tmp_path)
    with pytest.raises(UserInputError) as info:
        PlantTransport.parse({"plant_path": path, "dt_control": 0.1})
    assert info.value.field == "context_spec.dt_control" and "plant_path" in str(info.value)
    with pytest.raises(UserInputError) as info:
        PlantTransport.parse({"dt_control_s": 0.1})
    assert info.value.field == "context_spec.plant_path"
    with pytest.raises(UserInputError, match="finite JSON"):
        PlantTransport.parse({"plant_path": path, "design_goals": {"x": float("nan")}})
    with pytest.raises(UserInputError) as info:
        PlantTransport.parse({"plant_path": path, "dt_control_s": -1.0})
    assert info.value.field == "context_spec.dt_control_s"


def test_the_child_gets_the_description_or_the_files_text_never_a_path(tmp_path):
    path = write_first_order(tmp_path)
    plant = load_plant(path)
    described = PlantTransport(plant_path=str(path), plant_description=describe_plant(plant), dt_control_s=0.5,
                               design_goals={"all_cvs": {"phase_margin_min_deg": 45}}).to_child()
    assert described.source is None and described.description is not None and described.dt_control_s == 0.5
    as_text = PlantTransport.parse({"plant_path": path}).to_child()
    assert as_text.description is None and as_text.source == path.read_text() and as_text.filename == path.name
    wire = as_text.model_dump(mode="json", exclude_none=True)
    assert "plant_path" not in wire and str(tmp_path) not in str(wire)
    with pytest.raises(SandboxUnavailable, match="cannot read the plant file"):
        PlantTransport.parse({"plant_path": tmp_path / "gone.py"}).to_child()


def test_the_child_validates_what_it_receives_before_building_its_context(tmp_path):
    plant = load_plant(write_first_order(tmp_path))
    wire = PlantTransport(plant_path=str(plant.source_path), plant_description=describe_plant(plant),
                          rk4_substeps=3).to_child().model_dump(mode="json", exclude_none=True)
    ctx = make_context(wire)
    assert ctx.cv_names == ["y"] and ctx.dt_control_s == 0.25
    for broken in ({**wire, "extra": 1}, {**wire, "source": "x = 1"}, {k: v for k, v in wire.items()
                                                                         if k != "description"}):
        with pytest.raises(ValueError):
            make_context(broken)
    assert ChildPlant.model_validate(wire, strict=False).rk4_substeps == 3
