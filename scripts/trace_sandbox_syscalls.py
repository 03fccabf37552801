"""Derive the sandbox child's seccomp allow list by tracing the worker with ``strace``.

Every sandboxed run of the chosen workloads is launched as usual (bubblewrap, namespaces, the
current seccomp filter, rlimits) but under ``strace -f``. A run's calls count from the moment its
process loaded the seccomp filter (``prctl(PR_SET_SECCOMP)``/``seccomp(SET_MODE_FILTER)``: bwrap's
init and the worker) and in every process or thread those start afterwards: exactly the calls the
filter decides on. bubblewrap's own set-up before that is not filtered and not counted.

Workloads (the legitimate ones; the allow list is derived from these):

* ``designs``: the generate stage of a template-backend design (the CLI's own load and generate
  stages) of every ``examples/**/*_model.py`` plant, presets ``paper``, ``simc`` and ``auto``, plus a
  NumPy-only plant (``symbolic="callback"``: its text runs inside the child);
* ``tests``: the test files that run legitimate, failing and hostile-but-policy-clean modules
  in the worker: ``tests/generation/`` ``test_sandbox.py``, ``test_pipeline.py``,
  ``test_litellm_repair.py``, ``test_hostile_modules.py``, ``test_hostile_end_to_end.py``,
  ``test_hostile_parent.py``. ``test_os_isolation.py`` runs unrestricted attack code that makes
  refused calls on purpose: it is the check of the list, not a source of it.

Usage (repository root, as root or any user; needs ``strace``: ``apt-get install strace``)::

    python scripts/trace_sandbox_syscalls.py [--workloads designs,tests] [--presets paper,simc,auto]
        [--models <path part>] [--out /tmp/autoctl-seccomp-trace] [--keep]

(``--workloads ""`` with ``--keep`` only parses the traces already in ``--out``.)

It prints every traced call with its count and where it was seen, then the calls traced but not on
``seccomp_filter.ALLOWED_SYSCALLS`` (these must be added, or the filter refuses them) and the
allowed calls no workload made (kept on purpose: see the comments in ``seccomp_filter.py``), and
writes ``syscalls.json`` into ``--out``. The tracer counts calls whatever the filter answers: a
call the filter refuses shows with EPERM among its errors.
"""

from __future__ import annotations

import argparse
import collections
import itertools
import json
import os
import re
import resource
import shutil
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TEST_FILES = ("test_sandbox.py", "test_pipeline.py", "test_litellm_repair.py", "test_hostile_modules.py",
              "test_hostile_end_to_end.py", "test_hostile_parent.py")

_LINE = re.compile(r"^(\d+)\s+(?:<\.\.\. (\w+) resumed>|(\w+)\()")
_RESULT = re.compile(r"\)\s+=\s+(-?\d+|\?)(?:\s+(E[A-Z0-9]+))?")
_FILTER_LOADED = ("prctl(PR_SET_SECCOMP, SECCOMP_MODE_FILTER", "seccomp(SECCOMP_SET_MODE_FILTER")
_SPAWNS = {"clone", "clone3", "fork", "vfork"}


def install_tracer(out: Path) -> None:
    """Launch every sandboxed run under ``strace -f -o out/trace.<n>``."""
    from autoctl.generation import isolation

    strace = shutil.which("strace")
    if strace is None:
        raise SystemExit("strace is not installed (apt-get install strace)")
    original = isolation.prepare_launch
    counter = itertools.count()

    def traced(command, **kwargs):
        launch = original(command, **kwargs)
        name = f"trace.{os.getpid()}.{next(counter)}"
        launch.argv = [strace, "-f", "-qq", "-o", str(out / name), *launch.argv]
        return launch

    def rlimits_but_file_size(memory_bytes: int, cpu_s: int) -> None:
        # strace runs as the launcher's child and writes its log: RLIMIT_FSIZE = 0 would stop it.
        # The other limits stay (the worker's own calls under them are what the filter sees).
        isolation._clamp(resource.RLIMIT_AS, memory_bytes, memory_bytes)
        isolation._clamp(resource.RLIMIT_CPU, cpu_s, cpu_s + 1)
        isolation._clamp(resource.RLIMIT_CORE, 0, 0)

    isolation.prepare_launch = traced
    isolation._apply_rlimits = rlimits_but_file_size


def run_designs(presets: list[str], only: str) -> list[str]:
    """The generate stage of a template design of every example plant (and a NumPy-only plant)."""
    from autoctl.orchestration import stages
    from autoctl.orchestration.config import DesignConfig

    sys.path.insert(0, str(REPO / "tests"))
    from support.plants import write_numpy_only_plant  # noqa: E402 - test support, tracing only

    scratch = Path(tempfile.mkdtemp(prefix="autoctl-trace-designs-"))
    models = sorted(str(p) for p in (REPO / "examples").rglob("*_model.py"))
    models.append(str(write_numpy_only_plant(scratch, symbolic="callback")))
    models = [m for m in models if only in m]
    done = []
    for model in models:
        for preset in presets:
            config = DesignConfig.from_options({"out_dir": scratch / f"{Path(model).stem}-{preset}", "preset": preset,
                                                "cache_dir": False})
            try:
                loaded = stages.load(model, "template", config)
                stages.generate(loaded, config, [])
                done.append(f"{Path(model).relative_to(REPO) if model.startswith(str(REPO)) else Path(model).name} {preset}: ok")
            except Exception as error:  # a plant the template cannot design: recorded, not fatal
                done.append(f"{Path(model).name} {preset}: {type(error).__name__}: {str(error)[:120]}")
            print(done[-1], flush=True)
    shutil.rmtree(scratch, ignore_errors=True)
    return done


def run_tests() -> list[str]:
    import pytest

    os.chdir(REPO)
    files = [str(REPO / "tests" / "generation" / name) for name in TEST_FILES]
    # Not -x: a test whose wall-clock limit strace makes it miss (printing a lot) is no reason to stop.
    code = pytest.main(["-q", "-p", "no:cacheprovider", *files])
    return [f"pytest {' '.join(TEST_FILES)}: exit {int(code)}"]


def parse(trace_files: list[Path]) -> dict[str, dict]:
    """Per call: count, the errors it returned, and how many traces (runs) made it."""
    calls: dict[str, dict] = collections.defaultdict(lambda: {"count": 0, "errors": collections.Counter(), "runs": 0})
    for path in trace_files:
        lines = path.read_text(errors="replace").splitlines()
        filtered_from: dict[int, int] = {}  # pid -> index of the line where its filter was loaded
        spawned: list[tuple[int, int, int]] = []  # (parent, line index of the spawn call, child)
        pending: dict[int, tuple[str, int]] = {}  # pid -> (unfinished call, its line index)
        events: list[tuple[int, int, str, str]] = []  # (line, pid, call, result line)
        for index, line in enumerate(lines):
            match = _LINE.match(line)
            if not match:
                continue
            pid = int(match.group(1))
            if match.group(3):  # a call starts
                name = match.group(3)
                if line.endswith("<unfinished ...>"):
                    pending[pid] = (name, index)
                    continue
                start = index
            else:  # a call resumes
                name, start = pending.pop(pid, (match.group(2), index))
            if any(marker in line or (start != index and marker in lines[start]) for marker in _FILTER_LOADED):
                if " = 0" in line:
                    filtered_from.setdefault(pid, index)
            result = _RESULT.search(line)
            if name in _SPAWNS and result and result.group(1).isdigit() and int(result.group(1)) > 0:
                spawned.append((pid, start, int(result.group(1))))
            events.append((start, pid, name, result.group(2) if result and result.group(2) else ""))
        # A process started by a filtered one is filtered from its first call (the filter is inherited).
        changed = True
        while changed:
            changed = False
            for parent, at, child in spawned:
                if child not in filtered_from and parent in filtered_from and filtered_from[parent] < at:
                    filtered_from[child] = -1
                    changed = True
        seen = set()
        for start, pid, name, error in events:
            if pid in filtered_from and start > filtered_from[pid]:
                calls[name]["count"] += 1
                if error:
                    calls[name]["errors"][error] += 1
                seen.add(name)
        for name in seen:
            calls[name]["runs"] += 1
    return {name: {"count": v["count"], "runs": v["runs"], "errors": dict(v["errors"])} for name, v in sorted(calls.items())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workloads", default="designs,tests", help="comma-separated: designs, tests")
    parser.add_argument("--presets", default="paper,simc,auto", help="design presets, comma-separated")
    parser.add_argument("--models", default="", help="only example models whose path contains this text")
    parser.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "autoctl-seccomp-trace")
    parser.add_argument("--keep", action="store_true", help="add to the traces already in --out (else start afresh)")
    options = parser.parse_args()
    out = options.out
    if not options.keep:
        shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    os.chmod(out, 0o1777)  # strace runs as the launcher's user (uid 65534 when autoctl runs as root)
    install_tracer(out)
    notes_file = out / "workloads.txt"
    notes = notes_file.read_text().splitlines() if notes_file.exists() else []
    workloads = [w for w in options.workloads.split(",") if w]
    if "designs" in workloads:
        notes += run_designs(options.presets.split(","), options.models)
    if "tests" in workloads:
        notes += run_tests()
    notes_file.write_text("\n".join(notes) + "\n")
    traces = sorted(out.glob("trace.*"))
    calls = parse(traces)
    from autoctl.generation import seccomp_filter

    ALLOWED_SYSCALLS = getattr(seccomp_filter, "ALLOWED_SYSCALLS", ())
    missing = sorted(set(calls) - set(ALLOWED_SYSCALLS))
    unused = sorted(set(ALLOWED_SYSCALLS) - set(calls))
    import platform

    summary = {"host": {"kernel": platform.release(), "machine": platform.machine(), "libc": platform.libc_ver(),
                        "python": sys.version.split()[0]},
               "runs_traced": len(traces), "workloads": notes, "calls": calls,
               "traced_not_allowed": missing, "allowed_not_traced": unused}
    (out / "syscalls.json").write_text(json.dumps(summary, indent=1))
    for note in notes:
        print(note)
    print(f"{len(traces)} sandboxed runs traced; {len(calls)} distinct system calls after the filter was loaded:")
    for name, info in calls.items():
        errors = ", ".join(f"{e} x{n}" for e, n in sorted(info["errors"].items()))
        print(f"  {name:24s} {info['count']:8d} calls in {info['runs']:4d} runs" + (f"  errors: {errors}" if errors else ""))
    print("traced but NOT on ALLOWED_SYSCALLS:", ", ".join(missing) or "none")
    print("allowed but not traced (kept on purpose, see seccomp_filter.py):", ", ".join(unused) or "none")
    print(f"written: {out / 'syscalls.json'}")


if __name__ == "__main__":
    main()
