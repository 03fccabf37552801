"""The seccomp allow list: what it lets through, what it refuses, and that the old deny list still fails.

The filter (``autoctl.generation.seccomp_filter``) is checked from inside the real sandbox with
arbitrary Python (``run_unrestricted_in_sandbox``): each call is made by number through libc's
``syscall`` with harmless arguments, so what answers is the filter (EPERM), not a library's wrapper.
How the list was derived: ``scripts/trace_sandbox_syscalls.py`` and docs/threat-model.md.
"""

from __future__ import annotations

import errno

import pytest

from autoctl.generation import isolation, seccomp_filter
from autoctl.generation.sandbox import SandboxLimits, run_unrestricted_in_sandbox

pytestmark = pytest.mark.skipif(not isolation.host_support().full,
                                reason="no full OS isolation here: " + "; ".join(isolation.host_support().missing))

LIMITS = SandboxLimits(timeout_s=30.0, memory_mb=512)


def _numbers(names) -> dict[str, int]:
    import pyseccomp

    numbers = {}
    for name in names:
        try:
            number = pyseccomp.resolve_syscall(pyseccomp.Arch.NATIVE, name)
        except (ValueError, RuntimeError, OSError):
            continue
        if number >= 0:  # libseccomp's negative pseudo-numbers: not a call on this architecture
            numbers[name] = number
    return numbers


def _run(body: str):
    source = "import os, sys, ctypes, time\n\ndef probe(ctx):\n" + "\n".join("    " + line for line in body.splitlines())
    return run_unrestricted_in_sandbox(source, entry="probe", limits=LIMITS).result


def test_the_allow_list_and_the_old_deny_list_are_apart():
    assert not set(seccomp_filter.ALLOWED_SYSCALLS) & set(seccomp_filter.DENIED_SYSCALLS)
    assert len(set(seccomp_filter.ALLOWED_SYSCALLS)) == len(seccomp_filter.ALLOWED_SYSCALLS)
    # Every allowed name is a system call libseccomp knows (a typo would silently allow nothing).
    import pyseccomp

    for name in seccomp_filter.ALLOWED_SYSCALLS:
        pyseccomp.resolve_syscall(pyseccomp.Arch.NATIVE, name)


def test_every_call_of_the_old_deny_list_and_calls_off_the_list_are_refused():
    # Not on the allow list either: symlink/link/mknod (filling a tmpfs), sync, ... (each call's
    # zero-argument answer differs from EPERM when it runs: EFAULT, EINVAL, EBADF, success).
    off_list = ("symlink", "symlinkat", "link", "linkat", "mknod", "mknodat", "sync", "sched_setaffinity", "prctl", "inotify_init1", "eventfd2", "timerfd_create",
                "signalfd4", "fanotify_mark", "sendfile", "splice", "vmsplice", "tee", "process_madvise",
                "pidfd_open", "pidfd_send_signal", "ptrace")
    numbers = _numbers((*seccomp_filter.DENIED_SYSCALLS, *off_list))
    report = _run(f"""libc = ctypes.CDLL(None, use_errno=True)
libc.syscall.restype = ctypes.c_long
outcome = {{}}
for name, number in {numbers!r}.items():
    ctypes.set_errno(0)
    # All-zero arguments: a refused call never runs; an allowed one would fail harmlessly (EFAULT, EINVAL).
    result = libc.syscall(number, 0, 0, 0, 0, 0, 0)
    outcome[name] = ctypes.get_errno() if result == -1 else "ran"
return outcome""")
    expected = {name: errno.ENOSYS if name == "clone3" else errno.EPERM for name in numbers}
    assert report == expected, {k: v for k, v in report.items() if v != expected[k]}
    assert {"shmget", "memfd_create", "socketpair", "socket", "ptrace", "unshare"} <= set(report)


def test_a_forking_worker_has_what_it_needs_and_clone_cannot_make_namespaces():
    # One worker per design that forks a fresh child per job (issue 16): every job here ran in such
    # a child, so fork works under the filter. The job child itself may not fork (RLIMIT_NPROC, in
    # _sandbox_server): the filter lets a plain fork through to that limit (EAGAIN, not EPERM), and
    # lets the pipe, a wait and a signal through; clone into a new user, mount or network
    # namespace stays refused by the filter itself (EPERM, before any limit).
    if _numbers(["clone"]).get("clone") != 56:
        pytest.skip("the raw clone() below uses x86_64's number")
    report = _run("""import signal
libc = ctypes.CDLL(None, use_errno=True)
read_end, write_end = os.pipe()
os.write(write_end, b"job done")
outcome = {"message": os.read(read_end, 100).decode()}
try:
    os.fork()
    outcome["fork"] = "ran"
except OSError as error:
    outcome["fork"] = error.errno
try:
    os.waitpid(-1, 0)
except OSError as error:
    outcome["wait"] = error.errno
os.kill(os.getpid(), 0)
outcome["kill"] = True
for name, flag in (("plain", 0), ("newuser", 0x10000000), ("newns", 0x00020000), ("newnet", 0x40000000)):
    ctypes.set_errno(0)
    result = libc.syscall(56, flag | 17, 0, 0, 0, 0)  # clone(flags | SIGCHLD) on x86_64
    if result == 0:
        os._exit(0)
    outcome[name] = ctypes.get_errno() if result == -1 else "ran"
return outcome""")
    assert report == {"message": "job done", "fork": errno.EAGAIN, "wait": errno.ECHILD, "kill": True,
                      "plain": errno.EAGAIN, "newuser": errno.EPERM, "newns": errno.EPERM,
                      "newnet": errno.EPERM}, report


def test_ioctl_answers_terminal_queries_but_never_types_into_a_terminal():
    report = _run("""import fcntl, termios
outcome = {}
for name, request in (("TIOCSTI", termios.TIOCSTI), ("TIOCLINUX", 0x541C), ("TIOCSCTTY", termios.TIOCSCTTY)):
    try:
        fcntl.ioctl(0, request, b"x")
        outcome[name] = "ran"
    except OSError as error:
        outcome[name] = error.errno
try:
    os.isatty(0)  # TCGETS: answered (ENOTTY on a pipe), not refused
    outcome["isatty"] = "answered"
except OSError as error:
    outcome["isatty"] = error.errno
return outcome""")
    assert report == {"TIOCSTI": errno.EPERM, "TIOCLINUX": errno.EPERM, "TIOCSCTTY": errno.EPERM,
                      "isatty": "answered"}, report
