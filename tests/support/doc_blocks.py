"""Code blocks of README.md and docs/*.md, and how each one is run as a test.

Every ```` ```python ```` and ```` ```bash ```` block is run, unless an HTML comment directly
above it (blank lines allowed) says otherwise:

* ``<!-- doctest: skip: REASON -->``: not run (a real provider, a fragment with ``...``); the
  reason is required and shows in the test id;
* ``<!-- doctest: write FILE -->`` (or ``<!-- docs-example: FILE -->``): not run, written to
  ``FILE`` in the working folder, for a later block of the same page to use (a source model that
  a snippet then loads);
* ``<!-- doctest: full -->``: a bash block run exactly as written (no short budget): the page shows
  its output;
* ``<!-- doctest: output -->`` above a ```` ```text ```` block: the stdout of the page's last
  ``full`` block, compared line by line (``AUTOCTL_REGENERATE_DOCS=1`` rewrites the block instead),
  so a sample output cannot drift from what the command prints.

Python blocks run in a fresh interpreter, in a working folder where ``examples/`` links to the
repository's; lines that start with ``>>>`` or ``...`` are taken as code. Bash blocks run line by
line (``\\`` continues a line; comments and ``export`` lines are honoured); ``bash
scripts/bootstrap.sh &&`` is dropped (the suite runs inside the bootstrapped environment) and
``.venv/bin/`` is this interpreter's environment. Designs get a short budget (:data:`SHORT`) and
no JIT compilation, example scripts (``python examples/....py``) included.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
SHORT = {"budget": 14, "n_mesh": 2}

_FENCE = re.compile(r"^```(\w*)\s*$")
_MARKER = re.compile(r"<!--\s*(?:doctest:\s*(?P<action>skip|write|full|output)|docs-(?P<example>example))\s*:?\s*(?P<argument>.*?)\s*-->")


@dataclass(frozen=True)
class Block:
    page: Path
    line: int  # 1-based line of the opening fence
    language: str
    code: str
    action: str  # "run", "skip" or "write"
    argument: str = ""  # the skip reason or the file name

    @property
    def id(self) -> str:
        where = f"{self.page.relative_to(REPO)}:{self.line}"
        return f"{where}[skip: {self.argument}]" if self.action == "skip" else where


def blocks(pages=PAGES) -> list[Block]:
    out = []
    for page in pages:
        lines = page.read_text(encoding="utf-8").splitlines()
        i = 0
        while i < len(lines):
            match = _FENCE.match(lines[i])
            if not match or not match.group(1):
                i += 1
                continue
            language, start = match.group(1), i
            j = i + 1
            while j < len(lines) and not lines[j].startswith("```"):
                j += 1
            k = start - 1
            while k >= 0 and not lines[k].strip():
                k -= 1
            marker = _MARKER.search(lines[k]) if k >= 0 else None
            if language in ("python", "bash") or (language == "text" and marker and marker.group("action") == "output"):
                action, argument = "run", ""
                if marker:  # <!-- docs-example: FILE --> (older marker) means write too
                    action = "write" if marker.group("example") else marker.group("action")
                    argument = marker.group("argument")
                out.append(Block(page, start + 1, language, "\n".join(lines[start + 1:j]) + "\n", action, argument))
            i = j + 1
    return out


def python_source(block: Block) -> str:
    """The block as a script; doctest-style prompts become code."""
    code = []
    for line in block.code.splitlines():
        if line.startswith(">>> ") or line.startswith("... "):
            line = line[4:]
        code.append(line)
    return "\n".join(code) + "\n"


PYTHON_PRELUDE = f'''
import sys

import autoctl
import autoctl.orchestration
import autoctl.orchestration.design

_design_module = sys.modules["autoctl.orchestration.design"]  # the package re-exports a function of this name

_full_design = _design_module.design


def _short_design(plant, backend="template", **options):
    # Documentation runs with a short budget: the API and the options are what is tested here.
    options["n_mesh"] = options.get("n_mesh", {SHORT["n_mesh"]})
    options.setdefault("jit", False)  # compiling the closed loop costs more than 14 evaluations
    if options.get("budget") is None or options["budget"] > {SHORT["budget"]}:
        options["budget"] = {SHORT["budget"]}
    return _full_design(plant, backend, **options)


autoctl.design = autoctl.orchestration.design = _design_module.design = _short_design
'''


def bash_commands(block: Block, venv_bin: Path) -> list[str]:
    """The block's command lines, ready for ``bash -c``: joined continuations, short budgets (unless ``full``)."""
    joined, current = [], ""
    for raw in block.code.splitlines():
        line = raw.rstrip()
        if line.endswith("\\"):
            current += line[:-1] + " "
            continue
        joined.append((current + line).strip())
        current = ""
    commands = []
    for line in joined:
        if not line or line.startswith("#"):
            continue
        line = line.removeprefix("bash scripts/bootstrap.sh && ").replace(".venv/bin/", f"{venv_bin}/")
        if line == "bash scripts/bootstrap.sh":
            continue
        if re.search(r"\bautoctl design\b", line) and block.action != "full":
            line += f" --budget {SHORT['budget']} --n-mesh {SHORT['n_mesh']} --no-jit --quiet"
        if line.split()[0] == "autoctl":
            line = f"{venv_bin}/{line}"
        script = re.fullmatch(rf"{re.escape(str(venv_bin))}/python (examples/\S+\.py)", line)
        if script:  # an example script runs under the prelude too: short budget, no JIT
            code = PYTHON_PRELUDE + f"import runpy\nrunpy.run_path({script.group(1)!r}, run_name='__main__')\n"
            line = f"{venv_bin}/python -c {shlex.quote(code)}"
        commands.append(line)
    return commands
