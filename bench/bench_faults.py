"""Fault injection: kill a design (SIGKILL) at random points, rerun it, compare with an uninterrupted run.

    .venv/bin/python bench/bench_faults.py [--kills 20] [--seed 0] [--budget 20] [--work DIR]

One uninterrupted reference run first (the CLI, report included). Then, for each trial, the same
command in a fresh folder is killed with SIGKILL at a point drawn at random, in one of three ways
(taken in turn):

* ``time``: after a random delay within the reference run's wall time (any stage);
* ``log-write``: the moment ``evaluations.jsonl`` grows for the k-th time (k random), i.e. right
  after or during an append;
* ``temp-file``: the moment a temporary of an atomic write exists anywhere in the folder (a
  figure, the evidence record, a stage summary, the trajectories): during a write.

The killed folder is then given to the same command again, which must exit 0 and leave: the same
evidence as the reference (bit for bit, ignoring times, paths and the bookkeeping of the resume
itself), a verified log of every evaluation, a report, and no temporary file. Prints one line per
trial and a summary ``survived/tried``; exit status 0 only when every trial survived.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))
from compare_evidence import PATH_KEYS, TIME_KEYS, _clean, differences  # noqa: E402

MODEL = REPO / "examples" / "gas_preheater" / "gas_preheater_model.py"
# What legitimately differs between a resumed run and an uninterrupted one: how it got there.
RESUME_KEYS = {"cached", "resumed_from", "log_notices"}
MODES = ("time", "log-write", "temp-file")


def command(out: Path, budget: int) -> list[str]:
    # Each trial's artifact cache is its own (out/cache), so a kill during generation is a real case.
    return [sys.executable, "-m", "autoctl.cli", "design", str(MODEL), "--backend", "template", "--out", str(out),
            "--budget", str(budget), "--n-mesh", "2", "--quiet"]


def evidence_of(run: Path) -> dict:
    from autoctl.runfolder import EvaluationLog

    evidence = json.loads((run / "evidence.json").read_text())
    records = [r.model_dump(mode="json") for r in EvaluationLog(run / "evaluations.jsonl").read()]
    return _clean({"evidence": evidence, "evaluations": records}, TIME_KEYS | PATH_KEYS | RESUME_KEYS)


def temporaries(run: Path) -> list[Path]:
    return [p for p in run.rglob("*") if p.is_file() and ".tmp" in p.name and p.name.startswith(".")]


def kill_when(proc: subprocess.Popen, out: Path, mode: str, rng: random.Random, reference_s: float,
              budget: int) -> str:
    """Wait for the chosen moment, SIGKILL the process; returns where it was killed."""
    log = out / "evaluations.jsonl"
    if mode == "time":
        delay = rng.uniform(0.0, reference_s)
        deadline = time.monotonic() + delay
        while time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.005)
        where = f"t = {delay:.2f} s"
    elif mode == "log-write":
        target = rng.randint(1, budget)  # the k-th growth of the log (1 = the header)
        seen, size = 0, -1
        while proc.poll() is None:
            now = log.stat().st_size if log.exists() else -1
            if now != size and now >= 0:
                seen, size = seen + 1, now
                if seen >= target:
                    break
            time.sleep(0.0005)
        where = f"log growth #{target}"
    else:
        skip = rng.randint(0, 30)  # the n-th temporary seen (a run makes about 30), so late writes get their turn
        seen: set[str] = set()
        found = ""
        while proc.poll() is None:
            names = [p.name for p in temporaries(out)]
            fresh = [n for n in names if n not in seen]
            seen.update(fresh)
            if fresh and len(seen) > skip:
                found = fresh[0]
                break
            time.sleep(0.0005)
        where = f"writing {found or '?'}"
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        return where
    return where + " (too late: the run had finished)"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--budget", type=int, default=20)
    parser.add_argument("--work", type=Path, default=None, help="working folder (default: a temporary one)")
    args = parser.parse_args(argv)
    rng = random.Random(args.seed)
    work = args.work or Path(tempfile.mkdtemp(prefix="autoctl-faults-"))
    work.mkdir(parents=True, exist_ok=True)

    reference = work / "reference"
    shutil.rmtree(reference, ignore_errors=True)
    t0 = time.perf_counter()
    done = subprocess.run(command(reference, args.budget), capture_output=True, text=True)
    reference_s = time.perf_counter() - t0
    if done.returncode != 0:
        print(done.stderr)
        return 2
    expected = evidence_of(reference)
    print(f"reference run: {reference_s:.1f} s, {len(expected['evaluations'])} evaluations")

    survived = 0
    for trial in range(args.kills):
        mode = MODES[trial % len(MODES)]
        out = work / f"trial{trial:02d}"
        for _ in range(5):  # a point drawn past the end of the run is drawn again: every trial is a kill
            shutil.rmtree(out, ignore_errors=True)
            proc = subprocess.Popen(command(out, args.budget), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                    text=True)
            where = kill_when(proc, out, mode, rng, reference_s, args.budget)
            if "too late" not in where:
                break
        left = [p.name for p in temporaries(out)] if out.exists() else []
        rerun = subprocess.run(command(out, args.budget), capture_output=True, text=True)
        problems = []
        if rerun.returncode != 0:
            problems.append(f"rerun exit {rerun.returncode}: {rerun.stderr.strip().splitlines()[-1:]}")
        else:
            diffs = differences(expected, evidence_of(out))
            if diffs:
                problems.append(f"{len(diffs)} difference(s), first {diffs[0]}")
            if temporaries(out):
                problems.append(f"temporaries left: {[p.name for p in temporaries(out)]}")
            if not (out / "report" / "report.md").is_file():
                problems.append("no report")
        survived += not problems
        print(f"trial {trial + 1:2d} [{mode:9s}] killed at {where}; temporaries after the kill: {len(left)}; "
              + ("OK" if not problems else "FAILED: " + "; ".join(problems)), flush=True)
    print(f"survived {survived}/{args.kills} (target {args.kills}/{args.kills}); work folder {work}")
    return 0 if survived == args.kills else 1


if __name__ == "__main__":
    sys.exit(main())
