"""Campaign-wide limits on LLM requests: at most N in flight, at most R per minute, across workers.

A campaign of hundreds of designs on many workers must not flood a provider. Every LLM request of
every design passes :class:`LimitedBackend`, which

* holds a lease of a :class:`distributed.Semaphore` named after the campaign while the request is
  in flight (``max_concurrent`` leases in all; a dead worker's lease expires on the scheduler);
* spaces request starts at least ``60 / requests_per_minute`` seconds apart, campaign-wide: the
  next allowed start time lives in a :class:`distributed.Variable`, read and advanced under a
  :class:`distributed.Lock`.

Outside a Dask worker (a serial campaign) the same limits hold within the process, with a
``threading`` semaphore and a local clock. The wrapper keeps the inner backend's ``name``, so the
artifact cache and the evidence do not depend on whether a limit was in place.
"""

from __future__ import annotations

import threading
import time
from contextlib import contextmanager

from ..backends.base import Backend, GenerationRequest, GenerationResponse
from .spec import LLMLimits

_local_semaphores: dict[str, threading.BoundedSemaphore] = {}
_local_next_start: dict[str, float] = {}
_local_guard = threading.Lock()


def needs_limits(backend_spec: str) -> bool:
    """LLM backends are limited; the offline template backend asks nobody."""
    return not backend_spec.strip().startswith("template")


def next_start_variable_name(campaign_key: str) -> str:
    return f"{campaign_key}-llm-next-start"


def _in_dask_worker() -> bool:
    try:
        from distributed import get_worker

        get_worker()
        return True
    except (ImportError, ValueError):
        return False


class LimitedBackend(Backend):
    """Wrap ``inner`` so its requests obey the campaign's :class:`LLMLimits`.

    Args:
        inner: the backend that answers.
        limits: concurrency and rate limits.
        campaign_key: names the shared semaphore, lock and variable (one set per campaign).
    """

    def __init__(self, inner: Backend, limits: LLMLimits, campaign_key: str) -> None:
        self.inner, self.limits, self.campaign_key = inner, limits, campaign_key
        self.name = inner.name
        self.distributed = _in_dask_worker()

    def generate(self, request: GenerationRequest) -> GenerationResponse:
        with self._lease():
            self._wait_for_rate_slot()
            return self.inner.generate(request)

    @contextmanager
    def _lease(self):
        if self.distributed:
            from distributed import Semaphore

            with Semaphore(max_leases=self.limits.max_concurrent, name=f"{self.campaign_key}-llm"):
                yield
            return
        with _local_guard:
            sem = _local_semaphores.setdefault(self.campaign_key, threading.BoundedSemaphore(self.limits.max_concurrent))
        with sem:
            yield

    def _wait_for_rate_slot(self) -> None:
        if self.limits.requests_per_minute is None:
            return
        interval = 60.0 / self.limits.requests_per_minute
        if self.distributed:
            from distributed import Lock, Variable

            with Lock(f"{self.campaign_key}-llm-rate"):
                variable = Variable(next_start_variable_name(self.campaign_key))
                try:
                    next_start = float(variable.get(timeout=1))
                except TimeoutError:  # never set: the first request of the campaign
                    next_start = 0.0
                start = max(time.time(), next_start)
                variable.set(start + interval)
        else:
            with _local_guard:
                start = max(time.time(), _local_next_start.get(self.campaign_key, 0.0))
                _local_next_start[self.campaign_key] = start + interval
        # Sleep outside the lock: the slot is reserved, others may reserve the following ones.
        time.sleep(max(0.0, start - time.time()))
