"""Import torch, GPyTorch and BoTorch in a background thread while the design does other work.

They take seconds to import (most of it module code and shared-library loading), and the tuner is the
only part of a design that needs them. :func:`start` begins the import on a daemon thread when the
design's scenario stage starts (which mostly waits on gcc compiling the closed loop), so by the time the
tuner runs the modules are in ``sys.modules`` and its own ``import`` statements cost little or nothing.

Why not during generation, which waits longer: the sandbox starts its workers with a ``preexec_fn``,
and Python code run between fork and exec may deadlock on a lock (the dynamic loader's, an import
lock) that another thread -- this one, loading torch's shared libraries -- held at the fork. Python's
per-module import locks make the overlap safe: a module the main thread asks for while the thread is
importing it is waited for, not imported twice. ``import autoctl`` itself still imports none of them.
"""

from __future__ import annotations

import importlib
import threading

__all__ = ["start"]

#: What :mod:`autoctl.tuning.bo` imports when a run starts, in dependency order.
MODULES = ("torch", "gpytorch", "gpytorch.mlls", "botorch", "botorch.models", "botorch.fit", "botorch.optim",
           "botorch.acquisition", "botorch.sampling")

_started: threading.Thread | None = None
_lock = threading.Lock()


def _import_all() -> None:
    for name in MODULES:
        try:
            importlib.import_module(name)
        except Exception:  # the tuner's own import will raise it, with its context, where it matters
            return


def start() -> threading.Thread:
    """Start the background import (once per process); returns its thread."""
    global _started
    with _lock:
        if _started is None:
            _started = threading.Thread(target=_import_all, name="autoctl-preload-botorch", daemon=True)
            _started.start()
        return _started
