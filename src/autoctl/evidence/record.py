"""The evidence record: one versioned JSON document per design run (schema defined with pydantic).

A run folder holds:

* ``evidence.json``: the :class:`EvidenceRecord` (configuration, hashes, generation attempts,
  pairing diagnostics, every evaluation, incumbent trace, final comparison, stage summaries);
* ``evaluations.jsonl``: one checksummed :class:`EvaluationRecord` per line, appended and flushed as
  each evaluation happens, so an interrupted run loses nothing and can resume
  (:class:`autoctl.runfolder.EvaluationLog`);
* ``trajectories.npz``: baseline and optimized replays (see :func:`save_trajectories`);
* ``stages/<name>.json``: the machine-readable summary of each stage;
* ``generated/``: the validated modules and every attempt.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import AliasChoices, BaseModel, ConfigDict, Field

from .atomic import atomic_write_text

EVIDENCE_SCHEMA = "autoctl.evidence/1"
TRAJECTORY_FIELDS = ("t", "y_n", "r_n", "e_n", "u_n", "u_cmd_n", "d_n", "y", "r", "u", "d", "x_physical")


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class EvaluationRecord(BaseModel):
    """One objective evaluation: what the tuner produced, what the simulation said, as stored.

    The one record of an evaluation from the tuner (:func:`~autoctl.tuning.tune` creates it with
    ``J`` and ``incumbent_J``) through the evaluation log and the evidence to the report; the design
    adds the simulation's error norms and failure with :meth:`with_simulation`.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    index: int = Field(description="position in the run, from 0 (the report's evaluation #index + 1)")
    phase: str = Field(description="initial | seed | mesh | bo")
    theta: tuple[float, ...] = Field(description="the parameters, physical units")
    z: tuple[float, ...] = Field((), description="position in the unit cube")
    objective: float = Field(validation_alias=AliasChoices("objective", "J"), description="J as returned")
    mae_n: float | None = None
    max_abs_n: float | None = None
    failed: bool = False
    failure_reason: str | None = None
    wall_time_s: float = Field(0.0, description="objective wall time per row of its call; recorded value on replay")
    incumbent: float = Field(validation_alias=AliasChoices("incumbent", "incumbent_J"),
                             description="best J up to and including this evaluation")
    replayed: bool = Field(False, exclude=True, description="J came from a resumed run's history (not stored)")
    constraints: tuple[float, ...] | None = Field(None, description="goal slacks (<= 0 met) when tuning to goals")

    @property
    def J(self) -> float:
        """The tuner's name for :attr:`objective`."""
        return self.objective

    @property
    def incumbent_J(self) -> float:
        """The tuner's name for :attr:`incumbent`."""
        return self.incumbent

    def with_simulation(self, evaluation, *, penalty_threshold: float) -> "EvaluationRecord":
        """This record with the simulation's error norms and failure (``evaluation`` may be ``None``)."""
        if evaluation is None:
            return self.model_copy(update={"failed": self.objective >= penalty_threshold})
        ok = not evaluation.failed
        return self.model_copy(update={
            "mae_n": evaluation.mae_n if ok else None, "max_abs_n": evaluation.max_abs_n if ok else None,
            "failed": bool(evaluation.failed), "failure_reason": evaluation.failure_reason})


class StageSummary(_Model):
    name: str
    status: Literal["completed", "failed", "skipped"]
    wall_time_s: float
    summary: dict[str, Any] = Field(default_factory=dict)


class ControllerRun(_Model):
    """A replay of one parameter vector on the fixed scenario."""

    label: str
    theta: dict[str, float]
    metrics: dict[str, Any]


class Comparison(_Model):
    baseline: ControllerRun
    optimized: ControllerRun
    objective_change_percent: float


class TuningRecord(_Model):
    parameter_names: list[str]
    box_lower: list[float]
    box_upper: list[float]
    log_scale: list[bool]
    config: dict[str, Any]
    evaluations: list[EvaluationRecord]
    incumbent_trace: list[float]
    best_index: int = Field(description="index (0-based) of the best record in evaluations; the report says #best_index + 1")
    best_theta: list[float]
    best_objective: float
    status: Literal["completed", "interrupted"]
    wall_time_s: float
    surrogate_fit_time_s: float | None = None
    trust_region: dict[str, Any] | None = Field(default=None, description="settings; None: fixed box (paper)")
    box_history: list[dict[str, Any]] = Field(default_factory=list, description="boxes searched, from which evaluation")
    final_box_lower: list[float] = Field(default_factory=list)
    final_box_upper: list[float] = Field(default_factory=list)
    best_interior: list[bool] = Field(default_factory=list, description="best gain strictly inside the final box")


class FailureRecord(_Model):
    """Where and why a design stopped."""

    stage: str
    error_type: str
    message: str
    field: str | None = None
    fix: str | None = None


class SignalInfo(_Model):
    """One channel as the report shows it: unit, description, physical and normalized range."""

    name: str
    role: Literal["mv", "cv", "disturbance"]
    unit: str = ""
    description: str = ""
    lower: float | None = None
    upper: float | None = None
    lower_n: float | None = Field(None, description="lower bound, normalized (MVs: the actuator bound)")
    upper_n: float | None = Field(None, description="upper bound, normalized")


class EvidenceRecord(_Model):
    """Everything a design run did and found (schema ``autoctl.evidence/1``).

    A failed design (``status == "failed"``) keeps what it established before the failure:
    the fields of later stages are None and ``failure`` says where and why it stopped.
    """

    schema_id: Literal["autoctl.evidence/1"] = EVIDENCE_SCHEMA
    autoctl_version: str
    created_utc: str
    plant: dict[str, Any]
    configuration: dict[str, Any]
    prompts: dict[str, Any] = Field(default_factory=dict)
    generation_attempts: list[dict[str, Any]] = Field(default_factory=list)
    modules: dict[str, str] = Field(default_factory=dict)
    module_hashes: dict[str, str] = Field(default_factory=dict)
    pairing: dict[str, Any] | None = None
    controller_spec: dict[str, Any] | None = None
    scenario: dict[str, Any] | None = None
    tuning: TuningRecord | None = None
    comparison: Comparison | None = None
    stages: list[StageSummary] = Field(default_factory=list)
    status: Literal["completed", "failed"] = "completed"
    failure: FailureRecord | None = None
    linearization: dict[str, Any] | None = Field(default=None, description="normalized plant at nominal")
    robustness: dict[str, Any] | None = Field(
        default=None, description="margins of baseline and optimized on the linearization (analysis.robustness)")
    cv_changes: dict[str, Any] | None = Field(default=None, description="per-CV change, baseline to optimized")
    plant_analysis: dict[str, Any] | None = Field(
        default=None, description="linearization (eigenvalues, open-loop stability, steady-state gains), time scales "
        "in the model's unit, settling rule, and per replay the linearized closed loop and set-point offsets")
    time_unit: str = Field("s", description="unit of every time in the record and the trajectories")
    signals: list[SignalInfo] = Field(default_factory=list, description="every channel, for the report")
    goals: dict[str, Any] | None = Field(None, description="design goals and per-goal verdicts, if any")
    validation: dict[str, Any] | None = Field(
        None, description="both controllers on set-point steps beyond the scenario (orchestration.validation)")

    def signal(self, name: str) -> SignalInfo | None:
        """The stored description of channel ``name`` (``None`` in records written before it was stored)."""
        return next((s for s in self.signals if s.name == name), None)

    def write(self, folder: str | Path) -> Path:
        return atomic_write_text(Path(folder) / "evidence.json", self.model_dump_json(indent=1))

    @classmethod
    def read(cls, folder_or_file: str | Path) -> "EvidenceRecord":
        path = Path(folder_or_file)
        if path.is_dir():
            path = path / "evidence.json"
        return cls.model_validate_json(path.read_text(encoding="utf-8"))


def save_trajectories(path: str | Path, runs: dict[str, Any]) -> Path:
    """Save replays as ``<label>__<field>`` arrays plus ``<label>__names`` (JSON of channel names)."""
    arrays: dict[str, np.ndarray] = {}
    for label, result in runs.items():
        for name in TRAJECTORY_FIELDS:
            arrays[f"{label}__{name}"] = np.asarray(getattr(result, name))
        names = {"cv": list(result.cv_names), "mv": list(result.mv_names),
                 "disturbance": list(result.disturbance_names), "state": list(result.state_names)}
        arrays[f"{label}__names"] = np.array(json.dumps(names))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.npz")
    try:
        _savez_fast(tmp, arrays)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _savez_fast(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """:func:`numpy.savez_compressed`'s file, deflated at level 1 instead of zlib's default 6.

    Trajectories are float columns that deflate to the same size either way (1.75 against 1.74 MB for
    the gas preheater's replay), at a quarter of the time (60 against 270 ms); ``np.load`` reads both.
    """
    import zipfile

    with zipfile.ZipFile(path, mode="w", compression=zipfile.ZIP_DEFLATED, compresslevel=1, allowZip64=True) as zf:
        for name, value in arrays.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)


def load_trajectories(path: str | Path) -> dict[str, dict[str, Any]]:
    """Inverse of :func:`save_trajectories`: ``{label: {field: array, "names": {...}}}``."""
    out: dict[str, dict[str, Any]] = {}
    with np.load(path, allow_pickle=False) as data:
        for key in data.files:
            label, name = key.split("__", 1)
            value = data[key]
            out.setdefault(label, {})[name] = json.loads(str(value)) if name == "names" else value
    return out
