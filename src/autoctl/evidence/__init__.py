"""The evidence record and how it is written: below orchestration and report, which both use it.

* :mod:`.record`: :class:`EvidenceRecord` (the versioned ``evidence.json`` schema) and the
  trajectories ``.npz`` (the evaluation log is :class:`autoctl.runfolder.EvaluationLog`);
* :mod:`.atomic`: atomic file writes (temporary file + rename);
* :mod:`.jsonable`: NumPy values to plain Python data and strict JSON.
"""

from .atomic import atomic_write_text
from .jsonable import jsonable, plain
from .record import (
    EVIDENCE_SCHEMA, Comparison, ControllerRun, EvaluationRecord, EvidenceRecord, FailureRecord,
    SignalInfo,
    StageSummary, TuningRecord, load_trajectories, save_trajectories,
)

__all__ = [
    "EVIDENCE_SCHEMA", "Comparison", "ControllerRun", "EvaluationRecord", "EvidenceRecord",
    "FailureRecord", "SignalInfo", "StageSummary", "TuningRecord", "atomic_write_text", "jsonable",
    "load_trajectories", "plain", "save_trajectories",
]
