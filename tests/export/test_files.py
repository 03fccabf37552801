"""``autoctl export``: refusals are named errors with a fix and exit code 2, never a traceback."""

from __future__ import annotations

import json

import pytest

from autoctl.cli import EXIT_USER_ERROR, main
from autoctl.errors import ExportError
from autoctl.export.files import export_run


def test_export_of_a_failed_run_exits_2_with_the_reason_and_the_fix(gas_run, tmp_path, capsys):
    failed = tmp_path / "failed"
    failed.mkdir()
    evidence = json.loads((gas_run.out_dir / "evidence.json").read_text())
    evidence.update(status="failed", failure={"stage": "generate", "error_type": "GenerationError",
                                              "message": "no valid pairing within the repair budget"})
    (failed / "evidence.json").write_text(json.dumps(evidence))
    for fmt in ("c", "st"):
        assert main(["export", str(failed), "--to", fmt, "--out", str(tmp_path / fmt)]) == EXIT_USER_ERROR
        err = capsys.readouterr().err
        assert "failed at stage 'generate'" in err and "Fix:" in err and "Traceback" not in err
        assert not (tmp_path / fmt).exists(), "nothing is written for a refused export"


def test_export_of_a_folder_without_a_run_or_to_an_unknown_format(tmp_path, capsys):
    assert main(["export", str(tmp_path), "--to", "c", "--out", str(tmp_path / "c")]) == EXIT_USER_ERROR
    assert "no evidence.json" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        main(["export", str(tmp_path), "--to", "fortran", "--out", str(tmp_path / "f")])
    assert info.value.code == EXIT_USER_ERROR
    with pytest.raises(ExportError, match="not an export format"):
        export_run(tmp_path, to="fortran", out_dir=tmp_path / "f")
