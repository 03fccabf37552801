"""Campaign execution: skip and resume, a killed worker, Ctrl-C and rerun, a real scheduler and workers.

Every distributed run is compared with the serial reference (``serial_reference``): each design's
evidence must equal its serial twin, ignoring timings, paths and run history (``compare.py``).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from autoctl.campaign.compare import evidence_differences
from autoctl.campaign.execution import run_campaign
from autoctl.campaign.results import MARKER_NAME, read_marker, read_table, run_dir_of
from support.campaigns import SHORT_BUDGET, small_campaign

DASK = Path(sys.executable).with_name("dask")
#: Not a share of the machine that a step may take (these tests wait for events: a marker written, a
#: process ended), only how long a test may hang before it fails instead of blocking CI for ever.
HANG_GUARD_S = 3600.0


def _assert_same_evidence(campaign, reference) -> None:
    for task in campaign.expand():
        ours, theirs = run_dir_of(campaign.out_dir, task), run_dir_of(reference.out_dir, task)
        assert evidence_differences(ours, theirs) == [], task.design_id


def _log_lines(run_dir: Path) -> int:
    log = run_dir / "evaluations.jsonl"
    return sum(1 for line in log.read_text().splitlines() if line.strip()) if log.is_file() else 0


def _spec_file(campaign, path: Path) -> Path:
    """The campaign as a TOML file (what a user hands the CLI)."""
    lines = [f'name = "{campaign.name}"', f'out = "{campaign.out}"',
             "plants = [" + ", ".join(f'"{p}"' for p in campaign.plants) + "]",
             "presets = [" + ", ".join(f'"{p}"' for p in campaign.presets) + "]",
             f"seeds = {list(campaign.seeds)}", f"budgets = {list(campaign.budgets)}", "[design_options]",
             *[f"{k} = {json.dumps(v)}" for k, v in campaign.design_options.items()]]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_rerun_skips_finished_designs_and_the_markers_record_memory(serial_reference):
    run = run_campaign(serial_reference, scheduler="serial")
    assert run.ran == [] and len(run.skipped) == 4
    rows = read_table(serial_reference.out_dir / "campaign.csv")
    assert [r["status"] for r in rows] == ["completed"] * 4 and all(r["evaluations"] == SHORT_BUDGET for r in rows)
    assert (serial_reference.out_dir / "report.md").is_file()
    for task in serial_reference.expand():
        memory = read_marker(run_dir_of(serial_reference.out_dir, task))["memory"]
        assert memory["rss_peak_mb"] > 100 and memory["rss_peak_mb"] >= memory["rss_start_mb"]
        assert memory["sandbox_rss_peak_mb"] > 10  # the generated modules ran in sandbox children


@pytest.mark.slow
@pytest.mark.allow_network
def test_killing_a_worker_mid_campaign_still_gives_the_uninterrupted_evidence(tmp_path, serial_reference):
    from distributed import Client, LocalCluster

    campaign = small_campaign(tmp_path / "killed", seeds=[0])
    tasks = campaign.expand()
    killed: dict[str, object] = {}

    def kill_a_worker_mid_design(client: Client, stop: threading.Event) -> None:
        while not stop.is_set():
            for task in tasks:
                folder = run_dir_of(campaign.out_dir, task)
                if _log_lines(folder) >= 3 and not (folder / MARKER_NAME).exists():
                    for address, keys in client.processing().items():
                        if any(task.design_id in str(k) for k in keys):
                            pid = client.run(os.getpid, workers=[address])[address]
                            killed.update(design_id=task.design_id, pid=pid, evaluations=_log_lines(folder))
                            os.kill(pid, signal.SIGKILL)
                            return
            time.sleep(0.05)

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                      host="127.0.0.1") as cluster, Client(cluster) as client:
        stop = threading.Event()
        killer = threading.Thread(target=kill_a_worker_mid_design, args=(client, stop), daemon=True)
        killer.start()
        try:
            run = run_campaign(campaign, scheduler=cluster.scheduler_address, write_report=False)
        finally:
            stop.set()
            killer.join(timeout=10)
    assert killed, "no design was caught mid-run"
    assert [r["status"] for r in run.rows] == ["completed"] * 2 and run.errors == {}
    task = next(t for t in tasks if t.design_id == killed["design_id"])
    marker = read_marker(run_dir_of(campaign.out_dir, task))
    assert marker["worker"].split(":")[-1] != str(killed["pid"])  # finished by another worker process
    optimize = json.loads((run_dir_of(campaign.out_dir, task) / "stages" / "optimize.json").read_text())
    assert optimize["summary"]["resumed_from"] >= 3  # resumed from the killed run's log, not started over
    _assert_same_evidence(campaign, serial_reference)


@pytest.mark.slow
def test_ctrl_c_then_rerun_runs_only_the_unfinished_designs(tmp_path, serial_reference):
    campaign = small_campaign(tmp_path / "interrupted")
    spec = _spec_file(campaign, tmp_path / "campaign.toml")
    tasks = campaign.expand()
    # One worker: Ctrl-C lets the design that is running finish (the worker drains its task while the
    # cluster shuts down), so with two workers a quiet machine could finish all four before the
    # cancel; with one, at least the last design is still unstarted.
    # The child gets Ctrl-C's default action even where this test runs with SIGINT ignored (a
    # background job of a shell without job control): Python then turns it into KeyboardInterrupt.
    proc = subprocess.Popen([sys.executable, "-m", "autoctl.cli", "campaign", str(spec), "--workers", "1", "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    # Wait for the event (one design finished, the next one tuning), however loaded the machine is.
    guard = time.monotonic() + HANG_GUARD_S
    finished: list[str] = []
    while proc.poll() is None:
        finished = [t.design_id for t in tasks if (run_dir_of(campaign.out_dir, t) / MARKER_NAME).exists()]
        started = [t for t in tasks if t.design_id not in finished and _log_lines(run_dir_of(campaign.out_dir, t)) >= 2]
        if finished and started:
            break
        assert time.monotonic() < guard, f"hung: no design finished and the next one started in {HANG_GUARD_S:g} s"
        time.sleep(0.05)
    if proc.poll() is not None:
        _, stderr = proc.communicate()
        pytest.fail(f"the campaign ended (exit {proc.returncode}) before one design had finished while the next "
                    f"one was tuning; finished: {finished}; stderr: {stderr[-2000:]}")
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=HANG_GUARD_S)  # the running design drains first
    assert proc.returncode == 130, stderr
    assert "run the same command again to resume" in stderr
    done_before = {t.design_id: (run_dir_of(campaign.out_dir, t) / MARKER_NAME).read_text() for t in tasks
                   if (run_dir_of(campaign.out_dir, t) / MARKER_NAME).exists()}
    assert 0 < len(done_before) < len(tasks)
    rerun = run_campaign(campaign, scheduler="serial", write_report=False)
    assert sorted(rerun.skipped) == sorted(done_before)
    assert sorted(rerun.ran) == sorted(t.design_id for t in tasks if t.design_id not in done_before)
    for design_id, text in done_before.items():  # finished designs were not touched
        assert (campaign.out_dir / "designs" / design_id / MARKER_NAME).read_text() == text
    _assert_same_evidence(campaign, serial_reference)


@pytest.mark.slow
@pytest.mark.allow_network
def test_a_campaign_on_a_separately_started_scheduler_and_workers(tmp_path, serial_reference):
    scheduler_file = tmp_path / "scheduler.json"
    common = ["--no-dashboard", "--host", "127.0.0.1"]
    scheduler = subprocess.Popen([str(DASK), "scheduler", "--scheduler-file", str(scheduler_file), "--port", "0", *common],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers = None
    try:
        guard = time.monotonic() + HANG_GUARD_S
        while not scheduler_file.is_file():  # the event: the scheduler wrote its address
            assert scheduler.poll() is None, f"the dask scheduler exited with {scheduler.returncode}"
            assert time.monotonic() < guard, "hung: the dask scheduler never wrote its address"
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        workers = subprocess.Popen([str(DASK), "worker", "--scheduler-file", str(scheduler_file), "--nworkers", "1",
                                    "--nthreads", "1", *common], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        campaign = small_campaign(tmp_path / "remote", seeds=[0])
        spec = _spec_file(campaign, tmp_path / "campaign.toml")
        proc = subprocess.run([sys.executable, "-m", "autoctl.cli", "campaign", str(spec), "--scheduler", address],
                              capture_output=True, text=True, timeout=HANG_GUARD_S)
        assert proc.returncode == 0, proc.stderr
        assert "ran 2, skipped 0" in proc.stdout
        import psutil

        worker_pids = {str(p.pid) for p in psutil.Process(workers.pid).children(recursive=True)}
        for task in campaign.expand():
            marker = read_marker(run_dir_of(campaign.out_dir, task))
            assert marker["status"] == "completed"
            assert marker["worker"].split(":")[-1] in worker_pids  # ran in a `dask worker` process
        _assert_same_evidence(campaign, serial_reference)
        status = subprocess.run([sys.executable, "-m", "autoctl.cli", "campaign", "--status", str(spec)],
                                capture_output=True, text=True, timeout=HANG_GUARD_S)
        assert "2/2 designs (2 completed" in status.stdout and "done" in status.stdout
    finally:
        for proc in (workers, scheduler):
            if proc is not None:
                proc.terminate()
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    proc.kill()


@pytest.mark.slow
def test_the_shipped_example_campaign_succeeds_with_tiny_budgets(tmp_path):
    """The example its docs describe (24 designs) is built to succeed: every plant x preset x operating
    point of it designs (one seed each, the shortest budget; seeds only change the tuning)."""
    from autoctl.campaign.spec import load_campaign
    from support.plants import REPO

    spec = REPO / "examples" / "campaigns" / "presets_seeds_operating_points.toml"
    example = load_campaign(spec)
    tasks = example.expand()
    assert len(tasks) == 24  # docs/campaigns.md: "runs the 24 designs of the example"
    assert "24 designs" in (REPO / "docs" / "campaigns.md").read_text()
    tiny = example.model_copy(update={"out": str(tmp_path / "example"), "seeds": [0], "budgets": [10],
                                      "design_options": {**example.design_options, "n_mesh": 0, "jit": False}})
    run = run_campaign(tiny, scheduler="serial", write_report=False)
    statuses = {r["design_id"]: r["status"] for r in run.rows}
    assert len(statuses) == 8 and set(statuses.values()) == {"completed"}, statuses
