"""The plant contract (autoctl.plant.contract): every violation is one PlantContractError naming its field.

Most cases write a broken toy model and load it, the path a user's model takes; a few build
contract variants directly with ``dataclasses.replace`` to show the checks live in the contract.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autoctl.errors import PlantContractError
from autoctl.plant import load_plant
from support.plants import (
    FIRST_ORDER_X_NOM,
    NUMPY_ONLY_OUTPUTS,
    first_order_metadata,
    load_error,
    write_first_order,
    write_linear_plant,
    write_numpy_only_plant,
)


def broken(**changes) -> dict:
    """First-order metadata with ``changes`` applied as ``{"group.index.key": value}`` paths."""
    meta = first_order_metadata()
    for dotted, value in changes.items():
        *parents, key = dotted.split(".")
        node = meta
        for part in parents:
            node = node[int(part)] if part.isdigit() else node[part]
        node[key] = value
    return meta


@pytest.fixture
def first_order(tmp_path):
    return load_plant(write_first_order(tmp_path))


# ---------------------------------------------------------------------- valid toy plants
def test_first_order_plant_loads_with_its_nominal_point(first_order):
    assert (first_order.n_states, first_order.n_mvs, first_order.n_cvs, first_order.n_disturbances) == (1, 1, 1, 1)
    assert first_order.x_nominal.tolist() == [FIRST_ORDER_X_NOM]
    assert first_order.is_traceable


@pytest.mark.parametrize("n, coupling", [(3, 0.0), (3, 0.2), (5, 0.1)])
def test_square_linear_plant_of_any_size_without_disturbances_loads(tmp_path, n, coupling):
    plant = load_plant(write_linear_plant(tmp_path, n=n, coupling=coupling))
    assert (plant.n_states, plant.n_mvs, plant.n_cvs, plant.n_disturbances) == (n, n, n, 0)
    assert plant.d_nominal_source.shape == (0,)
    xdot = np.asarray(plant.rhs_function(0.0, plant.x_nominal, plant.u_nominal, []), float).ravel()
    assert np.max(np.abs(xdot)) < 1e-12


# ---------------------------------------------------------------------- ranges and nominal values
def test_nominal_outside_the_bounds_is_rejected(tmp_path):
    err = load_error(write_first_order(tmp_path, broken(**{"mvs.0.bounds": [5.0, 10.0]})))
    assert err.field == "mvs[0] (u).nominal"
    assert "nominal 3.0 lies outside the bounds [5.0, 10.0]" in str(err)


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_non_finite_mv_nominal_is_rejected(tmp_path, value):
    err = load_error(write_first_order(tmp_path, broken(**{"mvs.0.nominal": value})))
    assert err.field == "mvs[0] (u).nominal"
    assert "must be a finite number" in str(err)


def test_non_finite_state_nominal_is_rejected(tmp_path):
    err = load_error(write_first_order(tmp_path, broken(**{"states.0.nominal": float("nan")})))
    assert err.field == "states[0] (x).nominal"
    assert "must be a finite number" in str(err)


def test_infinite_bound_is_rejected(tmp_path):
    err = load_error(write_first_order(tmp_path, broken(**{"states.0.upper": float("inf")})))
    assert err.field == "states[0] (x).bounds"
    assert "upper bound must be finite" in str(err)


def test_zero_state_scale_is_rejected(tmp_path):
    err = load_error(write_first_order(tmp_path, broken(**{"states.0.scale": 0.0})))
    assert err.field == "states[0] (x).scale"


def test_state_nominal_below_its_lower_guard_is_rejected(tmp_path):
    meta = broken(**{"states.0.lower": 8.0})
    err = load_error(write_first_order(tmp_path, meta))
    assert err.field == "states[0] (x).nominal"
    assert "outside the bounds" in str(err)


def test_contract_checks_ranges_itself_without_the_adapter(first_order):
    mv = first_order.mvs[0]
    with pytest.raises(PlantContractError) as info:
        dataclasses.replace(first_order, mvs=(dataclasses.replace(mv, lower=4.0, upper=1.0),))
    assert info.value.field == "mvs[0] (u).bounds"
    assert "bounds are not ordered: lower 4.0 >= upper 1.0" in str(info.value)


def test_mv_without_actuator_bounds_is_rejected_by_the_contract(first_order):
    mv = dataclasses.replace(first_order.mvs[0], lower=None, upper=None)
    with pytest.raises(PlantContractError) as info:
        dataclasses.replace(first_order, mvs=(mv,))
    assert info.value.field == "mvs[0] (u).bounds"
    assert "actuator bounds are required" in str(info.value)


# ---------------------------------------------------------------------- the user's functions
def test_wrong_rhs_output_shape_is_rejected(tmp_path):
    err = load_error(write_first_order(tmp_path, rhs="return [0.0, 0.0]"))
    assert err.field == "functions.rhs"
    assert "returned shape (2,), expected (1,)" in str(err)


def test_wrong_outputs_shape_is_rejected(tmp_path):
    err = load_error(write_first_order(tmp_path, outputs="return [x[0], x[0]]"))
    assert err.field == "functions.outputs"
    assert "returned shape (2,), expected (1,)" in str(err)


def test_nan_at_the_nominal_point_is_rejected(tmp_path):
    err = load_error(write_first_order(tmp_path, rhs="return [np.log(x[0] - 100.0)]"))
    assert err.field == "functions.rhs"
    assert "non-finite value (nan) at entry 0" in str(err)


def test_rhs_that_raises_is_reported_with_its_exception(tmp_path):
    err = load_error(write_first_order(tmp_path, rhs="raise RuntimeError('pump table missing')"))
    assert err.field == "functions.rhs"
    assert "rhs raised RuntimeError: pump table missing" in str(err)
    assert isinstance(err.__cause__, RuntimeError)


def test_function_with_three_arguments_is_rejected(tmp_path):
    err = load_error(write_first_order(tmp_path, rhs_args="t, x, u"))
    assert err.field == "functions.rhs"
    assert "does not accept the four arguments (t, x, u, d)" in str(err)
    assert "def rhs(t, x, u, d)" in str(err)


def test_outputs_with_wrong_signature_is_rejected(tmp_path):
    err = load_error(write_first_order(tmp_path, outputs_args="x, u"))
    assert err.field == "functions.outputs"


def test_cv_nominal_must_equal_the_output_at_the_nominal_point(tmp_path):
    err = load_error(write_first_order(tmp_path, broken(**{"cvs.0.nominal": 7.5})))
    assert err.field == "cvs[0] (y).nominal"
    assert "declared 7.5 m but outputs gives" in str(err)
    assert "7.0" in str(err)


def test_cv_nominal_mismatch_message_shows_a_plain_number(tmp_path):
    err = load_error(write_first_order(tmp_path, broken(**{"cvs.0.nominal": 7.5})))
    assert "np.float64" not in str(err)


# ---------------------------------------------------------------------- steady state
def test_non_steady_nominal_says_by_how_much(tmp_path):
    # x = 6 where the steady state is 7: dx/dt = (2*3 + 1 - 6) / 5 = 0.2, relative 0.2 / 6.
    meta = broken(**{"states.0.nominal": 6.0, "cvs.0.nominal": 6.0})
    err = load_error(write_first_order(tmp_path, meta))
    assert err.field == "states.nominal"
    assert "not a steady state: d(x)/dt = 0.2 (relative 0.0333 > tolerance 1e-06)" in str(err)
    assert "solve_steady_state=True" in str(err)


def test_steady_state_tolerance_from_metadata_is_used(tmp_path):
    meta = broken(**{"states.0.nominal": 6.0, "cvs.0.nominal": 6.0, "steady_state_tolerance": 0.05})
    plant = load_plant(write_first_order(tmp_path, meta))
    assert plant.steady_state_residual()[0] == pytest.approx(0.2 / 6.0)


# ---------------------------------------------------------------------- dimensions and names
def test_non_square_system_loads_and_its_monitored_cvs_are_checked(tmp_path):
    meta = first_order_metadata()
    meta["cvs"].append({"name": "y2", "nominal": FIRST_ORDER_X_NOM, "normalization": {"kind": "identity"}})
    plant = load_plant(write_first_order(tmp_path, meta, outputs="return [x[0], x[0]]"))
    assert plant.n_cvs == 2 and plant.controlled_cvs == ("y", "y2")  # which to control: chosen at design
    meta["control"] = {"monitored_cvs": ["y2"]}
    part = load_plant(write_first_order(tmp_path, meta, outputs="return [x[0], x[0]]")).controlled_part()
    assert [c.name for c in part.cvs] == ["y"] and part.control["monitored"] == ["y2"]
    assert part.evaluate_outputs(part.x_nominal, part.u_nominal, part.d_nominal_source).shape == (1,)
    # The monitored CV stays a secondary measurement (for inner cascade loops), in its own rows.
    assert [m.name for m in part.measurements] == ["y2"] and part.n_measurements == 1
    m = part.measurement_function(0.0, part.x_nominal, part.u_nominal, part.d_nominal_source)
    assert float(m) == pytest.approx(FIRST_ORDER_X_NOM)
    from autoctl.analysis.linear import linearize
    from autoctl.plant.description import describe_plant, plant_from_description

    lin = linearize(part)
    assert lin.measured().C.shape == (2, 1) and np.array_equal(lin.measured().C[1], lin.Cm[0])
    again = plant_from_description(describe_plant(part))
    assert [c.name for c in again.measurements] == ["y2"] and np.array_equal(linearize(again).Cm, lin.Cm)
    with pytest.raises(PlantContractError, match="measurement_outputs"):
        dataclasses.replace(part, measurement_outputs=None)
    meta["control"] = {"monitored_cvs": ["nope"]}
    err = load_error(write_first_order(tmp_path, meta, outputs="return [x[0], x[0]]"))
    assert err.field == "control.monitored_cvs" and "'nope' is not a CV" in str(err)
    meta["control"] = {"pairing": {"y": "w"}}
    err = load_error(write_first_order(tmp_path, meta, outputs="return [x[0], x[0]]"))
    assert err.field == "control.pairing.y"


def test_name_shared_across_groups_is_rejected(tmp_path):
    err = load_error(write_first_order(tmp_path, broken(**{"disturbances.0.name": "u"})))
    assert err.field == "disturbances[0].name"
    assert "name 'u' is already used by mvs[0].name" in str(err)


def test_constant_named_like_a_channel_is_rejected(tmp_path):
    meta = first_order_metadata(constants={"y": 1.0})
    err = load_error(write_first_order(tmp_path, meta))
    assert err.field == "constants.y"
    assert "already used by cvs[0].name" in str(err)


def test_a_state_may_share_a_channel_name(tmp_path):
    # States never appear in feedforward expressions, so 'y' as a state and a CV is unambiguous.
    plant = load_plant(write_first_order(tmp_path, broken(**{"states.0.name": "y"})))
    assert plant.states[0].name == plant.cvs[0].name == "y"


@pytest.mark.parametrize("name", ["u_sp", "u_nom", "sqrt", "t", "clip"])
def test_reserved_channel_names_are_rejected(tmp_path, name):
    err = load_error(write_first_order(tmp_path, broken(**{"mvs.0.name": name})))
    assert err.field == "mvs[0].name"
    assert f"{name!r} is reserved by the feedforward expression language" in str(err)


def test_reserved_constant_name_is_rejected(tmp_path):
    err = load_error(write_first_order(tmp_path, first_order_metadata(constants={"exp": 2.718})))
    assert err.field == "constants.exp"
    assert "reserved" in str(err)


@pytest.mark.parametrize("name", ["2u", "class", "u-1"])
def test_names_must_be_identifiers(tmp_path, name):
    err = load_error(write_first_order(tmp_path, broken(**{"mvs.0.name": name})))
    assert err.field == "mvs[0].name"
    assert "is not a valid identifier" in str(err)


# ---------------------------------------------------------------------- tracing and the callback path
def test_python_branch_on_a_state_is_a_clear_tracing_error(tmp_path):
    err = load_error(write_first_order(tmp_path, rhs="return [(2.0*u[0] + d[0] - x[0]) / 5.0 if x[0] > 0 else 0.0]"))
    assert err.field == "functions.rhs"
    assert "cannot be traced with CasADi symbols" in str(err)
    assert "symbolic_math" in str(err) and "'callback'" in str(err)


def test_if_else_from_symbolic_math_traces(tmp_path):
    plant = load_plant(write_first_order(tmp_path, rhs="return [sm.if_else(x[0] > 0, (2.0*u[0] + d[0] - x[0]) / 5.0, 0.0)]"))
    assert plant.is_traceable
    assert float(plant.rhs_function(0.0, [-1.0], [3.0], [1.0])) == 0.0
    assert float(plant.rhs_function(0.0, [6.0], [3.0], [1.0])) == pytest.approx(0.2)


def test_numpy_only_model_is_rejected_without_callback(tmp_path):
    err = load_error(write_numpy_only_plant(tmp_path))
    assert err.field == "functions.rhs"
    assert "CasADi" in str(err)


def test_numpy_only_model_error_points_to_the_callback_option(tmp_path):
    err = load_error(write_numpy_only_plant(tmp_path))
    assert "'callback'" in str(err)


def test_numpy_only_outputs_function_is_rejected_without_callback(tmp_path):
    err = load_error(write_first_order(tmp_path, outputs=NUMPY_ONLY_OUTPUTS))
    assert err.field == "functions.outputs"


def test_numpy_only_model_with_callback_loads_and_evaluates(tmp_path):
    plant = load_plant(write_numpy_only_plant(tmp_path, symbolic="callback"))
    assert plant.symbolic == "callback" and not plant.is_traceable
    x, u, d = [6.0], [3.0], [1.0]
    assert float(plant.rhs_function(0.0, x, u, d)) == pytest.approx(0.2)
    assert float(plant.output_function(0.0, x, u, d)) == 6.0
    assert plant.evaluate_rhs(x, u, d).tolist() == pytest.approx([0.2])


def test_callback_and_traced_versions_of_a_model_agree(tmp_path):
    traced = load_plant(write_first_order(tmp_path))
    callback = load_plant(write_numpy_only_plant(tmp_path, symbolic="callback"))
    for x in ([0.0], [6.5], [12.0]):
        args = (0.0, x, [2.5], [0.3])
        assert float(callback.rhs_function(*args)) == pytest.approx(float(traced.rhs_function(*args)), rel=1e-14)


# ---------------------------------------------------------------------- operating points
@pytest.mark.parametrize("point, field, says", [
    ({"name": "p", "setpoints": {"z": 7.5}}, "control.operating_points[0].setpoints.z", "'z' is not a CV"),
    ({"name": "p", "disturbances": {"w": 9.0}}, "control.operating_points[0].disturbances.w", "outside w's range"),
    ({"name": "p"}, "control.operating_points[0]", "moves nothing"),
])
def test_an_operating_point_names_real_channels_inside_their_ranges(tmp_path, point, field, says):
    err = load_error(write_first_order(tmp_path, broken(control={"operating_points": [point]})))
    assert isinstance(err, PlantContractError) and err.field == field and says in str(err)


def test_two_operating_points_need_two_names(first_order):
    points = [{"name": "a", "setpoints": {"y": 7.5}, "disturbances": {}, "description": ""}] * 2
    with pytest.raises(PlantContractError) as info:
        dataclasses.replace(first_order, control={"operating_points": points})
    assert info.value.field == "control.operating_points[1].name"


def test_an_operating_point_loads_with_its_defaults(tmp_path):
    plant = load_plant(write_first_order(tmp_path, broken(control={"operating_points": [
        {"name": "high", "setpoints": {"y": 7.5}}]})))
    assert plant.control["operating_points"] == [{"name": "high", "setpoints": {"y": 7.5}, "disturbances": {},
                                                 "description": ""}]


def test_operating_points_are_bounded_in_number(tmp_path):
    points = [{"name": f"p{k}", "setpoints": {"y": 7.5}} for k in range(11)]
    err = load_error(write_first_order(tmp_path, broken(control={"operating_points": points})))
    assert err.field == "MODEL_METADATA.control.operating_points" and "at most 10" in str(err)
