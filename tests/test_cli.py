"""The autoctl command line: a short design, the report command, help and exit codes."""

from __future__ import annotations

import subprocess
import sys

import pytest

from support.plants import GAS_PREHEATER, QUADRUPLE_TANK

from autoctl.cli import EXIT_DESIGN_FAILED, EXIT_OK, EXIT_USER_ERROR, main


#: How long a CLI subprocess may hang before the test fails: not a share of a loaded machine.
HANG_GUARD_S = 3600


def _cli(*args, timeout=HANG_GUARD_S):
    return subprocess.run([sys.executable, "-m", "autoctl.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def test_design_then_report_through_the_cli(tmp_path):
    out = tmp_path / "run"
    proc = _cli("design", GAS_PREHEATER, "--backend", "template", "--out", out, "--budget", "14", "--n-mesh", "2", "--seed", "1")
    assert proc.returncode == EXIT_OK, proc.stderr
    assert "objective J" in proc.stdout and "P<->m_out" in proc.stdout
    assert (out / "evidence.json").is_file() and (out / "report" / "report.md").is_file()
    # Not a terminal: plain progress lines, one per event, no carriage returns or escape codes.
    assert "\r" not in proc.stderr and "\x1b[" not in proc.stderr
    for line in ("load: started", "generate pairing (probes the plant): attempt 1", "generate scenario: attempt 1",
                 "scenario: done", "tuning eval 1/14", "tuning eval 14/14", "replay: done", "report: done"):
        assert line in proc.stderr, line
    assert all(len(line) < 200 for line in proc.stderr.splitlines())
    (out / "report" / "report.md").unlink()
    proc = _cli("report", out)
    assert proc.returncode == EXIT_OK, proc.stderr
    assert (out / "report" / "report.md").is_file()


def test_quadruple_tank_through_the_cli(tmp_path):
    proc = _cli("design", QUADRUPLE_TANK, "--out", tmp_path / "qt", "--budget", "14", "--n-mesh", "2", "--quiet", "--no-report")
    assert proc.returncode == EXIT_OK, proc.stderr
    assert "y1<->v1" in proc.stdout


def test_help_reads_well():
    proc = _cli("--help")
    assert proc.returncode == 0 and "design" in proc.stdout and "Exit codes" in proc.stdout
    proc = _cli("design", "--help")
    assert "--budget" in proc.stdout and "--preset" in proc.stdout


def test_user_errors_have_their_own_exit_code(tmp_path, capsys):
    assert main(["design", str(tmp_path / "missing.py"), "--out", str(tmp_path / "o")]) == EXIT_USER_ERROR
    assert "no such file" in capsys.readouterr().err
    assert main(["design", str(GAS_PREHEATER), "--out", str(tmp_path / "o"), "--budget", "2"]) == EXIT_USER_ERROR
    assert "budget" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "nothing")]) == EXIT_USER_ERROR
    proc = _cli("design", GAS_PREHEATER)  # --out missing: argparse error
    assert proc.returncode == EXIT_USER_ERROR and "--out" in proc.stderr
    assert EXIT_DESIGN_FAILED not in (EXIT_OK, EXIT_USER_ERROR)


def test_a_design_failure_has_its_own_exit_code(tmp_path, capsys, monkeypatch):
    import autoctl.orchestration.design  # noqa: F401  (loads the module the CLI calls)
    from autoctl.errors import GenerationError
    design_module = sys.modules["autoctl.orchestration.design"]

    def failing_design(*args, **kwargs):
        raise GenerationError("task 'pairing': no valid module after 6 attempts")

    monkeypatch.setattr(design_module, "design", failing_design)
    assert main(["design", str(GAS_PREHEATER), "--out", str(tmp_path / "o"), "--quiet"]) == EXIT_DESIGN_FAILED
    assert "design failed" in capsys.readouterr().err


def test_time_scale_and_box_flags_reach_the_design(tmp_path, monkeypatch):
    import autoctl.orchestration.design  # noqa: F401
    design_module = sys.modules["autoctl.orchestration.design"]
    seen = {}

    def recording_design(model, backend, config=None, **options):
        seen.update(config.model_dump())
        raise KeyboardInterrupt  # stop before any work; the CLI answers 130

    monkeypatch.setattr(design_module, "design", recording_design)
    code = main(["design", str(QUADRUPLE_TANK), "--out", str(tmp_path / "o"), "--dt", "0.5", "--max-horizon", "900",
                 "--kp-box", "0.2,5", "--ki-box", "0.1,10", "--quiet"])
    assert code == 130
    assert seen["dt_control_s"] == 0.5 and seen["max_horizon"] == 900.0
    assert seen["kp_factors"] == (0.2, 5.0) and seen["ki_factors"] == (0.1, 10.0)
    assert seen["preset"] == "auto"


def test_a_malformed_box_flag_is_a_user_error(tmp_path):
    proc = _cli("design", QUADRUPLE_TANK, "--out", tmp_path / "o", "--kp-box", "5,0.2")
    assert proc.returncode == EXIT_USER_ERROR and "0 < LO < HI" in proc.stderr
def test_json_summary_and_quiet(tmp_path):
    import json

    out = tmp_path / "run"
    proc = _cli("design", GAS_PREHEATER, "--out", out, "--budget", "14", "--n-mesh", "2", "--quiet", "--json",
                "--no-report")
    assert proc.returncode == EXIT_OK, proc.stderr
    assert proc.stderr == ""  # --quiet
    summary = json.loads(proc.stdout)  # nothing but the JSON on stdout
    evidence = json.loads((out / "evidence.json").read_text())
    assert summary["evaluations"] == 14 and summary["best_index"] == evidence["tuning"]["best_index"]
    assert summary["best_evaluation"] == summary["best_index"] + 1
    assert summary["objective"]["optimized"] == evidence["comparison"]["optimized"]["metrics"]["objective"]
    assert summary["pairing"] == [{"cv": "P", "mv": "m_out"}, {"cv": "T", "mv": "Q"}]


def test_bad_out_folders_are_named_errors_without_a_traceback(tmp_path):
    (tmp_path / "a_file").write_text("x")
    cases = {"": "out_dir (--out): is empty",
             str(tmp_path / "a_file"): "is a file, not a folder",
             str(tmp_path / "a_file" / "run"): "which is a file",
             "/sys/kernel/autoctl-run": "cannot be written"}
    for out, expected in cases.items():
        proc = _cli("design", GAS_PREHEATER, "--out", out, "--budget", "14", "--n-mesh", "2", "--quiet")
        assert proc.returncode == EXIT_USER_ERROR, (out, proc.stderr)
        assert expected in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path.parent / "autoctl-runs").exists()


def test_two_concurrent_designs_into_one_folder_the_second_is_refused(tmp_path):
    import time

    from autoctl.runfolder import EvaluationLog

    out = tmp_path / "shared"
    args = [sys.executable, "-m", "autoctl.cli", "design", str(GAS_PREHEATER), "--out", str(out), "--budget", "30",
            "--n-mesh", "2", "--quiet", "--no-report"]
    first = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    guard = time.monotonic() + HANG_GUARD_S
    while not (out / ".autoctl.lock.holder.json").exists():  # the event: the first run holds the folder
        assert first.poll() is None, first.stderr.read()
        assert time.monotonic() < guard, "hung: the first run never took the folder"
        time.sleep(0.05)
    second = subprocess.run(args, capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert first.wait(timeout=HANG_GUARD_S) == EXIT_OK, first.stderr.read()
    assert second.returncode == EXIT_USER_ERROR, second.stderr
    assert f"is in use by another autoctl run: pid {first.pid}" in second.stderr and "--out" in second.stderr
    assert "Fix: pass the history" not in second.stderr
    assert [r.index for r in EvaluationLog(out / "evaluations.jsonl").read()] == list(range(30))  # no index twice


@pytest.mark.allow_network
def test_a_budget_too_small_costs_no_request_through_the_cli(openai_server, tmp_path):
    import os

    env = {**os.environ, "OPENAI_API_KEY": "sk-test-cli"}
    proc = subprocess.run([sys.executable, "-m", "autoctl.cli", "design", str(GAS_PREHEATER), "--backend",
                           "litellm:openai/test-model", "--api-base", openai_server.url + "/v1", "--out",
                           str(tmp_path / "o"), "--budget", "5"], capture_output=True, text=True, timeout=HANG_GUARD_S, env=env)
    assert proc.returncode == EXIT_USER_ERROR
    assert "budget (--budget): must be an integer of at least" in proc.stderr and "TuningConfig" not in proc.stderr
    assert openai_server.requests == []


def test_margin_and_trust_region_flags_are_checked_before_any_work(tmp_path, capsys):
    out = tmp_path / "flags"
    code = main(["design", str(GAS_PREHEATER), "--out", str(out), "--max-ms", "0.5", "--quiet"])
    assert code == EXIT_USER_ERROR
    assert "MarginRequirements.max_sensitivity_peak" in capsys.readouterr().err
    assert not (out / "generated").exists()


def test_campaign_errors_name_the_spec_field(tmp_path, capsys):
    spec = tmp_path / "c.toml"
    spec.write_text(f'out = "o"\nplants = ["{QUADRUPLE_TANK}"]\npresets = ["paper", "fastest"]\n')
    assert main(["campaign", str(spec)]) == EXIT_USER_ERROR
    assert f"{spec}: presets[1]: " in capsys.readouterr().err
    assert main(["campaign", str(tmp_path / "missing.toml")]) == EXIT_USER_ERROR
    assert "no such campaign file" in capsys.readouterr().err
    spec.write_text(f'out = "o"\nplants = ["{QUADRUPLE_TANK}"]\n')
    assert main(["campaign", str(spec), "--status"]) == EXIT_OK
    assert "0/1 designs (0 completed, 0 failed, 0 interrupted, 1 pending)" in capsys.readouterr().out


@pytest.mark.allow_network
def test_an_unreachable_scheduler_is_a_user_error(tmp_path, capsys):
    spec = tmp_path / "c.toml"
    spec.write_text(f'out = "o"\nplants = ["{QUADRUPLE_TANK}"]\n')
    assert main(["campaign", str(spec), "--scheduler", "tcp://127.0.0.1:9", "--quiet"]) == EXIT_USER_ERROR
    assert "cannot reach a Dask scheduler" in capsys.readouterr().err


# ---------------------------------------------------------------------- one top-level handler
def _fail_at_load(monkeypatch, exc):
    from autoctl.orchestration import stages

    def load(*args, **kwargs):  # where an error surfaces does not matter to the handler: fail at once
        raise exc

    monkeypatch.setattr(stages, "load", load)


@pytest.mark.parametrize("exc, code, words", [
    (OSError(28, "No space left on device", "/full/disk/trajectories.npz"), 5,
     ["No space left on device", "/full/disk/trajectories.npz", "errno 28 ENOSPC", "free space"]),
    (PermissionError(13, "Permission denied", "/ro/evidence.json"), 5, ["Permission denied", "errno 13 EACCES"]),
    (ZeroDivisionError("division by zero"), 1, ["unexpected error: ZeroDivisionError", "--debug"]),
])
def test_host_and_unexpected_errors_are_one_named_message_without_a_traceback(tmp_path, capsys, monkeypatch,
                                                                              exc, code, words):
    from autoctl.cli import EXIT_CODES

    _fail_at_load(monkeypatch, exc)
    args = ["design", str(GAS_PREHEATER), "--out", str(tmp_path / "run"), "--budget", "14", "--n-mesh", "2",
            "--quiet", "--no-report"]
    assert main(args) == code and code in EXIT_CODES
    err = capsys.readouterr().err
    assert "Traceback" not in err and all(w in err for w in words), err
    assert main(["--debug", *args]) == code
    assert "Traceback (most recent call last)" in capsys.readouterr().err


def test_a_closed_stdout_is_named_once_without_a_traceback(tmp_path):
    spec = tmp_path / "c.toml"
    spec.write_text(f'out = "o"\nplants = ["{QUADRUPLE_TANK}"]\n')
    script = ("import os, sys\nr, w = os.pipe()\nos.close(r)\nos.dup2(w, 1)\n"
              "from autoctl.cli import main\nsys.exit(main(sys.argv[1:]))\n")
    done = subprocess.run([sys.executable, "-c", script, "campaign", str(spec), "--status"], capture_output=True,
                          text=True, timeout=HANG_GUARD_S)
    assert done.returncode == 141, done.stderr
    assert "stdout was closed" in done.stderr and "Traceback" not in done.stderr
    assert "Exception ignored" not in done.stderr


def test_exit_codes_are_documented_in_help_and_quickstart():
    from autoctl.cli import EXIT_CODES, _parser
    from support.plants import REPO

    text = _parser().format_help()
    quickstart = (REPO / "docs" / "quickstart.md").read_text()
    for code in EXIT_CODES:
        assert f"{code} " in text.split("Exit codes:")[1]
        assert f"| {code} |" in quickstart, code


def test_a_campaign_out_that_is_a_file_is_a_named_error(tmp_path, capsys):
    (tmp_path / "o").write_text("not a folder")
    spec = tmp_path / "c.toml"
    spec.write_text(f'out = "o"\nplants = ["{QUADRUPLE_TANK}"]\n')
    assert main(["campaign", str(spec), "--quiet", "--scheduler", "serial"]) == EXIT_USER_ERROR
    err = capsys.readouterr().err
    assert "out: " in err and "is a file" in err and "Traceback" not in err


def test_a_budget_too_small_reads_as_the_quickstart_says(tmp_path, capsys):
    from support.plants import REPO

    assert main(["design", str(GAS_PREHEATER), "--out", str(tmp_path / "o"), "--budget", "5", "--quiet"]) == 2
    (line,) = [ln for ln in capsys.readouterr().err.splitlines() if "budget" in ln]
    assert f"`{line}`" in (REPO / "docs" / "quickstart.md").read_text(), line  # "for 0 parameters" no more


def test_main_called_from_python_leaves_the_heap_collectable(monkeypatch, tmp_path):
    """The design freezes the heap for a one-shot process; main(argv) from Python code undoes it
    (a frozen heap is never collected: an embedding program, or the next test, would inherit it)."""
    import gc

    import autoctl.cli as cli

    def frozen_run(args, started):
        gc.freeze()
        return cli.EXIT_OK

    monkeypatch.setattr(cli, "_run", frozen_run)
    assert gc.get_freeze_count() == 0
    assert cli.main(["report", str(tmp_path)]) == cli.EXIT_OK
    assert gc.get_freeze_count() == 0
