"""The ``autoctl`` command line.

    autoctl design MODEL.py --backend template --out DIR [--budget N] [--preset auto|paper|simc] [--seed S]
                   [--dt DT] [--max-horizon T] [--kp-box LO,HI] [--ki-box LO,HI]
    autoctl report DIR

Exit codes: 0 success; 2 user error (bad arguments, malformed model, bad option values);
3 the design failed (no valid generated artifact within the repair budget, a CV that never
settles); 1 anything unexpected.
"""

from __future__ import annotations

import argparse
import sys
import time

EXIT_OK, EXIT_UNEXPECTED, EXIT_USER_ERROR, EXIT_DESIGN_FAILED = 0, 1, 2, 3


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
        epilog="Exit codes: 0 ok, 2 user error, 3 design failed, 1 unexpected error. "
        "Docs: docs/quickstart.md.",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    d = sub.add_parser("design", help="design and tune a controller for a source model, write the report",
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
    d.add_argument("--no-jit", action="store_true", help="do not JIT-compile the closed loop")
    d.add_argument("--no-cache", action="store_true", help="do not replay cached generated artifacts")
    d.add_argument("--fresh", action="store_true", help="ignore an interrupted run in DIR and start over")
    d.add_argument("--no-report", action="store_true", help="skip writing report.md/report.html")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    r = sub.add_parser("report", help="regenerate the report of a finished run from its evidence record")
    r.add_argument("run_dir", help="a run folder written by 'autoctl design'")
    return p


def _factor_pair(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO,HI (two numbers), got {text!r}") from None
    if not (0 < lo < hi):
        raise argparse.ArgumentTypeError(f"expected 0 < LO < HI, got {text!r}")
    return lo, hi


class _Progress:
    """A one-line progress bar on stderr with the incumbent objective."""

    def __init__(self, stream=sys.stderr, width: int = 28) -> None:
        self.stream, self.width, self.t0 = stream, width, time.perf_counter()

    def __call__(self, record, total: int) -> None:
        done = record.index + 1
        filled = int(self.width * done / max(total, 1))
        bar = "#" * filled + "-" * (self.width - filled)
        fail = " (failed)" if record.failed else ""
        self.stream.write(f"\rtuning [{bar}] {done}/{total}  best J {record.incumbent:.4e}  "
                          f"{record.phase:<7}{fail}  {time.perf_counter() - self.t0:5.1f} s")
        if done >= total:
            self.stream.write("\n")
        self.stream.flush()


def _design(args) -> int:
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
    if args.no_cache:
        options["cache_dir"] = False
    if args.api_base:
        options["backend_options"] = {"api_base": args.api_base}
    if not args.quiet:
        options["progress"] = _Progress()
    config = DesignConfig.from_options(options)  # every value checked before any work starts
    print(f"autoctl: designing a controller for {args.model} with the {args.backend} backend", file=sys.stderr)
    result = design(args.model, args.backend, config=config)
    print(result.summary_table())
    pairs = ", ".join(f"{p.cv}<->{p.mv}" for p in result.pairing.pairs)
    print(f"pairing: {pairs}; evaluations: {len(result.tuning.records)}; evidence: {result.out_dir / 'evidence.json'}")
    if not args.no_report:
        files = result.write_report()
        print(f"report: {getattr(files, 'markdown', files)}")
    return EXIT_OK


def _report(args) -> int:
    from .report.writer import write_report

    files = write_report(args.run_dir)
    print(f"report: {getattr(files, 'markdown', files)}")
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    from .errors import AutoctlError, GenerationError, ScenarioError, UserInputError

    args = _parser().parse_args(argv)
    if args.command is None:
        _parser().print_help()
        return EXIT_USER_ERROR
    try:
        return _design(args) if args.command == "design" else _report(args)
    except UserInputError as exc:
        print(f"autoctl: error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except (GenerationError, ScenarioError) as exc:
        print(f"autoctl: design failed: {exc}", file=sys.stderr)
        return EXIT_DESIGN_FAILED
    except AutoctlError as exc:
        print(f"autoctl: design failed: {exc}", file=sys.stderr)
        return EXIT_DESIGN_FAILED
    except KeyboardInterrupt:
        print("\nautoctl: interrupted; run the same command again to resume.", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
