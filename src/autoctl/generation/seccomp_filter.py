"""The sandbox child's seccomp filter: which system calls fail, compiled once by libseccomp.

The filter is loaded by bubblewrap (``--seccomp``) just before the worker starts. Refused calls
fail with ``EPERM`` (``clone3`` with ``ENOSYS``, so glibc falls back to ``clone``, whose
namespace flags are checked); a system call of another architecture kills the process.
"""

from __future__ import annotations

import errno
from functools import lru_cache

__all__ = ["DENIED_SYSCALLS", "SYSV_IPC_SYSCALLS", "seccomp_program"]

#: SysV IPC: shared memory attached outside RLIMIT_AS, semaphores and message queues. The private
#: IPC namespace already keeps them from outliving the run; refusing them keeps a child from
#: holding host memory beyond its limit while it runs.
SYSV_IPC_SYSCALLS = (
    "shmget", "shmat", "shmdt", "shmctl", "semget", "semop", "semtimedop", "semctl",
    "msgget", "msgsnd", "msgrcv", "msgctl", "ipc",
)

#: System calls the child may not make (EPERM). Everything here is either a way out of the
#: namespaces, a way into other processes or the kernel, a network endpoint, or memory that is
#: not counted by RLIMIT_AS (SysV shared memory, memfd).
DENIED_SYSCALLS = (
    "ptrace", "process_vm_readv", "process_vm_writev", "pidfd_getfd", "kcmp",
    "mount", "umount2", "pivot_root", "chroot", "move_mount", "open_tree", "fsopen", "fsconfig",
    "fsmount", "fspick", "mount_setattr", "unshare", "setns",
    "keyctl", "add_key", "request_key", "bpf", "perf_event_open", "userfaultfd", "fanotify_init",
    "io_uring_setup", "io_uring_enter", "io_uring_register",
    "kexec_load", "kexec_file_load", "init_module", "finit_module", "delete_module", "reboot",
    "swapon", "swapoff", "acct", "quotactl", "syslog", "name_to_handle_at", "open_by_handle_at",
    "iopl", "ioperm", "settimeofday", "clock_settime", "clock_adjtime", "adjtimex", "sethostname",
    "setdomainname", "vhangup", "lookup_dcookie", "personality",
    "socket", "socketcall", "socketpair", "connect", "bind", "listen", "accept", "accept4",
    "memfd_create", "memfd_secret",
    *SYSV_IPC_SYSCALLS,
)

_NAMESPACE_FLAGS = (0x00020000, 0x02000000, 0x04000000, 0x08000000, 0x10000000, 0x20000000, 0x40000000, 0x00000080)
_TIOCSTI, _TIOCLINUX = 0x5412, 0x541C


@lru_cache(maxsize=1)
def seccomp_program() -> bytes:
    """The child's seccomp filter as a BPF program (bytes), compiled once by libseccomp."""
    import tempfile

    import pyseccomp as seccomp

    deny = seccomp.ERRNO(errno.EPERM)
    program = seccomp.SyscallFilter(defaction=seccomp.ALLOW)
    for name in DENIED_SYSCALLS:
        try:
            program.add_rule(deny, name)
        except (RuntimeError, ValueError, OSError):
            pass  # not a system call on this architecture (e.g. socketcall, iopl, ipc)
    for flag in _NAMESPACE_FLAGS:  # clone() into new namespaces; clone3 is refused as ENOSYS below
        program.add_rule(deny, "clone", seccomp.Arg(0, seccomp.MASKED_EQ, flag, flag))
    program.add_rule(seccomp.ERRNO(errno.ENOSYS), "clone3")  # glibc falls back to clone()
    for request in (_TIOCSTI, _TIOCLINUX):
        program.add_rule(deny, "ioctl", seccomp.Arg(1, seccomp.MASKED_EQ, 0xFFFFFFFF, request))
    with tempfile.TemporaryFile() as file:
        program.export_bpf(file)
        file.seek(0)
        return file.read()
