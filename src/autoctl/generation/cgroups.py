"""Whether this host could hold a whole sandbox (every process of it) in a cgroup v2 limit.

RLIMIT_AS bounds each process of the sandbox, not their sum: up to ``RLIMIT_NPROC`` (16) times
``memory_mb`` in theory. A cgroup v2 with the ``memory`` and ``pids`` controllers, delegated to
this user, would bound the sum. :func:`cgroup_support` reports what the host offers, for
:func:`autoctl.generation.isolation.host_support` and the evidence; autoctl does not yet place the
sandbox in such a cgroup (no host it was developed on delegates one; see docs/threat-model.md).
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["cgroup_support"]

_NEEDED = ("memory", "pids")


def _own_cgroup_v2(proc_cgroup: str) -> str | None:
    """The unified (v2) cgroup path of this process from ``/proc/self/cgroup`` text, or None."""
    for line in proc_cgroup.splitlines():
        hierarchy, _, rest = line.partition(":")
        controllers, _, path = rest.partition(":")
        if hierarchy == "0" and controllers == "":
            return path
    return None


def _v2_mount(mountinfo: str) -> str | None:
    for line in mountinfo.splitlines():
        fields = line.split(" - ", 1)
        if len(fields) == 2 and fields[1].split()[:1] == ["cgroup2"]:
            return fields[0].split()[4]
    return None


def cgroup_support(root: str = "/") -> str:
    """One sentence: whether a delegated cgroup v2 with memory and pids limits is available here.

    ``root`` lets tests point at a fake ``/proc`` and cgroup file system.
    """
    base = Path(root)
    try:
        own = _own_cgroup_v2((base / "proc/self/cgroup").read_text())
        mount = _v2_mount((base / "proc/self/mountinfo").read_text())
    except OSError as error:
        return f"cgroup v2 limit for the whole sandbox: unavailable (cannot read /proc: {error.strerror})"
    if own is None or mount is None:
        return "cgroup v2 limit for the whole sandbox: unavailable (no cgroup v2 hierarchy)"
    folder = base / mount.lstrip("/") / own.lstrip("/")
    try:
        controllers = (folder / "cgroup.controllers").read_text().split()
    except OSError:
        controllers = []
    missing = [c for c in _NEEDED if c not in controllers]
    if missing:
        return (f"cgroup v2 limit for the whole sandbox: unavailable (cgroup v2 at {mount} offers "
                f"{', '.join(controllers) or 'no controllers'}; {', '.join(missing)} not delegated)")
    if not os.access(folder, os.W_OK):
        return f"cgroup v2 limit for the whole sandbox: unavailable ({folder} is not writable by this user)"
    return f"cgroup v2 limit for the whole sandbox: available at {folder} (memory, pids), not yet applied by autoctl"
