"""Campaign progress read from the folder: finished, started (running or interrupted), pending."""

from __future__ import annotations

import io
import json

from filelock import FileLock

from autoctl.campaign.execution import LOCK_NAME
from autoctl.campaign.results import MARKER_NAME, run_dir_of
from autoctl.campaign.spec import campaign_json, load_campaign
from autoctl.campaign.status import campaign_progress, render, runner_active, watch
from support.campaigns import SHORT_BUDGET, small_campaign


def _fake_folder(campaign):
    tasks = campaign.expand()
    campaign.out_dir.mkdir(parents=True, exist_ok=True)
    (campaign.out_dir / "campaign.json").write_text(campaign_json(campaign, tasks))  # as a runner writes it
    done, started = run_dir_of(campaign.out_dir, tasks[0]), run_dir_of(campaign.out_dir, tasks[1])
    done.mkdir(parents=True)
    (done / MARKER_NAME).write_text(json.dumps({"task_sha256": tasks[0].task_sha256, "status": "completed",
                                                "outcome": {"evaluations": SHORT_BUDGET}}))
    started.mkdir(parents=True)
    (started / "evaluations.jsonl").write_text("{}\n" * 4)
    return tasks


def test_progress_counts_designs_and_credits_started_ones_by_their_evaluations(tmp_path):
    campaign = small_campaign(tmp_path)
    _fake_folder(campaign)
    progress = campaign_progress(campaign)
    assert (progress.total, progress.completed, progress.started, progress.pending) == (4, 1, 1, 2)
    assert progress.evaluations == SHORT_BUDGET + 4
    assert progress.fraction == (1 + 4 / SHORT_BUDGET) / 4
    assert not progress.running
    assert "1/4 designs (1 completed, 0 failed, 1 interrupted, 2 pending)" in render(progress)


def test_a_held_campaign_lock_means_a_runner_is_active(tmp_path):
    campaign = small_campaign(tmp_path)
    _fake_folder(campaign)
    lock = FileLock(str(campaign.out_dir / LOCK_NAME))
    with lock:
        assert runner_active(campaign.out_dir)
        assert "1 started" in render(campaign_progress(campaign))
    assert not runner_active(campaign.out_dir)


def test_status_prints_once_when_nothing_runs(tmp_path):
    campaign = small_campaign(tmp_path)
    stream = io.StringIO()
    progress = watch(campaign, stream=stream, interval_s=0.01)
    assert progress.pending == 4 and stream.getvalue().count("\n") == 1 and "not started" in stream.getvalue()


def test_status_stays_live_while_a_runner_holds_the_campaign(tmp_path):
    import threading
    import time

    campaign = small_campaign(tmp_path)
    tasks = _fake_folder(campaign)
    lock = FileLock(str(campaign.out_dir / LOCK_NAME))
    locked = threading.Event()

    def finish_a_design_then_stop():  # the "runner": takes and gives back the lock in its own thread
        lock.acquire()
        locked.set()
        time.sleep(0.3)
        folder = run_dir_of(campaign.out_dir, tasks[2])
        folder.mkdir(parents=True)
        (folder / MARKER_NAME).write_text(json.dumps({"task_sha256": tasks[2].task_sha256, "status": "failed"}))
        time.sleep(0.3)
        lock.release()

    runner = threading.Thread(target=finish_a_design_then_stop)
    runner.start()
    locked.wait(5)
    stream = io.StringIO()
    progress = watch(campaign, stream=stream, interval_s=0.05)
    runner.join()
    lines = stream.getvalue().splitlines()
    assert "1/4 designs" in lines[0] and "running" in lines[0]
    assert any("2/4 designs (1 completed, 1 failed" in line and "running" in line for line in lines)
    assert "stopped" in lines[-1] and progress.failed == 1


def test_status_never_executes_plant_code(tmp_path):
    # Issue 17: --status reads the folder; loading the spec's model files would run their code.

    from autoctl.cli import main
    from support.plants import QUADRUPLE_TANK

    marker = tmp_path / "executed"
    model = tmp_path / "model.py"
    model.write_text(f"open({str(marker)!r}, 'w').close()\n" + QUADRUPLE_TANK.read_text(encoding="utf-8"))
    spec = tmp_path / "c.toml"
    spec.write_text('out = "o"\nplants = ["model.py"]\npresets = ["paper", "simc"]\n')
    assert main(["campaign", str(spec), "--status"]) == 0
    assert not marker.exists()
    # After a run recorded its designs, the status reads them from campaign.json, still without loading.
    campaign = load_campaign(spec)
    tasks = campaign.expand()  # the runner's own expansion (this one does execute the model)
    marker.unlink()
    _fake_folder(campaign)
    marker.unlink(missing_ok=True)
    progress = watch(campaign, stream=io.StringIO(), live=False)
    assert (progress.total, progress.completed, progress.started) == (len(tasks), 1, 1)
    assert not marker.exists()
