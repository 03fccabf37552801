"""What a design reports while it runs: stages, generation requests, evaluations, notices.

:func:`autoctl.design` calls a :class:`ProgressSink` (``progress=``); every method is a no-op
here, so a sink overrides only what it shows. The CLI's sinks (a live ``rich`` display on a
terminal, plain lines otherwise) are in :mod:`autoctl.cli_progress`. A plain callable
``f(record, total)`` is still accepted and is called after every evaluation.
"""

from __future__ import annotations

from typing import Any, Callable

STAGES = ("load", "generate", "probes", "scenario", "tuning", "replay", "report")
"""The stages a person sees, in order (``probes`` run inside the generated pairing task)."""


class ProgressSink:
    """Receives a design's progress; subclass and override what you want to show."""

    def stage_started(self, name: str, detail: str = "") -> None:
        """A stage from :data:`STAGES` begins."""

    def stage_finished(self, name: str, wall_time_s: float, detail: str = "") -> None:
        """A stage ended after ``wall_time_s`` seconds."""

    def generation_request(self, task: str, attempt: int) -> None:
        """The backend is asked for ``task``; ``attempt`` is 1-based, 0 for a cache replay."""

    def evaluation(self, record: Any, total: int) -> None:
        """One tuning evaluation finished (``record.index`` is 0-based, as in the JSON)."""

    def notice(self, text: str) -> None:
        """Something a person should know (a repaired log, a moved-aside run)."""

    def __call__(self, record: Any, total: int) -> None:
        """A sink is also the plain ``f(record, total)`` callback ``progress=`` accepts."""
        self.evaluation(record, total)


class _CallableSink(ProgressSink):
    def __init__(self, callback: Callable[[Any, int], None]) -> None:
        self.callback = callback

    def evaluation(self, record: Any, total: int) -> None:
        self.callback(record, total)


def as_sink(progress: ProgressSink | Callable | None) -> ProgressSink:
    """The sink for ``design(progress=...)``: a sink as is, a callable wrapped, None silent."""
    if progress is None:
        return ProgressSink()
    if isinstance(progress, ProgressSink):
        return progress
    if callable(progress):
        return _CallableSink(progress)
    from .errors import UserInputError

    raise UserInputError("progress", f"must be a ProgressSink or a callable f(record, total), got {progress!r}.")
