"""Orchestration: the design entry point and the evidence record."""

from .design import DesignResult, design
from .evidence import EVIDENCE_SCHEMA, EvaluationRecord, EvidenceRecord, load_trajectories

__all__ = ["DesignResult", "EVIDENCE_SCHEMA", "EvaluationRecord", "EvidenceRecord", "design", "load_trajectories"]
