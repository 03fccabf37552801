"""A model file's first load, in a child process: its fate is never the caller's.

Loading a model executes its top level with the user's privileges. Python can catch ``sys.exit``
and exceptions there, but not ``os._exit(0)`` (the process ends with status 0: a CI job reads
success), a crash of the interpreter (a segfault in an extension) or a signal. So a model *file*
is first executed in a child process (:mod:`._load_probe_child`, standard library only), which
reports what it defines (``MODEL_METADATA``'s name and channels) or how its top level failed; only
a file whose top level finished is then loaded in this process. The verdict is kept per file
content, so a file is probed once per process however often it is loaded. An FMU's binary is
probed the same way: loaded and evaluated once at its start values in the child
(:func:`autoctl.plant.fmu.probe_fmu_binary`) before this process loads it.

Cost: one Python start plus the model's own imports (NumPy for most models), about 0.1-0.5 s
once per model file (docs/benchmarks.md, "Model load in a child process").
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

from ..errors import PlantContractError

#: How long executing a model file (or an FMU's first load) may take (s). Building MODEL_METADATA and
#: defining functions is instantaneous; anything slower is a model that does work (or waits) at import time.
MODEL_LOAD_TIMEOUT_S = 60.0

_CHILD = Path(__file__).with_name("_load_probe_child.py")
_verified: dict[tuple[str, str], dict] = {}  # (path, sha256 of the text) -> the child's report


def probe_model_file(path: Path, timeout_s: float) -> dict:
    """Execute ``path``'s top level in a child process; its report, or a :class:`PlantContractError`.

    Raises:
        PlantContractError: the top level raised, exited, hung past ``timeout_s``, or ended the
            process (``os._exit``, a crash, a signal); the message says which, with the child's
            last output.
    """
    key = (str(path), hashlib.sha256(path.read_bytes()).hexdigest())
    if key in _verified:
        return _verified[key]
    read_fd, write_fd = os.pipe()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}  # the same imports as here
    try:
        child = subprocess.Popen([sys.executable, str(_CHILD), str(path), str(write_fd)], pass_fds=(write_fd,),
                                 stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                 env=env, start_new_session=True)
    except OSError as exc:
        os.close(read_fd)
        os.close(write_fd)
        raise PlantContractError("source", f"cannot start a process to load {path.name}: {exc}.") from None
    os.close(write_fd)
    try:
        output, _ = child.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(child.pid, signal.SIGKILL)
        child.communicate()
        os.close(read_fd)
        raise PlantContractError("source", f"importing {path.name} did not finish within {timeout_s:g} s.",
                                 "remove work or waiting from the model's top level.") from None
    with os.fdopen(read_fd, "r", encoding="utf-8") as channel:
        text = channel.read()
    tail = output.decode("utf-8", "replace").strip()[-600:]
    seen = f" Its last output: {tail}" if tail else ""
    try:
        report = json.loads(text) if text else None
    except ValueError:
        report = None
    fmu = path.suffix.lower() == ".fmu"
    if not isinstance(report, dict):
        raise PlantContractError("source", _death(path.name, child.returncode, fmu) + seen,
                                 _FMU_FIX if fmu else
                                 "a model file must only define MODEL_METADATA and its functions at import: remove "
                                 "the call that ends the process (os._exit, a crashing extension, a signal).")
    if not report.get("ok"):
        raise PlantContractError("source", _failure(path.name, report, fmu) + seen,
                                 _FMU_FIX if fmu else _FIXES.get(report.get("kind")))
    _verified[key] = report
    return report


_FMU_FIX = ("export the FMU again (an FMI 2.0 model-exchange FMU with a binary for this platform), and check it "
            "with FMPy: python -m fmpy.gui, or fmpy.simulate_fmu(path, fmi_type='ModelExchange').")


def _death(filename: str, returncode: int, fmu: bool = False) -> str:
    doing, until = ("loading and evaluating the binary of", "it answered") if fmu else ("importing", "its top level finished")
    if returncode < 0:
        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = f"signal {-returncode}"
        return f"{doing} {filename} killed the Python process ({name}) before {until}."
    return (f"{doing} {filename} ended the Python process with status {returncode} before {until} "
            "(os._exit, or a crash of the interpreter); autoctl never reads that as success.")


_FIXES = {"exit": "a model file must not exit at import: remove the call.",
          "interrupt": None, "error": "fix the model file's top level (run it with python to see the traceback)."}


def _failure(filename: str, report: dict, fmu: bool = False) -> str:
    kind = report.get("kind")
    if fmu:
        return f"loading the binary of {filename} failed: {report.get('type')}: {report.get('message')}"
    if kind == "exit":
        return f"importing {filename} called sys.exit({report.get('code')})."
    if kind == "interrupt":
        return f"importing {filename} was interrupted (KeyboardInterrupt)."
    return f"importing {filename} failed: {report.get('type')}: {report.get('message')}"
