"""The CLI's progress display: live (``rich``) on a terminal, plain lines in a pipe or a CI log.

A live display redraws one area in place; in a log that would pile up as carriage returns on one
line, so when stderr is not a terminal every stage start and end, every generation request, every
notice and every ``N``-th evaluation is one line of its own (no carriage return, no escape codes).
"""

from __future__ import annotations

import logging
import sys
import threading
import time
from typing import IO, Any

from .progress import ProgressSink
from .text_safety import clean_text, rich_text


def _evaluation_text(record: Any, total: int) -> str:
    fail = " (failed)" if record.failed else ""
    # 1-based for people: evaluation #1 is the first; the JSON keeps index 0.
    return f"eval {record.index + 1}/{total}  best J {record.incumbent:.4e}  {record.phase}{fail}"


def _request_text(task: str, attempt: int) -> str:
    probes = " (probes the plant)" if task == "pairing" else ""
    return f"{task}{probes}: cached module, re-validating" if attempt == 0 else f"{task}{probes}: attempt {attempt}"


class PlainProgress(ProgressSink):
    """One line per event on ``stream``; evaluations every ``every`` (default a tenth of the run).

    While the backend is asked (an LLM request can take minutes), a line every ``heartbeat_s``
    says it is still waiting, so a log never goes silent.
    """

    def __init__(self, stream: IO[str] | None = None, every: int | None = None, heartbeat_s: float = 15.0) -> None:
        self.stream = stream or sys.stderr
        self.every = every
        self.heartbeat_s = heartbeat_s
        self.t0 = time.perf_counter()
        self._lock = threading.Lock()
        self._waiting: threading.Event | None = None

    def _line(self, text: str, *, from_heartbeat: bool = False) -> None:
        if not from_heartbeat:
            self._stop_heartbeat()
        with self._lock:
            # Notices and details may carry a provider's or a module's text: one cleaned line.
            self.stream.write(f"[{time.perf_counter() - self.t0:7.1f} s] {clean_text(text)}\n")
            self.stream.flush()

    def _stop_heartbeat(self) -> None:
        if self._waiting is not None:
            self._waiting.set()
            self._waiting = None

    def _heartbeat(self, what: str) -> None:
        stop = threading.Event()
        self._waiting = stop
        started = time.perf_counter()

        def beat() -> None:
            while not stop.wait(self.heartbeat_s):
                self._line(f"generate {what}: waiting for the backend, {time.perf_counter() - started:.0f} s",
                           from_heartbeat=True)

        threading.Thread(target=beat, name="autoctl-progress-heartbeat", daemon=True).start()

    def stage_started(self, name: str, detail: str = "") -> None:
        self._line(f"{name}: started" + (f" ({detail})" if detail else ""))

    def stage_finished(self, name: str, wall_time_s: float, detail: str = "") -> None:
        self._line(f"{name}: done in {wall_time_s:.1f} s" + (f" ({detail})" if detail else ""))

    def generation_request(self, task: str, attempt: int) -> None:
        self._line("generate " + _request_text(task, attempt))
        self._heartbeat(_request_text(task, attempt))

    def evaluation(self, record: Any, total: int) -> None:
        every = self.every or max(1, total // 10)
        done = record.index + 1
        if done % every == 0 or done == total or record.index == 0:
            self._line("tuning " + _evaluation_text(record, total))

    def notice(self, text: str) -> None:
        self._line(f"note: {text}")

    def close(self) -> None:
        self._stop_heartbeat()


class LiveProgress(ProgressSink):
    """A ``rich`` live display on a terminal: finished stages scroll above one live status line."""

    def __init__(self, stream: IO[str] | None = None) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

        self.console = Console(file=stream or sys.stderr)
        self.progress = Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                 TimeElapsedColumn(), console=self.console, transient=True)
        self.task = None
        self.total: int | None = None
        self.progress.start()

    def _status(self, text: str, total: int | None = None) -> None:
        if self.task is not None:
            self.progress.remove_task(self.task)
        self.task, self.total = self.progress.add_task(rich_text(text), total=total), total

    def stage_started(self, name: str, detail: str = "") -> None:
        self._status(name + (f" ({detail})" if detail else ""))

    def stage_finished(self, name: str, wall_time_s: float, detail: str = "") -> None:
        self.console.print(f"[green]done[/green] {rich_text(name)} in {wall_time_s:.1f} s"
                           + (f"  {rich_text(detail)}" if detail else ""))

    def generation_request(self, task: str, attempt: int) -> None:
        self._status("generate " + _request_text(task, attempt))

    def evaluation(self, record: Any, total: int) -> None:
        if self.total != total:
            self._status("tuning", total=total)
        self.progress.update(self.task, completed=record.index + 1,
                             description="tuning " + _evaluation_text(record, total).split("  ", 1)[1])

    def notice(self, text: str) -> None:
        self.console.print(f"[yellow]note:[/yellow] {rich_text(text)}")

    def close(self) -> None:
        refresher = getattr(self.progress.live, "_refresh_thread", None)  # rich's; its stop() does not join it
        self.progress.stop()
        if refresher is not None:
            # Gone before the report draws its figures, which fork only where no other thread runs
            # (autoctl.report.forked).
            refresher.join(timeout=1.0)


def make_progress(stream: IO[str] | None = None) -> PlainProgress | LiveProgress:
    """Live on a terminal, plain lines otherwise."""
    stream = stream or sys.stderr
    isatty = getattr(stream, "isatty", None)
    return LiveProgress(stream) if callable(isatty) and isatty() else PlainProgress(stream)


class NoticeHandler(logging.Handler):
    """Routes autoctl's warnings (backend retries, ...) to the progress display as notices."""

    def __init__(self, sink: ProgressSink) -> None:
        super().__init__(level=logging.WARNING)
        self.sink = sink

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.sink.notice(record.getMessage())
        except Exception:  # noqa: BLE001 - a display problem must not end a design
            self.handleError(record)
