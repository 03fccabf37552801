"""A process-wide switch that makes outgoing network connections fail loudly.

The test suite runs with every connection refused, so an accidental call to a real provider (or
a library phoning home) shows up as a :class:`~autoctl.errors.NetworkBlockedError` instead of a
hang, a bill or a silently skipped feature. A test that talks to a local server opts in to
*loopback only*; nothing here ever lets a test reach beyond ``127.0.0.0/8``, ``::1`` and
``localhost``.

How it works: :func:`install_guard` patches the Python-level entry points every pure-Python
client goes through (``socket.socket.connect``/``connect_ex``, ``socket.create_connection``,
``socket.getaddrinfo``, ``socket.gethostbyname``/``gethostbyname_ex``); :func:`block_network`
sets the policy they enforce. Unix-domain sockets are never blocked (they are local IPC, and
asyncio and multiprocessing rely on them).

Limits, on purpose stated here: native code that opens its own sockets (C extensions, and
LiteLLM's Rust core, which fetches a price map over the internet unless told not to) bypasses
the Python socket module and therefore this guard. Such paths must be switched off by
configuration (see :mod:`autoctl.backends.litellm_backend`).

HTTP clients often wrap whatever their transport raises (the OpenAI SDK turns it into an
``APIConnectionError``), so every refused attempt is also *recorded*; read them with
:func:`blocked_attempts` or consume them with :func:`take_blocked_attempts`.

Example:
    >>> import socket
    >>> from autoctl.backends.network import block_network
    >>> with block_network(allow_loopback=False):
    ...     socket.create_connection(("example.com", 443))  # doctest: +SKIP
    Traceback (most recent call last):
    autoctl.errors.NetworkBlockedError: ...
"""

from __future__ import annotations

import enum
import ipaddress
import socket
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from ..errors import NetworkBlockedError

__all__ = [
    "NetworkPolicy",
    "block_network",
    "blocked_attempts",
    "current_policy",
    "guard_installed",
    "install_guard",
    "is_loopback_host",
    "take_blocked_attempts",
    "uninstall_guard",
]


class NetworkPolicy(enum.Enum):
    """What the installed guard lets through."""

    ALLOW_ALL = "allow_all"
    """The guard is transparent (the state outside any :func:`block_network`)."""
    LOOPBACK_ONLY = "loopback_only"
    """Connections and name lookups for loopback hosts only."""
    BLOCK_ALL = "block_all"
    """No connection at all, not even to loopback; loopback *names* may still be resolved
    (that needs no network)."""


# The policy is process-wide, not thread-local, on purpose: the calls we want to catch are often
# made from worker threads (HTTP client pools, logging threads) that a test never sees.
_lock = threading.RLock()
_policy = NetworkPolicy.ALLOW_ALL
_blocked: list[str] = []
_originals: dict[str, Any] = {}


def is_loopback_host(host: object) -> bool:
    """True if ``host`` (an IP literal or host name) names this machine's loopback interface.

    ``localhost`` and ``*.localhost`` count (RFC 6761 reserves them for loopback); so do
    ``127.0.0.0/8``, ``::1`` and IPv4-mapped loopback. The unspecified address (``0.0.0.0``,
    ``""``) does not: connecting to it is a platform quirk, not a stated intent.
    """
    if isinstance(host, bytes):
        host = host.decode("ascii", "replace")
    if not isinstance(host, str) or not host:
        return False
    name = host.strip().rstrip(".").lower()
    if name.startswith("[") and name.endswith("]"):
        name = name[1:-1]
    if name == "localhost" or name.endswith(".localhost"):
        return True
    try:
        address = ipaddress.ip_address(name.split("%", 1)[0])  # drop an IPv6 zone id
    except ValueError:
        return False
    mapped = getattr(address, "ipv4_mapped", None)
    return bool(address.is_loopback or (mapped is not None and mapped.is_loopback))


def _refuse(what: str, target: str) -> None:
    """Record the attempt and raise; the message says how a test may legitimately opt in."""
    with _lock:
        policy = _policy
        _blocked.append(f"{what} {target}")
    if policy is NetworkPolicy.BLOCK_ALL:
        hint = (
            "all network access is disabled; a test that needs a local server must be marked "
            "@pytest.mark.allow_network (loopback only)"
        )
    else:
        hint = "only loopback (127.0.0.1, ::1, localhost) is allowed"
    raise NetworkBlockedError(f"network access blocked: {what} {target} ({hint})")


def _check_lookup(host: object) -> None:
    """Name resolution may hit DNS, so only loopback names are resolved while blocked."""
    if _policy is NetworkPolicy.ALLOW_ALL or host is None or is_loopback_host(host):
        return
    _refuse("name lookup of", repr(host))


def _check_connect(sock: socket.socket, address: Any) -> None:
    policy = _policy
    if policy is NetworkPolicy.ALLOW_ALL:
        return
    family = getattr(sock, "family", None)
    if getattr(socket, "AF_UNIX", None) is not None and family == socket.AF_UNIX:
        return
    host = address[0] if isinstance(address, tuple) and address else address
    if policy is NetworkPolicy.LOOPBACK_ONLY and family in (socket.AF_INET, socket.AF_INET6):
        if is_loopback_host(host):
            return
    _refuse("connection to", repr(address))


def _guarded_connect(self: socket.socket, address: Any) -> None:
    _check_connect(self, address)
    return _originals["connect"](self, address)


def _guarded_connect_ex(self: socket.socket, address: Any) -> int:
    _check_connect(self, address)
    return _originals["connect_ex"](self, address)


def _guarded_create_connection(address: Any, *args: Any, **kwargs: Any) -> socket.socket:
    # Checked up front so the error names the host the caller asked for, not a resolved IP.
    if _policy is not NetworkPolicy.ALLOW_ALL:
        host = address[0] if isinstance(address, tuple) and address else address
        if _policy is NetworkPolicy.BLOCK_ALL or not is_loopback_host(host):
            _refuse("connection to", repr(address))
    return _originals["create_connection"](address, *args, **kwargs)


def _guarded_getaddrinfo(host: Any, *args: Any, **kwargs: Any) -> Any:
    _check_lookup(host)
    return _originals["getaddrinfo"](host, *args, **kwargs)


def _guarded_gethostbyname(host: Any) -> Any:
    _check_lookup(host)
    return _originals["gethostbyname"](host)


def _guarded_gethostbyname_ex(host: Any) -> Any:
    _check_lookup(host)
    return _originals["gethostbyname_ex"](host)


# (owner object, attribute name, replacement); the owner is the class for methods so every socket,
# including ssl.SSLSocket (a subclass), goes through the guard.
_PATCHES: tuple[tuple[Any, str, Any], ...] = (
    (socket.socket, "connect", _guarded_connect),
    (socket.socket, "connect_ex", _guarded_connect_ex),
    (socket, "create_connection", _guarded_create_connection),
    (socket, "getaddrinfo", _guarded_getaddrinfo),
    (socket, "gethostbyname", _guarded_gethostbyname),
    (socket, "gethostbyname_ex", _guarded_gethostbyname_ex),
)


def guard_installed() -> bool:
    """True while the socket patches are in place."""
    with _lock:
        return bool(_originals)


def install_guard() -> None:
    """Patch the socket module so the current :class:`NetworkPolicy` is enforced (idempotent).

    Installing alone changes nothing (the policy starts as ``ALLOW_ALL``); use
    :func:`block_network` to restrict.
    """
    with _lock:
        if _originals:
            return
        for owner, attribute, replacement in _PATCHES:
            _originals[attribute] = getattr(owner, attribute)
            setattr(owner, attribute, replacement)


def uninstall_guard() -> None:
    """Restore the original socket functions (idempotent)."""
    with _lock:
        if not _originals:
            return
        for owner, attribute, _ in _PATCHES:
            setattr(owner, attribute, _originals[attribute])
        _originals.clear()


def current_policy() -> NetworkPolicy:
    """The policy the guard enforces right now."""
    return _policy


@contextmanager
def block_network(*, allow_loopback: bool = False) -> Iterator[None]:
    """Refuse outgoing connections inside the ``with`` block.

    Args:
        allow_loopback: if True, connections to loopback hosts are let through (for a local test
            server); everything else is refused either way.

    Nests: the previous policy is restored on exit, and the guard is uninstalled again if this
    block was the one that installed it. The policy is process-wide (all threads).
    """
    global _policy
    with _lock:
        installed_here = not _originals
        install_guard()
        previous = _policy
        _policy = NetworkPolicy.LOOPBACK_ONLY if allow_loopback else NetworkPolicy.BLOCK_ALL
    try:
        yield
    finally:
        with _lock:
            _policy = previous
            if installed_here:
                uninstall_guard()


def blocked_attempts() -> tuple[str, ...]:
    """Every refused attempt since the last :func:`take_blocked_attempts`, oldest first."""
    with _lock:
        return tuple(_blocked)


def take_blocked_attempts() -> tuple[str, ...]:
    """Return the refused attempts recorded so far and forget them."""
    with _lock:
        taken = tuple(_blocked)
        _blocked.clear()
        return taken
