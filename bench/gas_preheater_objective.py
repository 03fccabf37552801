"""The gas preheater's fixed tuning problem, shared by the tuning benchmarks.

Builds, once, what ``autoctl.design`` builds before its optimize stage: the template backend's
artifacts (paper preset), the compiled closed loop on the fixed scenario, and the paper's local box.
``make_problem()`` returns ``(objective, box, spec)`` with ``objective(thetas: q x d) -> q`` J values.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from autoctl.backends.template import TemplateBackend
from autoctl.generation.pipeline import run_design_generation
from autoctl.strategies.base import DesignOptions
from autoctl.plant import load_plant
from autoctl.simulation import ClosedLoopEngine
from autoctl.orchestration.design_plan import tuning_box

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "examples" / "gas_preheater" / "gas_preheater_model.py"


def make_problem(preset: str = "paper", jit: bool = True):
    plant = load_plant(MODEL)
    with tempfile.TemporaryDirectory() as work:
        gen = run_design_generation(plant, TemplateBackend(), workdir=work, metadata={"name": plant.name},
                                    options=DesignOptions(preset=preset))
    spec = gen.controller_spec
    engine = ClosedLoopEngine(plant, spec, gen.scenario, jit=jit)
    box = tuning_box(spec)

    def objective(thetas: np.ndarray) -> np.ndarray:
        return np.array([ev.objective for ev in engine.evaluate_batch(thetas)])

    objective(spec.theta_initial[None, :])  # compile before anything is timed
    return objective, box, spec
