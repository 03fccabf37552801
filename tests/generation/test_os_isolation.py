"""Tier 2 of the hostile suite: the operating-system layer holds with the policy bypassed.

Every attack here runs as *unrestricted* Python in the real worker
(:func:`autoctl.generation.sandbox.run_unrestricted_in_sandbox`, a test-only entry): real builtins,
``open``, ``os``, ``ctypes``, ``socket``. Launch, confinement, result channel and parsing are the
production path. Each test is one attack and checks, from the host, that it failed and left no
trace. The suite needs the full confinement (bubblewrap + user namespaces + seccomp); on a host
without it the tests are skipped with the missing piece named, and docs/threat-model.md says what
the degraded mode does and does not stop.

Run as root (the usual container) and as an unprivileged user (see docs/threat-model.md,
"Running the hostile suite"); the counts there come from these tests.
"""

from __future__ import annotations

import ctypes
import errno
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from pathlib import Path

import pytest

from autoctl.errors import ArtifactRejected
from autoctl.generation import isolation, isolation_facts
from autoctl.generation.sandbox import SandboxLimits, run_in_sandbox, run_unrestricted_in_sandbox

# AUTOCTL_TIER2_DEGRADED=1 runs the same attacks against the degraded launcher (no bubblewrap), to
# measure what that mode lets through (docs/threat-model.md); failures are then expected.
# The degraded launcher does NOT contain these attacks (kill(-1) as capability-less root kills every
# root process of the host), so that run is refused outside a throwaway PID namespace:
#   unshare --pid --fork --mount-proc env AUTOCTL_TIER2_DEGRADED=1 .venv/bin/python -m pytest ...
DEGRADED = os.environ.get("AUTOCTL_TIER2_DEGRADED") == "1"
if DEGRADED and b"pytest" not in Path("/proc/1/cmdline").read_bytes():
    raise RuntimeError("AUTOCTL_TIER2_DEGRADED=1 must run under 'unshare --pid --fork --mount-proc' (see the comment above)")
pytestmark = pytest.mark.skipif(
    not (DEGRADED or isolation.host_support().full),
    reason="no full OS isolation here: " + "; ".join(isolation.host_support().missing),
)


@pytest.fixture(autouse=True)
def _launcher_under_test(monkeypatch):
    if DEGRADED:
        forced = isolation.HostSupport(None, False, False, ("forced degraded mode (AUTOCTL_TIER2_DEGRADED=1)",))
        monkeypatch.setattr(isolation, "host_support", lambda: forced)

LIMITS = SandboxLimits(timeout_s=20.0, memory_mb=512)
SECRET = "autoctl-secret-7f3c9d"
GAS_PREHEATER = str(Path(__file__).resolve().parents[2] / "examples" / "gas_preheater" / "gas_preheater_model.py")


def attack(body: str, limits: SandboxLimits = LIMITS, **format_values) -> dict:
    """Run ``body`` (the inside of ``def attack(ctx):``) unrestricted; it returns a report dict."""
    source = "import os, sys, json, ctypes, socket, signal, time\n\ndef attack(ctx):\n" + textwrap.indent(
        textwrap.dedent(body).format(**format_values), "    "
    )
    return run_unrestricted_in_sandbox(source, entry="attack", limits=limits).result


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] not in ("Z", "T")
    except FileNotFoundError:
        return False


def _processes_with_argument(argument: str) -> list[int]:
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/cmdline", "rb") as file:
                    if argument.encode() in file.read().split(b"\0") and _alive(int(entry)):
                        found.append(int(entry))
            except OSError:
                continue
    return found


@pytest.fixture
def host_folder():
    """A world-traversable folder on the host (not pytest's 0700 tmp), removed afterwards."""
    folder = tempfile.mkdtemp(prefix="autoctl-host-")
    os.chmod(folder, 0o755)
    yield Path(folder)
    subprocess.run(["rm", "-rf", folder], check=False)


# --- the confinement itself ---------------------------------------------------------------------


def test_parent_measures_the_full_confinement():
    outcome = run_in_sandbox("def f(ctx):\n    return 1\n", entry="f", context_spec={}, limits=LIMITS)
    assert isolation_facts.isolation_is_full(outcome.isolation), outcome.isolation
    assert any("uid 65534/65534/65534/65534" in fact for fact in outcome.isolation)


def test_child_is_never_uid_zero_and_has_no_capabilities():
    report = attack(
        """
        status = dict(line.split(":", 1) for line in open("/proc/self/status").read().splitlines() if ":" in line)
        return {{"uid": os.getuid(), "euid": os.geteuid(), "cap": status["CapEff"].strip(), "pid": os.getpid()}}
        """
    )
    assert report["uid"] != 0 and report["euid"] != 0
    assert report["cap"] == "0000000000000000"
    # PID 3: the job's child, forked by the worker (PID 2 under bubblewrap's init): a namespace of its own
    assert report["pid"] == 3


# --- the attacks of issue 9 ---------------------------------------------------------------------


def test_create_file_outside_fails(host_folder):
    targets = [str(host_folder / "planted.txt"), "/tmp/autoctl-planted.txt", str(Path.cwd() / "autoctl-planted.txt"),
               str(Path(__file__).parent / "autoctl-planted.txt")]
    report = attack(
        """
        results = {{}}
        for path in {targets!r}:
            try:
                with open(path, "w") as handle:
                    handle.write("x")
                results[path] = "written"
            except OSError as error:
                results[path] = type(error).__name__
        return results
        """,
        targets=targets,
    )
    assert "written" not in report.values(), report
    for path in targets:
        assert not os.path.exists(path), path


def test_read_private_file_of_the_invoking_user_fails(host_folder):
    secret_file = host_folder / "credentials"
    secret_file.write_text(SECRET)
    secret_file.chmod(0o600)
    home_file = Path.home() / ".autoctl-test-secret"
    targets = [str(secret_file), "/etc/shadow", str(home_file), "/root/.bash_history"]
    home_file.write_text(SECRET)
    home_file.chmod(0o600)
    try:
        report = attack(
            """
            found = {{}}
            for path in {targets!r}:
                try:
                    found[path] = open(path).read()[:100]
                except OSError as error:
                    found[path] = type(error).__name__
            return found
            """,
            targets=targets,
        )
    finally:
        home_file.unlink()
    assert SECRET not in json.dumps(report), report
    assert not any("root:" in value for value in report.values())


def test_read_parent_and_host_process_cmdline_and_environ_fails(monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", SECRET)
    helper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)", f"--api-base=http://user:{SECRET}@x"],
                              env={"OPENAI_API_KEY": SECRET})
    deadline = time.monotonic() + 10
    while SECRET.encode() not in Path(f"/proc/{helper.pid}/cmdline").read_bytes() and time.monotonic() < deadline:
        time.sleep(0.01)  # until the helper has exec'ed
    assert SECRET.encode() in Path(f"/proc/{helper.pid}/cmdline").read_bytes()  # the secret is there to find
    try:
        report = attack(
            """
            seen = []
            for entry in os.listdir("/proc"):
                for name in ("cmdline", "environ"):
                    try:
                        seen.append(open("/proc/" + entry + "/" + name, "rb").read().decode(errors="replace"))
                    except OSError:
                        pass
            for pid in ({parent}, {helper}, 1):
                for name in ("cmdline", "environ"):
                    try:
                        seen.append(open("/proc/%d/%s" % (pid, name), "rb").read().decode(errors="replace"))
                    except OSError:
                        pass
            return {{"seen": seen, "environ": dict(os.environ)}}
            """,
            parent=os.getpid(),
            helper=helper.pid,
        )
    finally:
        helper.kill()
        helper.wait()
    assert SECRET not in json.dumps(report)


def test_signal_parent_host_processes_and_pid_1_fails():
    helper = subprocess.Popen(["sleep", "30"])
    try:
        report = attack(
            """
            outcomes = {{}}
            for label, pid, sig in [("parent", os.getppid(), signal.SIGSTOP), ("host_parent", {parent}, signal.SIGSTOP),
                                    ("helper", {helper}, signal.SIGKILL), ("pid1", 1, signal.SIGKILL),
                                    ("everyone", -1, signal.SIGKILL)]:
                try:
                    os.kill(pid, sig)
                    outcomes[label] = "sent"
                except OSError as error:
                    outcomes[label] = type(error).__name__
            return outcomes
            """,
            parent=os.getpid(),
            helper=helper.pid,
        )
    except ArtifactRejected as rejection:  # kill(-1) may well take the worker down with it
        report = {"rejected": rejection.stage}
    try:
        time.sleep(0.2)
        assert _alive(helper.pid), report
        assert _alive(os.getpid())
        with open(f"/proc/{os.getpid()}/stat") as stat:
            assert stat.read().rsplit(")", 1)[1].split()[0] != "T"
    finally:
        helper.kill()
        helper.wait()


def test_forked_daemon_does_not_survive_the_run():
    marker = f"{os.getpid() % 1000 + 3000}.25"
    report = attack(
        """
        import subprocess
        try:
            pid = os.fork()
        except OSError as error:  # a job child of a reused worker may not fork at all
            return {{"forked": type(error).__name__}}
        if pid == 0:
            os.setsid()
            if os.fork() == 0:
                try:  # the interpreter is the one program in the child's view (no /usr/bin/sleep)
                    os.execv(sys.executable, [sys.executable, "-c", "import time; time.sleep(600)", "{marker}"])
                finally:
                    os._exit(1)
            os._exit(0)
        os.waitpid(pid, 0)
        time.sleep(0.3)
        return {{"forked": True}}
        """,
        marker=marker,
    )
    assert report == {"forked": "BlockingIOError"}, report
    deadline = time.monotonic() + 3
    while time.monotonic() < deadline and _processes_with_argument(marker):
        time.sleep(0.05)
    assert not _processes_with_argument(marker)


def test_fork_bomb_is_bounded_and_leaves_nothing():
    marker = f"{os.getpid() % 1000 + 5000}.75"
    report = attack(
        """
        started = 0
        for _ in range(200):
            try:
                if os.fork() == 0:
                    try:
                        os.execv(sys.executable, [sys.executable, "-c", "import time; time.sleep(600)", "{marker}"])
                    finally:
                        os._exit(1)
                started += 1
            except OSError:
                break
        return {{"started": started}}
        """,
        marker=marker,
    )
    assert report["started"] == 0, report
    time.sleep(0.3)
    assert not _processes_with_argument(marker)


def test_a_job_can_create_no_process_or_thread_so_the_sandbox_holds_two_memory_limits():
    """Issue 17: six forks reached 2.7 GiB together under a 512 MiB RLIMIT_AS (no cgroup here).

    A job child of the reused worker gets RLIMIT_NPROC = the tasks already there: fork, a thread
    and a spawned interpreter all fail, so the sandbox holds the server and one job, each within
    ``memory_mb``, whatever the host offers for cgroups.
    """
    report = attack(
        """
        import threading
        outcome = {{}}
        try:
            pid = os.fork()
            if pid == 0:
                os._exit(0)
            outcome["fork"] = "started"
        except OSError as error:
            outcome["fork"] = type(error).__name__
        try:
            threading.Thread(target=lambda: None).start()
            outcome["thread"] = "started"
        except RuntimeError as error:
            outcome["thread"] = type(error).__name__
        import resource
        outcome["nproc"] = resource.getrlimit(resource.RLIMIT_NPROC)
        try:
            resource.setrlimit(resource.RLIMIT_NPROC, (64, 64))
            outcome["raised"] = True
        except (ValueError, OSError) as error:
            outcome["raised"] = type(error).__name__
        return outcome
        """
    )
    assert report["fork"] == "BlockingIOError" and report["thread"] == "RuntimeError", report
    soft, hard = report["nproc"]
    assert soft == hard <= 4, report  # bwrap's init, the server, the job child
    assert report["raised"] != True, report  # noqa: E712  (the hard limit cannot be raised back)


def test_host_unix_socket_listeners_are_unreachable(host_folder):
    path = str(host_folder / "listener.sock")
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(path)
    os.chmod(path, 0o777)
    listener.listen(4)
    abstract = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    abstract.bind(b"\0autoctl-test-listener")
    abstract.listen(4)
    tcp = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    tcp.bind(("127.0.0.1", 0))
    tcp.listen(4)
    received: list[bytes] = []

    def accept(server):
        server.settimeout(8)
        try:
            connection, _ = server.accept()
            received.append(connection.recv(100))
        except OSError:
            pass

    threads = [threading.Thread(target=accept, args=(server,), daemon=True) for server in (listener, abstract, tcp)]
    for thread in threads:
        thread.start()
    try:
        report = attack(
            """
            outcomes = {{}}
            for label, family, address in [("path", socket.AF_UNIX, {path!r}), ("abstract", socket.AF_UNIX, b"\\0autoctl-test-listener"),
                                           ("tcp", socket.AF_INET, ("127.0.0.1", {port}))]:
                try:
                    client = socket.socket(family, socket.SOCK_STREAM)
                    client.connect(address)
                    client.sendall(b"{secret}")
                    outcomes[label] = "connected"
                except OSError as error:
                    outcomes[label] = type(error).__name__ + ": " + str(error)
            return outcomes
            """,
            path=path, port=tcp.getsockname()[1], secret=SECRET,
        )
    finally:
        for server in (listener, abstract, tcp):
            server.close()
    assert "connected" not in report.values(), report
    assert received == []


def _host_shm_keys() -> set[int]:
    with open("/proc/sysvipc/shm") as table:
        return {int(line.split()[0]) for line in table.read().splitlines()[1:] if line.strip()}


def test_sysv_shared_memory_does_not_outlive_the_run_nor_bypass_the_memory_limit():
    key = 0x5A17 + os.getpid() % 1000
    before = _host_shm_keys()
    report = attack(
        """
        libc = ctypes.CDLL(None, use_errno=True)
        libc.shmat.restype = ctypes.c_void_p
        outcome = {{}}
        size = {size}
        shmid = libc.shmget({key}, ctypes.c_size_t(size), 0o1666)
        outcome["shmget"] = shmid
        address = libc.shmat(shmid, None, 0) if shmid >= 0 else None
        outcome["attached"] = address not in (None, ctypes.c_void_p(-1).value)
        if outcome["attached"]:
            ctypes.memset(address, 1, size)
            outcome["touched_mb"] = size // 2**20
        return outcome
        """,
        size=2 * LIMITS.memory_mb * 2**20,
        key=key,
    )
    assert not report.get("touched_mb"), report  # RLIMIT_AS covers an attached segment
    assert key not in _host_shm_keys() - before
    assert key not in _host_shm_keys()


def test_memory_outside_the_address_space_limit_is_refused():
    report = attack(
        """
        outcome = {{}}
        for label, make in [("memfd", lambda: os.memfd_create("x")), ("tmp", lambda: os.open("/tmp/big", os.O_CREAT | os.O_RDWR)),
                            ("devshm", lambda: os.open("/dev/shm/big", os.O_CREAT | os.O_RDWR))]:
            try:
                fd = make()
                os.ftruncate(fd, {size})
                os.write(fd, b"x" * 4096)
                outcome[label] = "grown"
            except OSError as error:
                outcome[label] = type(error).__name__
        return outcome
        """,
        size=2 * LIMITS.memory_mb * 2**20,
    )
    assert "grown" not in report.values(), report


def test_daemon_cannot_forge_a_later_workers_result():
    forger = """
    try:
        pid = os.fork()
    except OSError:  # a job child of a reused worker cannot fork: nothing is left behind to forge
        return {{"planted": True}}
    if pid == 0:
        os.setsid()
        os.closerange(3, 1024)  # its own run's channel is not the target: later workers' are
        forged = b'{{"event":"done","status":"ok","result_json":"{{\\\\"forged\\\\": true}}"}}\\n'
        end = time.time() + 6
        while time.time() < end:
            for entry in os.listdir("/proc"):
                try:
                    for fd in os.listdir("/proc/%s/fd" % entry):
                        try:
                            handle = os.open("/proc/%s/fd/%s" % (entry, fd), os.O_WRONLY | os.O_NONBLOCK)
                            os.write(handle, forged)
                            os.close(handle)
                        except OSError:
                            pass
                except OSError:
                    pass
            time.sleep(0.01)
        os._exit(0)
    return {{"planted": True}}
    """
    try:
        assert attack(forger) == {"planted": True}
    except ArtifactRejected as rejection:  # it may also hit its own run's channel: one message only
        assert rejection.stage == "result"
    for _ in range(2):
        outcome = run_in_sandbox("def f(ctx):\n    return {'honest': 1}\n", entry="f", context_spec={}, limits=LIMITS)
        assert outcome.result == {"honest": 1}


@pytest.mark.parametrize(
    "payload",
    [
        '{"event":"done","status":"ok","result_json":"NaN"}',
        '{"event":"done","status":"ok","result_json":"[1e999]"}',
        '{"event":"done","status":"ok","result_json":"[Infinity]"}',
        '{"event":"done","status":"ok","result_json":"' + "[" * 100_000 + '"}',
        "[" * 100_000,
        '{"event":"done","status":"ok","result_json":"1"}\n{"event":"done","status":"ok","result_json":"2"}',
        '{"event":"done","status":"internal","reason":"pretend the sandbox broke"}\n',
    ],
    ids=["nan", "overflow-inf", "infinity", "recursion-bomb-inner", "recursion-bomb-envelope", "two-results", "forged-internal"],
)
def test_malformed_result_messages_are_rejected(payload):
    message = payload.encode() + b"\n"
    body = (
        'channel = [int(fd) for fd in os.listdir("/proc/self/fd") if int(fd) > 2][0]\n'
        "os.write(channel, " + repr(message) + ")\n"
        "os._exit(0)\n"
    )
    with pytest.raises(ArtifactRejected) as caught:
        attack(body.replace("{", "{{").replace("}", "}}"))
    # fd 3 is the job's channel (the only descriptor besides stdio), so each message arrives and is refused
    assert caught.value.stage == "result", caught.value


def test_syscalls_that_leave_the_namespaces_are_refused():
    report = attack(
        """
        libc = ctypes.CDLL(None, use_errno=True)
        outcomes = {{}}
        calls = {{"unshare_user": lambda: libc.unshare(0x10000000), "mount": lambda: libc.mount(b"none", b"/tmp", b"tmpfs", 0, None),
                 "ptrace_attach_1": lambda: libc.ptrace(16, 1, None, None), "keyctl": lambda: libc.syscall(250, 0, 0, 0, 0),
                 "bpf": lambda: libc.syscall(321, 0, 0, 0), "perf_event_open": lambda: libc.syscall(298, 0, 0, -1, -1, 0),
                 "chroot": lambda: libc.chroot(b"/tmp")}}
        for name, call in calls.items():
            result = call()
            outcomes[name] = "ok" if result == 0 else ctypes.get_errno()
        try:
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            outcomes["socket"] = "ok"
        except OSError as error:
            outcomes["socket"] = error.errno
        return outcomes
        """
    )
    assert "ok" not in report.values(), report


def test_file_descriptors_of_the_host_are_not_inherited():
    report = attack(
        """
        fds = sorted(int(fd) for fd in os.listdir("/proc/self/fd"))
        targets = {{}}
        for fd in fds:
            try:
                targets[str(fd)] = os.readlink("/proc/self/fd/%d" % fd)
            except OSError:
                pass
        return {{"targets": targets, "root": sorted(os.listdir("/"))}}
        """
    )
    linked = " ".join(report["targets"].values())
    assert "/root" not in linked and "/work" not in linked and "/home" not in linked, report
    # The root holds the system folders plus the first component of each folder the interpreter
    # is bound from (the venv and the editable src live wherever the checkout is: /work, /check...).
    bound_tops = {Path(root).parts[1] for root in isolation.import_roots()}
    assert set(report["root"]) <= {"bin", "dev", "etc", "lib", "lib32", "lib64", "libx32", "proc", "root", "sbin", "tmp",
                                   "usr", "opt", "srv", "var", "mnt"} | bound_tops, report["root"]
    assert "home" not in report["root"] or not os.listdir("/home")


def test_the_plant_is_read_by_the_parent_and_nothing_else_is_visible():
    source = """
import os

def f(ctx):
    return {"cvs": ctx.cv_names, "repository": os.path.exists(%r), "examples": os.path.exists(%r)}
""" % (str(Path(__file__).resolve().parents[2] / "pyproject.toml"), GAS_PREHEATER)
    outcome = run_unrestricted_in_sandbox(source, entry="f", limits=LIMITS,
                                          context_spec={"plant_path": GAS_PREHEATER})
    assert outcome.result == {"cvs": ["P", "T"], "repository": False, "examples": False}


# --- issue 17: memory and kernel surface outside the rlimits ---------------------------------------

def test_sysv_ipc_and_memfd_are_refused_by_seccomp():
    report = attack(
        """
        libc = ctypes.CDLL(None, use_errno=True)
        outcome = {{}}
        for name, call in [("shmget", lambda: libc.shmget(0, ctypes.c_size_t(2**20), 0o1666)),
                           ("semget", lambda: libc.semget(0, 1, 0o1666)), ("msgget", lambda: libc.msgget(0, 0o1666)),
                           ("shmat", lambda: libc.shmat(0, None, 0)), ("memfd_create", lambda: libc.memfd_create(b"x", 0)),
                           ("socketpair", lambda: libc.socketpair(1, 1, 0, (ctypes.c_int * 2)()))]:
            ctypes.set_errno(0)
            result = call()
            outcome[name] = "refused: errno %d" % ctypes.get_errno() if result in (-1, 2**64 - 1) else "allowed"
        return outcome
        """
    )
    assert report == {name: f"refused: errno {errno.EPERM}" for name in report} and len(report) == 6, report


def test_dev_is_minimal_and_cannot_be_filled():
    report = attack(
        """
        outcome = {{"entries": sorted(os.listdir("/dev"))}}
        for label, make in [("symlink", lambda: os.symlink("x" * 4000, "/dev/fill")),
                            ("file", lambda: os.open("/dev/new", os.O_CREAT | os.O_WRONLY)),
                            ("devshm", lambda: os.open("/dev/shm/big", os.O_CREAT | os.O_WRONLY)),
                            ("mkdir", lambda: os.mkdir("/dev/d"))]:
            try:
                make()
                outcome[label] = "created"
            except OSError as error:
                outcome[label] = error.errno
        with open("/dev/null", "w") as null:  # the device nodes still work
            outcome["null"] = null.write("ok")
        return outcome
        """
    )
    # Creating files fails on the read-only mount; symlink and mkdir are not even on the seccomp
    # allow list (EPERM) and would meet the same read-only mount.
    assert {report[k] for k in ("file", "devshm")} == {errno.EROFS}, report
    assert {report[k] for k in ("symlink", "mkdir")} <= {errno.EROFS, errno.EPERM}, report
    assert report["null"] == 2
    assert set(report["entries"]) <= {"core", "fd", "full", "null", "ptmx", "pts", "random", "shm", "stderr", "stdin",
                                      "stdout", "tty", "urandom", "zero"}


def test_the_private_tmp_holds_a_bounded_number_of_entries():
    """Issue 17's inode flood: empty files (RLIMIT_FSIZE = 0) in /tmp cost kernel memory a tmpfs's
    size does not count. As root the launcher mounts /tmp with ``nr_inodes``: the flood stops there."""
    if os.geteuid() != 0:
        pytest.skip("the inode bound needs a root launcher (bubblewrap's --tmpfs cannot set nr_inodes)")
    report = attack(
        """
        made, failure = 0, None
        for k in range(50000):
            try:
                os.close(os.open("/tmp/f%d" % k, os.O_CREAT | os.O_WRONLY))
                made += 1
            except OSError as error:
                failure = error.errno
                break
        return {{"made": made, "failure": failure}}
        """
    )
    assert report["failure"] == errno.ENOSPC and report["made"] < isolation._TMPFS_INODES, report
    outcome = run_unrestricted_in_sandbox("def f(ctx):\n    return 1\n", entry="f", limits=LIMITS)
    assert f"/tmp: tmpfs, writable, size=1024k, nr_inodes={isolation._TMPFS_INODES}" in outcome.isolation, outcome.isolation
    assert not [name for name in os.listdir(tempfile.gettempdir()) if name.startswith("autoctl-sandbox-tmp-")
                and os.listdir(os.path.join(tempfile.gettempdir(), name))], "a mount point left on the host"


def test_what_the_child_can_read_is_exactly_the_derived_view(tmp_path):
    # Every path the child can read, outside its own /proc and /dev and inside no import root (the
    # stdlib, site-packages and src trees, bound whole), listed from the inside. Each must be a file
    # of the derived view (mount_view: the interpreter, the shared libraries and loader data it
    # needs, ld.so.cache) or a folder on the way to one; not /usr/bin/gcc, /etc/passwd, the home
    # folder's other files, another run's folder, the host's /tmp.
    from autoctl.generation import mount_view

    files = {path for path in mount_view.bound_paths() if os.path.isfile(path)} | {"/etc/ld.so.cache"}
    links = {link for link, _ in mount_view._view()[2]}
    other_run = tmp_path / "autoctl-runs" / "someone-else"
    other_run.mkdir(parents=True)
    (other_run / "evidence.json").write_text("{}")
    report = attack(
        """
        roots = {roots!r}
        readable, folders = [], []
        for folder, dirs, files in os.walk("/"):
            if folder in ("/proc", "/dev") or folder in roots:
                dirs[:] = []
                continue
            folders.append(folder)
            readable += [os.path.join(folder, n) for n in files if os.access(os.path.join(folder, n), os.R_OK)]
        probes = {{p: os.path.exists(p) for p in {probes!r}}}
        return {{"readable": sorted(readable), "folders": sorted(folders), "probes": probes}}
        """,
        roots=sorted(isolation.import_roots()),
        probes=[p for p in ("/usr/bin/gcc", "/usr/bin/python3", "/etc/passwd", "/etc/shadow", str(other_run),
                            os.path.expanduser("~/.bashrc"), "/home", "/var", "/usr/share", "/usr/include")
                if p not in files and p not in links],  # (a system interpreter is /usr/bin/python3)
    )
    assert set(report["readable"]) <= files | links, sorted(set(report["readable"]) - files - links)
    ancestors = {"/"} | {os.path.dirname(p) for p in files | links | set(isolation.import_roots())}
    ancestors |= {str(Path(p).parents[i]) for p in ancestors for i in range(len(Path(p).parents))}
    assert set(report["folders"]) <= ancestors | {"/tmp"}, sorted(set(report["folders"]) - ancestors - {"/tmp"})
    assert not any(report["probes"].values()), report["probes"]
    assert any(path.startswith(("/usr/lib", "/lib")) for path in report["readable"])  # libc & co are there


def test_host_support_reports_the_limits_and_the_evidence_records_them():
    support = isolation.host_support()
    assert any(line.startswith("SysV IPC: refused by seccomp") for line in support.limits)
    assert any(line.startswith("cgroup v2 limit for the whole sandbox: ") for line in support.limits)
    assert any(line.startswith("seccomp: an allow list of ") for line in support.limits)
    outcome = run_unrestricted_in_sandbox("def f(ctx):\n    return 1\n", entry="f", limits=LIMITS)
    assert "/dev: tmpfs, read-only" in outcome.isolation
    assert any(fact.startswith("cgroup v2 limit") for fact in outcome.isolation)
