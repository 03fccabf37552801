"""Suite-wide fixtures: no test touches the network unless it says so, and then only loopback."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

from autoctl.backends import network
from support.openai_server import OpenAIServer

# The compiled closed loops the suite builds go to a folder of this run (shared by its tests and the
# processes they start), never to the user's ~/.cache: a test run leaves nothing behind and never
# loads an object an earlier run or another checkout built.
os.environ.setdefault("AUTOCTL_COMPILE_CACHE", tempfile.mkdtemp(prefix="autoctl-test-compiled-"))


TESTS = Path(__file__).resolve().parent
# Packages whose conftest holds session fixtures that several of their files share (a campaign run
# serially, a tuned design, compiled engines): their tests run in one worker so each is built once.
PACKAGES_SHARING_FIXTURES = frozenset({"campaign", "export", "report", "simulation"})
# Session fixtures of this file that tests of several packages use: their tests share one worker.
SUITE_SESSION_FIXTURES = ("gas_run",)


@pytest.hookimpl(tryfirst=True)  # before xdist reads the marks into its groups
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Group the tests for pytest-xdist's ``--dist loadgroup`` (the README's test command).

    A group runs in one worker, in file order: one for the tests using a fixture of
    :data:`SUITE_SESSION_FIXTURES`, one per package of :data:`PACKAGES_SHARING_FIXTURES`, else one per
    file (module fixtures, and the docs pages whose blocks build on each other). Without ``-n`` the
    marks do nothing.
    """
    for item in items:
        parts = Path(str(item.fspath)).resolve().relative_to(TESTS).parts
        shared = [name for name in SUITE_SESSION_FIXTURES if name in getattr(item, "fixturenames", ())]
        if shared:
            group = shared[0]
        elif len(parts) > 1 and parts[0] in PACKAGES_SHARING_FIXTURES:
            group = parts[0]
        else:
            group = "/".join(parts)
        item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture(autouse=True)
def _network_guard(request: pytest.FixtureRequest):
    """Refuse every connection; ``@pytest.mark.allow_network`` lets loopback (only) through.

    Refused attempts that a client swallowed (HTTP libraries wrap errors) still fail the test.
    """
    allow_loopback = request.node.get_closest_marker("allow_network") is not None
    network.take_blocked_attempts()
    with network.block_network(allow_loopback=allow_loopback):
        yield
    leaked = network.take_blocked_attempts()
    if leaked:
        pytest.fail(f"test attempted blocked network access: {list(leaked)}", pytrace=False)


@pytest.fixture
def openai_server(request: pytest.FixtureRequest):
    """A scripted OpenAI-compatible server on 127.0.0.1 (see ``support/openai_server.py``)."""
    if request.node.get_closest_marker("allow_network") is None:
        pytest.fail("tests using openai_server must be marked @pytest.mark.allow_network", pytrace=False)
    with OpenAIServer() as server:
        yield server


@pytest.fixture(scope="session")
def gas_run(tmp_path_factory):
    """One short gas-preheater design (PI loops, feedforward, clamping), shared by the export tests and
    the FMU design test (which designs the FMU of the same plant with the same options)."""
    import autoctl
    from support.plants import GAS_PREHEATER, SHORT_DESIGN

    out = tmp_path_factory.mktemp("export_gas_run")
    return autoctl.design(GAS_PREHEATER, out_dir=out, cache_dir=out / "cache", **SHORT_DESIGN)
