"""cgroup_support on fake /proc and cgroup trees: what a host offers for a whole-sandbox limit."""

from __future__ import annotations

from autoctl.generation.cgroups import cgroup_support


def _host(tmp_path, controllers: str, *, v1_only: bool = False):
    (tmp_path / "proc/self").mkdir(parents=True)
    (tmp_path / "proc/self/cgroup").write_text("4:memory:/x\n" + ("" if v1_only else "0::/user.slice/me\n"))
    (tmp_path / "proc/self/mountinfo").write_text(
        "30 25 0:26 / /sys/fs/cgroup rw,nosuid - cgroup2 cgroup2 rw\n" if not v1_only else
        "30 25 0:26 / /sys/fs/cgroup/memory rw - cgroup cgroup rw,memory\n")
    folder = tmp_path / "sys/fs/cgroup/user.slice/me"
    folder.mkdir(parents=True)
    (folder / "cgroup.controllers").write_text(controllers + "\n")
    return str(tmp_path)


def test_a_delegated_memory_and_pids_cgroup_is_reported_available(tmp_path):
    assert "available at" in cgroup_support(_host(tmp_path, "cpu memory pids"))


def test_missing_controllers_or_no_v2_are_named(tmp_path):
    assert "offers hugetlb; memory, pids not delegated" in cgroup_support(_host(tmp_path / "a", "hugetlb"))
    assert "no cgroup v2 hierarchy" in cgroup_support(_host(tmp_path / "b", "", v1_only=True))
