"""A confined process: bounded, cleaned output tails; exit statuses in words; the environment it gets."""

from __future__ import annotations

import os
import subprocess
import sys
import time

from autoctl.generation.confined_process import Tail, child_environment, describe_status, tail_chars, wait_until


def test_a_tail_keeps_the_last_bytes_counts_the_rest_and_cleans_escapes():
    tail = Tail(8)
    tail.add(b"0123456789")
    tail.add(b"\x1b]52;c;evil\x07ab")
    text = tail.text()
    assert text.startswith("[... ") and "bytes truncated" in text and "\x1b" not in text and "\x07" not in text
    assert tail.dropped == len(b"0123456789\x1b]52;c;evil\x07ab") - 8


def test_exit_statuses_in_words():
    assert describe_status(None) == "unknown status"
    assert describe_status(-9) == "killed by SIGKILL"
    assert describe_status(3) == "exit status 3"
    assert tail_chars("abcdef", 3) == "[... truncated ...]\ndef" and tail_chars("abc", 3) == "abc"


def test_the_environment_holds_no_secret_and_one_thread_per_blas(monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", "sk-should-not-pass")
    env = child_environment("/tmp")
    assert "OPENAI_API_KEY" not in env and env["HOME"] == env["TMPDIR"] == "/tmp"
    assert env["OMP_NUM_THREADS"] == env["OPENBLAS_NUM_THREADS"] == "1"


def test_wait_until_leaves_the_child_unreaped_and_times_out():
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        assert wait_until(sleeper, time.monotonic() + 0.05) is None
    finally:
        sleeper.kill()
    assert wait_until(sleeper, time.monotonic() + 10) == -9
    assert os.waitpid(sleeper.pid, 0)[0] == sleeper.pid  # still ours to reap: its pgid could not be reused
