"""Compare two designs' evidence, ignoring what legitimately differs between two runs of one design.

A design run serially and on a campaign worker (uninterrupted, or resumed after a killed worker)
must give the same evidence. What may differ -- timings, paths, timed hashes and the run history
of a resume -- is defined once, in :mod:`autoctl.evidence.comparison`; this module reads a record
(a path, a run folder, an :class:`~autoctl.evidence.record.EvidenceRecord` or a dict) and applies it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..evidence.comparison import comparable, differences


def comparable_evidence(evidence: Any) -> dict[str, Any]:
    """The evidence as a dict with timings, paths and run history removed (:func:`comparable`)."""
    # The configuration hash covers the plant file's path only through the file's hash; it is kept.
    return comparable(_as_dict(evidence), across_resume=True)


def _as_dict(evidence: Any) -> dict[str, Any]:
    if isinstance(evidence, (str, Path)):
        path = Path(evidence)
        path = path / "evidence.json" if path.is_dir() else path
        return json.loads(path.read_text(encoding="utf-8"))
    if hasattr(evidence, "model_dump"):
        return evidence.model_dump(mode="json")
    return dict(evidence)


def evidence_differences(a: Any, b: Any, limit: int = 5) -> list[str]:
    """Dotted paths where two evidence records differ after :func:`comparable_evidence` (empty: equal)."""
    return differences(comparable_evidence(a), comparable_evidence(b), limit=limit)
