"""The run-folder lock: a second holder is refused at once, with the first holder named."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import pytest

from autoctl.errors import RunFolderError, UserInputError
from autoctl.runfolder import RunFolderLock


def hold_in_child(folder, seconds: float = 30.0) -> subprocess.Popen:
    code = textwrap.dedent(f"""
        import sys, time
        from autoctl.runfolder import RunFolderLock
        with RunFolderLock({str(folder)!r}):
            print("held", flush=True)
            time.sleep({seconds})
    """)
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "held"
    return child


def test_a_folder_held_by_another_process_is_refused_naming_it(tmp_path):
    child = hold_in_child(tmp_path)
    try:
        started = time.perf_counter()
        with pytest.raises(RunFolderError) as info:
            RunFolderLock(tmp_path).acquire()
        # Refused at once (the lock's timeout is 0), not after waiting: a bound no loaded machine reaches.
        assert time.perf_counter() - started < 30.0
        message = str(info.value)
        assert f"pid {child.pid}" in message and "started 20" in message and "--out" in message
        assert isinstance(info.value, UserInputError)  # exit code 2 in the CLI
    finally:
        child.kill()
        child.wait()
    # The kernel dropped the killed holder's lock: the folder is usable again at once.
    with RunFolderLock(tmp_path) as lock:
        assert lock.holder()["pid"] != child.pid


def test_release_removes_the_holder_record(tmp_path):
    with RunFolderLock(tmp_path) as lock:
        assert (tmp_path / ".autoctl.lock.holder.json").is_file() and lock.holder()["purpose"] == "design"
    assert not (tmp_path / ".autoctl.lock.holder.json").exists()
