"""Campaign-wide LLM limits: concurrency and request spacing hold across worker processes."""

from __future__ import annotations

import threading
import time

import pytest

from autoctl.backends.base import GenerationRequest
from autoctl.backends.scripted import ScriptedBackend
from autoctl.campaign.llm_limits import LimitedBackend, needs_limits
from autoctl.campaign.spec import LLMLimits

REQUEST_S = 0.3


def _timed_request(campaign_key: str, limits_json: str) -> tuple[float, float]:
    """One request through the limiter; the answer is the (start, end) wall-clock time of the backend call."""

    def answer(request):
        start = time.time()
        time.sleep(REQUEST_S)
        return f"{start} {time.time()}"

    backend = LimitedBackend(ScriptedBackend(answer, name="slow"), LLMLimits.model_validate_json(limits_json), campaign_key)
    assert backend.name == "slow"  # cache keys and evidence do not see the wrapper
    text = backend.generate(GenerationRequest("pairing", "system", "user", max_output_tokens=10, attempt=1)).text
    start, end = map(float, text.split())
    return start, end


def _max_overlap(intervals) -> int:
    events = sorted([(s, 1) for s, _ in intervals] + [(e, -1) for _, e in intervals])
    level = peak = 0
    for _, step in events:
        level += step
        peak = max(peak, level)
    return peak


def _check(intervals, limits: LLMLimits) -> None:
    assert _max_overlap(intervals) <= limits.max_concurrent
    starts = sorted(s for s, _ in intervals)
    spacing = 60.0 / limits.requests_per_minute
    # The limiter reserves start slots `spacing` apart; a busy machine may start one a little late,
    # which shortens the gap to the next, so single gaps get slack and the whole span almost none.
    assert min(b - a for a, b in zip(starts, starts[1:])) >= spacing / 2
    assert starts[-1] - starts[0] >= (len(starts) - 1) * spacing - 0.05


def test_only_llm_backends_are_limited():
    assert needs_limits("litellm:openai/gpt-4o-mini") and not needs_limits("template")


@pytest.mark.allow_network
def test_limits_hold_across_dask_worker_processes():
    from distributed import Client, LocalCluster

    limits = LLMLimits(max_concurrent=2, requests_per_minute=300)  # at most 2 in flight, starts >= 0.2 s apart
    with LocalCluster(n_workers=2, threads_per_worker=3, processes=True, dashboard_address="127.0.0.1:0",
                      host="127.0.0.1") as cluster, Client(cluster) as client:
        futures = [client.submit(_timed_request, "autoctl-test-limits", limits.model_dump_json(), pure=False)
                   for _ in range(8)]
        intervals = client.gather(futures)
    _check(intervals, limits)
    assert _max_overlap(intervals) == 2  # six slots wanted to run at once; the semaphore let two


def test_limits_hold_between_threads_of_one_process():
    limits = LLMLimits(max_concurrent=1, requests_per_minute=600)
    intervals: list[tuple[float, float]] = []
    threads = [threading.Thread(target=lambda: intervals.append(_timed_request("autoctl-test-local", limits.model_dump_json())))
               for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(intervals) == 4
    _check(intervals, limits)
