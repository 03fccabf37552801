"""Fault injection: kill a design (SIGKILL) at random points, rerun it, compare with an uninterrupted run.

    .venv/bin/python bench/bench_faults.py [--kills 20] [--seed 0] [--budget 20] [--work DIR]
        [--modes time,log-write,temp-file,write] [--hog 2] [--no-report] [--tamper]

One uninterrupted reference run first (the CLI, report included). Then, for each trial, the same
command in a fresh folder is killed with SIGKILL at a point drawn at random, in one of three ways
(taken in turn, or those named by ``--modes``):

* ``time``: after a random delay within the reference run's wall time (any stage);
* ``log-write``: the moment ``evaluations.jsonl`` grows for the k-th time (k random), i.e. right
  after or during an append;
* ``temp-file``: the moment a temporary of an atomic write exists anywhere in the folder (a
  figure, the evidence record, a stage summary, the trajectories): during a write;
* ``write``: at the k-th *write event* into the run folder (``bench/fault_points.py``: just before or
  after every rename of an atomic write, the log's start included; before, half-way through (a torn
  line) or after every append to the log), k drawn from every point an uninterrupted run passes.
  Deterministic: no timer, so the same k kills at the same point however loaded the machine.

``--hog N`` runs N CPU-bound neighbours (``python -c 'while 1: pass'``) for the whole benchmark, so
the kills land under load (they are killed at the end). ``--tamper`` also edits copies of the
reference's log in every way a hand (or a script) could, each time *recomputing the checksum chain*
(the log is rewritten through ``EvaluationLog.start``), and checks that the rerun names the edit and
still gives the reference's evidence (a record removed from the middle, or two swapped, must be
refused with a named error: each still simulates to its own J). It edits the BO rounds' records
(``tuner_steps.jsonl``: hyperparameters, a proposal, the refit flag, a round removed) the same way,
re-hashed and re-chained; each must end in a named refusal or in the reference's evidence.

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
from autoctl.evidence.comparison import comparable, differences  # noqa: E402

MODEL = REPO / "examples" / "gas_preheater" / "gas_preheater_model.py"
MODES = ("time", "log-write", "temp-file", "write")
FAULT_POINTS = REPO / "bench" / "fault_points.py"


def cli_args(out: Path, budget: int, report: bool = True) -> list[str]:
    # Each trial's artifact cache is its own (out/cache), so a kill during generation is a real case.
    return ["design", str(MODEL), "--backend", "template", "--out", str(out), "--budget", str(budget),
            "--n-mesh", "2", "--quiet"] + ([] if report else ["--no-report"])


def command(out: Path, budget: int, report: bool = True) -> list[str]:
    return [sys.executable, "-m", "autoctl.cli", *cli_args(out, budget, report)]


def killed_at_write(out: Path, budget: int, report: bool, k: int) -> str:
    """Run the design and SIGKILL it at its k-th write event; returns the point's name."""
    count = out.with_name(out.name + ".points")
    proc = subprocess.run([sys.executable, str(FAULT_POINTS), str(k), str(count), "--", *cli_args(out, budget, report)],
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    first = count.read_text().splitlines()[0].split(" ", 1) if count.exists() else ["0", ""]
    if proc.returncode != -signal.SIGKILL:
        return f"write point #{k} (too late: the run had finished, exit {proc.returncode})"
    return f"write point #{k}: {first[1]}"


def count_write_points(work: Path, budget: int, report: bool) -> list[str]:
    """Every write event an uninterrupted run passes, in order (a fresh folder)."""
    out = work / "count"
    shutil.rmtree(out, ignore_errors=True)
    count = work / "count.points"
    subprocess.run([sys.executable, str(FAULT_POINTS), "0", str(count), "--", *cli_args(out, budget, report)],
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    return [line.split(" ", 1)[1] for line in count.read_text().splitlines()[1:]]


def evidence_of(run: Path) -> dict:
    from autoctl.runfolder import EvaluationLog

    evidence = json.loads((run / "evidence.json").read_text())
    records = [r.model_dump(mode="json") for r in EvaluationLog(run / "evaluations.jsonl").read()]
    # What may differ between a resumed run and an uninterrupted one is how it got there (across_resume).
    return comparable({"evidence": evidence, "evaluations": records}, across_resume=True)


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


TAMPERING = ("J of a non-best record", "J of the best record", "J of the first record", "mae_n of a record",
             "failed flag of a record", "incumbent of a record", "a record removed", "two records swapped",
             "theta of a record", "constraints added to a record", "garbage line inserted", "torn last line",
             "header of another configuration")
# The BO rounds' records (``tuner_steps.jsonl``), each edit re-hashed and re-chained. A resume takes a
# round from its record only to warm-start the next round and to check the log's theta; the last
# round and a random sample are recomputed. So an edit either is caught (a named refusal, or a notice
# and a recomputation) or cannot reach the result: the evidence must equal the reference either way.
STEP_TAMPERING = ("hyperparameters of an early BO round", "hyperparameters of the next-to-last BO round",
                  "hyperparameters of the last BO round", "proposal of a BO round", "refit flag of a BO round",
                  "a BO round removed")


def tamper(run: Path, case: str) -> None:
    """Edit ``run``'s log as ``case`` says; every edit that keeps a record re-chains the checksums."""
    from autoctl.runfolder import EvaluationLog

    path = run / "evaluations.jsonl"
    log = EvaluationLog(path)
    readout = log.inspect()
    records = list(readout.records)
    best = min(range(len(records)), key=lambda i: records[i].objective)
    other = next(i for i in range(len(records) - 1, -1, -1) if i != best)

    def edit(i, **update):
        records[i] = records[i].model_copy(update=update)

    if case == "J of a non-best record":
        edit(other, objective=records[other].objective * 1.001)
    elif case == "J of the best record":
        edit(best, objective=records[best].objective * 0.5)
    elif case == "J of the first record":
        edit(0, objective=records[0].objective * 2.0)
    elif case == "mae_n of a record":
        edit(other, mae_n=(records[other].mae_n or 0.0) * 1.5 + 1e-9)
    elif case == "failed flag of a record":
        edit(other, failed=not records[other].failed)
    elif case == "incumbent of a record":
        edit(other, incumbent=records[other].incumbent * 0.5)
    elif case == "a record removed":  # from the middle (removing the last one is an interruption)
        del records[len(records) // 2]
        records = [r.model_copy(update={"index": i}) for i, r in enumerate(records)]
    elif case == "two records swapped":
        records[other], records[other - 1] = (records[other - 1].model_copy(update={"index": other}),
                                              records[other].model_copy(update={"index": other - 1}))
    elif case == "theta of a record":
        edit(other, theta=tuple(v * 1.01 for v in records[other].theta))
    elif case == "constraints added to a record":
        edit(other, constraints=(0.0,))
    if case in ("garbage line inserted", "torn last line", "header of another configuration"):
        lines = path.read_text().splitlines(keepends=True)
        if case == "garbage line inserted":
            lines.insert(len(lines) // 2, "{not a record}\n")
        elif case == "torn last line":
            lines[-1] = lines[-1][: len(lines[-1]) // 2]
        else:
            lines[0] = lines[0].replace(readout.configuration_sha256, "0" * 64)
        path.write_text("".join(lines))
    else:
        log.start(readout.configuration_sha256, records)


def tamper_steps(run: Path, case: str) -> None:
    """Edit ``run``'s BO round records as ``case`` says, re-hashing each edited record and re-chaining the file."""
    from autoctl.orchestration.resume import step_log
    from autoctl.tuning.steps import TunerStep

    log = step_log(run)
    readout = log.inspect()
    steps = list(readout.records)
    if len(steps) < 3:
        raise SystemExit(f"--tamper needs at least 3 BO rounds in the reference run, it has {len(steps)}: "
                         "raise --budget")

    def rehashed(step: TunerStep, **update) -> TunerStep:
        fields = {**step.model_dump(), **update}
        fields["sha256"] = TunerStep.digest(fields["hyperparameters"], fields["shapes"], fields["proposal"])
        return TunerStep(**fields)

    def scaled(step: TunerStep) -> dict:
        name = sorted(step.hyperparameters)[0]
        return {**step.hyperparameters, name: [v * 1.5 + 0.1 for v in step.hyperparameters[name]]}

    target = {"hyperparameters of an early BO round": 0, "hyperparameters of the next-to-last BO round": len(steps) - 2,
              "hyperparameters of the last BO round": len(steps) - 1}.get(case, len(steps) // 2)
    if case.startswith("hyperparameters"):
        steps[target] = rehashed(steps[target], hyperparameters=scaled(steps[target]))
    elif case == "proposal of a BO round":
        proposal = [[min(1.0, v + 0.01) for v in row] for row in steps[target].proposal]
        steps[target] = rehashed(steps[target], proposal=proposal)
    elif case == "refit flag of a BO round":
        steps[target] = rehashed(steps[target], refit=not steps[target].refit)
    elif case == "a BO round removed":
        del steps[target]
        steps = [rehashed(s, index=i) for i, s in enumerate(steps)]
    log.start(readout.configuration_sha256, steps)


def tampering_trials(work: Path, reference: Path, expected: dict, budget: int, report: bool) -> tuple[int, int]:
    caught = 0
    for case in TAMPERING + STEP_TAMPERING:
        out = work / ("tamper-" + case.replace(" ", "-"))
        shutil.rmtree(out, ignore_errors=True)
        shutil.copytree(reference, out, ignore=shutil.ignore_patterns("report", "evidence.json", "trajectories.npz"))
        (tamper_steps if case in STEP_TAMPERING else tamper)(out, case)
        rerun = subprocess.run(command(out, budget, report), capture_output=True, text=True)
        problems = []
        if case in STEP_TAMPERING:
            # Caught (a named refusal naming the round) or without effect: never a different result.
            # The refusal names the BO round, or the logged theta its recorded proposal contradicts.
            if rerun.returncode == 2 and ("BO round" in rerun.stderr or "history" in rerun.stderr):
                outcome = "refused by name"
            elif rerun.returncode != 0:
                outcome = ""
                problems.append(f"rerun exit {rerun.returncode}: {rerun.stderr.strip()[-200:]}")
            else:
                diffs = differences(expected, evidence_of(out))
                outcome = "the result is the reference's"
                if diffs:
                    problems.append(f"{len(diffs)} difference(s), first {diffs[0]}")
            caught += not problems
            print(f"tampering [{case}]: " + (outcome if not problems else "FAILED: " + "; ".join(problems)), flush=True)
            continue
        if case in ("a record removed", "two records swapped"):
            # Every record is self-consistent (its θ simulates to its J), but the tuner proposes another
            # θ at that index: the log does not belong to this run, a named refusal (exit 2, --fresh).
            if rerun.returncode != 2 or "history" not in rerun.stderr:
                problems.append(f"exit {rerun.returncode}, not a named refusal: {rerun.stderr.strip()[-200:]}")
        elif rerun.returncode != 0:
            problems.append(f"rerun exit {rerun.returncode}: {rerun.stderr.strip().splitlines()[-1:]}")
        else:
            stage = json.loads((out / "stages" / "optimize.json").read_text())
            notices = stage.get("summary", stage).get("log_notices") or []
            if not notices:
                problems.append("not caught: no notice")
            diffs = differences(expected, evidence_of(out))
            if diffs:
                problems.append(f"{len(diffs)} difference(s), first {diffs[0]}")
        caught += not problems
        print(f"tampering [{case}]: " + ("caught" if not problems else "FAILED: " + "; ".join(problems)), flush=True)
    return caught, len(TAMPERING) + len(STEP_TAMPERING)


def start_hogs(n: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while 1: pass"]) for _ in range(n)]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--budget", type=int, default=20)
    parser.add_argument("--modes", default=",".join(MODES), help=f"kill points taken in turn, of {', '.join(MODES)}")
    parser.add_argument("--hog", type=int, default=0, help="CPU-bound neighbours running beside the whole benchmark")
    parser.add_argument("--no-report", action="store_true", help="designs without the report (faster)")
    parser.add_argument("--tamper", action="store_true", help="also run every tampering case of the log")
    parser.add_argument("--work", type=Path, default=None, help="working folder (default: a temporary one)")
    args = parser.parse_args(argv)
    modes = [m for m in args.modes.split(",") if m]
    if not set(modes) <= set(MODES):
        parser.error(f"--modes: expected some of {', '.join(MODES)}, got {args.modes!r}")
    report = not args.no_report
    rng = random.Random(args.seed)
    work = args.work or Path(tempfile.mkdtemp(prefix="autoctl-faults-"))
    work.mkdir(parents=True, exist_ok=True)
    hogs = start_hogs(args.hog)
    try:
        return _run(args, modes, report, rng, work)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def _run(args, modes, report: bool, rng: random.Random, work: Path) -> int:
    reference = work / "reference"
    shutil.rmtree(reference, ignore_errors=True)
    t0 = time.perf_counter()
    done = subprocess.run(command(reference, args.budget, report), capture_output=True, text=True)
    reference_s = time.perf_counter() - t0
    if done.returncode != 0:
        print(done.stderr)
        return 2
    expected = evidence_of(reference)
    points = count_write_points(work, args.budget, report) if "write" in modes and args.kills else []
    print(f"reference run: {reference_s:.1f} s, {len(expected['evaluations'])} evaluations"
          + (f", {len(points)} write points" if points else ""), flush=True)

    survived = 0
    for trial in range(args.kills):
        mode = modes[trial % len(modes)]
        out = work / f"trial{trial:02d}"
        for _ in range(5):  # a point drawn past the end of the run is drawn again: every trial is a kill
            shutil.rmtree(out, ignore_errors=True)
            if mode == "write":
                where = killed_at_write(out, args.budget, report, rng.randint(1, len(points)))
            else:
                proc = subprocess.Popen(command(out, args.budget, report), stdout=subprocess.DEVNULL,
                                        stderr=subprocess.PIPE, text=True)
                where = kill_when(proc, out, mode, rng, reference_s, args.budget)
            if "too late" not in where:
                break
        left = [p.name for p in temporaries(out)] if out.exists() else []
        rerun = subprocess.run(command(out, args.budget, report), capture_output=True, text=True)
        problems = []
        if rerun.returncode != 0:
            problems.append(f"rerun exit {rerun.returncode}: {rerun.stderr.strip().splitlines()[-1:]}")
        else:
            diffs = differences(expected, evidence_of(out))
            if diffs:
                problems.append(f"{len(diffs)} difference(s), first {diffs[0]}")
            if temporaries(out):
                problems.append(f"temporaries left: {[p.name for p in temporaries(out)]}")
            if report and not (out / "report" / "report.md").is_file():
                problems.append("no report")
        survived += not problems
        print(f"trial {trial + 1:2d} [{mode:9s}] killed at {where}; temporaries after the kill: {len(left)}; "
              + ("OK" if not problems else "FAILED: " + "; ".join(problems)), flush=True)
    print(f"survived {survived}/{args.kills} (target {args.kills}/{args.kills}); work folder {work}")
    ok = survived == args.kills
    if args.tamper:
        caught, cases = tampering_trials(work, reference, expected, args.budget, report)
        print(f"tampering caught {caught}/{cases} (target {cases}/{cases})")
        ok = ok and caught == cases
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
