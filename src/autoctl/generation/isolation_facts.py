"""What the parent measures of a confined child: the facts recorded with every generated module.

The launcher (:mod:`autoctl.generation.isolation`) sets the confinement up; this module reads, from
``/proc`` and bubblewrap's ``--info-fd``, what the child actually got (its user, capabilities,
``no_new_privs``, seccomp mode, namespaces, how it sees ``/dev`` and ``/tmp``), before it receives
generated code. The child is never asked: everything is read from the parent's side.
:func:`isolation_is_full` judges the facts.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from typing import Any

from .isolation import host_support

__all__ = ["child_of", "isolation_is_full", "measure_child", "read_info"]

_NAMESPACES = ("user", "pid", "net", "ipc", "mnt", "uts")


def read_info(info_fd: int | None, timeout_s: float) -> dict[str, Any]:
    """bwrap's ``--info-fd`` JSON (child pid, namespace ids); ``{}`` when none is available."""
    if info_fd is None:
        return {}
    import select

    data = b""
    while b"}" not in data:
        ready, _, _ = select.select([info_fd], [], [], timeout_s)
        if not ready:
            break
        chunk = os.read(info_fd, 4096)
        if not chunk:
            break
        data += chunk
    try:
        info = json.loads(data.decode())
        return info if isinstance(info, dict) else {}
    except ValueError:
        return {}


def measure_child(pid: int, mode: str, info: dict[str, Any]) -> tuple[str, ...]:
    """What the parent observes of the child ``pid`` (before it has received generated code)."""
    facts = [f"launcher: {mode}" + (" (bubblewrap)" if mode.startswith("full") else " (no bubblewrap; see threat-model.md)")]
    status: dict[str, str] = {}
    try:
        with open(f"/proc/{pid}/status", encoding="ascii", errors="replace") as file:
            for line in file:
                key, _, value = line.partition(":")
                status[key] = value.strip()
    except OSError as error:
        facts.append(f"status: not measurable ({error.strerror})")
    if status:
        uids = status.get("Uid", "").split()
        gids = status.get("Gid", "").split()
        facts.append(f"user: uid {'/'.join(uids)} gid {'/'.join(gids)}" + (" (ROOT)" if "0" in uids else ""))
        facts.append(f"capabilities: effective {status.get('CapEff')} bounding {status.get('CapBnd')}")
        facts.append(f"no_new_privs: {status.get('NoNewPrivs')}; seccomp: "
                     + {"0": "none", "1": "strict", "2": "filter"}.get(status.get("Seccomp", ""), "unknown"))
    separate = []
    shared = []
    for name in _NAMESPACES:
        own = _namespace_id(f"/proc/self/ns/{name}")
        theirs = info.get(f"{name}-namespace") if name != "user" else None
        if theirs is None:
            theirs = _namespace_id(f"/proc/{pid}/ns/{name}")
        if own is None or theirs is None:
            shared.append(f"{name}?")
        elif own != theirs:
            separate.append(name)
        else:
            shared.append(name)
    facts.append(f"namespaces: private {','.join(separate) or 'none'}; shared {','.join(shared) or 'none'}")
    facts.append(f"/dev: {_mount_of(pid, '/dev')}")
    facts.append(f"/tmp: {_mount_of(pid, '/tmp')}")
    return tuple(facts) + host_support().limits[1:] if mode.startswith("full") else tuple(facts)


def _mount_of(pid: int, path: str) -> str:
    """How the child sees ``path`` (``/dev``, ``/tmp``), from its mountinfo (the parent reads it; the
    child says nothing): the file system, read-only or writable, and a tmpfs's size and inode bound."""
    try:
        with open(f"/proc/{pid}/mountinfo", encoding="utf-8", errors="replace") as file:
            for line in file:
                fields = line.split()
                if len(fields) > 5 and fields[4] == path:
                    after = line.split(" - ", 1)[1].split() if " - " in line else ["?"]
                    kind, options = after[0], (after[2].split(",") if len(after) > 2 else [])
                    bounds = [o for o in options if o.startswith(("size=", "nr_inodes="))]
                    access = "read-only" if "ro" in fields[5].split(",") else "WRITABLE" if path == "/dev" else "writable"
                    return ", ".join([kind, access, *bounds])
    except OSError as error:
        return f"not measurable ({error.strerror})"
    return "the host's (no mount of its own)"


def child_of(pid: int) -> int | None:
    """The first process whose parent is ``pid`` (bwrap's init -> the worker), by scanning /proc."""
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat", "rb") as file:
                    fields = file.read().rsplit(b")", 1)[1].split()
                if int(fields[1]) == pid:
                    return int(entry)
            except (OSError, ValueError, IndexError):
                continue
    return None


def _namespace_id(link: str) -> int | None:
    try:
        text = os.readlink(link)  # "net:[4026531840]"
        return int(text[text.index("[") + 1 : -1])
    except (OSError, ValueError):
        return None


def isolation_is_full(facts: Sequence[str]) -> bool:
    """Whether measured ``facts`` show the full confinement (unprivileged, all namespaces, seccomp)."""
    text = "\n".join(facts)
    return ("launcher: full " in text and "(ROOT)" not in text and "seccomp: filter" in text
            and "shared none" in text and "effective 0000000000000000" in text)
