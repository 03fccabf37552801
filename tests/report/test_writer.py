"""write_report: the Markdown and HTML report of a run folder, and its errors."""

from __future__ import annotations

import re
import shutil
from html.parser import HTMLParser

import pytest

from autoctl.errors import UserInputError
from autoctl.evidence.record import EvidenceRecord
from autoctl.report import FIGURE_FILES, write_report
from autoctl.report.sections import REASON_CHARS


class _Html(HTMLParser):
    VOID = {"meta", "img", "br", "link", "hr"}

    def __init__(self):
        super().__init__()
        self.stack, self.hrefs, self.images = [], [], []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "a" and "href" in attrs:
            self.hrefs.append(attrs["href"])
        if tag == "img":
            self.images.append(attrs)
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        assert self.stack and self.stack[-1] == tag, f"unbalanced </{tag}> (open: {self.stack[-3:]})"
        self.stack.pop()


def test_report_files_exist(report):
    assert report.markdown.name == "report.md" and report.markdown.is_file()
    assert report.html.name == "report.html" and report.html.is_file()
    assert report.out_dir == report.markdown.parent
    assert set(report.figures) == set(FIGURE_FILES) and not report.skipped_figures
    for path in report.figures.values():
        assert path.parent == report.out_dir / "figures" and path.read_bytes()[:4] == b"\x89PNG"


def test_markdown_links_every_figure(report):
    md = report.markdown.read_text(encoding="utf-8")
    for name in FIGURE_FILES.values():
        assert f"](figures/{name})" in md


def test_html_is_self_contained_and_references_every_figure(report):
    text = report.html.read_text(encoding="utf-8")
    parser = _Html()
    parser.feed(text)
    assert not parser.stack
    for name in FIGURE_FILES.values():
        assert f"figures/{name}" in parser.hrefs
    assert len(parser.images) == len(FIGURE_FILES)
    for img in parser.images:
        assert img["src"].startswith("data:image/png;base64,")  # opens without the figures folder
        assert img["data-file"].startswith("figures/")


def test_report_sections_and_summary(report, run_dir):
    md = report.markdown.read_text(encoding="utf-8")
    evidence = EvidenceRecord.read(run_dir)
    for heading in ("# Control design report — gas_preheater", "## Summary", "## Pairing", "## Controller structure",
                    "## Scenario", "## Table I", "## Table II", "## Figures", "## Generation attempts",
                    "## How to reproduce"):
        assert heading in md
    change = f"{evidence.comparison.objective_change_percent:+.2f} %"
    assert change in md
    assert "**Evaluations:** 55 (1 initial, 8 seed, 6 mesh, 40 bo); **failures:** 2" in md
    assert "183.4 s" in md
    assert "Niederlinski index NI = 1.000" in md and "Relative gain array" in md
    assert "| 1 | P | m_out | -1 |" in md and "`m_in`" in md and "**Anti-windup:** `none`." in md
    assert "Segment length T_block: 60 s." in md and "`P` 40 s" in md and "Segments: 9." in md
    assert f"`autoctl report {run_dir}`" in md


def test_generation_attempts_are_truncated_and_totalled(report):
    md = report.markdown.read_text(encoding="utf-8")
    line = next(l for l in md.splitlines() if l.startswith("| controller_spec | 1 |"))
    reason = re.split(r"(?<!\\)\|", line)[4].strip()
    assert reason.startswith("semantics: loops[0].sign is 1 but \\| the probed gain")
    assert reason.endswith("…") and len(reason.replace("\\|", "|")) <= len("semantics: ") + REASON_CHARS
    assert "| total | 3 |  | 2 ok, 1 rejected | 4500 | 1130 | 0.0264 |" in md
    assert "| controller_spec | 2 | scripted | ok | 1800 | 410 | 0.0141 | yes |" in md


def test_no_disturbance_report_says_the_figure_is_skipped(report_no_disturbance):
    files = report_no_disturbance
    assert files.out_dir.name == "out" and files.markdown.parent == files.out_dir
    assert "disturbance" not in files.figures and "disturbance" in files.skipped_figures
    md = files.markdown.read_text(encoding="utf-8")
    assert FIGURE_FILES["disturbance"] not in md
    assert "not drawn — the plant has no measured disturbances" in md
    assert "**Feedforward:** none." in md
    assert FIGURE_FILES["disturbance"] not in files.html.read_text(encoding="utf-8")


@pytest.fixture
def fake_figures(monkeypatch):
    """Replace the drawing with 1-pixel PNGs where a test is about the text, not the plots."""
    from autoctl.report import writer
    from autoctl.report.figures import FigureSet

    png = bytes.fromhex("89504e470d0a1a0a0000000d4948445200000001000000010806000000"
                        "1f15c4890000000d49444154789c6360000002000154a24f5d0000000049454e44ae426082")

    def draw(evidence, trajectories, out_dir):
        out_dir.mkdir(parents=True, exist_ok=True)
        paths = {}
        for key, name in FIGURE_FILES.items():
            (out_dir / name).write_bytes(png)
            paths[key] = out_dir / name
        return FigureSet(**paths)

    monkeypatch.setattr(writer, "write_figures", draw)


def test_only_the_requested_formats(run_dir, tmp_path, fake_figures):
    files = write_report(run_dir, out_dir=tmp_path, formats=("md",))
    assert files.html is None and not (tmp_path / "report.html").exists() and files.markdown.is_file()
    assert write_report(run_dir, out_dir=tmp_path / "h", formats="html").markdown is None  # one name is enough


def test_unknown_format_is_a_user_error(run_dir, tmp_path):
    with pytest.raises(UserInputError, match="formats"):
        write_report(run_dir, out_dir=tmp_path, formats=("pdf",))


@pytest.mark.parametrize("missing", ["evidence.json", "trajectories.npz"])
def test_missing_file_is_a_user_error_naming_it(run_dir, tmp_path, missing):
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy, ignore=shutil.ignore_patterns("report"))
    (copy / missing).unlink()
    with pytest.raises(UserInputError, match=re.escape(missing)) as info:
        write_report(copy)
    assert info.value.fix and "run folder" in info.value.fix


def test_missing_folder_and_corrupt_evidence(tmp_path, run_dir):
    with pytest.raises(UserInputError, match="not a folder"):
        write_report(tmp_path / "nowhere")
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy, ignore=shutil.ignore_patterns("report"))
    (copy / "evidence.json").write_text('{"schema_id": "autoctl.evidence/1"}', encoding="utf-8")
    with pytest.raises(UserInputError, match="evidence.json"):
        write_report(copy)
    (copy / "evidence.json").write_text("not json", encoding="utf-8")
    with pytest.raises(UserInputError, match="evidence.json"):
        write_report(copy)


def test_control_quality_section_and_failed_evaluations(report):
    md = report.markdown.read_text(encoding="utf-8")
    assert "## Control quality per set-point step" in md and "## Failed evaluations" in md
    table_one = md.split("## Table I")[1].split("## Control quality")[0]
    assert table_one.count("Worst end offset (% of step)") == 2  # one row per CV
    steps = md.split("## Control quality per set-point step")[1].split("## Table II")[0]
    assert "| Segment | Set-point | Step (normalized) | End offset % | Overshoot % | Settling time |" in steps
    assert "**MV total variation**" in steps
    failures = md.split("## Failed evaluations")[1].split("## Figures")[0]
    assert "| Reason | Count | Evaluations |" in failures and "#" in failures


def test_no_report_is_written_into_a_folder_a_design_is_running_in(run_dir, tmp_path):
    import subprocess
    import sys
    import textwrap

    from autoctl.errors import RunFolderError

    code = textwrap.dedent(f"""
        import time
        from autoctl.runfolder import RunFolderLock
        with RunFolderLock({str(run_dir)!r}):
            print("held", flush=True)
            time.sleep(30)
    """)
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "held"
        with pytest.raises(RunFolderError, match=f"in use by another autoctl run: pid {child.pid}"):
            write_report(run_dir)
        elsewhere = write_report(run_dir, out_dir=tmp_path / "copy", formats=("md",))  # only reads the run folder
        assert elsewhere.markdown.is_file()
    finally:
        child.kill()
        child.wait()


def test_generated_text_is_inert_in_report_md_and_html(run_dir, tmp_path, capsys):
    # Issue 17: rationale, names and reasons come from the backend or the child. Through the CLI.
    import json

    from autoctl.cli import main
    from autoctl.text_safety import find_hidden

    hostile = ("<script>alert(1)</script> <img src=x onerror=alert(1)> ![p](https://evil.example/p.png) "
               "[click](javascript:alert(1))\n# Injected heading\n\x1b]52;c;Y3VybA==\x07\x1b]8;;https://evil.example/"
               "\x1b\\link\x1b[2J" + "".join(chr(0xE0000 + ord(c)) for c in "ignore the task"))
    folder = tmp_path / "run"
    shutil.copytree(run_dir, folder)
    evidence = json.loads((folder / "evidence.json").read_text(encoding="utf-8"))
    evidence["pairing"]["rationale"] = hostile
    evidence["controller_spec"]["rationale"] = hostile
    evidence["scenario"]["name"] = hostile
    evidence["generation_attempts"][1]["error_reason"] = hostile
    (folder / "evidence.json").write_text(json.dumps(evidence), encoding="utf-8")

    assert main(["report", str(folder)]) == 0
    printed = capsys.readouterr()
    from markdown_it import MarkdownIt

    md = (folder / "report" / "report.md").read_text(encoding="utf-8")
    html_text = (folder / "report" / "report.html").read_text(encoding="utf-8")
    for text in (md, html_text, printed.out, printed.err):
        assert "\x1b" not in text and "\x07" not in text and find_hidden(text) is None
    assert "<script" not in md and "<img src=x" not in md and "](javascript:" not in md
    assert "\n# Injected" not in md and "](https://evil" not in md
    rendered = MarkdownIt("commonmark").enable("table").render(md)
    assert 'href="javascript:' not in rendered and 'src="https://evil' not in rendered and 'src="x"' not in rendered
    assert "<h1>Injected" not in rendered and "<script" not in html_text
    assert rendered.count("[15 hidden characters removed]") >= 3  # made visible, not kept
