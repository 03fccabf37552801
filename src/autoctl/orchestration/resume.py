"""The tuner's round records in the run folder: ``tuner_steps.jsonl``, beside ``evaluations.jsonl``.

Each BO round's :class:`~autoctl.tuning.steps.TunerStep` (fitted hyperparameters and proposal, hashed)
is appended as the round ends, in the same checksummed, chained format as the evaluation log
(:class:`~autoctl.runfolder.EvaluationLog`, with a header naming the run's configuration). On resume
the verified rounds are handed to the tuner, which takes most of them from the file and recomputes a
logarithmic sample (:func:`~autoctl.tuning.steps.rounds_to_verify`), so a resume does not redo every
round. A damaged or foreign file only costs speed: the rounds it cannot vouch for are recomputed,
exactly as before this file existed.
"""

from __future__ import annotations

from pathlib import Path

from ..progress import ProgressSink
from ..runfolder import EvaluationLog

STEPS_FILE = "tuner_steps.jsonl"


def step_log(out_dir: Path) -> EvaluationLog:
    from ..tuning.steps import TunerStep

    return EvaluationLog(Path(out_dir) / STEPS_FILE, record_type=TunerStep)


def recorded_steps(out_dir: Path, configuration_sha256: str, history: list, sink: ProgressSink) -> tuple[list, EvaluationLog]:
    """The verified rounds of an interrupted run (none without a history), and the log to append new ones to.

    The file is rewritten to exactly those rounds, so appends continue its chain.
    """
    log = step_log(out_dir)
    steps: list = []
    if history:
        readout = log.inspect()
        if readout.configuration_sha256 == configuration_sha256:
            steps = list(readout.records)
            if readout.damaged:
                sink.notice(f"{STEPS_FILE}: {len(steps)} recorded BO round(s) verified; the later ones are "
                            "recomputed.")
    log.start(configuration_sha256, steps)
    return steps, log
