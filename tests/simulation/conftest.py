"""Plants and controller specs shared by the simulation tests (helpers are fixtures: no test imports conftest)."""

from __future__ import annotations

import copy
import importlib.util
import types
from pathlib import Path

import pytest

from autoctl.controller import ControllerSpec
from autoctl.plant import load_plant

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
GAS_PREHEATER_MODEL = EXAMPLES / "gas_preheater" / "gas_preheater_model.py"
QUADRUPLE_TANK_MODEL = EXAMPLES / "quadruple_tank" / "quadruple_tank_model.py"

#: The heat-input ceiling of the narrowed gas preheater (W): below the 8.7e7 W that T_nom + 20 K needs.
NARROW_Q_UPPER_W = 8.5e7


def gas_preheater_spec(**options) -> ControllerSpec:
    """The paper's initial PI (Kp = 1, Ki = 1e-3 per loop) with its two feedforward rules."""
    return _import(EXAMPLES / "gas_preheater" / "paper_controller.py").paper_controller_spec(**options)


def quadruple_tank_spec() -> ControllerSpec:
    """Diagonal pairing (minimum-phase setting): y1 with v1, y2 with v2, both positive gains."""
    return ControllerSpec(
        loops=[{"cv": "y1", "mv": "v1", "sign": 1}, {"cv": "y2", "mv": "v2", "sign": 1}],
        parameters=[
            {"name": "Kp_1", "loop": 0, "kind": "kp", "initial": 1.0, "lower": 0.01, "upper": 100},
            {"name": "Ki_1", "loop": 0, "kind": "ki", "initial": 0.01, "lower": 1e-6, "upper": 10},
            {"name": "Kp_2", "loop": 1, "kind": "kp", "initial": 1.0, "lower": 0.01, "upper": 100},
            {"name": "Ki_2", "loop": 1, "kind": "ki", "initial": 0.01, "lower": 1e-6, "upper": 10},
        ],
    )


def _import(path: Path) -> types.ModuleType:
    spec = importlib.util.spec_from_file_location(f"simtest_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def gas_plant():
    return load_plant(GAS_PREHEATER_MODEL)


@pytest.fixture(scope="session")
def tank_plant():
    return load_plant(QUADRUPLE_TANK_MODEL)


@pytest.fixture(scope="session")
def gas_preheater_module():
    """The example model imported on its own, for calling ``gas_tank_ODES`` numerically."""
    return _import(GAS_PREHEATER_MODEL)


@pytest.fixture(scope="session")
def narrow_q_plant(gas_preheater_module):
    """The gas preheater with the heater capped at ``NARROW_Q_UPPER_W``, so a high T set-point is out of reach."""
    source = gas_preheater_module
    module = types.ModuleType("gas_preheater_narrow_q")
    module.gas_tank_ODES = source.gas_tank_ODES
    module.gas_tank_outputs = source.gas_tank_outputs
    metadata = copy.deepcopy(source.MODEL_METADATA)
    metadata["name"] = "gas_preheater_narrow_q"
    metadata["mvs"][1]["bounds"] = [0.0, NARROW_Q_UPPER_W]
    module.MODEL_METADATA = metadata
    return load_plant(module)


@pytest.fixture(scope="session")
def make_gas_spec():
    """The factory :func:`gas_preheater_spec` (pressure-loop sign and anti-windup are its options)."""
    return gas_preheater_spec


@pytest.fixture(scope="session")
def gas_spec():
    """The paper's initial PI for the gas preheater, with the default (clamping) anti-windup."""
    return gas_preheater_spec()


@pytest.fixture(scope="session")
def tank_spec():
    return quadruple_tank_spec()
