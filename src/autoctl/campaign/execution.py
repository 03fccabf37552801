"""Run a campaign on Dask: each design one task, each task its own run folder.

* The default cluster is a :class:`distributed.LocalCluster` sized to the machine: one worker
  *process* per core, one thread each (the engine and torch are CPU-bound, and a design's sandbox
  children need their own process). ``scheduler="tcp://host:8786"`` (or ``DASK_SCHEDULER_ADDRESS``)
  uses an existing cluster; ``scheduler="serial"`` runs every design in this process, one after
  the other (debugging, benchmarks).
* A design is finished when its run folder holds ``campaign-design.json`` for the same task. A rerun
  skips finished designs and resubmits the rest; an interrupted design resumes from its
  ``evaluations.jsonl`` (design()'s own resume). A task whose worker died is rescheduled by Dask
  (``distributed.scheduler.allowed-failures``); one that raised an unexpected error is retried
  (``retries``) and, if it still fails, becomes an ``error`` row that the next rerun tries again.
  A design that fails for a reason rerunning cannot change (a user error, no valid generated
  artifact, a CV that never settles) is finished, with status ``failed``.
* Only one runner per campaign folder at a time (a lock file beside the table).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import logging
import os
import socket
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from ..errors import AutoctlError, GenerationError, RunFolderError, ScenarioError, UserInputError
from ..evidence.atomic import atomic_write_text
from .results import MARKER_NAME, collect_rows, is_finished, is_success, outcome_from_evidence, read_marker, run_dir_of, write_table
from .spec import Campaign, DesignTask, LLMLimits, campaign_json

log = logging.getLogger(__name__)

LOCK_NAME = ".campaign.lock"
#: Retries of a task that raised (a worker that died is Dask's allowed-failures, not this).
TASK_RETRIES = 2


@dataclass
class CampaignRun:
    """What :func:`run_campaign` returns: the rows, what ran and what was skipped."""

    out_dir: Path
    rows: list[dict[str, Any]]
    ran: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    errors: dict[str, str] = field(default_factory=dict)
    wall_time_s: float = 0.0
    table: Path | None = None
    report: Path | None = None


def campaign_key(out_dir: Path) -> str:
    """Names the campaign's shared Dask primitives (LLM semaphore, rate lock); one per folder."""
    return "autoctl-" + hashlib.sha256(str(Path(out_dir).resolve()).encode()).hexdigest()[:12]


def machine_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def run_campaign(
    campaign: Campaign,
    *,
    scheduler: str | None = None,
    n_workers: int | None = None,
    on_design: Callable[[str, dict[str, Any]], None] | None = None,
    write_report: bool = True,
    retry_failed: bool = False,
) -> CampaignRun:
    """Run every unfinished design of ``campaign``; write ``campaign.csv`` and the report.

    Args:
        campaign: the spec (validated and expanded here, before anything runs).
        scheduler: ``None`` (``DASK_SCHEDULER_ADDRESS`` if set, else a LocalCluster), a scheduler
            address ``tcp://host:8786``, or ``"serial"`` (this process, one design after another).
        n_workers: LocalCluster size (default: one per core).
        on_design: called as ``f(design_id, marker_or_error)`` when a design finishes.
        write_report: also write ``report.md`` and its figures.
        retry_failed: run designs whose earlier run failed (status ``failed``) again.

    Raises:
        UserInputError: a bad spec, an unreachable scheduler, or another runner on the same folder.
        KeyboardInterrupt: passed on after the cluster is shut down; a rerun resumes.
    """
    from filelock import FileLock, Timeout

    t_start = time.perf_counter()
    tasks = campaign.expand()
    out_dir = campaign.out_dir
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise UserInputError("out", f"{out_dir} is a file, or lies under one, not a folder.",
                             "set the campaign's 'out' to a folder name, or move the file away.") from None
    except OSError as exc:
        raise UserInputError("out", f"{out_dir} cannot be created: {exc.strerror or exc}.",
                             "set the campaign's 'out' to a folder you can write to.") from None
    lock = FileLock(str(out_dir / LOCK_NAME))
    try:
        lock.acquire(timeout=0)
    except Timeout:
        raise UserInputError("out", f"another autoctl campaign is running on {out_dir}.",
                             "wait for it (autoctl campaign --status SPEC.toml) or choose another 'out' folder.") from None
    try:
        atomic_write_text(out_dir / "campaign.json", campaign_json(campaign, tasks))
        run = CampaignRun(out_dir=out_dir, rows=[])
        todo = []
        for task in tasks:
            done = is_finished(out_dir, task)
            if done and retry_failed and (read_marker(run_dir_of(out_dir, task)) or {}).get("status") == "failed":
                (run_dir_of(out_dir, task) / MARKER_NAME).unlink()
                done = False
            (run.skipped if done else todo).append(task)
        run.skipped = [t.design_id for t in run.skipped]
        key = campaign_key(out_dir)
        address = scheduler if scheduler is not None else os.environ.get("DASK_SCHEDULER_ADDRESS") or None
        if todo:
            if address == "serial":
                _run_serially(todo, out_dir, key, campaign.llm, run, on_design)
            else:
                _run_on_dask(todo, out_dir, key, campaign.llm, run, on_design, address, n_workers)
        run.rows = collect_rows(out_dir, tasks, run.errors)
        run.table = write_table(out_dir, run.rows)
        if write_report:
            from .report import write_campaign_report

            run.report = write_campaign_report(out_dir, run.rows, title=campaign.name)
        run.wall_time_s = time.perf_counter() - t_start
        return run
    finally:
        lock.release()


def _run_serially(todo, out_dir, key, limits, run, on_design) -> None:
    for task in todo:
        marker = execute_design(task.model_dump_json(), str(run_dir_of(out_dir, task)), key, limits.model_dump_json())
        run.ran.append(task.design_id)
        if on_design is not None:
            on_design(task.design_id, marker)


def _run_on_dask(todo, out_dir, key, limits, run, on_design, address, n_workers) -> None:
    from distributed import Variable, as_completed

    from .llm_limits import next_start_variable_name

    from .llm_limits import needs_limits

    # Workers keep provider keys only when a design talks to a provider from there.
    with dask_client(address, n_workers, keep_secrets=any(needs_limits(t.backend) for t in todo)) as client:
        Variable(next_start_variable_name(key), client=client).set(0.0)
        futures = {}
        for task in todo:
            future = client.submit(execute_design, task.model_dump_json(), str(run_dir_of(out_dir, task)), key,
                                   limits.model_dump_json(), key=f"autoctl-design-{task.design_id}-{os.urandom(4).hex()}",
                                   retries=TASK_RETRIES, pure=False)
            futures[future] = task.design_id
        try:
            for future in as_completed(futures):
                design_id = futures[future]
                run.ran.append(design_id)
                if future.status == "error":
                    exc = future.exception()
                    run.errors[design_id] = f"{type(exc).__name__}: {exc}"
                    result: Any = run.errors[design_id]
                else:
                    result = future.result()
                if on_design is not None:
                    on_design(design_id, result)
        except BaseException:
            # On an existing cluster the tasks would otherwise keep running after we leave.
            client.cancel(list(futures))
            raise


def _scheduler_security(address: str):
    """The security an explicit scheduler needs: ``tls://`` with Dask's TLS settings, or a warning.

    An unauthenticated ``tcp://`` scheduler lets anyone who can reach it (any local user, for a
    loopback address) run code in its workers, which hold the campaign's provider keys.
    """
    import dask

    if address.startswith("tls://"):
        missing = [key for key in ("distributed.comm.tls.ca-file", "distributed.comm.tls.client.cert")
                   if not dask.config.get(key, None)]
        if missing:
            raise UserInputError("--scheduler", f"{address} needs TLS credentials, and {', '.join(missing)} "
                                 "is not set.", "set DASK_DISTRIBUTED__COMM__TLS__CA_FILE and "
                                 "DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT (and __KEY), see docs/campaigns.md.")
        return None  # Client reads them from the Dask configuration
    log.warning("campaign: the scheduler %s is not authenticated (no tls://): anyone who can connect to it can "
                "run code in its workers and read their environment; see docs/campaigns.md", address)
    return None


@contextmanager
def dask_client(address: str | None, n_workers: int | None = None, *, keep_secrets: bool = True):
    """A Dask client: to ``address``, or to a new, authenticated LocalCluster (processes, one thread each).

    The LocalCluster listens on loopback with TLS and a temporary per-campaign certificate
    (``distributed.security.Security.temporary()``, held in memory by this process and its workers
    only): a client without it, such as another local user, cannot connect. Unless
    ``keep_secrets``, the workers drop credential-like environment variables (:mod:`.worker_secrets`).
    """
    from distributed import Client, LocalCluster

    if address:
        security = _scheduler_security(address)
        try:
            client = Client(address, timeout="10s", security=security)
        except (OSError, TimeoutError) as exc:
            raise UserInputError("--scheduler", f"cannot reach a Dask scheduler at {address} ({exc}).",
                                 "start one with `dask scheduler` and workers with `dask worker ADDRESS` "
                                 "(docs/campaigns.md), or leave --scheduler out for a local cluster.") from None
        with client:
            yield client
        return
    n = n_workers or machine_cores()
    # Loopback only, dashboard on a free port: a local cluster serves nobody else, and a fixed
    # 8787 collides with anyone else's cluster on a shared machine.
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1", protocol="tls://",
                      security=_temporary_security(), dashboard_address="127.0.0.1:0",
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        if not keep_secrets:
            from .worker_secrets import ScrubSecrets

            client.register_plugin(ScrubSecrets())
        yield client


def _temporary_security():
    """A fresh self-signed certificate for this campaign's cluster (needs ``cryptography``)."""
    try:
        from distributed.security import Security

        return Security.temporary()
    except ImportError:
        raise UserInputError("cluster", "the local Dask cluster authenticates with a temporary TLS certificate, "
                             "which needs the 'cryptography' package.",
                             "pip install cryptography, or run with --scheduler serial.") from None


def execute_design(task_json: str, run_dir: str, key: str, limits_json: str) -> dict[str, Any]:
    """Run one design where this is called (a Dask worker, or this process) and mark it finished.

    Returns the marker written to ``<run_dir>/campaign-design.json``. A task that already has its
    marker (an earlier try finished just before its worker died) returns it without running again.
    """
    from .adapter import run_design_task
    from .llm_limits import LimitedBackend, needs_limits

    task = DesignTask.model_validate_json(task_json)
    folder = Path(run_dir)
    marker = read_marker(folder)
    if marker is not None and marker.get("task_sha256") == task.task_sha256:
        return marker
    backend = None
    if needs_limits(task.backend):
        from ..backends.registry import resolve_backend

        inner = resolve_backend(task.backend, **dict(task.design_options.get("backend_options") or {}))
        backend = LimitedBackend(inner, LLMLimits.model_validate_json(limits_json), key)
    t0 = time.perf_counter()
    with MemorySampler() as memory:
        try:
            result = run_design_task(task, folder, backend)
            status, error, outcome = "completed", None, outcome_from_evidence(result.evidence)
        except RunFolderError:
            raise  # busy (another process runs this design) or unwritable: not finished, retried, rerun
        except (UserInputError, GenerationError, ScenarioError) as exc:
            status, error, outcome = "failed", f"{type(exc).__name__}: {exc}", {}
        except AutoctlError:
            raise  # e.g. a backend that could not answer: worth a retry, not a finished design
    marker = {
        "design_id": task.design_id, "task_sha256": task.task_sha256, "task": task.model_dump(mode="json"),
        "status": status, "success": is_success(status, outcome), "outcome": outcome, "error": error,
        "wall_time_s": time.perf_counter() - t0, "memory": memory.summary(),
        "worker": f"{socket.gethostname()}:{os.getpid()}",
        "finished_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    import json

    atomic_write_text(folder / MARKER_NAME, json.dumps(marker, indent=1))
    return marker


class MemorySampler:
    """Resident memory of this process (and, separately, its sandbox children) during a design.

    Sampled every 0.1 s in a thread: the peak of a short-lived sandbox child would be missed by a
    before/after reading. Figures in MiB.
    """

    def __init__(self, interval_s: float = 0.1) -> None:
        import psutil

        self.interval_s = interval_s
        self.process = psutil.Process()
        self.start_mb = self.peak_mb = self.process.memory_info().rss / 2**20
        self.children_peak_mb = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True, name="autoctl-memory-sampler")

    def _sample(self) -> None:
        import psutil

        while not self._stop.wait(self.interval_s):
            try:
                self.peak_mb = max(self.peak_mb, self.process.memory_info().rss / 2**20)
                children = 0.0
                for child in self.process.children(recursive=True):
                    try:
                        children += child.memory_info().rss / 2**20
                    except psutil.Error:  # a child that just exited
                        pass
                self.children_peak_mb = max(self.children_peak_mb, children)
            except psutil.Error:
                pass

    def __enter__(self) -> "MemorySampler":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        self.peak_mb = max(self.peak_mb, self.process.memory_info().rss / 2**20)

    def summary(self) -> dict[str, float]:
        return {"rss_start_mb": round(self.start_mb, 1), "rss_peak_mb": round(self.peak_mb, 1),
                "design_rss_increase_mb": round(self.peak_mb - self.start_mb, 1),
                "sandbox_rss_peak_mb": round(self.children_peak_mb, 1)}
