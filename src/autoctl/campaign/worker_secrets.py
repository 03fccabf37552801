"""Provider credentials leave a campaign's worker processes that do not talk to a provider.

Dask worker processes inherit the environment of the process that starts the cluster, API keys
included. A campaign whose designs all use the offline template backend needs none of them, so
:class:`ScrubSecrets` (a Dask worker plugin, applied again to every restarted worker) removes
every variable that looks like a credential before the worker runs a task. A campaign with an LLM
backend keeps them: its workers are the processes that talk to the provider. The sandbox children
of every design get a rebuilt environment either way (``generation/sandbox.py``).

Imported only where Dask runs (it imports ``distributed``).
"""

from __future__ import annotations

import os

from distributed.diagnostics.plugin import WorkerPlugin

from ..backends.credentials import is_secret_variable

__all__ = ["ScrubSecrets", "secret_variables"]


def secret_variables(environ=None) -> list[str]:
    """Names of the variables in ``environ`` (default ``os.environ``) that look like credentials."""
    return sorted(name for name in (os.environ if environ is None else environ) if is_secret_variable(name))


class ScrubSecrets(WorkerPlugin):
    """Remove credential-like environment variables from the worker process."""

    name = "autoctl-scrub-secrets"

    def setup(self, worker) -> None:
        for name in secret_variables():
            os.environ.pop(name, None)
