"""The CLI's progress sinks: plain lines off a terminal, a live rich display on one."""

from __future__ import annotations

import io
from types import SimpleNamespace

from autoctl.cli_progress import LiveProgress, PlainProgress, make_progress


def rec(index, failed=False):
    return SimpleNamespace(index=index, incumbent=1e-3 / (index + 1), phase="bo", failed=failed)


def test_plain_progress_writes_whole_lines_every_nth_evaluation():
    stream = io.StringIO()
    sink = PlainProgress(stream)
    sink.stage_started("tuning", "55 evaluations")
    for i in range(55):
        sink.evaluation(rec(i, failed=i == 9), 55)
    sink.notice("the last line was cut off")
    text = stream.getvalue()
    assert "\r" not in text and text.endswith("\n")
    evals = [line for line in text.splitlines() if "tuning eval" in line]
    # the first, every 5th (a tenth of 55), and the last; numbered from 1
    assert [int(line.split("eval ")[1].split("/")[0]) for line in evals] == [1, 5, 10, 15, 20, 25, 30, 35, 40, 45, 50, 55]
    assert "eval 10/55" in evals[2] and "(failed)" in evals[2]
    assert "note: the last line was cut off" in text


def test_a_non_terminal_gets_plain_lines_and_a_terminal_the_live_display():
    assert isinstance(make_progress(io.StringIO()), PlainProgress)

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    live = make_progress(Terminal())
    try:
        assert isinstance(live, LiveProgress)
        live.stage_finished("generate", 1.25, "3 attempt(s)")
        live.evaluation(rec(0), 14)
    finally:
        live.close()
    shown = live.console.file.getvalue()
    assert "\x1b[" in shown and "done" in shown and "generate in" in shown and "1/14" in shown  # redrawn in place


def test_a_closed_live_display_leaves_no_thread_and_still_prints():
    """The CLI closes it before the report, whose figures fork only where no other thread runs."""
    import threading

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    before = threading.active_count()
    live = make_progress(Terminal())
    assert threading.active_count() == before + 1  # rich's refresh thread
    live.stage_started("report", "out/report")
    live.close()
    assert threading.active_count() == before
    live.stage_finished("report", 0.9)
    live.close()  # the CLI closes it again at the end
    shown = live.console.file.getvalue()
    assert "report in" in shown and shown.index("report in") > shown.index("report (out/report)")


def test_a_long_backend_request_is_not_silent():
    import time

    stream = io.StringIO()
    sink = PlainProgress(stream, heartbeat_s=0.05)
    sink.generation_request("pairing", 1)
    time.sleep(0.3)
    sink.stage_finished("generate", 0.3)  # the answer came: the heartbeat stops
    time.sleep(0.15)
    lines = stream.getvalue().splitlines()
    beats = [line for line in lines if "waiting for the backend" in line]
    assert len(beats) >= 2 and "pairing (probes the plant): attempt 1: waiting for the backend" in beats[0]
    assert "generate: done" in lines[-1]  # nothing after the stage ended
    sink.close()
