"""Normalization maps (autoctl.plant.channels) and the normalized plant (autoctl.plant.normalized).

Round trips are checked with ``math.isclose(rel_tol=1e-12, abs_tol=1e-12 * scale)``: ``scale`` is the
size of the largest intermediate (e.g. ``|nominal| / span`` on the normalized side), because an affine
map loses absolute, not relative, precision when a value is small next to its nominal.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autoctl.plant import NormalizationMap, SourceMap, load_plant
from autoctl.plant.normalized import NormalizedPlant
from support.plants import GAS_PREHEATER, QUADRUPLE_TANK, write_linear_plant, write_numpy_only_plant

magnitudes = st.floats(min_value=-1e8, max_value=1e8, allow_nan=False)
# Widths relative to the magnitude of the values they go with: a span of 1e-4 around 1e8 is not a map
# anyone writes, and its round trip is only as good as |nominal| / span allows.
relative_widths = st.floats(min_value=1e-4, max_value=1e2)
unit_offsets = st.floats(min_value=-3.0, max_value=3.0, allow_nan=False)  # a value in spans from nominal
normalized_values = st.floats(min_value=-1.0, max_value=2.0, allow_nan=False)


def close(a: float, b: float, scale: float = 1.0) -> bool:
    return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-12 * max(scale, 1.0))


@st.composite
def nominal_and_span(draw):
    nominal = draw(magnitudes)
    return nominal, draw(relative_widths) * max(abs(nominal), 1.0)


@st.composite
def ordered_bounds(draw):
    lower = draw(magnitudes)
    return lower, lower + draw(relative_widths) * max(abs(lower), 1.0)


# ---------------------------------------------------------------------- nominal-centered
@given(ns=nominal_and_span(), z=unit_offsets)
def test_nominal_centered_denormalize_inverts_normalize(ns, z):
    nominal, span = ns
    m = NormalizationMap.nominal_centered(nominal, span)
    value = nominal + z * span
    assert close(m.denormalize(m.normalize(value)), value, scale=abs(nominal) + span)


@given(ns=nominal_and_span(), value_n=normalized_values)
def test_nominal_centered_normalize_inverts_denormalize(ns, value_n):
    nominal, span = ns
    m = NormalizationMap.nominal_centered(nominal, span)
    assert close(m.normalize(m.denormalize(value_n)), value_n, scale=abs(nominal) / span)


@given(ns=nominal_and_span())
def test_nominal_centered_puts_nominal_at_half_and_the_span_ends_at_zero_and_one(ns):
    nominal, span = ns
    m = NormalizationMap.nominal_centered(nominal, span)
    assert m.normalize(nominal) == 0.5  # exact, by the form of the map
    assert m.denormalize(0.5) == nominal
    scale = abs(nominal) / span
    assert close(m.normalize(nominal - span), 0.0, scale)
    assert close(m.normalize(nominal + span), 1.0, scale)


def test_nominal_centered_matches_the_papers_formula():
    m = NormalizationMap.nominal_centered(10e5, 2e5)  # the gas preheater's pressure
    assert m.normalize(11e5) == pytest.approx(0.5 + 1e5 / 4e5, rel=1e-15)


@pytest.mark.parametrize("span", [0.0, -1.0, math.inf, math.nan])
def test_nominal_centered_needs_a_positive_finite_span(span):
    with pytest.raises(ValueError, match="span must be a positive finite number"):
        NormalizationMap.nominal_centered(1.0, span)


# ---------------------------------------------------------------------- minmax
@given(bounds=ordered_bounds(), fraction=normalized_values)
def test_minmax_round_trips_both_ways(bounds, fraction):
    lower, upper = bounds
    m = NormalizationMap.minmax(lower, upper)
    width = upper - lower
    value = lower + fraction * width
    assert close(m.denormalize(m.normalize(value)), value, scale=abs(lower) + abs(upper))
    assert close(m.normalize(m.denormalize(fraction)), fraction, scale=(abs(lower) + abs(upper)) / width)


@given(bounds=ordered_bounds())
def test_minmax_puts_the_bounds_at_zero_and_one(bounds):
    lower, upper = bounds
    m = NormalizationMap.minmax(lower, upper)
    assert m.normalize(lower) == 0.0
    assert m.normalize(upper) == 1.0
    assert m.denormalize(0.0) == lower
    assert close(m.denormalize(1.0), upper, scale=abs(lower) + abs(upper))


@pytest.mark.parametrize("lower, upper", [(1.0, 1.0), (2.0, 1.0), (0.0, math.inf)])
def test_minmax_needs_finite_ordered_bounds(lower, upper):
    with pytest.raises(ValueError, match="minmax needs finite lower < upper"):
        NormalizationMap.minmax(lower, upper)


# ---------------------------------------------------------------------- identity and source maps
@given(value=magnitudes)
def test_identity_map_is_exact(value):
    m = NormalizationMap.identity()
    assert m.normalize(value) == value == m.denormalize(value)


@given(offset=magnitudes, scale=st.floats(min_value=1e-3, max_value=1e6), source=normalized_values)
def test_source_map_round_trips(offset, scale, source):
    sm = SourceMap(offset, scale)
    assert close(sm.to_source(sm.to_physical(source)), source, scale=abs(offset) / scale)


@pytest.mark.parametrize(
    "m", [NormalizationMap.nominal_centered(3.0, 0.5), NormalizationMap.minmax(-2.0, 6.0), NormalizationMap.identity()]
)
def test_maps_work_elementwise_on_arrays(m):
    values = np.linspace(-5.0, 5.0, 7)
    assert np.allclose(m.denormalize(m.normalize(values)), values, rtol=1e-14, atol=1e-14)


# ---------------------------------------------------------------------- the normalized plant
@pytest.fixture(scope="module")
def gas():
    return NormalizedPlant(load_plant(GAS_PREHEATER))


def test_gas_preheater_nominal_point_in_normalized_coordinates(gas):
    assert gas.u_nominal_n == pytest.approx([1 / 3, 0.703], rel=1e-12)
    assert gas.y_nominal_n.tolist() == [0.5, 0.5]
    assert gas.d_nominal_n.tolist() == [0.5, 0.5]
    lower, upper = gas.u_bounds_n
    assert lower.tolist() == [0.0, 0.0] and upper.tolist() == [1.0, 1.0]
    x = gas.plant.x_nominal
    assert np.max(np.abs(gas.rhs(0.0, x, gas.u_nominal_n, gas.d_nominal_n))) < 1e-9
    assert gas.outputs(0.0, x, gas.u_nominal_n, gas.d_nominal_n) == pytest.approx([0.5, 0.5], abs=1e-12)


def test_disturbances_go_through_the_source_map(gas):
    # m_in: nominal 100 kg/s, span 100, source m_in = 200 d1; T_in = 273.15 + 40 d2, span 20 K.
    assert gas.d_physical(np.array([0.5, 0.5])) == pytest.approx([100.0, 293.15], rel=1e-15)
    assert gas.d_source(np.array([0.5, 0.5])) == pytest.approx([0.5, 0.5], rel=1e-14)
    assert gas.d_source(np.array([1.0, 0.0])) == pytest.approx([1.0, 0.0], abs=1e-14)
    assert gas.normalize_d(np.array([100.0, 293.15])) == pytest.approx([0.5, 0.5], rel=1e-15)
    m_in = gas.plant.disturbances[0]
    assert (m_in.lower, m_in.upper) == (0.0, 200.0)  # the image of source coordinates [0, 1]


@settings(max_examples=60, deadline=None)
@given(
    x=st.tuples(st.floats(0.5, 1.5), st.floats(0.5, 1.5)),
    u_n=st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)),
    d_n=st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)),
)
def test_gas_preheater_normalized_functions_agree_with_the_source_model(gas, x, u_n, d_n):
    # Written out from the metadata, independently of the wrapper's maps.
    u = [300.0 * u_n[0], -2e8 + 4e8 * u_n[1]]
    m_in, t_in = 100.0 + (d_n[0] - 0.5) * 200.0, 293.15 + (d_n[1] - 0.5) * 40.0
    d_source = [m_in / 200.0, (t_in - 273.15) / 40.0]
    xdot = np.asarray(gas.plant.rhs(0.0, np.array(x), np.array(u), np.array(d_source)), float)
    pressure, temperature = gas.plant.outputs(0.0, np.array(x), np.array(u), np.array(d_source))
    y_n = [0.5 + (pressure - 10e5) / 4e5, 0.5 + (temperature - 573.15) / 100.0]
    assert gas.rhs(0.0, x, u_n, d_n) == pytest.approx(xdot, rel=1e-10, abs=1e-14)
    assert gas.outputs(0.0, x, u_n, d_n) == pytest.approx(y_n, rel=1e-12, abs=1e-12)


@pytest.fixture(scope="module")
def other_plants(tmp_path_factory):
    directory = tmp_path_factory.mktemp("plants")
    return {
        "quadruple_tank": NormalizedPlant(load_plant(QUADRUPLE_TANK)),
        "linear_3x3": NormalizedPlant(load_plant(write_linear_plant(directory, n=3, coupling=0.2))),
        "callback_1x1": NormalizedPlant(load_plant(write_numpy_only_plant(directory, symbolic="callback"))),
    }


@pytest.mark.parametrize("name", ["quadruple_tank", "linear_3x3", "callback_1x1"])
@settings(max_examples=25, deadline=None)
@given(data=st.data())
def test_normalized_functions_agree_with_denormalize_model_normalize(other_plants, name, data):
    nplant = other_plants[name]
    p = nplant.plant
    unit = st.floats(0.0, 1.0)
    x = np.array([data.draw(st.floats(0.5, 1.5)) for _ in range(p.n_states)]) * np.maximum(p.x_nominal, 1.0)
    u_n = np.array([data.draw(unit) for _ in range(p.n_mvs)])
    d_n = np.array([data.draw(unit) for _ in range(p.n_disturbances)])
    u = np.array([c.normalization.denormalize(v) for c, v in zip(p.mvs, u_n)])
    d = np.array([c.source_map.to_source(c.normalization.denormalize(v)) for c, v in zip(p.disturbances, d_n)])
    y = p.evaluate_outputs(x, u, d)
    y_n = [c.normalization.normalize(v) for c, v in zip(p.cvs, y)]
    assert nplant.rhs(0.0, x, u_n, d_n) == pytest.approx(p.evaluate_rhs(x, u, d), rel=1e-10, abs=1e-14)
    assert nplant.outputs(0.0, x, u_n, d_n) == pytest.approx(y_n, rel=1e-12, abs=1e-12)


def test_callback_plant_gets_an_mx_wrapper(other_plants):
    nplant = other_plants["callback_1x1"]
    assert not nplant.plant.is_traceable
    assert nplant.rhs_function.is_a("MXFunction")
    assert other_plants["linear_3x3"].rhs_function.is_a("SXFunction")


def test_vector_maps_act_on_the_last_axis(gas):
    u = np.array([[0.0, -2e8], [300.0, 2e8], [100.0, 8.12e7]])
    assert gas.normalize_u(u) == pytest.approx(np.array([[0.0, 0.0], [1.0, 1.0], [1 / 3, 0.703]]), rel=1e-12)
    assert gas.u_physical(gas.normalize_u(u)) == pytest.approx(u, rel=1e-12)
    y_n = np.array([[0.0, 1.0], [0.5, 0.5]])
    assert gas.normalize_y(gas.y_physical(y_n)) == pytest.approx(y_n, rel=1e-12, abs=1e-12)
