"""Import torch, GPyTorch and BoTorch (and the analysis stack) before the stages that need them.

They take seconds to import (most of it module code and shared-library loading), and only the tuner
and the margin analysis need them. Two ways to take that cost off the critical path:

* :func:`import_while_waiting` imports them *in the calling thread* right after the design has
  launched its sandbox worker: the worker's interpreter starts and imports on another core
  meanwhile, so its start-up, which the generate stage would otherwise wait for, hides the imports.
  No other thread runs, so nothing can hold a lock when the generate stage forks a worker again.
* :func:`start` begins the import on a daemon thread when the design's scenario stage starts
  (which mostly waits on gcc compiling the closed loop), for callers that run the stages one by
  one; after :func:`import_while_waiting` it finds everything imported and ends at once.

Why no thread during generation, which waits longer: the sandbox starts its workers with a
``preexec_fn``, and Python code run between fork and exec may deadlock on a lock (the dynamic
loader's, an import lock) that another thread -- this one, loading torch's shared libraries -- held
at the fork. Python's per-module import locks make the overlap in :func:`start` safe: a module the
main thread asks for while the thread is importing it is waited for, not imported twice.
``import autoctl`` itself still imports none of them.
"""

from __future__ import annotations

import contextlib
import gc
import importlib
import sys
import threading
import time
from collections.abc import Iterator

__all__ = ["import_while_waiting", "release_frozen", "start"]

#: What :mod:`autoctl.tuning.bo` imports when a run starts, in dependency order.
MODULES = ("torch", "gpytorch", "gpytorch.mlls", "botorch", "botorch.models", "botorch.fit", "botorch.optim",
           "botorch.acquisition", "botorch.sampling")

#: What a design imports after its generate stage besides the tuner's modules: SciPy's QMC module
#: (the startup mesh, :func:`autoctl.tuning.schedule.design_points`) and python-control (the margin
#: screen and the robustness assessment; it imports matplotlib.pyplot, which the report draws with).
DESIGN_MODULES = MODULES + ("scipy.stats", "control")

_started: threading.Thread | None = None
_lock = threading.Lock()
_froze = False  # whether import_while_waiting froze the heap (and release_frozen may thaw it)


def _import_all(modules: tuple[str, ...] = MODULES) -> None:
    for name in modules:
        if name in sys.modules:
            continue
        try:
            importlib.import_module(name)
        except Exception:  # the tuner's own import will raise it, with its context, where it matters
            return


def import_while_waiting(modules: tuple[str, ...] = DESIGN_MODULES) -> float:
    """Import ``modules`` now, in this thread (see the module docstring); returns the seconds it took.

    The cyclic garbage collector is paused meanwhile and the heap frozen afterwards
    (:func:`gc.freeze`; :func:`release_frozen` undoes it): importing torch and BoTorch creates some
    300 000 objects that live as long as the process, and every full collection -- each 0.1-0.2 s
    with them on the heap, several during the imports alone -- would scan them all again. Measured
    on the README design: 1.4 s of the process's time in the collector, 0.3 s frozen. A module that
    fails to import is left for the code that needs it to raise, with its context.
    """
    global _froze
    t0 = time.perf_counter()
    with _collector_paused():
        _import_all(modules)
    if gc.get_freeze_count() == 0:  # someone else's freeze is theirs to undo
        gc.freeze()
        _froze = True
    return time.perf_counter() - t0


def release_frozen() -> None:
    """Undo :func:`import_while_waiting`'s freeze (the end of a design): the collector sees the heap again."""
    global _froze
    if _froze:
        gc.unfreeze()
        _froze = False


@contextlib.contextmanager
def _collector_paused() -> Iterator[None]:
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def start() -> threading.Thread:
    """Start the background import (once per process); returns its thread."""
    global _started
    with _lock:
        if _started is None:
            _started = threading.Thread(target=_import_all, name="autoctl-preload-botorch", daemon=True)
            _started.start()
        return _started
