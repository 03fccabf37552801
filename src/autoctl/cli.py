"""The ``autoctl`` command line.

    autoctl design MODEL.py --backend template --out DIR [--budget N] [--preset auto|paper|simc] [--seed S]
                   [--dt DT] [--max-horizon T] [--kp-box LO,HI] [--ki-box LO,HI] [--quiet] [--json]
    autoctl report DIR
    autoctl export DIR --to c|st --out EXPORT_DIR [--name NAME]
    autoctl campaign SPEC.toml [--scheduler tcp://host:8786] [--workers N] [--status]

Exit codes (one table, :data:`EXIT_CODES`, shown by ``autoctl --help`` and in docs/quickstart.md):
0 success; 2 user error (bad arguments, malformed model, bad option values, a malformed goals
file); 3 the design failed (no valid generated artifact within the repair budget, a CV that never
settles); 4 the design finished but at least one design goal is not met; 5 the host refused (an
``OSError``: disk full, permission denied, ...); 130 interrupted; 141 stdout was closed (``| head``);
1 anything unexpected (a bug). Every one of them ends with one named message on stderr; a traceback
only with ``--debug``.
"""

from __future__ import annotations

import argparse
import gc
import sys
import time

EXIT_OK, EXIT_UNEXPECTED, EXIT_USER_ERROR, EXIT_DESIGN_FAILED, EXIT_GOALS_UNMET = 0, 1, 2, 3, 4
EXIT_HOST_ERROR, EXIT_INTERRUPTED, EXIT_BROKEN_PIPE = 5, 130, 141
EXIT_CODES = {
    EXIT_OK: "ok (design finished, report written)",
    EXIT_USER_ERROR: "user error (arguments, model, options, goals), named",
    EXIT_DESIGN_FAILED: "the design failed (evidence.json says where)",
    EXIT_GOALS_UNMET: "finished with a design goal unmet",
    EXIT_HOST_ERROR: "the host refused (disk full, permission denied, ...)",
    EXIT_INTERRUPTED: "interrupted (rerun to resume)",
    EXIT_BROKEN_PIPE: "stdout closed early (| head)",
    EXIT_UNEXPECTED: "unexpected error (a bug: rerun with --debug and report it)",
}


class _ArgumentParser(argparse.ArgumentParser):
    def error(self, message):  # argparse exits with 2 too; keep its message, add the hint
        self.print_usage(sys.stderr)
        self.exit(EXIT_USER_ERROR, f"autoctl: error: {message}\n")


def _default(name: str):
    """A design option's default, read from DesignConfig (imported only when the parser is built)."""
    from .orchestration.config import DesignConfig

    return DesignConfig.model_fields[name].default


def _help(name: str) -> str:
    from .orchestration.config import DesignConfig

    return DesignConfig.model_fields[name].description or ""


def _parser() -> argparse.ArgumentParser:
    p = _ArgumentParser(
        prog="autoctl",
        description="Turn a dynamic process model into a tuned, validated multi-loop PI controller.",
        epilog="Exit codes: " + "; ".join(f"{code} {meaning}" for code, meaning in EXIT_CODES.items())
        + ". Docs: docs/quickstart.md.",
    )
    p.add_argument("--debug", action="store_true", help="show the traceback of an error (default: one named message)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    debug = argparse.ArgumentParser(add_help=False)  # --debug after the command too
    debug.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    d = sub.add_parser("design", parents=[debug], help="design and tune a controller for a source model, write the report",
                       description="Generate pairing, controller spec and scenario, tune the PI gains with "
                       "Bayesian optimization, replay baseline and best, write evidence and report.")
    d.add_argument("model", help="the source-model file (.py with MODEL_METADATA)")
    d.add_argument("--out", required=True, metavar="DIR", help="run folder (resumes if it holds an interrupted run)")
    d.add_argument("--backend", default="template",
                   help="'template' (offline, default) or 'litellm:<provider/model>', e.g. litellm:openai/gpt-4o-mini")
    d.add_argument("--api-base", default=None, help="LiteLLM: base URL of an OpenAI-compatible server")
    d.add_argument("--budget", type=int, default=_default("budget"), help=_help("budget"))
    d.add_argument("--n-mesh", type=int, default=_default("n_mesh"),
                   help=f"{_help('n_mesh')} (default {_default('n_mesh')})")
    d.add_argument("--preset", choices=("auto", "paper", "simc"), default=_default("preset"), help=_help("preset"))
    d.add_argument("--dt", type=float, default=None, metavar="DT",
                   help="control interval in the model's time unit (default: from the plant; 0.25 with --preset paper)")
    d.add_argument("--max-horizon", type=float, default=None, metavar="T",
                   help="longest closed-loop settling window in the model's time unit (default: from the plant)")
    d.add_argument("--kp-box", type=_factor_pair, default=None, metavar="LO,HI",
                   help="tuning box of each Kp as factors of its initial value (default 0.5,1.5)")
    d.add_argument("--ki-box", type=_factor_pair, default=None, metavar="LO,HI",
                   help="tuning box of each Ki as factors of its initial value (default 0.25,4)")
    d.add_argument("--anti-windup", choices=("clamping", "back_calculation", "none"), default=_default("anti_windup"),
                   help=_help("anti_windup"))
    d.add_argument("--seed", type=int, default=_default("seed"), help=f"{_help('seed')} (default {_default('seed')})")
    d.add_argument("--goals", default=None, metavar="FILE",
                   help="design goals, .toml or .json (replaces MODEL_METADATA['goals']); exit 4 if one is unmet")
    d.add_argument("--no-jit", action="store_true", help="do not JIT-compile the closed loop")
    d.add_argument("--no-cache", action="store_true", help="do not replay cached generated artifacts")
    d.add_argument("--fresh", action="store_true", help="ignore an interrupted run in DIR and start over")
    d.add_argument("--no-report", action="store_true", help="skip writing report.md/report.html")
    d.add_argument("--allow-weak-sandbox", action="store_true",
                   help="run an LLM's code even where this host cannot isolate it fully (see docs/threat-model.md)")
    d.add_argument("--quiet", action="store_true", help="no progress display (errors are still shown)")
    d.add_argument("--json", action="store_true",
                   help="print a machine-readable summary (JSON) on stdout instead of the table")
    d.add_argument("--trust-region", action=argparse.BooleanOptionalAction, default=None,
                   help="move the tuning box when the best gains lie on a face (default: on, except --preset paper)")
    d.add_argument("--penalize-fragile", action=argparse.BooleanOptionalAction, default=None,
                   help="penalize candidates below the minimum margins like failed runs (default: on for --preset auto)")
    d.add_argument("--penalize-validation-failures", action=argparse.BooleanOptionalAction, default=None,
                   help="penalize candidates that oscillate or go unstable on a validation step (3x the scenario's "
                        "set-point and disturbance steps, both ways) on which the initial controller does not "
                        "(default: on for --preset auto without goals)")
    d.add_argument("--min-phase-margin", type=float, default=None, metavar="DEG",
                   help="minimum phase margin per loop, degrees (default 30)")
    d.add_argument("--min-gain-margin", type=float, default=None, metavar="FACTOR",
                   help="minimum gain-margin factor per loop (default 2)")
    d.add_argument("--max-ms", type=float, default=None, metavar="MS", help="maximum peak sensitivity per loop (default 2)")
    r = sub.add_parser("report", parents=[debug], help="regenerate the report of a finished run from its evidence record")
    r.add_argument("run_dir", help="a run folder written by 'autoctl design'")
    c = sub.add_parser("campaign", parents=[debug], help="run many designs (plants x presets x seeds x ...) on Dask",
                       description="Run every unfinished design of a campaign spec as a Dask task, then write "
                       "campaign.csv and report.md into its folder. A rerun skips finished designs and resumes "
                       "interrupted ones. Docs: docs/campaigns.md.")
    c.add_argument("spec", help="the campaign spec (.toml)")
    c.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler, e.g. tcp://host:8786 (default: $DASK_SCHEDULER_ADDRESS, "
                   "else a local cluster); 'serial' runs the designs one by one in this process")
    c.add_argument("--workers", type=int, default=None, metavar="N", help="local cluster size (default: one per core)")
    c.add_argument("--status", action="store_true", help="show the campaign's progress (live while it runs) and exit")
    c.add_argument("--retry-failed", action="store_true",
                   help="run designs that failed in an earlier run again (they count as finished otherwise)")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    e = sub.add_parser("export", help="export a finished design's controller: C source or IEC 61131-3 Structured Text",
                       description="Write the tuned controller of a run folder as C (CasADi code generation, "
                       "with an init/step API) or as IEC 61131-3 Structured Text plus PLCopen XML. Docs: docs/export.md.")
    e.add_argument("run_dir", help="a run folder written by 'autoctl design'")
    e.add_argument("--to", required=True, choices=("c", "st"), help="c: C99 source + header; st: Structured Text + PLCopen XML")
    e.add_argument("--out", required=True, metavar="DIR", help="folder for the exported files (created)")
    e.add_argument("--name", default=None, help="prefix of every exported symbol (default: the plant's name)")
    e.add_argument("--plant", default=None, metavar="MODEL.py",
                   help="the model the design ran on, if it is no longer where the evidence says")
    return p


def _export(args) -> int:
    from .export.files import export_run

    for path in export_run(args.run_dir, to=args.to, out_dir=args.out, name=args.name, plant=args.plant):
        print(path)
    return EXIT_OK


def _factor_pair(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO,HI (two numbers), got {text!r}") from None
    if not (0 < lo < hi):
        raise argparse.ArgumentTypeError(f"expected 0 < LO < HI, got {text!r}")
    return lo, hi


def _design(args) -> int:
    import json
    import logging

    from .cli_progress import NoticeHandler, make_progress
    from .orchestration.config import DesignConfig
    from .orchestration.design import design

    options = {
        "out_dir": args.out, "preset": args.preset, "seed": args.seed, "anti_windup": args.anti_windup,
        "jit": not args.no_jit, "resume": not args.fresh, "n_mesh": args.n_mesh, "budget": args.budget,
    }
    for flag, name in (("dt", "dt_control_s"), ("max_horizon", "max_horizon"), ("kp_box", "kp_factors"),
                       ("ki_box", "ki_factors")):
        if getattr(args, flag) is not None:
            options[name] = getattr(args, flag)
    if args.goals is not None:
        options["goals"] = args.goals
    if args.no_cache:
        options["cache_dir"] = False
    if args.api_base:
        options["backend_options"] = {"api_base": args.api_base}
    if args.allow_weak_sandbox:
        options["allow_weak_sandbox"] = True
    if args.trust_region is not None:
        options["trust_region"] = args.trust_region
    if args.penalize_fragile is not None:
        options["penalize_fragile"] = args.penalize_fragile
    if args.penalize_validation_failures is not None:
        options["penalize_validation_failures"] = args.penalize_validation_failures
    requirements = {name: value for name, value in (("min_phase_margin_deg", args.min_phase_margin),
                                                    ("min_gain_margin", args.min_gain_margin),
                                                    ("max_sensitivity_peak", args.max_ms)) if value is not None}
    if requirements:
        options["margin_requirements"] = requirements
    sink = None
    handler = None
    if not args.quiet:
        sink = make_progress(sys.stderr)
        options["progress"] = sink
        handler = NoticeHandler(sink)
        logging.getLogger("autoctl").addHandler(handler)
    try:
        config = DesignConfig.from_options(options)  # every value checked before any work starts
        if sink is not None:
            print(f"autoctl: designing a controller for {args.model} with the {args.backend} backend", file=sys.stderr)
        result = design(args.model, args.backend, config=config)
        # A one-shot process: what the design left on the heap (torch, BoTorch, ...) lives until exit.
        # Frozen, neither the report's collections nor the interpreter's shutdown scan it again
        # (README job: ~0.3 s in the report, 1.4-2.4 s at exit; docs/benchmarks.md).
        gc.freeze()
        files = None
        if not args.no_report:
            t0 = time.perf_counter()
            if sink is not None:
                sink.stage_started("report", str(result.out_dir / "report"))
                sink.close()  # no display thread while the report forks its figure child (report/forked.py)
            files = result.write_report()
            if sink is not None:
                sink.stage_finished("report", time.perf_counter() - t0)
    finally:
        if sink is not None:
            sink.close()
        if handler is not None:
            logging.getLogger("autoctl").removeHandler(handler)
    goals_unmet = result.goal_verdicts is not None and result.goals_met is not True
    if args.json:
        print(json.dumps(_summary(result, files), indent=1))
        return EXIT_GOALS_UNMET if goals_unmet else EXIT_OK
    print(result.summary_table())
    pairs = ", ".join(f"{p.cv}<->{p.mv}" for p in result.pairing.pairs)
    if result.controller_spec.decoupler is not None:
        pairs += " through a static decoupler"
    print(f"pairing: {pairs}; evaluations: {len(result.tuning.records)}; evidence: {result.out_dir / 'evidence.json'}")
    if result.goal_verdicts is not None:
        _print_goals(result)
    if files is not None:
        print(f"report: {getattr(files, 'markdown', files)}")
    if result.goal_verdicts is not None and result.goals_met is not True:
        print("autoctl: the design finished, but not every goal is met (exit 4)", file=sys.stderr)
        return EXIT_GOALS_UNMET
    return EXIT_OK


def _summary(result, files) -> dict:
    """The ``--json`` summary. Evaluation numbers are 1-based (``best_evaluation``), like the report;
    ``best_index`` is the 0-based index of ``evidence.json``'s ``tuning.evaluations``."""
    tuning = result.evidence.tuning
    return {
        "schema": "autoctl.design-summary/1",
        "plant": result.plant.name,
        "out_dir": str(result.out_dir),
        "evidence": str(result.out_dir / "evidence.json"),
        "report": None if files is None else str(getattr(files, "markdown", files)),
        "pairing": [{"cv": p.cv, "mv": p.mv} for p in result.pairing.pairs],
        "evaluations": len(tuning.evaluations),
        "failed_evaluations": sum(e.failed for e in tuning.evaluations),
        "best_evaluation": tuning.best_index + 1,
        "best_index": tuning.best_index,
        "objective": {"baseline": result.baseline_metrics.objective, "optimized": result.best_metrics.objective,
                      "change_percent": result.improvement_percent},
        "theta": {"baseline": result.evidence.comparison.baseline.theta,
                  "optimized": result.evidence.comparison.optimized.theta},
        "validation_flagged": None if result.evidence.validation is None
        else list(result.evidence.validation["optimized_flagged"]),
    }


def _print_goals(result) -> None:
    """The goals table: per goal the bound, baseline and optimized values, a check mark, the margin."""
    marks = {True: "✓", False: "✗", None: "?"}
    header = ("goal", "bound", "baseline", "optimized", "", "margin")

    def value(v):
        return "—" if v.measured is None else f"{v.measured:.4g}"

    rows = [(o.label, f"{'<=' if o.sense == 'max' else '>='} {o.bound:g} {o.unit}".rstrip(), value(b), value(o),
             marks[o.met], "" if o.margin is None else f"{o.margin:+.3g}")
            for b, o in zip(result.baseline_goal_verdicts, result.goal_verdicts)]
    widths = [max(len(r[i]) for r in rows + [header]) for i in range(len(header))]
    print()
    for row in [header] + rows:
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
    for verdict in result.goal_verdicts:
        if verdict.met is not True:
            print(f"  {verdict.describe()}")
    if not result.evidence.goals["feasible_found"]:
        print("no evaluation met every goal; reported: the least-violating design")


def _report(args) -> int:
    from .report.writer import write_report

    files = write_report(args.run_dir)
    print(f"report: {getattr(files, 'markdown', files)}")
    return EXIT_OK


def _failure_hint(args, started: float) -> None:
    """Point at the evidence this failed design left (what it established, the failing stage)."""
    from pathlib import Path

    if args.command != "design":
        return
    try:
        _point_at_evidence(Path(args.out), started)
    except OSError:  # the folder itself may be what the host refused
        pass


def _point_at_evidence(out, started: float) -> None:
    from .orchestration.failure import FAILED_RUNS

    # Only a record written by this command: an error before any work leaves an older one alone. A
    # folder holding a finished run keeps its evidence; the failure is then recorded under failed/.
    written = [p for p in [out / "evidence.json", *out.glob(f"{FAILED_RUNS}/*/evidence.json")]
               if p.is_file() and p.stat().st_mtime >= started]
    if written:
        evidence = max(written, key=lambda p: p.stat().st_mtime)
        print(f"autoctl: what the design established is in {evidence}; render it with "
              f"'autoctl report {evidence.parent}'.", file=sys.stderr)
        if evidence.parent != out:
            print(f"autoctl: the finished run's evidence in {out / 'evidence.json'} was left as it was.",
                  file=sys.stderr)


def _campaign(args) -> int:
    import threading

    from .campaign.spec import load_campaign
    from .campaign.status import watch

    campaign = load_campaign(args.spec)
    if args.status:
        watch(campaign, stream=sys.stdout)
        return EXIT_OK
    if args.workers is not None and args.workers < 1:
        from .errors import UserInputError

        raise UserInputError("--workers", f"must be at least 1, got {args.workers}.")
    from .campaign.execution import run_campaign

    tasks = campaign.expand()
    print(f"autoctl: campaign {campaign.name!r}: {len(tasks)} designs into {campaign.out_dir}", file=sys.stderr)
    stop = threading.Event()
    bar = None
    if not args.quiet:
        bar = threading.Thread(target=watch, args=(campaign,), kwargs={"stop": stop, "interval_s": 1.0, "tasks": tasks},
                               daemon=True, name="autoctl-campaign-bar")
        bar.start()
    try:
        run = run_campaign(campaign, scheduler=args.scheduler, n_workers=args.workers, retry_failed=args.retry_failed)
    finally:
        stop.set()
        if bar is not None:
            bar.join(timeout=5)
    counts = {s: sum(r["status"] == s for r in run.rows) for s in ("completed", "failed", "error", "pending")}
    print(f"ran {len(run.ran)}, skipped {len(run.skipped)} finished; " + ", ".join(f"{n} {s}" for s, n in counts.items())
          + f"; {run.wall_time_s:.1f} s")
    print(f"table: {run.table}")
    if run.report:
        print(f"report: {run.report}")
    return EXIT_OK if not counts["error"] and not counts["failed"] else EXIT_DESIGN_FAILED


def main(argv: list[str] | None = None) -> int:
    """Run one command; every way it can end is an exit code of :data:`EXIT_CODES` and one message."""
    args = _parser().parse_args(argv)
    if args.command is None:
        _parser().print_help()
        return EXIT_USER_ERROR
    started = time.time() - 1.0  # file times may be rounded down to the second
    frozen_before = gc.get_freeze_count()
    try:
        return _run(args, started)
    except BrokenPipeError:
        return _stdout_closed()
    finally:
        # A design freezes the heap for the rest of a one-shot process (the console script: argv None).
        # Called from Python code, main() leaves the heap as it found it, collectable again.
        if argv is not None and frozen_before == 0:
            gc.unfreeze()


def _run(args, started: float) -> int:
    from .errors import AutoctlError, GenerationError, ScenarioError, UserInputError

    debug = getattr(args, "debug", False)
    try:
        return {"design": _design, "report": _report, "campaign": _campaign, "export": _export}[args.command](args)
    except UserInputError as exc:
        _say(f"autoctl: error: {exc}", debug)
        _failure_hint(args, started)
        return EXIT_USER_ERROR
    except (GenerationError, ScenarioError, AutoctlError) as exc:
        _say(f"autoctl: design failed: {exc}", debug)
        _failure_hint(args, started)
        return EXIT_DESIGN_FAILED
    except KeyboardInterrupt:
        print("\nautoctl: interrupted; run the same command again to resume.", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        raise
    except OSError as exc:
        _say(f"autoctl: error: {_host_error(exc)}", debug)
        _failure_hint(args, started)
        return EXIT_HOST_ERROR
    except Exception as exc:  # noqa: BLE001 - the one place every other exception becomes a named message
        _say(f"autoctl: unexpected error: {type(exc).__name__}: {exc}\n"
             "autoctl: this is a bug; rerun with --debug for the traceback and report it.", debug)
        _failure_hint(args, started)
        return EXIT_UNEXPECTED


def _say(message: str, debug: bool) -> None:
    """One message on stderr, cleaned: it may quote a provider's or a generated module's text."""
    from .text_safety import clean_text

    message = clean_text(message)
    if debug:
        import traceback

        traceback.print_exc(file=sys.stderr)
    print(message, file=sys.stderr)


_HOST_FIXES = {28: "free space on that disk (or choose another --out), then rerun the same command: it resumes",
               13: "fix the permissions, or choose a folder you can write to", 30: "choose a writable location",
               122: "raise the disk quota or free space, then rerun the same command: it resumes",
               24: "raise the open-file limit (ulimit -n)", 12: "free memory, or lower --budget / the scenario"}


def _host_error(exc: OSError) -> str:
    """``exc`` named: what the host refused, where, the errno, and what to do."""
    import errno as _errno

    code = exc.errno
    where = exc.filename if exc.filename is not None else ""
    name = _errno.errorcode.get(code, "") if code is not None else ""
    text = exc.strerror or str(exc) or type(exc).__name__
    fix = _HOST_FIXES.get(code, "check the file system and rerun the same command: it resumes")
    return (f"the host refused an operation{f' on {where}' if where else ''}: {text}"
            f"{f' (errno {code} {name})' if code is not None else ''}. Fix: {fix}.")


def _stdout_closed() -> int:
    """stdout went away mid-output (``autoctl ... | head``): say so once, exit quietly."""
    import os

    try:  # what is still buffered for the closed pipe must not raise again at interpreter exit
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    try:
        print("autoctl: stdout was closed before the output was written (a pipe such as '| head'); "
              "the run folder holds the complete result.", file=sys.stderr)
    except OSError:
        pass
    return EXIT_BROKEN_PIPE


if __name__ == "__main__":
    sys.exit(main())
