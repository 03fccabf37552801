"""The autoctl command line: a short design, the report command, help and exit codes."""

from __future__ import annotations

import subprocess
import sys

import pytest

from support.plants import GAS_PREHEATER, QUADRUPLE_TANK

from autoctl.cli import EXIT_DESIGN_FAILED, EXIT_OK, EXIT_USER_ERROR, main


def _cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "autoctl.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def test_design_then_report_through_the_cli(tmp_path):
    out = tmp_path / "run"
    proc = _cli("design", GAS_PREHEATER, "--backend", "template", "--out", out, "--budget", "14", "--n-mesh", "2", "--seed", "1")
    assert proc.returncode == EXIT_OK, proc.stderr
    assert "objective J" in proc.stdout and "P<->m_out" in proc.stdout
    assert (out / "evidence.json").is_file() and (out / "report" / "report.md").is_file()
    assert "tuning [" in proc.stderr  # the progress bar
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
