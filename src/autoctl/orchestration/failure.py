"""What a design has established so far, and the evidence a failed design leaves behind.

The design stages record into one :class:`DesignProgress` as they go (the plant, the
linearization, generation attempts and validated artifacts, the configuration, evaluations). When
a stage raises, :meth:`DesignProgress.write_failure` writes ``evidence.json`` with all of it,
``status = "failed"`` and a :class:`~autoctl.evidence.record.FailureRecord` naming the stage
and the error, so the pairing, the probes and the reason are not lost; ``autoctl report`` renders
it. The error itself is then re-raised unchanged.
"""

from __future__ import annotations

import datetime as _dt
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import __version__
from ..evidence.jsonable import jsonable
from ..evidence.record import EvidenceRecord, FailureRecord, StageSummary
from ..runfolder import EvaluationLog

__all__ = ["DesignProgress", "FAILED_RUNS", "finished_run"]


def _as_json(value: Any) -> Any:
    if value is None:
        return None
    dump = getattr(value, "model_dump", None)
    return dump(mode="json") if dump is not None else value


@dataclass
class DesignProgress:
    """The facts of one design run, filled in stage by stage (all JSON-ready except ``artifacts``)."""

    out_dir: Path
    stage: str = "load"
    plant: dict[str, Any] = field(default_factory=dict)
    linearization: dict[str, Any] | None = None
    configuration: dict[str, Any] = field(default_factory=dict)
    attempts: list[dict[str, Any]] = field(default_factory=list)
    artifacts: dict[str, Any] = field(default_factory=dict)  # task name -> validated result (pydantic)
    modules: dict[str, str] = field(default_factory=dict)
    module_hashes: dict[str, str] = field(default_factory=dict)
    prompts: dict[str, Any] = field(default_factory=dict)
    stages: list[StageSummary] = field(default_factory=list)  # the design's own list, shared
    signals: list[Any] = field(default_factory=list)  # evidence.record.SignalInfo of every channel

    def enter(self, stage: str) -> None:
        """Mark the start of ``stage`` (the one a failure is blamed on)."""
        self.stage = stage

    def record_attempt(self, attempt) -> None:
        """``on_attempt`` hook of the generation pipeline: keep every attempt as it happens."""
        self.attempts.append(jsonable(attempt.as_dict()))

    def _evaluations_so_far(self) -> int:
        # The tuning stage resets and then appends to evaluations.jsonl; before it, the log may
        # be an older run's.
        if self.stage not in ("optimize", "replay", "report"):
            return 0
        return len(EvaluationLog(self.out_dir / "evaluations.jsonl").read())

    def failure_evidence(self, exc: BaseException) -> EvidenceRecord:
        """The evidence record of a design that stopped with ``exc`` in the current stage."""
        failure = FailureRecord(stage=self.stage, error_type=type(exc).__name__, message=str(exc),
                                field=getattr(exc, "field", None), fix=getattr(exc, "fix", None))
        stages = list(self.stages) + [StageSummary(name=self.stage, status="failed", wall_time_s=0.0,
                                                   summary={"error": f"{type(exc).__name__}: {exc}"})]
        configuration = dict(self.configuration)
        done = self._evaluations_so_far()
        if done:
            configuration["evaluations_before_failure"] = done
        return EvidenceRecord(
            autoctl_version=__version__,
            created_utc=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            plant=self.plant, configuration=configuration, prompts=self.prompts,
            generation_attempts=self.attempts, modules=self.modules, module_hashes=self.module_hashes,
            pairing=_as_json(self.artifacts.get("pairing")),
            controller_spec=_as_json(self.artifacts.get("controller_spec")),
            scenario=_as_json(self.artifacts.get("scenario")),
            stages=stages, status="failed", failure=failure, linearization=self.linearization,
            signals=self.signals,
        )

    def write_failure(self, exc: BaseException) -> Path | None:
        """Write the failure evidence; never raises (the design's own error is the one the caller must see).

        It goes to ``out_dir/evidence.json`` unless that holds a finished run (``status =
        "completed"``): a failed rerun never replaces a finished run's evidence, so its record goes
        to ``out_dir/failed/<UTC>/evidence.json`` instead (``autoctl report`` renders either folder).
        """
        try:
            target = self.out_dir
            if finished_run(self.out_dir):
                stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%S.%fZ")
                target = self.out_dir / FAILED_RUNS / stamp
            return self.failure_evidence(exc).write(target)
        except Exception as err:  # noqa: BLE001 - a broken record must not mask the design's error
            warnings.warn(f"autoctl could not write the failure evidence to {self.out_dir}: {err}", stacklevel=2)
            return None


FAILED_RUNS = "failed"


def finished_run(out_dir: Path) -> bool:
    """``out_dir/evidence.json`` is the record of a finished (completed) design."""
    try:
        return json.loads((Path(out_dir) / "evidence.json").read_text(encoding="utf-8")).get("status") == "completed"
    except (OSError, ValueError, AttributeError):
        return False
