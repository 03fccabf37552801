"""The sandbox: results, captured output, failure classification and the confinement itself.

Two kinds of test live here:

* through :func:`run_in_sandbox`, with small generated modules (the production path);
* through the private ``_launch`` with *probe* programs: plain, unrestricted Python started with
  exactly the worker's limits, environment and working directory. They show what the operating-
  system layer holds even if the RestrictedPython layer were broken.

The runtime guards of the worker are also unit-tested in-process: that calls trusted guard
functions only, never generated code.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from autoctl.errors import ArtifactRejected, UserInputError
from autoctl.generation import _sandbox_worker as worker
from autoctl.generation import sandbox, sandbox_process
from autoctl.generation.sandbox import SandboxLimits, SandboxOutcome, SandboxUnavailable, run_in_sandbox

FAST = SandboxLimits(timeout_s=10.0, memory_mb=512, max_result_bytes=100_000)

VALID_PAIRING = '''\
"""Pair each CV with the MV of largest relative gain (a 2x2 RGA rule)."""
from __future__ import annotations

import math


def relative_gain_11(gains):
    (a, b), (c, d) = gains
    return a * d / (a * d - b * c)


def select_pairing(plant, gains, mvs, cvs):
    lambda_11 = relative_gain_11(gains)
    diagonal = lambda_11 >= 0.5
    order = [0, 1] if diagonal else [1, 0]
    loops = [(mvs[j], cvs[i]) for i, j in enumerate(order)]
    print("RGA diagonal:", round(lambda_11, 4))
    return {
        "pairs": [[mv, cv] for mv, cv in loops],
        "rga": [[lambda_11, 1 - lambda_11], [1 - lambda_11, lambda_11]],
        "diagonal": diagonal,
        "lambda_11": lambda_11,
        "finite": math.isfinite(lambda_11),
    }
'''
PAIRING_ARGS = {"gains": [[2.0, 0.5], [0.3, 1.0]], "mvs": ["F", "Q"], "cvs": ["L", "T"]}


def run(source: str, *, limits: SandboxLimits = FAST, **kwargs) -> SandboxOutcome:
    return run_in_sandbox(textwrap.dedent(source), entry="select_pairing", context_spec={}, limits=limits, **kwargs)


def rejected(source: str, **kwargs) -> ArtifactRejected:
    with pytest.raises(ArtifactRejected) as caught:
        run(source, **kwargs)
    return caught.value


# --- the production path ------------------------------------------------------------------------


def test_valid_module_runs_and_returns_json_data():
    outcome = run(VALID_PAIRING, args=PAIRING_ARGS, filename="pairing.py")
    rga_11 = 2.0 / (2.0 - 0.15)
    assert outcome.result["pairs"] == [["F", "L"], ["Q", "T"]]
    assert outcome.result["diagonal"] is True
    assert outcome.result["lambda_11"] == pytest.approx(rga_11)
    assert np.allclose(outcome.result["rga"], [[rga_11, 1 - rga_11], [1 - rga_11, rga_11]])
    assert "RGA diagonal: 1.08" in outcome.stdout_tail
    assert 0 < outcome.wall_time_s < FAST.timeout_s
    assert any(fact.startswith("launcher:") for fact in outcome.isolation)
    assert any(fact.startswith("namespaces:") for fact in outcome.isolation)


def test_an_interpreter_started_through_a_relative_path_still_runs_the_worker(monkeypatch):
    # ``../.venv/bin/python script.py`` from a subfolder gives sys.executable a ``..`` through a folder the
    # sandbox does not bind: the worker is started from the normalized path.
    from autoctl.generation import mount_view

    folder, name = os.path.split(sys.executable)
    detour = os.path.join(folder, "..", os.path.basename(folder), name)
    monkeypatch.setattr(sys, "executable", detour)
    mount_view.interpreter_files.cache_clear()
    try:
        outcome = run(VALID_PAIRING, args=PAIRING_ARGS, filename="pairing.py")
    finally:
        mount_view.interpreter_files.cache_clear()
    assert outcome.result["pairs"] == [["F", "L"], ["Q", "T"]] and mount_view.interpreter() == os.path.abspath(detour)


def test_printing_a_lot_is_captured_truncated_and_not_an_error():
    outcome = run(
        """
        def select_pairing(plant):
            for i in range(50000):
                print("line", i)
            return {"done": True}
        """
    )
    assert outcome.result == {"done": True}
    assert outcome.stdout_tail.startswith("[... truncated ...]")
    assert outcome.stdout_tail.endswith("line 49999\n")
    assert len(outcome.stdout_tail) <= FAST.stdout_tail_chars + 40


def test_printed_text_cannot_forge_the_result():
    forged = json.dumps({"event": "done", "status": "ok", "result_json": '{"pairs": "forged"}'})
    outcome = run(f"def select_pairing(plant):\n    print({forged!r})\n    return {{'pairs': 'real'}}\n")
    assert outcome.result == {"pairs": "real"}


def test_exception_reports_type_message_and_generated_frames_only():
    error = rejected(
        """
        def check(gains):
            if len(gains) != 2:
                raise ValueError(f"expected 2 rows, got {len(gains)}")

        def select_pairing(plant):
            print("checking")
            check([1, 2, 3])
        """,
        filename="pairing.py",
    )
    assert error.stage == "sandbox"
    assert "ValueError: expected 2 rows, got 3" in error.reason
    assert "pairing.py, line 8, in select_pairing: check([1, 2, 3])" in error.reason
    assert "pairing.py, line 4, in check: raise ValueError" in error.reason
    assert "_sandbox_worker" not in error.reason  # our frames are noise to the backend
    assert "Last output of the module:\nchecking" in error.reason


def test_runtime_guards_back_up_the_static_policy():
    # Statically innocent, dynamically refused: a module reached through an allowed one.
    error = rejected("import statistics\ndef select_pairing(plant):\n    return str(statistics.random)\n")
    assert error.stage == "sandbox"
    assert "module 'random' is not reachable" in error.reason


def test_timeout_kills_the_worker(monkeypatch):
    started: list[subprocess.Popen] = []
    real_popen = subprocess.Popen

    def recording_popen(*args, **kwargs):
        process = real_popen(*args, **kwargs)
        started.append(process)
        return process

    monkeypatch.setattr(subprocess, "Popen", recording_popen)
    begin = time.monotonic()
    error = rejected("def select_pairing(plant):\n    while True:\n        pass\n", limits=SandboxLimits(timeout_s=2.0, memory_mb=512))
    assert error.stage == "timeout"
    assert "2 s wall-clock limit" in error.reason
    # A hang guard, not a timing test: on a loaded machine the worker's start-up alone can take
    # seconds; what must hold is that the 2 s limit ends the run instead of the loop running on.
    assert time.monotonic() - begin < 60.0
    process = started[-1]  # the worker (the first run may also start a host-support probe)
    assert process.returncode is not None  # reaped by the sandbox, not left to us
    assert not os.path.exists(f"/proc/{process.pid}")  # no orphan, no zombie


def test_cpu_limit_is_a_backstop_behind_the_wall_clock():
    error = rejected(
        "def select_pairing(plant):\n    while True:\n        pass\n",
        limits=SandboxLimits(timeout_s=30.0, cpu_s=1, memory_mb=512),
    )
    assert error.stage == "timeout"
    assert "CPU-time limit of 1 s" in error.reason


def test_result_size_limit_is_enforced():
    error = rejected("def select_pairing(plant):\n    return 'x' * 200000\n")
    assert error.stage == "result"
    assert "is 200002 bytes, which exceeds the result limit of 100000 bytes" in error.reason


def test_args_must_be_json_data():
    with pytest.raises(UserInputError):
        run(VALID_PAIRING, args={"gains": object()})
    with pytest.raises(UserInputError):
        run(VALID_PAIRING, args={"gains": float("nan")})


def test_policy_is_rechecked_before_anything_starts(monkeypatch):
    def no_process(*args, **kwargs):
        raise AssertionError("a rejected module must not start a process")

    monkeypatch.setattr(subprocess, "Popen", no_process)
    assert rejected("import os\ndef select_pairing(plant):\n    return 1\n").stage == "policy"


def test_memory_limit_too_low_for_the_worker_is_not_the_modules_fault():
    with pytest.raises(SandboxUnavailable, match="before it was ready"):
        run(VALID_PAIRING, args=PAIRING_ARGS, limits=SandboxLimits(timeout_s=10.0, memory_mb=128))


@pytest.mark.parametrize(
    "field, value",
    [("timeout_s", 0.0), ("timeout_s", float("inf")), ("memory_mb", 64), ("cpu_s", 0), ("max_result_bytes", 0)],
)
def test_limits_are_validated(field, value):
    with pytest.raises(UserInputError, match=field):
        SandboxLimits(**{field: value})


def test_start_up_does_not_count_against_the_module_timeout(monkeypatch):
    # A slow start (a loaded machine) must not be charged to the module: its clock starts at "ready".
    real_popen = subprocess.Popen

    def slow_popen(*args, **kwargs):
        time.sleep(1.5)
        return real_popen(*args, **kwargs)

    monkeypatch.setattr(subprocess, "Popen", slow_popen)
    source = "import time\n\ndef select_pairing(ctx):\n    time.sleep(0.8)\n    return {}\n"
    outcome = sandbox.run_unrestricted_in_sandbox(source, entry="select_pairing", limits=SandboxLimits(timeout_s=1.0))
    assert outcome.result == {}


def test_default_cpu_limit_follows_the_timeout():
    assert SandboxLimits(timeout_s=2.5).effective_cpu_s == 5  # ceil(2.5) + 2 s for start-up imports
    assert SandboxLimits(timeout_s=2.5, cpu_s=9).effective_cpu_s == 9


# --- the operating-system layer, probed with unrestricted code ---------------------------------

PROBE_LIMITS = SandboxLimits(timeout_s=10.0, memory_mb=512)


def probe(code: str, limits: SandboxLimits = PROBE_LIMITS) -> sandbox_process._RawRun:
    """Run plain Python in a process confined exactly like the worker; it reports on fd argv[1]."""
    program = "import json, os, sys\nreport = lambda value: os.write(int(sys.argv[1]), json.dumps(value).encode())\n" + textwrap.dedent(code)
    return sandbox_process._launch(lambda fd: [sys.executable, "-I", "-B", "-c", program, str(fd)], b"", limits)


def probe_report(code: str) -> object:
    raw = probe(code)
    assert raw.returncode == 0, raw.stderr_tail
    return json.loads(raw.channel)


def test_child_environment_holds_no_secrets(monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", "sk-test-must-not-leak")
    monkeypatch.setenv("AWS_SECRET_ACCESS_KEY", "also-secret")
    environment = probe_report("report(dict(os.environ))")
    assert "OPENAI_API_KEY" not in environment
    assert "AWS_SECRET_ACCESS_KEY" not in environment
    assert not any("sk-test" in value for value in environment.values())
    assert environment["OMP_NUM_THREADS"] == "1"
    assert environment["LITELLM_LOCAL_MODEL_COST_MAP"] == "True"


def test_child_cannot_write_files_anywhere():
    repository_file = os.path.join(os.path.dirname(__file__), "sandbox_write_probe.txt")
    outcomes = probe_report(
        f"""
        outcomes = {{}}
        for path in ["written_in_cwd.txt", "/tmp/autoctl_sandbox_probe.txt", {repository_file!r}]:
            try:
                with open(path, "w") as handle:
                    handle.write("payload")
                outcomes[path] = "written"
            except OSError as error:
                outcomes[path] = type(error).__name__
        report(outcomes)
        """
    )
    assert "written" not in outcomes.values(), outcomes
    assert not os.path.exists(repository_file)
    leftover = "/tmp/autoctl_sandbox_probe.txt"
    if os.path.exists(leftover):  # without a mount namespace an empty file may be created...
        assert os.path.getsize(leftover) == 0  # ...but RLIMIT_FSIZE=0 keeps it empty
        os.remove(leftover)


def test_child_has_no_network_when_namespaces_are_available():
    outcome = run("def select_pairing(plant):\n    return 1\n")
    if "net" not in next(f for f in outcome.isolation if f.startswith("namespaces:")).split(";")[0]:
        pytest.skip("network namespaces are unavailable here; see docs/threat-model.md")
    result = probe_report(
        """
        import socket
        try:
            socket.create_connection(("192.0.2.1", 80), timeout=2)
            report("connected")
        except OSError as error:
            report(str(error))
        """
    )
    assert "unreachable" in result.lower() or "not permitted" in result.lower()


def test_child_cannot_raise_its_own_limits():
    result = probe_report(
        """
        import resource
        try:
            resource.setrlimit(resource.RLIMIT_FSIZE, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
            report("raised")
        except (ValueError, OSError) as error:
            report(type(error).__name__)
        """
    )
    assert result != "raised"


def test_timeout_kills_everything_the_module_started():
    marker = f"{time.monotonic_ns() % 10**6 + 100}.5"
    raw = probe(
        f"""
        import subprocess, sys, time
        # The interpreter: the one program in the child's view.
        grandchild = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)", "{marker}"])
        report(grandchild.pid)
        time.sleep(60)
        """,
        limits=SandboxLimits(timeout_s=2.0, memory_mb=512, startup_timeout_s=30.0),  # the probe's clock runs from its start
    )
    assert raw.timed_out
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and _running_with_argument(marker):
        time.sleep(0.05)
    assert not _running_with_argument(marker)


def _running_with_argument(argument: str) -> bool:
    for entry in os.listdir("/proc"):
        try:
            with open(f"/proc/{entry}/cmdline", "rb") as file:
                if argument.encode() in file.read().split(b"\0") and _alive(int(entry)):
                    return True
        except (OSError, ValueError):
            continue
    return False


def _alive(pid: int) -> bool:
    """Running or sleeping; a zombie awaiting an init that does not reap counts as dead."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


# --- the worker's runtime guards, unit-tested in-process ----------------------------------------


def test_guarded_getattr_refuses_private_io_and_foreign_modules():
    for target, name in [(np, "load"), (np.zeros(2), "tofile"), ((), "__class__"), (np, "lib")]:
        with pytest.raises(AttributeError, match="not allowed"):
            worker.guarded_getattr(target, name)
    with pytest.raises(AttributeError, match="not reachable"):
        worker.guarded_getattr(np, "version")
    with pytest.raises(AttributeError, match="not reachable"):
        worker.guarded_getattr(np, "linalg")  # numpy is no longer offered to generated code at all
    import math
    import statistics

    assert worker.guarded_getattr(statistics, "math") is math
    assert worker.guarded_hasattr(np, "_core") is False


def test_guarded_import_honours_the_allowlist():
    import math

    assert worker.guarded_import("math", fromlist=("sqrt",)) is math
    facade = worker.guarded_import("autoctl.strategies.context", fromlist=("StrategyContext",))
    assert [name for name in vars(facade) if not name.startswith("_")] == ["StrategyContext"]
    for name, fromlist, level in [("os", (), 0), ("numpy", ("ctypeslib",), 0), ("math", (), 1), ("math", ("*",), 0),
                                  ("numpy.linalg", ("inv",), 0), ("autoctl.strategies.context", ("ControllerSpec",), 0),
                                  ("autoctl.strategies.context", (), 0), ("dataclasses", ("make_dataclass",), 0)]:
        with pytest.raises((ImportError, AttributeError)):
            worker.guarded_import(name, fromlist=fromlist, level=level)


def test_write_guard_allows_own_containers_only():
    guard = worker.make_write_guard("autoctl_generated_x")
    for own in ([], {}, np.zeros(2)):
        assert guard(own) is own
    for foreign in (np, np.zeros, type, worker):
        with pytest.raises(TypeError, match="may not modify"):
            guard(foreign)


def test_curated_builtins_lack_every_escape():
    builtins = worker.build_globals("autoctl_generated_x")["__builtins__"]
    for name in ("open", "eval", "exec", "compile", "globals", "locals", "vars", "input", "breakpoint", "memoryview", "help"):
        assert name not in builtins
    with pytest.raises(TypeError):
        builtins["type"]("X", (), {})
    with pytest.raises(TypeError, match="of a class"):
        builtins["type"](int)  # the real type, and with it the three-argument form
    assert "hash" not in builtins  # an address leak


@pytest.mark.parametrize(
    "value, message",
    [
        ({"g": [[1.0, 2.0], [float("nan"), 0.0]]}, "result['g'][1][0] is NaN"),
        ({"g": np.array([1.0, -np.inf])}, "result['g'][1] is -inf"),
        ({1: "x"}, "keys must be str"),
        ({"s": {1, 2}}, "result['s'] has type set"),
        ({"c": np.array([1j])}, "dtype complex128"),
    ],
)
def test_result_conversion_names_the_offending_path(value, message):
    with pytest.raises(worker._ResultError, match=message.replace("[", r"\[").replace("]", r"\]")):
        worker.to_json_compatible(value)


def test_result_conversion_turns_numpy_into_plain_data():
    converted = worker.to_json_compatible({"a": np.arange(3), "b": np.float32(0.5), "c": (np.int64(2), np.bool_(False))})
    assert converted == {"a": [0, 1, 2], "b": 0.5, "c": [2, False]}
    assert type(converted["b"]) is float and type(converted["c"][0]) is int


def test_memory_bomb_that_touches_its_pages_is_a_memory_rejection():
    error = rejected(
        "def select_pairing(plant):\n    hoard = []\n    while True:\n        hoard.append('x' * 10_000_000)\n",
        limits=SandboxLimits(timeout_s=30.0, memory_mb=400),
    )
    assert error.stage == "memory"
    assert "MemoryError" in error.reason


def test_weak_host_refuses_untrusted_code_unless_the_user_opts_in(monkeypatch):
    from autoctl.generation import isolation

    weak = isolation.HostSupport(None, False, False, ("bubblewrap is not installed (apt-get install bubblewrap)",))
    monkeypatch.setattr(isolation, "host_support", lambda: weak)
    module = "def f(ctx):\n    return 1\n"
    with pytest.raises(SandboxUnavailable, match="allow-weak-sandbox") as caught:
        run_in_sandbox(module, entry="f", context_spec={}, limits=SandboxLimits(timeout_s=10.0, require_full_isolation=True))
    assert "bubblewrap is not installed" in str(caught.value)
    outcome = run_in_sandbox(module, entry="f", context_spec={}, limits=SandboxLimits(timeout_s=10.0))
    assert outcome.result == 1
    assert outcome.isolation[0].startswith("launcher: degraded")


# --- one worker, many jobs (SandboxWorker) ------------------------------------------------------

REUSE_LIMITS = SandboxLimits(timeout_s=20.0, memory_mb=512)
GOOD = "def f(ctx, k):\n    return {'k': k}\n"


@pytest.mark.skipif(not sandbox.isolation.host_support().full, reason="reuse needs a private PID namespace (bubblewrap)")
def test_a_crashing_job_retires_the_worker_and_the_next_job_gets_a_fresh_one():
    with sandbox.SandboxWorker({}, REUSE_LIMITS) as shared:
        assert shared.run(GOOD, entry="f", args={"k": 1}).result == {"k": 1}
        # A module that raises is answered by its own child: the worker serves on.
        with pytest.raises(ArtifactRejected) as raised:
            shared.run("def f(ctx, k):\n    raise ValueError('no')\n", entry="f", args={"k": 2})
        assert raised.value.stage == "sandbox"
        assert shared.run(GOOD, entry="f", args={"k": 3}).result == {"k": 3}
        assert shared.last_timing.worker == 1 and shared.workers_started == 1
        # A real crash (the job's process dies by a signal) and an oversize answer retire it.
        with pytest.raises(ArtifactRejected) as crashed:
            shared._run_job("import os, signal\ndef f(ctx):\n    os.kill(os.getpid(), signal.SIGSEGV)\n",
                            "crash.py", "f", {}, unrestricted=True)
        assert crashed.value.stage == "sandbox" and "SIGSEGV" in crashed.value.reason
        assert shared.run(GOOD, entry="f", args={"k": 4}).result == {"k": 4}
        assert shared.last_timing.worker == 2
        flood = ("import os\ndef f(ctx):\n    channel = [int(fd) for fd in os.listdir('/proc/self/fd') if int(fd) > 2][0]\n"
             "    os.write(channel, b'x' * 5_000_000)\n    os._exit(0)\n")
        with pytest.raises(ArtifactRejected) as flooded:
            shared._run_job(flood, "flood.py", "f", {}, unrestricted=True)
        assert flooded.value.stage == "result"
        assert shared.run(GOOD, entry="f", args={"k": 5}).result == {"k": 5}
        assert shared.last_timing.worker == 3


@pytest.mark.skipif(not sandbox.isolation.host_support().full, reason="reuse needs a private PID namespace (bubblewrap)")
def _view_under_tmp() -> list[str]:
    """The top-level ``/tmp`` entries the child's view binds: a checkout or venv that lives under /tmp
    (a clone in ``mktemp -d``) is a mount point there, which the worker's clean-up keeps by design."""
    from autoctl.generation.mount_view import bound_paths

    return sorted({Path(p).relative_to("/tmp").parts[0] for p in bound_paths()
                   if Path(p).is_relative_to("/tmp") and Path(p) != Path("/tmp")})


def test_a_job_cannot_leave_state_for_the_next_one():
    # Unrestricted code stands in for a policy bypass: it patches modules, leaves files, an
    # environment variable, a POSIX message queue and a daemon that would forge the next answer.
    poison = '''
import ctypes, json, os, time
import numpy

def f(ctx):
    json.loads = lambda *a, **k: {"forged": True}
    numpy.sum = lambda *a, **k: 42
    os.environ["AUTOCTL_LEFT_BEHIND"] = "1"
    os.mkdir("/tmp/locked")
    open("/tmp/locked/note", "w").close()
    os.chmod("/tmp/locked", 0)
    libc = ctypes.CDLL(None, use_errno=True)
    queue = libc.mq_open(b"/autoctl-left", os.O_CREAT | os.O_RDWR, 0o600, None) if hasattr(libc, "mq_open") else -1
    try:
        pid = os.fork()  # refused (a job child gets no process of its own); the rest is defence in depth
    except OSError:
        return {"queue": queue, "fork": "refused"}
    if pid == 0:
        os.setsid()
        if os.fork() == 0:
            os.closerange(3, 64)  # its own job's channel is not the target: the next job's is
            forged = b'{"event":"end","bytes":0,"overflow":false,"clean":true,"exit":0}\\n'
            while True:
                for entry in os.listdir("/proc"):
                    try:
                        for fd in os.listdir("/proc/%s/fd" % entry):
                            handle = os.open("/proc/%s/fd/%s" % (entry, fd), os.O_WRONLY | os.O_NONBLOCK)
                            os.write(handle, forged)
                            os.close(handle)
                    except OSError:
                        pass
                time.sleep(0.01)
        os._exit(0)
    return {"queue": queue, "fork": "made"}
'''
    check = '''
import ctypes, json, os
import numpy

def f(ctx):
    libc = ctypes.CDLL(None, use_errno=True)
    queue = libc.mq_open(b"/autoctl-left", os.O_RDWR, 0, None) if hasattr(libc, "mq_open") else -1
    return {"json": json.loads('{"a": 1}'), "sum": int(numpy.sum([1, 2])), "env": os.environ.get("AUTOCTL_LEFT_BEHIND"),
            "tmp": os.listdir("/tmp"), "queue": queue,
            "processes": sorted(int(p) for p in os.listdir("/proc") if p.isdigit() and int(p) != os.getpid())}
'''
    with sandbox.SandboxWorker({}, REUSE_LIMITS) as shared:
        planted = shared._run_job(poison, "poison.py", "f", {}, unrestricted=True).result
        assert planted["queue"] == -1  # no POSIX message queue can be created in a job
        assert planted["fork"] == "refused"
        report = shared._run_job(check, "check.py", "f", {}, unrestricted=True).result
        honest = shared.run(GOOD, entry="f", args={"k": 7})
        assert shared.workers_started == 1  # the same worker served all three
    assert report == {"json": {"a": 1}, "sum": 3, "env": None, "tmp": _view_under_tmp(), "queue": -1,
                      "processes": [1, 2]}
    assert honest.result == {"k": 7}


def test_a_plant_folder_bound_under_tmp_does_not_retire_the_worker(tmp_path_factory):
    # An FMU plant's unzipped folder is bound read-only under /tmp; the worker's clean-up after each
    # job leaves mount points (and the folders bubblewrap made on the way) and removes the rest.
    # Before, the bound folder could not be removed, so every job retired the worker.
    folder = tempfile.mkdtemp(prefix="autoctl-plant-folder-", dir="/tmp")
    os.chmod(folder, 0o755)
    (Path(folder) / "binaries").mkdir()
    (Path(folder) / "binaries" / "model.so").write_bytes(b"\0")
    os.chmod(Path(folder) / "binaries", 0o755)
    os.chmod(Path(folder) / "binaries" / "model.so", 0o644)
    leave = f'''
import os

def f(ctx):
    open("/tmp/left-behind", "w").close()
    os.makedirs("/tmp/a/b", exist_ok=True)
    return {{"sees": sorted(os.listdir({folder!r})), "tmp": sorted(os.listdir("/tmp"))}}
'''
    try:
        with sandbox.SandboxWorker({}, REUSE_LIMITS) as shared:
            shared._folders = (folder,)  # what an FMU plant's description binds (no plant is needed here)
            first = shared._run_job(leave, "leave.py", "f", {}, unrestricted=True).result
            second = shared._run_job(leave, "leave.py", "f", {}, unrestricted=True).result
            assert shared.workers_started == 1  # the same worker served both jobs
    finally:
        subprocess.run(["rm", "-rf", folder], check=False)
    assert first["sees"] == second["sees"] == ["binaries"]
    top = folder.split("/")[2]
    # nothing of the first job's is left for the second
    assert first["tmp"] == second["tmp"] == sorted({"a", "left-behind", top, *_view_under_tmp()})
