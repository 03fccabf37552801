"""Strategy-module texts and template designs shared by the generation tests.

* :func:`example_plant` loads an example plant once per process (the sandbox gets the file's text
  from the parent, so any readable copy would do as well).
* :func:`template_design` runs the template backend once per (plant, preset) and process, with an
  artifact cache, and keeps the outcome, the module texts and the backend's requests; tests reuse
  it instead of paying ~3 s per generation. Treat what it returns as read-only.
* :func:`template_module_text` is the valid module a task's template renders, read from that run.
* The ``*_PAIRING`` constants are invalid pairing modules, one per validation stage, for repair tests.

Example:
    >>> design = template_design("gas_preheater")             # doctest: +SKIP
    >>> design.outcome.pairing.pairs                           # doctest: +SKIP
"""

from __future__ import annotations

import atexit
import shutil
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from autoctl.backends.base import GenerationRequest
from autoctl.backends.template import TemplateBackend
from autoctl.generation.pipeline import GenerationOutcome, run_design_generation
from autoctl.strategies.base import DesignOptions
from autoctl.plant.adapter import load_plant
from support.plants import GAS_PREHEATER, QUADRUPLE_TANK

EXAMPLE_PATHS = {"gas_preheater": GAS_PREHEATER, "quadruple_tank": QUADRUPLE_TANK}
TASK_NAMES = ("pairing", "controller_spec", "scenario")


@lru_cache(maxsize=None)
def example_plant(name: str):
    """The example plant ``name`` (``"gas_preheater"`` or ``"quadruple_tank"``), loaded from its file."""
    return load_plant(EXAMPLE_PATHS[name])


def prompt_metadata(plant) -> dict:
    """The plant description embedded in prompts (JSON data), as the orchestration layer builds it."""
    return {
        "name": plant.name,
        "description": plant.description,
        "states": [{"name": s.name, "unit": s.unit, "nominal": s.nominal} for s in plant.states],
        "channels": {c.name: {"role": c.role, "unit": c.unit, "nominal": c.nominal, "lower": c.lower,
                              "upper": c.upper, "description": c.description} for c in plant.channels},
        "constants": dict(plant.constants),
    }


@dataclass(frozen=True)
class TemplateDesign:
    """One template-backend generation: its outcome and everything a test may want to compare."""

    plant_name: str
    preset: str
    outcome: GenerationOutcome
    workdir: Path
    cache_dir: Path
    metadata: dict
    options: DesignOptions
    requests: tuple[GenerationRequest, ...]
    module_texts: dict  # task name -> the validated module's source


_scratch: list[Path] = []


@atexit.register
def _remove_scratch() -> None:
    for path in _scratch:
        shutil.rmtree(path, ignore_errors=True)


def template_design(plant_name: str, preset: str = "paper") -> TemplateDesign:
    """Generate pairing, controller spec and scenario for an example plant with the template backend."""
    return _template_design(plant_name, preset)  # one cache key however the preset is passed


@lru_cache(maxsize=None)
def _template_design(plant_name: str, preset: str) -> TemplateDesign:
    plant = example_plant(plant_name)
    root = Path(tempfile.mkdtemp(prefix=f"autoctl-template-{plant_name}-{preset}-"))
    _scratch.append(root)
    backend = TemplateBackend()
    options = DesignOptions(preset=preset)
    metadata = prompt_metadata(plant)
    outcome = run_design_generation(plant, backend, workdir=root / "work", metadata=metadata, options=options,
                                    cache_dir=root / "cache")
    texts = {task: Path(path).read_text(encoding="utf-8") for task, path in outcome.modules.items()}
    return TemplateDesign(plant_name, preset, outcome, root / "work", root / "cache", metadata, options,
                          tuple(backend.requests), texts)


def template_module_text(plant_name: str, task: str, preset: str = "paper") -> str:
    """The validated module the template backend rendered for ``task``."""
    return template_design(plant_name, preset).module_texts[task]


# ---------------------------------------------------------------------- invalid pairing modules
#: Fails at the syntax stage (an unclosed bracket).
SYNTAX_ERROR_PAIRING = '''\
"""A pairing module with a syntax error."""


def select_pairing(plant):
    probe = plant.probe_gains(step_n=0.01
    return {"pairs": []}
'''


def import_os_pairing(marker: Path) -> str:
    """Fails at the policy stage (``import os``); if it ever ran, ``marker`` would exist."""
    return f'''\
"""A pairing module that reaches for the operating system."""

import os

open({str(marker)!r}, "w").close()


def select_pairing(plant):
    open({str(marker)!r}, "w").close()
    os.system("touch " + {str(marker)!r})
    return {{}}
'''


#: Passes the static checks and never returns: only a sandbox time limit stops it.
INFINITE_LOOP_PAIRING = '''\
"""A pairing module that never returns."""


def select_pairing(plant):
    count = 0
    while True:
        count = count + 1
    return {"pairs": []}
'''

#: Runs, returns honest probe evidence, and pairs both CVs with the first MV: fails semantics.
TWO_CVS_ONE_MV_PAIRING = '''\
"""A pairing module whose pairing is not one-to-one."""


def select_pairing(plant):
    probe = plant.probe_gains(step_n=0.01, max_horizon_s=600.0, max_excursion_n=0.2)
    choice = plant.rga_pairing(probe["G_u"])
    first_mv = plant.mv_names[0]
    return {
        "pairs": [{"cv": cv, "mv": first_mv} for cv in plant.cv_names],
        "gain_matrix": probe["G_u"],
        "disturbance_gain_matrix": probe["G_d"],
        "rga": choice["rga"],
        "niederlinski_index": choice["niederlinski_index"],
        "probe": probe["settings"],
        "probe_horizon_s": probe["horizon_s"],
        "rationale": "every CV on the first MV",
    }
'''
