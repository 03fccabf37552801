"""Orchestration: the design entry point and the evidence record.

Names load on first use: ``autoctl.orchestration.evidence`` (needed by the report) must not pull in
the whole generation and tuning pipeline that ``design`` needs.
"""

import importlib

_EXPORTS = {
    "DesignResult": "autoctl.orchestration.design",
    "design": "autoctl.orchestration.design",
    "EVIDENCE_SCHEMA": "autoctl.orchestration.evidence",
    "EvaluationRecord": "autoctl.orchestration.evidence",
    "EvidenceRecord": "autoctl.orchestration.evidence",
    "load_trajectories": "autoctl.orchestration.evidence",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'autoctl.orchestration' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
