"""The network switch itself: refuses what it should, lets through only what it should."""

from __future__ import annotations

import socket
import threading

import pytest

from autoctl.backends import network
from autoctl.errors import NetworkBlockedError

NON_LOOPBACK = ("203.0.113.7", 80)  # TEST-NET-3: documentation-only, never a real host


@pytest.fixture
def listener():
    """A TCP socket listening on 127.0.0.1 (bind/listen are never blocked)."""
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    yield server.getsockname()
    server.close()


def test_suite_guard_is_active_and_blocks_everything_by_default():
    assert network.guard_installed()
    assert network.current_policy() is network.NetworkPolicy.BLOCK_ALL


def test_non_loopback_connection_is_blocked():
    with pytest.raises(NetworkBlockedError, match="203.0.113.7"):
        socket.create_connection(NON_LOOPBACK, timeout=1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    with sock, pytest.raises(NetworkBlockedError):
        sock.connect(NON_LOOPBACK)
    assert len(network.take_blocked_attempts()) == 2


def test_loopback_is_blocked_without_the_marker(listener):
    with pytest.raises(NetworkBlockedError, match="allow_network"):
        socket.create_connection(listener, timeout=1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    with sock, pytest.raises(NetworkBlockedError):
        sock.connect_ex(listener)
    assert len(network.take_blocked_attempts()) == 2


def test_dns_lookups_of_real_names_are_blocked():
    with pytest.raises(NetworkBlockedError, match="example.com"):
        socket.getaddrinfo("example.com", 443)
    with pytest.raises(NetworkBlockedError):
        socket.gethostbyname("example.com")
    network.take_blocked_attempts()
    assert socket.getaddrinfo("127.0.0.1", 80)  # a literal needs no network


@pytest.mark.allow_network
def test_marker_allows_loopback_only(listener):
    assert network.current_policy() is network.NetworkPolicy.LOOPBACK_ONLY
    socket.create_connection(listener, timeout=1).close()
    socket.create_connection(("localhost", listener[1]), timeout=1).close()
    with pytest.raises(NetworkBlockedError, match="only loopback"):
        socket.create_connection(NON_LOOPBACK, timeout=1)
    with pytest.raises(NetworkBlockedError):
        socket.getaddrinfo("example.com", 443)
    network.take_blocked_attempts()


def test_guard_applies_to_other_threads(listener):
    errors: list[BaseException] = []

    def connect() -> None:
        try:
            socket.create_connection(listener, timeout=1)
        except BaseException as exc:  # noqa: BLE001 - collected for the assertion
            errors.append(exc)

    worker = threading.Thread(target=connect)
    worker.start()
    worker.join()
    assert len(errors) == 1 and isinstance(errors[0], NetworkBlockedError)
    network.take_blocked_attempts()


@pytest.mark.skipif(not hasattr(socket, "AF_UNIX"), reason="needs Unix-domain sockets")
def test_unix_domain_sockets_are_not_network(tmp_path):
    path = str(tmp_path / "s")
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    with server:
        server.bind(path)
        server.listen(1)
        client = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        with client:
            client.connect(path)


def test_block_network_nests_and_restores():
    with network.block_network(allow_loopback=True):
        assert network.current_policy() is network.NetworkPolicy.LOOPBACK_ONLY
        with network.block_network():
            assert network.current_policy() is network.NetworkPolicy.BLOCK_ALL
        assert network.current_policy() is network.NetworkPolicy.LOOPBACK_ONLY
    assert network.current_policy() is network.NetworkPolicy.BLOCK_ALL


@pytest.mark.parametrize(
    "host, expected",
    [
        ("127.0.0.1", True), ("127.8.9.10", True), ("::1", True), ("[::1]", True), ("localhost", True),
        ("LOCALHOST.", True), ("api.localhost", True), ("::ffff:127.0.0.1", True), (b"127.0.0.1", True),
        ("0.0.0.0", False), ("", False), ("10.0.0.1", False), ("example.com", False),
        ("localhost.example.com", False), (None, False),
    ],
)
def test_is_loopback_host(host, expected):
    assert network.is_loopback_host(host) is expected
