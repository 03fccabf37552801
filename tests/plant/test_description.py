"""The plant as plain data: what the sandbox gets instead of executing the model file again."""

from __future__ import annotations

import json

import pytest

from autoctl.errors import SandboxUnavailable
from autoctl.generation.sandbox import SandboxLimits, run_in_sandbox
from autoctl.plant import load_plant
from autoctl.plant.description import describe_plant, plant_from_description
from autoctl.strategies.context import StrategyContext
from support.plants import GAS_PREHEATER, QUADRUPLE_TANK


@pytest.mark.parametrize("path", [GAS_PREHEATER, QUADRUPLE_TANK], ids=["gas_preheater", "quadruple_tank"])
def test_description_round_trip_gives_identical_probes(path):
    plant = load_plant(path)
    rebuilt = plant_from_description(json.loads(json.dumps(describe_plant(plant))))
    original, copy = StrategyContext(plant), StrategyContext(rebuilt)
    assert copy.describe() == original.describe()
    assert copy.constants == original.constants
    assert copy.probe_gains() == original.probe_gains()  # bit for bit: the same CasADi expressions


def test_sandbox_uses_the_description_and_never_reexecutes_the_model(tmp_path):
    model = tmp_path / "side_effect_model.py"
    # HOME is /tmp inside the sandbox: executing this file there fails loudly.
    model.write_text('import os\nif os.environ.get("HOME") == "/tmp":\n    raise RuntimeError("model executed in the sandbox")\n'
                     + GAS_PREHEATER.read_text())
    plant = load_plant(model)
    module = "from autoctl.strategies.context import StrategyContext\n\ndef f(ctx):\n    return ctx.cv_names\n"
    limits = SandboxLimits(timeout_s=60.0)
    spec = {"plant_path": str(model), "dt_control_s": 0.25, "plant_description": describe_plant(plant)}
    assert run_in_sandbox(module, entry="f", context_spec=spec, limits=limits).result == ["P", "T"]
    with pytest.raises(SandboxUnavailable, match="model executed in the sandbox"):
        run_in_sandbox(module, entry="f", context_spec={"plant_path": str(model)}, limits=limits)
