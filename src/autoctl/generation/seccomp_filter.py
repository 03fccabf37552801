"""The sandbox child's seccomp filter: an allow list of system calls, compiled once by libseccomp.

The filter is loaded by bubblewrap (``--seccomp``) in its init (PID 1 of the child's namespace)
and in the worker, just before the worker's ``execve``. Only the calls of :data:`ALLOWED_SYSCALLS`
reach the kernel, ``clone`` only without namespace flags and ``ioctl`` only for the terminal
queries and close-on-exec requests of ``_IOCTL_REQUESTS`` (never ``TIOCSTI``/``TIOCLINUX``).
Every other call fails with ``EPERM``; ``clone3`` fails with ``ENOSYS`` so that glibc falls back
to ``clone``, whose flags a filter can read. A call of another architecture (i386,
x32) kills the process.

**Why EPERM and not kill for a call off the list.** The list was derived by tracing (below); a
later glibc, Python or NumPy may make a call the trace did not see (glibc has moved ``stat`` to
``newfstatat`` and ``statx``, ``access`` to ``faccessat2``, thread creation to ``clone3``). glibc
and CPython treat a refused call as an error they report or work around (``clone3`` falls back;
``rseq`` stays unregistered; an ``OSError`` names the operation), so the worker still reports a
clean, attributable failure through its result channel, the design's evidence records it and the
parent is unaffected. With a kill the same host difference would end the worker with ``SIGSYS``
and nothing else. Either way the call does not reach the kernel: refusing it is the containment.
A call of another architecture still kills, as no legitimate worker makes one.

**How the list was derived, and how to re-derive it** (another host, kernel, glibc or Python):
``python scripts/trace_sandbox_syscalls.py`` runs the generate stage of a template design of
every ``examples/`` plant (presets ``paper``, ``simc``, ``auto``), a NumPy-only (``callback``)
plant and the sandbox tests of ``tests/generation`` with every sandboxed run under ``strace -f``,
counts the calls each run made after its filter was loaded, and prints the traced calls missing
from this list. docs/threat-model.md ("The seccomp allow list") has the trace of the development
host. The calls a worker makes on paths the traces may not reach (an error's traceback, a
signal, ``time.sleep``, a forked child per job) are added by hand, each group with its reason.
"""

from __future__ import annotations

import errno
from functools import lru_cache

__all__ = ["ALLOWED_SYSCALLS", "DENIED_SYSCALLS", "SYSV_IPC_SYSCALLS", "seccomp_program"]

#: SysV IPC: shared memory attached outside RLIMIT_AS, semaphores and message queues. The private
#: IPC namespace already keeps them from outliving the run; refusing them keeps a child from
#: holding host memory beyond its limit while it runs.
SYSV_IPC_SYSCALLS = (
    "shmget", "shmat", "shmdt", "shmctl", "semget", "semop", "semtimedop", "semctl",
    "msgget", "msgsnd", "msgrcv", "msgctl", "ipc",
)

#: Calls that must never be on the allow list (the deny list this filter replaced; a test keeps
#: the two apart): ways out of the namespaces, into other processes or the kernel, network
#: endpoints, and memory that RLIMIT_AS does not count (SysV shared memory, memfd).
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
    "memfd_create", "memfd_secret", "clone3",
    *SYSV_IPC_SYSCALLS,
)

#: The calls the worker (and bubblewrap's init, which waits for it) may make, by purpose. The
#: traced ones (docs/threat-model.md has the counts) and, marked "not traced", those a worker
#: needs on paths the traces may not reach.
ALLOWED_SYSCALLS = (
    # starting the interpreter: bwrap execs it after loading the filter; the dynamic loader, glibc
    "execve", "brk", "arch_prctl", "mmap", "mprotect", "munmap", "set_tid_address", "set_robust_list",
    "rseq", "prlimit64", "uname", "sysinfo", "sched_getaffinity", "getrandom", "mbind",
    "mremap", "madvise",  # not traced: realloc of large arrays, malloc trimming
    # reading the bound tree (imports, the plant description) and the result/job channels
    "openat", "read", "pread64", "readv", "write", "writev", "lseek", "close", "close_range", "fcntl", "ioctl",
    "fstat", "newfstatat", "access", "readlink", "getdents64",
    "statx", "faccessat", "faccessat2", "readlinkat", "stat", "lstat", "getcwd", "dup", "dup2", "dup3",
    "fstatfs", "statfs",  # not traced: other glibc versions' and CPython paths' forms of the calls above
    # the private, 1 MiB /tmp (the only writable place): tempfile and matplotlib's config folder
    # (python-control imports it in ``ctx.auto_pi``) create and remove entries there. Not symlink,
    # link or mknod. RLIMIT_FSIZE = 0 keeps files empty; their count is the tmpfs's inode limit.
    "mkdir", "mkdirat", "rmdir", "unlink", "unlinkat", "rename", "renameat", "renameat2", "umask",
    "chmod", "fchmod", "fchmodat",  # a forking worker clears /tmp between jobs, unlocking folders first
    # threads, locks, signals (the CPU limit's SIGXCPU, an error's traceback, bwrap's init)
    "futex", "gettid", "getpid", "getppid", "rt_sigaction", "rt_sigprocmask", "rt_sigreturn", "sigaltstack",
    "getuid", "geteuid", "getgid", "getegid", "getresuid", "getresgid", "getrusage", "times",
    "sched_yield", "exit", "exit_group",
    # The kernel's restart of a call with a timeout (a futex wait, nanosleep, poll) that a signal
    # interrupted: refused, glibc aborted a PID design's controller job with "The futex facility
    # returned an unexpected error code" (found by strace -Z; the traces had not hit the restart).
    "restart_syscall",
    "setitimer", "getitimer", "alarm",  # the worker's own deadline on loading a model file (traced by the tests)
    # waiting: select/poll/epoll on the job channel, time.sleep, clocks without the vDSO
    "epoll_create1", "epoll_ctl", "epoll_wait", "epoll_pwait", "poll", "ppoll", "select", "pselect6",
    "nanosleep", "clock_nanosleep", "clock_gettime", "clock_getres", "gettimeofday", "time",
    # a worker that forks a fresh child per job (and bwrap's init reaping the worker): clone
    # without namespace flags (checked below), the child's wait, the job pipe, killing the child.
    # Signals reach only the sandbox's own PID namespace.
    "clone", "fork", "vfork", "wait4", "waitid", "pipe", "pipe2", "kill", "tgkill", "setpgid", "getpgid",
    "setsid", "getsid",
    "prctl",  # only the options of _PRCTL_OPTIONS: a forking worker reaps its jobs' orphans
)

_NAMESPACE_FLAGS = (0x00020000, 0x02000000, 0x04000000, 0x08000000, 0x10000000, 0x20000000, 0x40000000, 0x00000080)
#: ``prctl`` options allowed (argument 0); every other option is refused. A forking worker makes
#: itself its jobs' subreaper, makes itself non-dumpable (``PR_SET_DUMPABLE`` only to 0: no way
#: back) and asks to die with its parent; glibc and CPython name threads and mappings; the rest
#: only read.
_PRCTL_OPTIONS = {"PR_SET_PDEATHSIG": 1, "PR_GET_PDEATHSIG": 2, "PR_GET_DUMPABLE": 3, "PR_SET_NAME": 15,
                  "PR_GET_NAME": 16, "PR_SET_CHILD_SUBREAPER": 36, "PR_GET_CHILD_SUBREAPER": 37,
                  "PR_SET_NO_NEW_PRIVS": 38, "PR_GET_NO_NEW_PRIVS": 39, "PR_SET_VMA": 0x53564D41}
_PR_SET_DUMPABLE = 4
#: ``ioctl`` requests the worker makes (traced: ``isatty`` on every opened file, the terminal size),
#: the close-on-exec pair CPython uses for ``os.set_inheritable`` and ``FIONBIO``, its
#: ``os.set_blocking`` (a forking worker drains a job's pipe without blocking); every other request
#: is refused.
_IOCTL_REQUESTS = {"TCGETS": 0x5401, "TIOCGWINSZ": 0x5413, "FIONREAD": 0x541B, "FIONBIO": 0x5421, "FIONCLEX": 0x5450,
                   "FIOCLEX": 0x5451}


def _add(program, action, name: str, *arguments) -> bool:
    try:
        program.add_rule(action, name, *arguments)
        return True
    except (RuntimeError, ValueError, OSError):
        return False  # not a system call on this architecture (e.g. stat/lstat on arm64, socketcall)


@lru_cache(maxsize=1)
def seccomp_program() -> bytes:
    """The child's seccomp filter as a BPF program (bytes), compiled once by libseccomp."""
    import tempfile

    import pyseccomp as seccomp

    refuse = seccomp.ERRNO(errno.EPERM)
    program = seccomp.SyscallFilter(defaction=refuse)
    program.set_attr(seccomp.Attr.ACT_BADARCH, seccomp.KILL_PROCESS)
    for name in ALLOWED_SYSCALLS:
        if name == "clone":  # only without namespace flags: every flag bit clear
            mask = 0
            for flag in _NAMESPACE_FLAGS:
                mask |= flag
            _add(program, seccomp.ALLOW, name, seccomp.Arg(0, seccomp.MASKED_EQ, mask, 0))
        elif name == "prctl":
            for option in _PRCTL_OPTIONS.values():
                _add(program, seccomp.ALLOW, name, seccomp.Arg(0, seccomp.EQ, option))
            _add(program, seccomp.ALLOW, name, seccomp.Arg(0, seccomp.EQ, _PR_SET_DUMPABLE), seccomp.Arg(1, seccomp.EQ, 0))
        elif name == "ioctl":  # only the requests traced: never TIOCSTI/TIOCLINUX (typing into a terminal)
            for request in _IOCTL_REQUESTS.values():
                _add(program, seccomp.ALLOW, name, seccomp.Arg(1, seccomp.MASKED_EQ, 0xFFFFFFFF, request))
        else:
            _add(program, seccomp.ALLOW, name)
    _add(program, seccomp.ERRNO(errno.ENOSYS), "clone3")  # glibc falls back to clone()
    with tempfile.TemporaryFile() as file:
        program.export_bpf(file)
        file.seek(0)
        return file.read()
