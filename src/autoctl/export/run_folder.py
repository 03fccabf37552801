"""A finished run folder as a :class:`~autoctl.export.law.ControllerLaw`, or a refusal that says why.

What a run folder holds is enough to rebuild the law exactly: ``evidence.json`` has the controller
spec, the best parameters, the control interval and the plant's channels with their normalization
maps; the plant's source model (its path and SHA-256 are in the evidence) supplies the channels'
full definitions. The model is loaded only to read its channels, and only when it is the file the
design ran on (same hash) and its channels still match the evidence; the dynamics are not used.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..errors import ExportError, PlantContractError
from ..evidence.record import EvidenceRecord
from ..plant.contract import PlantContract
from .law import ControllerLaw

__all__ = ["load_law", "read_finished_evidence"]


def read_finished_evidence(run_dir: str | Path) -> EvidenceRecord:
    """The evidence of a *completed* design in ``run_dir`` (``ExportError`` otherwise)."""
    folder = Path(run_dir)
    path = folder / "evidence.json" if folder.is_dir() else folder
    if not path.is_file():
        raise ExportError("run_dir", f"{folder} holds no evidence.json, so it is not a finished design run.",
                          "pass the --out folder of a finished 'autoctl design' run.")
    try:
        evidence = EvidenceRecord.read(path)
    except (ValueError, OSError) as exc:
        raise ExportError("run_dir", f"{path} is not a readable evidence record ({type(exc).__name__}).",
                          "pass the run folder of a finished design; rerun the design if the file was damaged.") from None
    if evidence.status != "completed":
        where = evidence.failure.stage if evidence.failure else "an unknown stage"
        why = evidence.failure.message if evidence.failure else "no reason recorded"
        raise ExportError("run_dir", f"the design in {folder} failed at stage {where!r} ({why}); "
                          "a failed run has no tuned controller to export.",
                          "fix what the failure names and run the design again, then export that run.")
    if evidence.controller_spec is None or evidence.tuning is None:
        raise ExportError("run_dir", f"the evidence in {folder} has no controller spec or tuning record.",
                          "run the design to completion, then export it.")
    return evidence


def load_law(run_dir: str | Path, *, plant: PlantContract | str | Path | None = None) -> ControllerLaw:
    """The tuned controller of the run in ``run_dir`` (best parameters, the design's control interval).

    Args:
        run_dir: a run folder written by :func:`autoctl.design` / ``autoctl design``.
        plant: the plant the design ran on (a :class:`PlantContract` or its model file); default the
            model file recorded in the evidence. Its channels must match the evidence.

    Raises:
        ExportError: a failed or unfinished run, a missing or changed model, channels that differ.
    """
    from ..controller.spec import ControllerSpec

    evidence = read_finished_evidence(run_dir)
    contract = _plant(Path(run_dir), evidence, plant)
    _check_channels(contract, evidence)
    spec = ControllerSpec.model_validate(evidence.controller_spec)
    dt = (evidence.configuration.get("engine") or {}).get("dt_control_s")
    if not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        raise ExportError("evidence.configuration.engine.dt_control_s", f"is {dt!r}, not a control interval.",
                          "rerun the design with this version of autoctl.")
    return ControllerLaw.from_design(contract, spec, evidence.tuning.best_theta, float(dt))


def _plant(run_dir: Path, evidence: EvidenceRecord, plant) -> PlantContract:
    from ..plant.adapter import load_plant

    if isinstance(plant, PlantContract):
        return plant
    recorded = evidence.plant.get("source_path")
    source = Path(plant) if plant is not None else (Path(recorded) if recorded else None)
    if source is None or not source.is_file():
        raise ExportError("plant", f"the model the design ran on ({recorded or 'not recorded'}) is not there.",
                          "pass it: load_controller(run_dir, plant='model.py') or --plant model.py.")
    options = _run_options(run_dir)
    try:
        contract = load_plant(source, solve_steady_state=bool(options.get("solve_steady_state", False)))
    except PlantContractError as exc:
        raise ExportError("plant", f"{source} no longer loads: {exc}", "pass the model file the design ran on.") from None
    expected = evidence.plant.get("source_sha256")
    if plant is None and expected and contract.source_sha256 != expected:
        raise ExportError("plant", f"{source} changed since the design (SHA-256 {contract.source_sha256[:12]}..., the "
                          f"design ran on {expected[:12]}...).",
                          "restore the model the design ran on, or pass it explicitly with plant= / --plant.")
    return contract


def _run_options(run_dir: Path) -> dict:
    try:
        return json.loads((run_dir / "run.json").read_text(encoding="utf-8")).get("options") or {}
    except (OSError, ValueError, AttributeError):
        return {}


def _check_channels(plant: PlantContract, evidence: EvidenceRecord) -> None:
    """The plant's channels, nominals, ranges and normalization maps are the evidence's."""
    recorded = evidence.plant.get("channels") or {}
    ours = {c.name: c for c in plant.channels}
    if set(recorded) != set(ours):
        raise ExportError("plant", f"has channels {sorted(ours)}, the design had {sorted(recorded)}.",
                          "pass the model the design ran on.")
    for name, info in recorded.items():
        ch = ours[name]
        for key, value in (("role", ch.role), ("nominal", ch.nominal), ("lower", ch.lower), ("upper", ch.upper),
                           ("normalization", ch.normalization.to_dict())):
            if info.get(key) != value:
                raise ExportError(f"plant.{name}.{key}", f"is {value!r}, the design ran with {info.get(key)!r}.",
                                  "pass the model the design ran on (the controller depends on these numbers).")
    if dict(evidence.plant.get("constants") or {}) != dict(plant.constants):
        raise ExportError("plant.constants", "differ from the design's (feedforward rules may use them).",
                          "pass the model the design ran on.")
