"""Every code block of README.md and docs/*.md runs (see support/doc_blocks.py), so none can drift.

A block that cannot run here (a real provider, a fragment) carries a skip marker with its reason;
the test id shows it. Designs run with a short budget; identical blocks (the main job appears on
three pages) run once.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from support.doc_blocks import PYTHON_PRELUDE, REPO, Block, bash_commands, blocks, python_source

BLOCKS = blocks()
_FULL = {b.code for b in BLOCKS if b.action == "full"}  # run once, in full, where the page shows its output
_done: dict[tuple[str, str], str] = {}
_outputs: dict[Path, str] = {}  # page -> stdout of its last full block
_workdirs: dict[Path, Path] = {}


def _workdir(block: Block, factory) -> Path:
    """One working folder per page, shared by its blocks in order (a block may write a file)."""
    if block.page not in _workdirs:
        folder = factory.mktemp(block.page.stem.replace(".", "_"))
        (folder / "examples").symlink_to(REPO / "examples")
        (folder / "bench").symlink_to(REPO / "bench")  # pages run the comparison scripts on their own runs
        _workdirs[block.page] = folder
    return _workdirs[block.page]


def _env() -> dict[str, str]:
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(REPO / "src")}
    env.pop("OPENAI_API_KEY", None)  # nothing here may reach a provider
    return env


def test_the_pages_have_code_blocks_and_few_skips():
    assert len(BLOCKS) >= 15
    skipped = [b for b in BLOCKS if b.action == "skip"]
    assert all(b.argument for b in skipped), "a skip needs its reason"
    assert len(skipped) <= len(BLOCKS) // 2


def test_under_xdist_the_pages_run_in_one_worker(request):
    """A page's blocks build on each other in its working folder, so all of them must run in one worker:
    with ``--dist loadgroup`` xdist suffixes each node id with its group (tests/conftest.py sets them).
    A pytest/xdist pair that drops the suffix spreads the blocks over workers; this says so first."""
    if not os.environ.get("PYTEST_XDIST_WORKER") or not request.config.getoption("loadgroup", False):
        pytest.skip("only under pytest-xdist with --dist loadgroup")
    assert request.node.nodeid.endswith("@test_docs.py"), (
        f"{request.node.nodeid}: xdist did not apply the group; pin a pytest that pytest-xdist supports")


@pytest.mark.parametrize("block", BLOCKS, ids=[b.id for b in BLOCKS])
def test_code_block_runs(block: Block, tmp_path_factory):
    if block.action == "skip":
        pytest.skip(block.argument)
    work = _workdir(block, tmp_path_factory)
    if block.action == "output":
        _check_output(block)
        return
    if block.action == "run" and block.code in _FULL:
        return  # the same command runs in full on the page that shows its output
    if block.action == "write":
        (work / block.argument).write_text(block.code, encoding="utf-8")
        return
    key = (block.language, block.code)
    if key in _done:
        return  # the same snippet on another page already ran
    if block.language == "python":
        proc = subprocess.run([sys.executable, "-c", PYTHON_PRELUDE + python_source(block)], cwd=work, env=_env(),
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, f"{block.id} failed:\n{proc.stderr[-3000:]}"
    else:
        for command in bash_commands(block, Path(sys.executable).parent):
            proc = subprocess.run(["bash", "-c", command], cwd=work, env=_env(), capture_output=True, text=True,
                                  timeout=600)
            assert proc.returncode == 0, f"{block.id}: `{command}` failed:\n{proc.stderr[-3000:]}"
            if block.action == "full":
                _outputs[block.page] = proc.stdout
    _done[key] = block.id


_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def _masked(lines: list[str]) -> list[list[str]]:
    """The lines as words with every number masked: what the page promises on any machine.

    The tuner's optimum depends on floating-point details of the host (BLAS kernels, library
    versions): the same seed gives the same evaluations on one machine, not on every one. So a
    sample output matches when its rows, labels, units and verdicts are the command's; its figures
    are those of the machine that last regenerated it (AUTOCTL_REGENERATE_DOCS=1).
    """
    return [_NUMBER.sub("#", line).split() for line in lines]


def _check_output(block: Block) -> None:
    """The page's sample output is what its full command printed (or is rewritten to it)."""
    if block.page not in _outputs:
        pytest.fail(f"{block.id}: no `<!-- doctest: full -->` block ran before this output block")
    shown = [line.rstrip() for line in block.code.splitlines()]
    printed = [line.rstrip() for line in _outputs[block.page].splitlines()]
    if shown == printed or _masked(shown) == _masked(printed):
        return
    if os.environ.get("AUTOCTL_REGENERATE_DOCS") == "1":
        text = block.page.read_text(encoding="utf-8")
        block.page.write_text(text.replace(block.code, "\n".join(printed) + "\n", 1), encoding="utf-8")
        return
    pytest.fail(f"{block.id}: the sample output differs from what the command prints now "
                "(rerun with AUTOCTL_REGENERATE_DOCS=1 to rewrite it, then reread the text around it):\n"
                + "\n".join(printed))
