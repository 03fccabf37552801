"""run_split: the child's tasks in a forked process where that is safe, and every task run whatever the child does."""

from __future__ import annotations

import os
import threading

import pytest

from autoctl.report import forked

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="POSIX only")


@pytest.fixture
def forking(monkeypatch):
    """Fork even here (a test runner may have threads of its own; these tasks touch none of their locks)."""
    monkeypatch.setattr(forked, "fork_is_safe", lambda: True)


def test_child_tasks_run_in_another_process_and_their_results_come_back(forking, tmp_path):
    parent = os.getpid()

    def where(name):
        def task():
            (tmp_path / name).write_text(str(os.getpid()))
            return str(tmp_path / name)
        return task

    results = forked.run_split({"c1": where("c1"), "c2": where("c2")}, {"p": where("p")})
    assert results == {name: str(tmp_path / name) for name in ("c1", "c2", "p")}
    assert int((tmp_path / "p").read_text()) == parent
    child = int((tmp_path / "c1").read_text())
    assert child != parent and int((tmp_path / "c2").read_text()) == child


def test_a_failing_child_task_is_run_again_in_the_parent(forking):
    parent = os.getpid()

    def only_here():
        if os.getpid() != parent:
            raise RuntimeError("fails in the child")
        return "parent"

    assert forked.run_split({"x": only_here, "y": lambda: 1}, {}) == {"x": "parent", "y": 1}


def test_a_child_past_its_deadline_is_killed_and_its_tasks_run_here(forking):
    parent = os.getpid()

    def slow_in_child():
        if os.getpid() != parent:
            threading.Event().wait(30)
        return os.getpid()

    assert forked.run_split({"x": slow_in_child}, {}, deadline_s=0.5) == {"x": parent}


def test_a_parent_task_error_propagates_after_the_child_is_reaped(forking, monkeypatch):
    children = []
    real_fork = os.fork

    def fork():
        pid = real_fork()
        if pid:
            children.append(pid)
        return pid

    monkeypatch.setattr(os, "fork", fork)

    def boom():
        raise ValueError("parent task")

    with pytest.raises(ValueError, match="parent task"):
        forked.run_split({"x": lambda: 1}, {"y": boom})
    assert len(children) == 1
    with pytest.raises(ChildProcessError):
        os.waitpid(children[0], os.WNOHANG)  # reaped: no zombie left behind


def test_no_fork_with_another_thread_alive():
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    try:
        assert not forked.fork_is_safe()
        assert forked.run_split({"x": os.getpid}, {}) == {"x": os.getpid()}  # ran here
    finally:
        stop.set()
        thread.join()
