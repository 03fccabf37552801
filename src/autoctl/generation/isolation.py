"""The operating-system layer of the sandbox: how the child process is confined, and proof of it.

This layer must hold on its own, as if the static policy and the runtime guards had both been
bypassed and the child ran arbitrary Python (or native code). Two launch modes exist:

``full`` (bubblewrap and user namespaces available): the worker runs under ``bwrap`` with

* a new user namespace, uid/gid 65534 inside *and outside*: when autoctl runs as root, the launcher
  itself switches to 65534 before ``bwrap`` starts, so the child is never uid 0 anywhere; no
  capabilities, ``no_new_privs``, no nested user namespaces (``--disable-userns``);
* new PID, IPC, network (no interfaces), UTS and cgroup namespaces; bubblewrap's init is PID 1
  and exits with the worker, and then the kernel kills everything left in the namespace: nothing
  the module forked outlives the run;
* a minimal mount view, derived by :mod:`autoctl.generation.mount_view`: the interpreter, its
  import roots and the shared libraries and loader data they need, file by file, all read-only;
  a fresh ``/proc``; bubblewrap's minimal ``/dev``, read-only; a small private tmpfs as ``/tmp``
  and cwd. Nothing else of ``/usr``, no host ``/tmp``, ``/run``, ``/home``, ``/etc`` (bar
  ``ld.so.cache``), no sockets. An interpreter under a root-only (``0700``) folder is reached by
  covering that folder with a read-only tmpfs in a launcher-private mount namespace;
* the seccomp allow list of :mod:`autoctl.generation.seccomp_filter` (anything else EPERM; ptrace,
  mounts, namespaces, keyrings, bpf, io_uring, sockets, SysV IPC, memfd, ``TIOCSTI``, ... refused).

``degraded`` (no bubblewrap, or the kernel refuses user namespaces): the pre-existing confinement
of a forked child (rlimits, scrubbed environment, network and read-only mount namespace and a
uid switch when root). :func:`host_support` says exactly what is missing; the pipeline refuses
to run an LLM's code this way unless the user opts in (``allow_weak_sandbox``).

In both modes the *parent* measures what the child got (:func:`measure_child`): it reads the
child's ``/proc/<pid>/status`` (uids, capabilities, ``NoNewPrivs``, seccomp) and compares its
namespaces with its own, before the child has received any generated code. The child reports
nothing about itself.
"""

from __future__ import annotations

import ctypes
import os
import resource
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

from .mount_view import bound_paths, import_roots, view_arguments  # noqa: F401  (import_roots: re-exported)
from .seccomp_filter import DENIED_SYSCALLS, seccomp_program  # noqa: F401  (DENIED_SYSCALLS: re-exported)

__all__ = ["HostSupport", "Launch", "host_support", "prepare_launch", "UNPRIVILEGED_ID"]

#: uid/gid of the child ("nobody" on Debian-like systems).
UNPRIVILEGED_ID = 65534
#: Size of the child's private /tmp (bytes): RLIMIT_FSIZE is 0 anyway; this bounds inodes' memory.
_TMPFS_BYTES = 1 << 20
#: Entries the private /tmp may hold (files and folders, its root included). Empty files under
#: RLIMIT_FSIZE = 0 still cost kernel memory (inode and dentry, ~1 KiB each), and a tmpfs's size
#: does not count them: bubblewrap's ``--tmpfs`` cannot set ``nr_inodes``, so a root launcher mounts
#: the tmpfs itself (:func:`_mount_private_tmp`). What a job legitimately makes there (tempfile,
#: matplotlib's config folder) is a handful of entries.
_TMPFS_INODES = 1024
_MAX_OPEN_FILES = 64

_CLONE_NEWNS, _CLONE_NEWNET, _CLONE_NEWIPC = 0x00020000, 0x40000000, 0x08000000
_MS_RDONLY, _MS_NOSUID, _MS_NODEV, _MS_NOEXEC = 1, 2, 4, 8
_MS_REMOUNT, _MS_NOATIME, _MS_NODIRATIME, _MS_BIND = 32, 1024, 2048, 4096
_MS_REC, _MS_PRIVATE, _MS_RELATIME = 16384, 1 << 18, 1 << 21
_MOUNT_OPTION_FLAGS = {
    "nosuid": _MS_NOSUID, "nodev": _MS_NODEV, "noexec": _MS_NOEXEC,
    "noatime": _MS_NOATIME, "nodiratime": _MS_NODIRATIME, "relatime": _MS_RELATIME,
}
_PR_SET_PDEATHSIG, _PR_CAPBSET_DROP, _PR_SET_NO_NEW_PRIVS = 1, 24, 38
_HIGHEST_CAPABILITY = 63

@dataclass(frozen=True)
class HostSupport:
    """What this host can provide for the sandbox.

    Attributes:
        bwrap: path of the bubblewrap executable, or ``None``.
        user_namespaces: whether ``bwrap`` could create an unprivileged user namespace here.
        seccomp: whether a seccomp program could be compiled (libseccomp via ``pyseccomp``).
        missing: what is missing for the full mode, one sentence each, with the fix.
        limits: the host-dependent bounds of the full mode, one sentence each (SysV IPC refused,
            a read-only ``/dev``, whether a cgroup v2 could bound the whole sandbox); recorded in
            the evidence with every run's measurement.
    """

    bwrap: str | None
    user_namespaces: bool
    seccomp: bool
    missing: tuple[str, ...]
    limits: tuple[str, ...] = ()

    @property
    def full(self) -> bool:
        return not self.missing


@dataclass
class Launch:
    """How to start one sandboxed child: the command, its fds and the launcher's ``preexec_fn``.

    ``info_fd`` (full mode) is where ``bwrap`` writes the child's pid and namespace ids; the
    parent reads it. ``close_after_start`` are the parent's copies of fds only the child needs.
    """

    argv: list[str]
    pass_fds: tuple[int, ...]
    preexec: Callable[[], None]
    mode: str
    info_fd: int | None
    close_after_start: list[int]
    #: Empty host folders the launch mounted on in its own namespace; removed when the child is gone.
    host_folders: list[str] = field(default_factory=list)


# --- host support --------------------------------------------------------------------------------


@lru_cache(maxsize=1)
def host_support() -> HostSupport:
    """Probe bubblewrap, user namespaces and seccomp once per process (~10 ms)."""
    missing = []
    bwrap = shutil.which("bwrap") or next((p for p in ("/usr/bin/bwrap", "/usr/local/bin/bwrap") if os.access(p, os.X_OK)), None)
    user_namespaces = False
    if bwrap is None:
        missing.append("bubblewrap is not installed (apt-get install bubblewrap, or run scripts/bootstrap.sh as root)")
    else:
        probe = [bwrap, "--unshare-all", "--unshare-user", "--disable-userns", "--uid", str(UNPRIVILEGED_ID),
                 "--gid", str(UNPRIVILEGED_ID), "--as-pid-1", "--ro-bind", "/", "/", "--", "/bin/true"]
        try:
            result = subprocess.run(probe, capture_output=True, timeout=10, preexec_fn=_switch_user_if_root)
            user_namespaces = result.returncode == 0
            detail = result.stderr.decode(errors="replace").strip()[:200]
        except (OSError, subprocess.SubprocessError) as error:
            detail = f"{type(error).__name__}: {error}"
        if not user_namespaces:
            missing.append(
                "the kernel refuses unprivileged user namespaces to bubblewrap "
                f"({detail or 'no reason given'}); enable them (sysctl kernel.unprivileged_userns_clone=1 "
                "or user.max_user_namespaces > 0)"
            )
    seccomp = False
    try:
        seccomp = bool(seccomp_program())
    except Exception as error:  # a missing package or libseccomp: say which
        missing.append(f"no seccomp filter: {type(error).__name__}: {error} (pip install pyseccomp; apt-get install libseccomp2)")
    from .cgroups import cgroup_support
    from .seccomp_filter import ALLOWED_SYSCALLS, SYSV_IPC_SYSCALLS

    limits = (f"SysV IPC: {'refused by seccomp (' + ', '.join(SYSV_IPC_SYSCALLS[:3]) + ', ...) and ' if seccomp else ''}"
              "a private IPC namespace" if bwrap and user_namespaces else "SysV IPC: a private IPC namespace as root only",
              "/dev: bubblewrap's minimal device set, read-only" if bwrap and user_namespaces else "/dev: the host's",
              cgroup_support(),
              f"seccomp: an allow list of {len(ALLOWED_SYSCALLS)} system calls, any other refused (EPERM)" if seccomp
              else "seccomp: no filter could be installed")
    return HostSupport(bwrap, user_namespaces, seccomp, tuple(missing), limits)


def _switch_user_if_root() -> None:
    if os.geteuid() == 0:
        os.setgroups([])
        os.setgid(UNPRIVILEGED_ID)
        os.setuid(UNPRIVILEGED_ID)


# --- the mount view ------------------------------------------------------------------------------


def _closed_ancestor(path: str) -> str | None:
    """The topmost ancestor of ``path`` that uid 65534 cannot traverse, or ``None``."""
    parts = path.strip("/").split("/")
    for depth in range(1, len(parts)):
        ancestor = "/" + "/".join(parts[:depth])
        try:
            if not os.stat(ancestor).st_mode & stat.S_IXOTH:
                return ancestor
        except OSError:
            return None
    return None


@lru_cache(maxsize=1)
def _libc() -> Any | None:
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.unshare.argtypes = [ctypes.c_int]
        libc.mount.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_ulong, ctypes.c_char_p]
        libc.prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
        return libc
    except (OSError, AttributeError):
        return None


def _clamp(kind: int, soft: int, hard: int) -> None:
    _, current_hard = resource.getrlimit(kind)
    if current_hard != resource.RLIM_INFINITY:
        soft, hard = min(soft, current_hard), min(hard, current_hard)
    resource.setrlimit(kind, (soft, hard))


def _apply_rlimits(memory_bytes: int, cpu_s: int) -> None:
    _clamp(resource.RLIMIT_AS, memory_bytes, memory_bytes)
    _clamp(resource.RLIMIT_CPU, cpu_s, cpu_s + 1)  # soft: SIGXCPU, hard: SIGKILL a second later
    _clamp(resource.RLIMIT_FSIZE, 0, 0)
    _clamp(resource.RLIMIT_NOFILE, _MAX_OPEN_FILES, _MAX_OPEN_FILES)
    _clamp(resource.RLIMIT_CORE, 0, 0)


# --- launching -----------------------------------------------------------------------------------


def prepare_launch(command: Sequence[str], *, result_fd: int, memory_mb: int, cpu_s: int,
                   read_only_folders: Sequence[str] = ()) -> Launch:
    """The launch of ``command`` (an interpreter command line) in the strongest mode this host allows.

    ``read_only_folders`` (the plant's, e.g. an unzipped FMU) are bound read-only at the same path in
    the full mode's view; the degraded mode's view is the host's, read-only, and holds them already.
    """
    support = host_support()
    if support.bwrap and support.user_namespaces:
        return _bwrap_launch(support.bwrap, command, result_fd, memory_mb, cpu_s, with_seccomp=support.seccomp,
                             read_only_folders=read_only_folders)
    return _degraded_launch(command, result_fd, memory_mb, cpu_s)


def _bwrap_launch(bwrap: str, command: Sequence[str], result_fd: int, memory_mb: int, cpu_s: int, *, with_seccomp: bool,
                  read_only_folders: Sequence[str] = ()) -> Launch:
    as_root = os.geteuid() == 0
    bound = bound_paths()  # the interpreter, its import roots and libraries (mount_view.py)
    # Folders uid 65534 cannot enter (a pyenv under /root): covered in the launcher's own mount
    # namespace by a tmpfs holding only the needed trees, bound back read-only.
    covered: dict[str, list[str]] = {}
    if as_root:
        for path in sorted({p if os.path.isdir(p) else os.path.dirname(p) for p in bound}, key=len):
            closed = _closed_ancestor(path)
            if closed is not None and not any(path.startswith(kept + "/") for kept in covered.get(closed, [])):
                covered.setdefault(closed, []).append(path)
    # Not --as-pid-1: bwrap's own init is PID 1 and the worker PID 2, so kernel signals with a
    # default action (SIGXCPU at the CPU limit) still reach the worker; when the worker exits,
    # init exits and the kernel kills everything left in the namespace.
    argv = [bwrap, "--unshare-all", "--unshare-user", "--disable-userns", "--die-with-parent", "--new-session",
            "--uid", str(UNPRIVILEGED_ID), "--gid", str(UNPRIVILEGED_ID), "--hostname", "sandbox"]
    if os.path.exists("/etc/ld.so.cache"):
        argv += ["--ro-bind", "/etc/ld.so.cache", "/etc/ld.so.cache"]
    # The private /tmp (and /proc, /dev) first: bwrap applies its operations in order, so a root that
    # lives under /tmp (a checkout or venv in /tmp, as CI may use) is bound on top of the tmpfs
    # instead of being hidden by it.
    # /dev: bubblewrap's minimal device set on a tmpfs, then read-only (the device nodes stay
    # usable): no files, symlinks or /dev/shm growth in host memory outside every rlimit.
    # As root the launcher mounts the /tmp tmpfs itself, with an inode bound, in its private mount
    # namespace on an empty host folder, and bwrap binds it; otherwise bwrap's own (size only).
    tmp_mount = tempfile.mkdtemp(prefix="autoctl-sandbox-tmp-") if as_root else None
    argv += ["--proc", "/proc", "--dev", "/dev", "--remount-ro", "/dev"]
    argv += ["--bind", tmp_mount, "/tmp"] if tmp_mount else ["--size", str(_TMPFS_BYTES), "--tmpfs", "/tmp"]
    argv += view_arguments()
    for folder in read_only_folders:  # after /tmp's tmpfs, so a folder under /tmp is bound on top of it
        argv += ["--ro-bind", folder, folder]
    argv += ["--chdir", "/tmp"]
    info_read, info_write = os.pipe()
    pass_fds = [result_fd, info_write]
    close_after = [info_write]
    argv += ["--info-fd", str(info_write)]
    if with_seccomp:
        seccomp_fd = os.memfd_create("autoctl-seccomp", 0)
        os.write(seccomp_fd, seccomp_program())
        os.lseek(seccomp_fd, 0, os.SEEK_SET)
        argv += ["--seccomp", str(seccomp_fd)]
        pass_fds.append(seccomp_fd)
        close_after.append(seccomp_fd)
    argv += ["--", *command]
    libc = _libc()
    memory_bytes = memory_mb * 1024 * 1024
    plan = [(os.fsencode(closed), [os.fsencode(r) for r in inner]) for closed, inner in covered.items()]

    def preexec() -> None:
        if plan or tmp_mount:
            _private_mount_namespace(libc)
        if plan:
            _cover_closed_folders(libc, plan)
        if tmp_mount:
            _mount_private_tmp(libc, os.fsencode(tmp_mount))
        _apply_rlimits(memory_bytes, cpu_s)
        _switch_user_if_root()
        if libc is not None:
            libc.prctl(_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)

    return Launch(argv, tuple(pass_fds), preexec, "full" if with_seccomp else "full-without-seccomp", info_read, close_after,
                  [tmp_mount] if tmp_mount else [])


def _private_mount_namespace(libc: Any) -> None:
    """The launcher's own mount namespace (root only): what it mounts there, the host never sees."""
    if libc is None or libc.unshare(_CLONE_NEWNS) != 0:
        raise OSError(ctypes.get_errno() if libc is not None else 0,
                      "unshare(CLONE_NEWNS) failed: cannot prepare the sandbox's mount view")
    if libc.mount(None, b"/", None, _MS_REC | _MS_PRIVATE, None) != 0:
        raise OSError(ctypes.get_errno(), "cannot make the launcher's mount namespace private")


def _mount_private_tmp(libc: Any, folder: bytes) -> None:
    """The child's /tmp: a tmpfs of ``_TMPFS_BYTES`` and ``_TMPFS_INODES`` entries, owned by the child's uid."""
    options = b"size=%d,nr_inodes=%d,mode=0700,uid=%d,gid=%d" % (_TMPFS_BYTES, _TMPFS_INODES, UNPRIVILEGED_ID,
                                                                 UNPRIVILEGED_ID)
    if libc.mount(b"tmpfs", folder, b"tmpfs", _MS_NOSUID | _MS_NODEV, options) != 0:
        raise OSError(ctypes.get_errno(), f"cannot mount the sandbox's /tmp on {folder!r}")


def _cover_closed_folders(libc: Any, plan: list[tuple[bytes, list[bytes]]]) -> None:
    """In the launcher's private mount namespace: a read-only tmpfs over each closed folder, needed trees bound back."""
    for closed, inner in plan:
        # Opened before the tmpfs hides them; bound from the descriptor afterwards.
        fds = [os.open(path, os.O_PATH | os.O_DIRECTORY) for path in inner]
        if libc.mount(b"tmpfs", closed, b"tmpfs", _MS_NOSUID | _MS_NODEV, b"mode=0755,size=65536") != 0:
            raise OSError(ctypes.get_errno(), f"cannot cover {closed!r} with a tmpfs")
        for path, fd in zip(inner, fds):
            os.makedirs(path, exist_ok=True)
            source = b"/proc/self/fd/%d" % fd
            if libc.mount(source, path, None, _MS_BIND | _MS_REC, None) != 0:
                raise OSError(ctypes.get_errno(), f"cannot bind {path!r}")
            libc.mount(None, path, None, _MS_REMOUNT | _MS_BIND | _MS_RDONLY | _MS_NOSUID | _MS_NODEV, None)
            os.close(fd)
        libc.mount(None, closed, None, _MS_REMOUNT | _MS_RDONLY | _MS_NOSUID | _MS_NODEV, None)


def _degraded_launch(command: Sequence[str], result_fd: int, memory_mb: int, cpu_s: int) -> Launch:
    """A forked child with what the host allows without bubblewrap (see the module docstring)."""
    libc = _libc()
    as_root = os.geteuid() == 0
    switch_user = as_root and _unprivileged_user_can_run_worker()
    memory_bytes = memory_mb * 1024 * 1024
    mounts = _mount_points() if as_root else []

    def preexec() -> None:
        if libc is not None:
            if libc.unshare(_CLONE_NEWNET | _CLONE_NEWNS | _CLONE_NEWIPC) == 0:
                if libc.mount(None, b"/", None, _MS_REC | _MS_PRIVATE, None) == 0:
                    for path, flags in mounts:
                        libc.mount(None, path, None, _MS_REMOUNT | _MS_BIND | _MS_RDONLY | flags, None)
            else:
                libc.unshare(_CLONE_NEWNET)
        _apply_rlimits(memory_bytes, cpu_s)
        if switch_user:
            _switch_user_if_root()
        if libc is not None:
            if as_root and not switch_user:
                for capability in range(_HIGHEST_CAPABILITY + 1):
                    libc.prctl(_PR_CAPBSET_DROP, capability, 0, 0, 0)
            libc.prctl(_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)

    return Launch(list(command), (result_fd,), preexec, "degraded", None, [])


def _mount_points() -> list[tuple[bytes, int]]:
    points = []
    try:
        with open("/proc/self/mountinfo", "rb") as mountinfo:
            for line in mountinfo:
                fields = line.split()
                if len(fields) >= 6:
                    path = fields[4].decode("unicode_escape").encode("latin-1")
                    flags = sum(_MOUNT_OPTION_FLAGS.get(option, 0) for option in fields[5].decode().split(","))
                    points.append((path, flags))
    except OSError:
        pass
    return points


@lru_cache(maxsize=1)
def _unprivileged_user_can_run_worker() -> bool:
    paths = [sys.executable, os.path.realpath(sys.executable), *import_roots()]
    return all(_world_readable(path) for path in paths)


def _world_readable(path: str) -> bool:
    path = os.path.realpath(path)
    try:
        if not os.stat(path).st_mode & stat.S_IROTH:
            return False
        directory = path if os.path.isdir(path) else os.path.dirname(path)
        while True:
            if not os.stat(directory).st_mode & stat.S_IXOTH:
                return False
            parent = os.path.dirname(directory)
            if parent == directory:
                return True
            directory = parent
    except OSError:
        return False
