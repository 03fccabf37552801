"""A campaign on a 2-worker LocalCluster against the same designs run serially in one process.

The campaign: every example plant x presets {auto, paper} x seeds {0, 1, 2}, template backend,
design()'s default budget (55 evaluations) or ``--budget``. The paper preset cannot serve every plant
(it probes open loop, so the unstable CSTR fails by design): such a design is a failed row in both
runs, and its failure evidence is compared like any other. Timed:

a. serial: ``run_campaign(scheduler="serial")``, every design one after another in this process;
b. distributed: ``run_campaign(n_workers=2)``, a fresh LocalCluster (2 processes, one thread each),
   cluster start-up included in the wall time.

Checked: every design's evidence equals its serial twin, ignoring timings, paths and run history
(``autoctl.campaign.compare``). Recorded: speed-up, load average before and after (the machine
is shared), memory per worker process (peak RSS) and per design (RSS increase of the worker
during the design; sandbox children at their peak). Run from the repository root::

    .venv/bin/python bench/bench_campaign.py                 # prints the table, writes JSON under --out
    .venv/bin/python bench/bench_campaign.py --budget 30     # shorter designs

Figures go to ``<out>/bench_campaign.json``; docs/benchmarks.md quotes a run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import time
from pathlib import Path

from autoctl.campaign.compare import evidence_differences
from autoctl.campaign.execution import machine_cores, run_campaign
from autoctl.campaign.results import read_marker, run_dir_of
from autoctl.campaign.spec import Campaign

ROOT = Path(__file__).resolve().parents[1]


def _campaign(out: Path, budget: int | None) -> Campaign:
    return Campaign(name="bench", out=str(out), plants=[str(ROOT / "examples" / "*" / "*_model.py")],
                    presets=["auto", "paper"], seeds=[0, 1, 2], budgets=[budget])


def _timed(campaign: Campaign, **kwargs) -> tuple[float, dict[str, str], tuple[float, float, float], tuple[float, float, float]]:
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    run = run_campaign(campaign, write_report=False, **kwargs)
    wall = time.perf_counter() - t0
    return wall, {r["design_id"]: r["status"] for r in run.rows}, load_before, os.getloadavg()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=None, help="evaluations per design (default: design()'s, 55)")
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "bench_campaign", help="scratch folder")
    args = parser.parse_args()
    shutil.rmtree(args.out, ignore_errors=True)
    serial, distributed = _campaign(args.out / "serial", args.budget), _campaign(args.out / "distributed", args.budget)
    tasks = serial.expand()
    print(f"{len(tasks)} designs, budget {args.budget}; {machine_cores()} cores; load average "
          f"{os.getloadavg()[0]:.2f} (1 min)")
    wall_d, status_d, load_d0, load_d1 = _timed(distributed, n_workers=2)
    print(f"distributed (LocalCluster, 2 workers): {wall_d:.1f} s")
    wall_s, status_s, load_s0, load_s1 = _timed(serial, scheduler="serial")
    assert status_d == status_s, "a design ended differently on the cluster than in one process"
    print(f"serial (one process):                  {wall_s:.1f} s")

    mismatches = {t.design_id: d for t in tasks
                  if (d := evidence_differences(run_dir_of(serial.out_dir, t), run_dir_of(distributed.out_dir, t)))}
    markers_d = [read_marker(run_dir_of(distributed.out_dir, t)) for t in tasks]
    markers_s = [read_marker(run_dir_of(serial.out_dir, t)) for t in tasks]
    per_worker: dict[str, float] = {}
    for m in markers_d:
        per_worker[m["worker"]] = max(per_worker.get(m["worker"], 0.0), m["memory"]["rss_peak_mb"])
    increases = [m["memory"]["design_rss_increase_mb"] for m in markers_d]
    sandboxes = [m["memory"]["sandbox_rss_peak_mb"] for m in markers_d]
    result = {
        "designs": len(tasks), "budget": args.budget, "cores": machine_cores(), "python": platform.python_version(),
        "serial_wall_s": round(wall_s, 1), "distributed_wall_s": round(wall_d, 1),
        "speed_up": round(wall_s / wall_d, 2),
        "design_wall_s_median": {"serial": round(statistics.median(m["wall_time_s"] for m in markers_s), 1),
                                 "distributed": round(statistics.median(m["wall_time_s"] for m in markers_d), 1)},
        "load_average_1min": {"distributed": [round(load_d0[0], 2), round(load_d1[0], 2)],
                              "serial": [round(load_s0[0], 2), round(load_s1[0], 2)]},
        "statuses": {status: list(status_s.values()).count(status) for status in sorted(set(status_s.values()))},
        "evidence_identical": not mismatches, "mismatches": mismatches,
        "memory_mb": {"worker_peak_rss": per_worker,
                      "serial_process_peak_rss": max(m["memory"]["rss_peak_mb"] for m in markers_s),
                      "design_rss_increase_median": statistics.median(increases),
                      "design_rss_increase_max": max(increases),
                      "first_design_on_a_worker_rss_increase": sorted(increases)[-len(per_worker):],
                      "sandbox_children_peak_median": statistics.median(sandboxes)},
    }
    (args.out / "bench_campaign.json").write_text(json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))
    print(f"speed-up {result['speed_up']:.2f}x; evidence identical for all {len(tasks)} designs: {not mismatches}")


if __name__ == "__main__":
    main()
