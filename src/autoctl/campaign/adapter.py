"""The one place a campaign calls :func:`autoctl.design`: a :class:`DesignTask` in, a run folder out.

Kept small on purpose: design()'s signature is being reworked (a ``DesignConfig``, staged design),
and only this function has to follow it.

Operating points. An override of nominal MV/disturbance values is applied by loading a *derived*
source model: a copy of the user's file, written into the run folder, whose last lines replace the
named nominals in ``MODEL_METADATA``; the state and CV nominals are then solved at the new inputs
(``solve_steady_state=True``). A file rather than an in-memory patch because the generated-code
sandbox reloads the plant from its path, the artifact cache is keyed by the file's hash (two
operating points must not share a cached pairing), and an LLM reading the model source should see
the operating point it designs for. The user's file is only read.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..evidence.atomic import atomic_write_text
from .design_config import check_design_config, design_accepts  # noqa: F401 (re-exported)
from .spec import DesignTask

_OVERRIDE_BLOCK = '''

# --- autoctl campaign: operating point {name!r} ---------------------------------------------
# Appended by autoctl to a copy of {source}; the nominal values below replace the model's, and
# autoctl solves the state and CV nominals again at these inputs (solve_steady_state=True).
def _autoctl_operating_point(metadata, nominal):
    import copy

    metadata = copy.deepcopy(metadata)
    for group in ("mvs", "disturbances"):
        for channel in metadata.get(group) or []:
            if channel["name"] in nominal:
                channel["nominal"] = nominal[channel["name"]]
    return metadata


MODEL_METADATA = _autoctl_operating_point(MODEL_METADATA, {nominal})
'''


def operating_point_model(task: DesignTask, run_dir: Path) -> Path:
    """The source model of ``task``: the user's file, or its derived copy for an operating point."""
    source = Path(task.plant_path)
    if not task.nominal_overrides:
        return source
    derived = run_dir / "plant" / f"{source.stem}__{task.operating_point}.py"
    text = source.read_text(encoding="utf-8") + _OVERRIDE_BLOCK.format(
        name=task.operating_point, source=source.name, nominal=json.dumps(task.nominal_overrides, sort_keys=True))
    if not derived.is_file() or derived.read_text(encoding="utf-8") != text:
        atomic_write_text(derived, text)  # rewritten only when changed, so a resumed run keeps its hash
    return derived


def run_design_task(task: DesignTask, run_dir: Path, backend: Any = None):
    """Run one campaign design into ``run_dir`` (resuming an interrupted run there).

    Args:
        task: the resolved design.
        run_dir: its run folder (created).
        backend: a Backend object standing in for ``task.backend`` (the campaign's rate-limited
            wrapper around it), or None to let design() resolve the string.

    Returns:
        design()'s :class:`~autoctl.orchestration.design.DesignResult`.
    """
    from ..orchestration.design import design

    run_dir.mkdir(parents=True, exist_ok=True)
    options = dict(task.design_options)
    model = operating_point_model(task, run_dir)
    if task.nominal_overrides:
        options["solve_steady_state"] = True
    if task.budget is not None:
        options["budget"] = task.budget
    if backend is not None:
        options.pop("backend_options", None)  # they built ``backend`` already
    if task.goals_path is not None and design_accepts("goals"):
        options["goals"] = task.goals_path
    return design(model, backend if backend is not None else task.backend, out_dir=run_dir, preset=task.preset,
                  seed=task.seed, resume=True, **options)
