"""Loading source models (autoctl.plant.adapter.load_plant): files, modules, examples, steady states."""

from __future__ import annotations

import copy
import hashlib
import sys

import numpy as np
import pytest

from autoctl.errors import PlantContractError
from autoctl.plant import PlantContract, load_plant
from support.plants import (
    FIRST_ORDER_OUTPUTS,
    FIRST_ORDER_RHS,
    FIRST_ORDER_X_NOM,
    GAS_PREHEATER,
    QUADRUPLE_TANK,
    REPO,
    first_order_metadata,
    import_fresh,
    linear_plant_matrices,
    load_error,
    write_first_order,
    write_linear_plant,
    write_model,
)


# ---------------------------------------------------------------------- finding the model
def test_path_that_does_not_exist_is_a_contract_error(tmp_path):
    err = load_error(tmp_path / "no_such_model.py")
    assert err.field == "source"
    assert "no such file" in str(err) and "no_such_model.py" in str(err)


def test_directory_is_not_a_source_model(tmp_path):
    assert load_error(tmp_path).field == "source"


def test_module_without_model_metadata_is_rejected(tmp_path):
    err = load_error(write_model(tmp_path, None, rhs=FIRST_ORDER_RHS, outputs=FIRST_ORDER_OUTPUTS))
    assert err.field == "MODEL_METADATA"
    assert "defines no MODEL_METADATA dict" in str(err)


def test_file_that_fails_to_import_is_reported(tmp_path):
    path = write_first_order(tmp_path, preamble="import a_module_that_does_not_exist\n")
    err = load_error(path)
    assert err.field == "source"
    assert "importing model.py failed: ModuleNotFoundError" in str(err)


def test_function_named_in_metadata_must_exist(tmp_path):
    meta = first_order_metadata(functions={"rhs": "derivatives", "outputs": "outputs"})
    err = load_error(write_first_order(tmp_path, meta))
    assert err.field == "MODEL_METADATA.functions.rhs"
    assert "defines no function 'derivatives'" in str(err)


def test_unordered_bounds_are_rejected(tmp_path):
    meta = first_order_metadata()
    meta["mvs"][0]["bounds"] = [10.0, 0.0]
    err = load_error(write_first_order(tmp_path, meta))
    assert err.field == "MODEL_METADATA.mvs[0].bounds"
    assert "bounds are not ordered: lower 10.0 >= upper 0.0" in str(err)
    assert "[lower, upper]" in str(err)


def test_unordered_disturbance_bounds_are_rejected(tmp_path):
    meta = first_order_metadata()
    meta["disturbances"][0]["bounds"] = [5.0, -5.0]
    assert load_error(write_first_order(tmp_path, meta)).field == "MODEL_METADATA.disturbances[0].bounds"


def test_nominal_centered_normalization_without_span_is_rejected(tmp_path):
    meta = first_order_metadata()
    meta["cvs"][0]["normalization"] = {"kind": "nominal_centered"}
    err = load_error(write_first_order(tmp_path, meta))
    assert "span" in str(err)


def test_missing_span_error_names_the_span_field(tmp_path):
    meta = first_order_metadata()
    meta["cvs"][0]["normalization"] = {"kind": "nominal_centered"}
    err = load_error(write_first_order(tmp_path, meta))
    assert err.field == "MODEL_METADATA.cvs[0].normalization.span"
    assert str(err).count("MODEL_METADATA.cvs[0].normalization") == 1


def test_non_positive_span_is_rejected(tmp_path):
    meta = first_order_metadata()
    meta["cvs"][0]["normalization"] = {"kind": "nominal_centered", "span": -1.0}
    err = load_error(write_first_order(tmp_path, meta))
    assert err.field == "MODEL_METADATA.cvs[0].normalization"
    assert "span must be a positive finite number" in str(err)


# ---------------------------------------------------------------------- the loader only reads
def test_loader_never_modifies_the_modules_metadata():
    module = import_fresh(QUADRUPLE_TANK)
    before = copy.deepcopy(module.MODEL_METADATA)
    load_plant(module)
    load_plant(module, solve_steady_state=True, steady_state_tolerance=1e-3)
    assert module.MODEL_METADATA == before


def test_loading_a_file_leaves_no_module_behind():
    modules_before = set(sys.modules)
    load_plant(GAS_PREHEATER)
    assert not {m for m in set(sys.modules) - modules_before if m.startswith("autoctl_source_model_")}


def test_source_path_and_hash_identify_the_file():
    plant = load_plant(GAS_PREHEATER)
    assert plant.source_path == str(GAS_PREHEATER.resolve())
    assert plant.source_sha256 == hashlib.sha256(GAS_PREHEATER.read_bytes()).hexdigest()


def test_module_and_file_give_the_same_plant():
    from_file = load_plant(GAS_PREHEATER)
    from_module = load_plant(import_fresh(GAS_PREHEATER))
    assert from_module.source_sha256 == from_file.source_sha256
    assert from_module.mvs == from_file.mvs and from_module.cvs == from_file.cvs
    assert np.array_equal(from_module.x_nominal, from_file.x_nominal)


# ---------------------------------------------------------------------- steady state
def test_solve_steady_state_finds_the_analytic_steady_state(tmp_path):
    meta = first_order_metadata()
    meta["states"][0]["nominal"] = meta["cvs"][0]["nominal"] = 6.0  # true steady state: K u + d = 7
    path = write_first_order(tmp_path, meta)
    assert load_error(path).field == "states.nominal"
    plant = load_plant(path, solve_steady_state=True)
    assert plant.x_nominal[0] == pytest.approx(FIRST_ORDER_X_NOM, rel=1e-12)
    assert plant.cvs[0].nominal == pytest.approx(FIRST_ORDER_X_NOM, rel=1e-12)
    # The CV's nominal-centered map follows the recomputed nominal.
    assert plant.cvs[0].nominal_n == 0.5


def test_solve_steady_state_on_a_coupled_linear_plant(tmp_path):
    module = import_fresh(write_linear_plant(tmp_path, n=3, coupling=0.3))
    for state in module.MODEL_METADATA["states"]:
        state["nominal"] += 0.5
    for cv in module.MODEL_METADATA["cvs"]:
        cv["nominal"] += 0.5
    _, _, x_nom = linear_plant_matrices(3, 0.3)
    plant = load_plant(module, solve_steady_state=True)
    assert plant.x_nominal == pytest.approx(x_nom, rel=1e-12)
    assert plant.y_nominal == pytest.approx(x_nom, rel=1e-12)


def test_solve_steady_state_on_the_quadruple_tank_recovers_the_closed_form_levels():
    module = import_fresh(QUADRUPLE_TANK)
    for state in module.MODEL_METADATA["states"]:
        state["nominal"] *= 1.2
    for cv in module.MODEL_METADATA["cvs"]:
        cv["nominal"] *= 1.2
    plant = load_plant(module, solve_steady_state=True)
    assert plant.x_nominal == pytest.approx(module.H_NOM, rel=1e-10)
    assert plant.y_nominal == pytest.approx([module.KC * module.H_NOM[0], module.KC * module.H_NOM[1]], rel=1e-10)


def test_steady_state_tolerance_argument_overrides_the_metadata(tmp_path):
    meta = first_order_metadata()
    meta["states"][0]["nominal"] = meta["cvs"][0]["nominal"] = 6.0  # relative residual 0.2 / 6
    plant = load_plant(write_first_order(tmp_path, meta), steady_state_tolerance=0.05)
    assert plant.steady_state_tolerance == 0.05
    assert load_error(write_first_order(tmp_path, meta), steady_state_tolerance=0.01).field == "states.nominal"


# ---------------------------------------------------------------------- the example plants
def test_gas_preheater_loads_with_the_papers_nominal_point():
    plant = load_plant(GAS_PREHEATER)
    assert isinstance(plant, PlantContract) and plant.is_traceable
    assert [c.name for c in plant.mvs] == ["m_out", "Q"]
    assert [c.name for c in plant.cvs] == ["P", "T"]
    assert [c.name for c in plant.disturbances] == ["m_in", "T_in"]
    mass, temperature = plant.states
    assert round(mass.nominal, 4) == 503.6267 == mass.scale
    assert temperature.scale == temperature.nominal == 573.15
    assert plant.mvs[1].nominal == pytest.approx(8.12e7, rel=1e-12)
    assert plant.y_nominal == pytest.approx([10e5, 573.15], rel=1e-12)
    assert plant.d_nominal_source == pytest.approx([0.5, 0.5], rel=1e-12)


def test_gas_preheater_nominal_is_a_steady_state():
    plant = load_plant(GAS_PREHEATER)
    assert np.max(plant.steady_state_residual()) < 1e-12


def test_quadruple_tank_nominal_levels_are_a_steady_state():
    plant = load_plant(QUADRUPLE_TANK)
    assert plant.n_disturbances == 0 and plant.n_states == 4
    assert np.max(plant.steady_state_residual()) < 1e-12
    assert plant.x_nominal == pytest.approx([12.3, 12.8, 1.6, 1.4], abs=0.05)
    assert plant.y_nominal == pytest.approx(0.5 * plant.x_nominal[:2], rel=1e-12)


@pytest.mark.parametrize(
    "broken_rhs",
    [{"rhs_args": "t, x, u"}, {"rhs": "raise RuntimeError('boom')"}, {"rhs": "return [0.0, 0.0]"}],
    ids=["three_arguments", "raises", "wrong_shape"],
)
def test_solve_steady_state_reports_a_broken_rhs_as_a_contract_error(tmp_path, broken_rhs):
    err = load_error(write_first_order(tmp_path, **broken_rhs), solve_steady_state=True)
    assert err.field == "functions.rhs"


# ---------------------------------------------------------------------- the documented example
def test_the_example_in_the_source_model_docs_loads(tmp_path):
    text = (REPO / "docs" / "source-model.md").read_text()
    marker = "<!-- docs-example: one_tank_model.py -->\n```python\n"
    source = text[text.index(marker) + len(marker) :].split("\n```", 1)[0]
    path = tmp_path / "one_tank_model.py"
    path.write_text(source)
    plant = load_plant(path)
    assert plant.is_traceable
    assert plant.x_nominal[0] == pytest.approx(((3.33 * 3.0) / 0.071) ** 2 / (2 * 981.0), rel=1e-12)
    assert np.max(plant.steady_state_residual()) < 1e-12
    assert [c.name for c in plant.channels] == ["v", "level", "w"]


@pytest.mark.parametrize(
    "top_level, message",
    [("import sys\nsys.exit(0)\n", r"called sys.exit\(0\)"), ("raise SystemExit(3)\n", r"called sys.exit\(3\)"),
     ("raise KeyboardInterrupt\n", "interrupted")],
)
def test_model_that_exits_at_import_is_a_named_error_never_success(tmp_path, top_level, message):
    path = tmp_path / "exits.py"
    path.write_text(top_level + "MODEL_METADATA = {}\n")
    with pytest.raises(PlantContractError, match=message):
        load_plant(path)


def test_model_that_hangs_at_import_is_stopped(tmp_path, monkeypatch):
    from autoctl.plant import adapter

    monkeypatch.setattr(adapter, "MODEL_LOAD_TIMEOUT_S", 0.5)
    path = tmp_path / "hangs.py"
    path.write_text("while True:\n    pass\n")
    with pytest.raises(PlantContractError, match="did not finish within 0.5 s"):
        load_plant(path)


def test_cli_exits_non_zero_for_a_model_calling_sys_exit_0(tmp_path):
    import subprocess

    path = tmp_path / "exits.py"
    path.write_text("import sys\nsys.exit(0)\n")
    done = subprocess.run([sys.executable, "-m", "autoctl.cli", "design", str(path), "--out", str(tmp_path / "out"), "--quiet"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert "sys.exit(0)" in done.stderr


def test_an_unmeasured_disturbance_moves_the_plant_but_no_feedforward_reads_it():
    from pathlib import Path

    from autoctl.controller import ControllerSpec
    from autoctl.controller.spec import feedforward_names
    from autoctl.errors import AutoctlError
    from autoctl.plant.description import describe_plant, plant_from_description
    from autoctl.strategies.context import StrategyContext

    model = Path(__file__).parents[2] / "examples" / "jacketed_reactor" / "jacketed_reactor_model.py"
    plant = load_plant(model).controlled_part()
    assert [d.measured for d in plant.disturbances] == [False, True]
    assert "T_j0" not in feedforward_names(plant) and "T_0" in feedforward_names(plant)
    assert [d.measured for d in plant_from_description(describe_plant(plant)).disturbances] == [False, True]
    ctx = StrategyContext.from_plant(plant, dt_control_s=0.05)
    gains = ctx.linear_gains()
    (rule,) = ctx.static_feedforward(gains["G_u"], gains["G_d"], [{"cv": "T_reactor", "mv": "F_j"}])
    assert "T_j0" not in rule["expression"] and "T_0 - T_0_nom" in rule["expression"]
    spec = ControllerSpec.model_validate({
        "loops": [{"cv": "T_reactor", "mv": "F_j", "sign": -1}],
        "parameters": [{"name": "Kp", "loop": 0, "kind": "kp", "initial": 1, "lower": 0.1, "upper": 10},
                       {"name": "Ki", "loop": 0, "kind": "ki", "initial": 1, "lower": 0.1, "upper": 10}],
        "feedforward": [{"mv": "F_j", "expression": "F_j_nom + 0.1 * (T_j0 - T_j0_nom)"}]})
    with pytest.raises(AutoctlError, match="T_j0"):
        spec.check_against(plant)
