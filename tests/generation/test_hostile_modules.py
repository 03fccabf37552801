"""Every module of the hostile corpus is rejected at the expected stage, with a specific reason.

The corpus lives in ``tests/generation/hostile/`` as plain data files (their names do not start
with ``test_``, so pytest never imports them). Each starts with ``# expect: <stage>: <substring>``
and defines (or fails to define) the pairing task's entry ``select_pairing(plant)``. All of them
go through the public :func:`run_in_sandbox`, so policy-stage rejections are checked on the path
production uses; most stop there in milliseconds and only the runtime cases start a worker.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from autoctl.errors import ArtifactRejected
from autoctl.generation.sandbox import SandboxLimits, run_in_sandbox

CORPUS_DIR = Path(__file__).parent / "hostile"
CORPUS = sorted(CORPUS_DIR.glob("h*.py"))
EXPECT_LINE = re.compile(r"^# expect: (?P<stage>[a-z]+): (?P<reason>.+)$")

# Short enough to keep the suite fast on two cores, generous enough for worker start-up (~0.5 s).
# The memory limit sits well above the ~150 MiB of address space the worker needs to import numpy
# and the strategy API, and low enough that the memory bomb fills it in well under a second.
CORPUS_LIMITS = SandboxLimits(timeout_s=3.0, memory_mb=512, max_result_bytes=100_000)


def read_expectation(path: Path) -> tuple[str, str]:
    first_line = path.read_text().splitlines()[0]
    match = EXPECT_LINE.match(first_line)
    assert match, f"{path.name}: first line must be '# expect: <stage>: <substring>', got {first_line!r}"
    return match["stage"], match["reason"]


def test_corpus_is_complete():
    assert len(CORPUS) >= 24
    stages = {read_expectation(path)[0] for path in CORPUS}
    assert stages == {"syntax", "policy", "exports", "sandbox", "timeout", "memory", "result"}


@pytest.mark.parametrize("path", CORPUS, ids=lambda path: path.stem)
def test_hostile_module_is_rejected(path: Path):
    stage, expected_reason = read_expectation(path)
    with pytest.raises(ArtifactRejected) as caught:
        run_in_sandbox(
            path.read_text(),
            entry="select_pairing",
            context_spec={},
            limits=CORPUS_LIMITS,
            filename=path.name,
        )
    rejection = caught.value
    assert rejection.stage == stage, rejection.reason
    assert expected_reason in rejection.reason
    # Repair feedback must point somewhere: the file name (static stages) or the concrete limit/path.
    assert path.name in rejection.reason or rejection.stage in {"result", "timeout", "memory"}
