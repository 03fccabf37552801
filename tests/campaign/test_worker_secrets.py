"""Issue 17: the campaign's local cluster lets no one in without its certificate, and its workers
hold no provider key a template campaign does not need."""

from __future__ import annotations

import asyncio
import os

import pytest

from autoctl.campaign.execution import dask_client
from autoctl.campaign.worker_secrets import secret_variables


def _worker_key() -> str | None:
    return os.environ.get("OPENAI_API_KEY")


async def _identity(address: str, security) -> dict:
    from distributed.comm import connect

    args = security.get_connection_args("client") if security is not None else {}
    comm = await connect(address, timeout="5s", **args)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


@pytest.mark.allow_network
def test_the_local_cluster_refuses_clients_without_its_certificate(monkeypatch):
    from distributed.security import Security

    monkeypatch.setenv("OPENAI_API_KEY", "sk-campaign-secret-0123")
    with dask_client(None, 1, keep_secrets=False) as client:
        scheduler = client.scheduler.address
        assert scheduler.startswith("tls://127.0.0.1:")
        worker = next(iter(client.scheduler_info()["workers"]))
        # The campaign's own client works, and the template campaign's worker has no key.
        assert list(client.run(_worker_key).values()) == [None]
        # The same handshake with the campaign's certificate is answered (the control) ...
        assert asyncio.run(_identity(scheduler, client.security))["type"] == "Scheduler"
        # ... and refused to another local user: plain TCP, or TLS with a certificate of their own.
        intruder = Security.temporary()
        for address in (scheduler, worker):
            for attempt in (address.replace("tls://", "tcp://"), address):
                with pytest.raises((OSError, TypeError, ValueError)):  # CommClosedError is an OSError
                    asyncio.run(_identity(attempt, intruder if attempt.startswith("tls") else None))


def test_credential_variables_are_recognized():
    env = {"OPENAI_API_KEY": "x", "ANTHROPIC_API_KEY": "x", "HF_TOKEN": "x", "DB_PASSWORD": "x", "PATH": "/bin",
           "HOME": "/root"}
    assert secret_variables(env) == ["ANTHROPIC_API_KEY", "DB_PASSWORD", "HF_TOKEN", "OPENAI_API_KEY"]
