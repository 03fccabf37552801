"""--out checks, the configuration diff, moving an old run aside, stale temporaries."""

from __future__ import annotations

import os

import pytest

from autoctl.errors import RunFolderError
from autoctl.runfolder import check_out_dir, clean_temporaries, configuration_differences, move_previous_run


def test_a_new_folder_is_created(tmp_path):
    assert check_out_dir(tmp_path / "a" / "b") == tmp_path / "a" / "b" and (tmp_path / "a" / "b").is_dir()


@pytest.mark.parametrize("value", ["", "   ", None])
def test_an_empty_out_is_refused(value):
    with pytest.raises(RunFolderError, match="is empty") as info:
        check_out_dir(value)
    assert info.value.field == "out_dir (--out)"


def test_a_file_or_a_path_under_a_file_is_refused(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(RunFolderError, match="is a file, not a folder"):
        check_out_dir(tmp_path / "f")
    with pytest.raises(RunFolderError, match="lies under .* which is a file"):
        check_out_dir(tmp_path / "f" / "run")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_an_unwritable_folder_is_refused(tmp_path):
    locked = tmp_path / "ro"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(RunFolderError, match="cannot be written: Permission denied"):
            check_out_dir(locked / "run")
        with pytest.raises(RunFolderError, match="cannot be written"):
            check_out_dir(locked)
    finally:
        locked.chmod(0o700)


def test_differences_name_the_changed_leaves():
    old = {"budget": 55, "engine": {"jit": True, "dt": 0.25}, "seed": 0}
    new = {"budget": 20, "engine": {"jit": True, "dt": 0.5}, "seed": 0, "q": 2}
    assert configuration_differences(old, new) == ["budget: 55 -> 20", "engine.dt: 0.25 -> 0.5", "q: '<absent>' -> 2"]


def test_moving_a_run_aside_keeps_its_files_and_leaves_the_cache(tmp_path):
    for name in ("run.json", "evidence.json", "evaluations.jsonl"):
        (tmp_path / name).write_text(name)
    (tmp_path / "report").mkdir()
    (tmp_path / "cache").mkdir()
    target = move_previous_run(tmp_path)
    assert target.parent == tmp_path / "previous"
    assert sorted(p.name for p in target.iterdir()) == ["evaluations.jsonl", "evidence.json", "report", "run.json"]
    assert (tmp_path / "cache").is_dir() and not (tmp_path / "run.json").exists()
    assert move_previous_run(tmp_path) is None


def test_stale_temporaries_are_removed_and_nothing_else(tmp_path):
    (tmp_path / "report" / "figures").mkdir(parents=True)
    stale = [tmp_path / "report" / "figures" / ".objective_trace.tmp.png", tmp_path / ".evidence.json.abc123.tmp",
             tmp_path / ".trajectories.tmp.npz"]
    kept = [tmp_path / "report" / "figures" / "objective_trace.png", tmp_path / "notes.tmp.txt", tmp_path / "evidence.json"]
    for path in stale + kept:
        path.write_text("x")
    assert sorted(clean_temporaries(tmp_path)) == sorted(stale)
    assert all(p.exists() for p in kept) and not any(p.exists() for p in stale)


@pytest.mark.skipif(not os.path.isdir("/sys/kernel"), reason="needs Linux sysfs")
def test_a_folder_on_a_filesystem_that_refuses_writes_is_refused():
    # Unlike permission bits, sysfs refuses even root: this case runs in every environment.
    with pytest.raises(RunFolderError, match="cannot be written: Operation not permitted"):
        check_out_dir("/sys/kernel/autoctl-run")
