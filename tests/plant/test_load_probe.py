"""A model file's first load runs in a child process: a top level that ends the process is a named error."""

from __future__ import annotations

import subprocess
import sys

import pytest

from autoctl.errors import PlantContractError
from autoctl.plant import load_plant
from autoctl.plant import load_probe
from support.plants import GAS_PREHEATER

METADATA = "MODEL_METADATA = {}\n"


@pytest.mark.parametrize("top_level, message", [
    ("import os\nos._exit(0)\n", r"ended the Python process with status 0 .*never reads that as success"),
    ("import os\nos._exit(7)\n", "ended the Python process with status 7"),
    ("import os, signal\nos.kill(os.getpid(), signal.SIGKILL)\n", r"killed the Python process \(SIGKILL\)"),
    ("import ctypes\nctypes.string_at(0)\n", r"killed the Python process \(SIGSEGV\)"),
])
def test_a_model_that_ends_the_process_at_import_is_a_named_error(tmp_path, top_level, message):
    path = tmp_path / "ends.py"
    path.write_text("print('loading the model')\n" + top_level + METADATA)
    with pytest.raises(PlantContractError, match=message) as caught:
        load_plant(path)
    assert caught.value.field == "source" and "ends.py" in str(caught.value)
    assert "loading the model" in str(caught.value)  # the child's last output


def test_the_child_reports_what_the_file_defines_and_runs_once_per_content(tmp_path, monkeypatch):
    report = load_probe.probe_model_file(GAS_PREHEATER.resolve(), 60.0)
    assert report["metadata"]["cvs"] == ["P", "T"] and report["metadata"]["mvs"] == ["m_out", "Q"]
    started = []
    monkeypatch.setattr(load_probe.subprocess, "Popen", lambda *a, **k: started.append(a) or 1 / 0)
    load_plant(GAS_PREHEATER)  # the same text: no second child
    assert not started


def test_the_child_does_not_see_autoctls_plant_modules_as_top_level_modules(tmp_path):
    path = tmp_path / "imports.py"
    path.write_text("import importlib.util\nassert importlib.util.find_spec('channels') is None\n" + METADATA)
    load_probe.probe_model_file(path, 60.0)  # raises if the child's path shadowed the model's imports


def test_cli_exits_non_zero_naming_a_model_that_calls_os_exit_0(tmp_path):
    path = tmp_path / "exits.py"
    path.write_text("import os\nos._exit(0)\n")
    done = subprocess.run([sys.executable, "-m", "autoctl.cli", "design", str(path), "--out", str(tmp_path / "out"),
                           "--quiet"], capture_output=True, text=True, timeout=3600)  # a hang guard only
    assert done.returncode == 2, done.stderr
    assert "ended the Python process with status 0" in done.stderr and "Traceback" not in done.stderr
