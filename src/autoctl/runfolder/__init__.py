"""The run folder: one design's outputs, guarded so that what it holds is never a lie.

* :mod:`~autoctl.runfolder.folder` checks an ``--out`` path before anything is spent, refuses a
  folder that holds a run with another configuration, and removes temporaries a killed run left;
* :mod:`~autoctl.runfolder.lock` holds an exclusive lock on the folder for the whole run;
* :mod:`~autoctl.runfolder.log` is the evaluation log ``evaluations.jsonl``, one checksummed
  record per line, chained to the previous one and to the run's configuration.
"""

from __future__ import annotations

from .folder import RUN_FILES, check_out_dir, clean_temporaries, configuration_differences, move_previous_run
from .lock import RunFolderLock
from .log import EvaluationLog, LogReadout

__all__ = [
    "RUN_FILES",
    "EvaluationLog",
    "LogReadout",
    "RunFolderLock",
    "check_out_dir",
    "clean_temporaries",
    "configuration_differences",
    "move_previous_run",
]
