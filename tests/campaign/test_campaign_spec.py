"""Campaign spec: product and explicit list, TOML with relative paths, named errors up front."""

from __future__ import annotations

import pytest

from autoctl.campaign.spec import Campaign, load_campaign
from autoctl.errors import UserInputError
from support.plants import EXAMPLES, GAS_PREHEATER, QUADRUPLE_TANK

from support.campaigns import small_campaign


def _error(**fields) -> UserInputError:
    with pytest.raises(UserInputError) as info:
        Campaign(**{"out": "x", **fields}).expand()
    return info.value


def test_the_product_of_the_factors_gives_one_task_per_combination(tmp_path):
    tasks = small_campaign(tmp_path, budgets=[13, 20]).expand()
    assert len(tasks) == 1 * 2 * 2 * 2
    assert {(t.preset, t.seed, t.budget) for t in tasks} == {(p, s, b) for p in ("paper", "simc") for s in (0, 1)
                                                              for b in (13, 20)}
    assert len({t.design_id for t in tasks}) == len(tasks)
    assert all(t.plant_name == "quadruple_tank" and t.design_options == {"n_mesh": 2} for t in tasks)


def test_a_scalar_is_one_level_and_a_glob_finds_every_example(tmp_path):
    tasks = Campaign(out=str(tmp_path), plants=str(EXAMPLES / "*" / "*_model.py"), seeds=3).expand()
    files = sorted(EXAMPLES.glob("*/*_model.py"))
    assert len(tasks) == len(files) >= 13  # one task per model file the glob finds, however many examples grow
    assert {"gas_preheater", "quadruple_tank", "wood_berry", "cstr_unstable", "van_de_vusse",
            "distillation_column_lv"} <= {t.plant_name for t in tasks}
    assert {t.seed for t in tasks} == {3}


def test_an_explicit_list_takes_defaults_for_unset_fields(tmp_path):
    campaign = Campaign(out=str(tmp_path), designs=[{"plant": str(GAS_PREHEATER), "seed": 4},
                                                    {"plant": str(QUADRUPLE_TANK), "preset": "simc", "budget": 20}])
    first, second = campaign.expand()
    assert (first.plant_name, first.preset, first.seed, first.budget) == ("gas_preheater", "paper", 4, None)
    assert (second.plant_name, second.preset, second.budget) == ("quadruple_tank", "simc", 20)


def test_operating_points_apply_to_their_plants_only(tmp_path):
    tasks = Campaign(out=str(tmp_path), plants=[str(GAS_PREHEATER), str(QUADRUPLE_TANK)], operating_points=[
        {"name": "nominal"}, {"name": "warm", "plants": ["gas_preheater"], "nominal": {"T_in": 303.15}}]).expand()
    assert sorted((t.plant_name, t.operating_point) for t in tasks) == [
        ("gas_preheater", "nominal"), ("gas_preheater", "warm"), ("quadruple_tank", "nominal")]
    warm = next(t for t in tasks if t.operating_point == "warm")
    assert warm.nominal_overrides == {"T_in": 303.15}


def test_toml_paths_are_relative_to_the_file(tmp_path):
    spec = tmp_path / "study" / "campaign.toml"
    spec.parent.mkdir()
    goals = spec.parent / "goals.toml"
    goals.write_text("settling_time_s = 100\n")
    rel = QUADRUPLE_TANK.relative_to(QUADRUPLE_TANK.parents[2])
    spec.write_text(f'out = "results"\nplants = ["{"../" * 0}{QUADRUPLE_TANK}"]\ngoals = ["goals.toml"]\n'
                    f'presets = "simc"\n[llm]\nmax_concurrent = 2\n')
    campaign = load_campaign(spec)
    assert campaign.out_dir == (spec.parent / "results").resolve()
    (task,) = campaign.expand()
    assert task.goals_path == str(goals.resolve()) and len(task.goals_sha256) == 64
    assert task.factors()["goals"] == "goals.toml" and task.preset == "simc"
    assert campaign.llm.max_concurrent == 2 and str(rel).endswith("quadruple_tank_model.py")


@pytest.mark.parametrize("fields, where, says", [
    ({"plants": ["/nonexistent/model.py"]}, "plants[0]", "no such file"),
    ({"plants": ["/nonexistent/*.py"]}, "plants[0]", "matches no file"),
    ({"plants": [str(QUADRUPLE_TANK)], "presets": ["fast"]}, "presets[0]", "'paper'"),
    ({"plants": [str(QUADRUPLE_TANK)], "budgets": [20, 11]}, "budgets[1]", "at least 16"),
    ({"plants": [str(QUADRUPLE_TANK)], "design_options": {"n_mesh": -1}}, "design_options.n_mesh", "greater"),
    ({"plants": [str(QUADRUPLE_TANK)], "design_options": {"n_mesh_": 1}}, "design_options.n_mesh_", "unknown"),
    ({"plants": [str(QUADRUPLE_TANK)], "backends": ["nosuch:model"]}, "backends[0]", "nosuch"),
    ({"plants": [str(QUADRUPLE_TANK)], "goals": ["/nonexistent/goals.toml"]}, "goals[0]", "no such goals file"),
    ({"plants": [str(QUADRUPLE_TANK)], "operating_points": [{"name": "x", "nominal": {"T_in": 300.0}}]},
     "operating_points[0].nominal.T_in", "has no MV or disturbance"),
    ({"plants": [str(QUADRUPLE_TANK)], "operating_points": [{"name": "x", "nominal": {"v1": 50.0}}]},
     "operating_points[0].nominal.v1", "outside"),
    ({"plants": [str(QUADRUPLE_TANK)], "operating_points": [{"name": "x", "plants": ["gas_preheater"]}]},
     "operating_points", "no operating point applies"),
    ({"designs": [{"plant": str(QUADRUPLE_TANK), "operating_point": "hot"}]}, "designs[0].operating_point", "unknown"),
])
def test_bad_specs_name_the_field_before_anything_runs(fields, where, says):
    err = _error(**fields)
    assert err.field == f"Campaign: {where}" and says in err.problem, str(err)
    assert err.fix


@pytest.mark.parametrize("fields, where", [
    ({"plants": [str(QUADRUPLE_TANK)], "seeds": [-1]}, "seeds"),
    ({"plants": [str(QUADRUPLE_TANK)], "budgets": [1]}, "budgets"),
    ({"plants": [str(QUADRUPLE_TANK)], "design_options": {"out_dir": "y"}}, "design_options"),
    ({"plants": [str(QUADRUPLE_TANK)], "design_options": {"cache_dir": "y"}}, "design_options"),
    ({"plants": [str(QUADRUPLE_TANK)], "designs": [{"plant": str(QUADRUPLE_TANK)}]}, "campaign"),
    ({}, "campaign"),
    ({"plants": [str(QUADRUPLE_TANK)], "sedes": [1]}, "sedes"),
])
def test_malformed_fields_are_named_errors_not_pydantic_tracebacks(fields, where):
    with pytest.raises(UserInputError) as info:
        Campaign(**{"out": "x", **fields})
    assert info.value.field == f"Campaign: {where}", str(info.value)


def test_a_toml_error_names_the_file_and_the_field(tmp_path):
    spec = tmp_path / "c.toml"
    spec.write_text('out = "o"\nplants = ["m.py"]\n[llm]\nmax_concurent = 3\n')
    with pytest.raises(UserInputError) as info:
        load_campaign(spec)
    assert info.value.field == f"{spec}: llm.max_concurent" and "spelling" in info.value.fix
    spec.write_text('out = "o"\nplants = ["missing_model.py"]\n')
    with pytest.raises(UserInputError) as info:
        load_campaign(spec).expand()
    assert info.value.field == f"{spec}: plants[0]" and str(tmp_path) in info.value.problem
    spec.write_text("out = [\n")
    with pytest.raises(UserInputError, match="not valid TOML"):
        load_campaign(spec)


def test_import_autoctl_and_a_campaign_spec_stay_light():
    import subprocess
    import sys

    code = ("import sys, autoctl; autoctl.Campaign; import autoctl.campaign.execution, autoctl.campaign.status; "
            "print(sorted(m for m in ('dask', 'distributed', 'torch', 'casadi', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
