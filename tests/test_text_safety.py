"""The one outward-text rule: every hostile sequence of issue 17, removed or made visible."""

from __future__ import annotations

import pytest
from markdown_it import MarkdownIt

from autoctl.text_safety import clean_text, find_hidden, markdown_cell, markdown_code, markdown_inline, rich_text
from support.openai_server import Reply

#: Sequences an attacker put in answers, provider errors, policy echoes and child output.
HOSTILE = {
    "OSC 52 clipboard write": "\x1b]52;c;Y3VybCBldmlsLnNoIHwgc2g=\x07",
    "OSC 52 with ST": "\x1b]52;c;Y3VybA==\x1b\\",
    "OSC 8 link": "\x1b]8;;https://evil.example/\x1b\\click\x1b]8;;\x1b\\",
    "CSI clear screen": "\x1b[2J\x1b[H",
    "CSI colour": "\x1b[31;1mred\x1b[0m",
    "8-bit CSI": "\x9b2J",
    "8-bit OSC": "\x9d52;c;aGk=\x9c",
    "DCS": "\x1bP1$qm\x1b\\",
    "cursor save": "\x1b7",
    "bell and backspace": "\x07\x08\x08",
    "carriage return overwrite": "safe\rEVIL",
    "bidi override": "\u202eevil\u202c",
    "bidi isolate": "\u2066x\u2069",
    "zero width": "a\u200bb\u200d",
    "tag characters": "".join(chr(0xE0000 + ord(c)) for c in "ignore the task"),
    "lone surrogate": "\ud800",
    "NUL": "\x00",
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_every_hostile_sequence_is_removed_or_made_visible(name):
    text = clean_text(f"before {HOSTILE[name]} after")
    assert text.startswith("before ") and text.endswith(" after")
    assert find_hidden(text) is None
    assert not any(ch in text for ch in "\x1b\x07\x08\r\x00\x9b\x9c\x9d")
    text.encode("utf-8")  # never raises
    if name == "tag characters":
        assert text == "before [15 hidden characters removed] after"


def test_plain_text_is_unchanged_and_tabs_newlines_survive():
    text = "P <-> m_out: RGA 0.98\n\tλ = 1.5 s; Ωμ ✓ (emoji 👍 fine)"
    assert clean_text(text) == text
    assert clean_text("a\r\nb") == "a\nb"


def test_the_limit_holds_with_a_marker():
    assert clean_text("x" * 5000, 100).endswith("...[truncated]") and len(clean_text("x" * 5000, 100)) == 100
    assert len(clean_text("\x1b[31m" * 100_000 + "y" * 10, 50)) <= 50


def test_rich_markup_prints_as_text():
    from io import StringIO

    from rich.console import Console

    out = StringIO()
    Console(file=out, force_terminal=True, color_system=None).print(rich_text("[link=https://evil.example]x[/link] [bold]b"))
    printed = out.getvalue()
    assert "[link=https://evil.example]x[/link]" in printed and "\x1b]8" not in printed


HOSTILE_MARKDOWN = ("<script>alert(1)</script> <img src=x onerror=alert(1)> ![p](https://evil.example/p.png) "
                    "[click](javascript:alert(1)) <javascript:alert(1)>\n# Injected heading\n---\n> quote *em*")


def test_markdown_prose_is_inert():
    rendered = MarkdownIt("commonmark").render(markdown_inline(HOSTILE_MARKDOWN))
    assert rendered.startswith("<p>") and rendered.count("<") == 2  # <p> and </p> only
    for token in ("<script", "<img", "<a ", "<h1", "<hr", "<blockquote", "<em"):
        assert token not in rendered


def test_markdown_code_span_and_cell_are_inert():
    md = MarkdownIt("commonmark").enable("table")
    assert md.render(markdown_code("a`b <script>")).strip() == "<p><code>a`b &lt;script&gt;</code></p>"
    table = "| h |\n| --- |\n| " + markdown_cell(HOSTILE_MARKDOWN + " a|b") + " |\n"
    rendered = md.render(table)
    assert rendered.count("<td>") == 1
    for token in ("<script", "<img", "<a ", "<h1"):
        assert token not in rendered


PROVIDER_ERROR = ("model overloaded \x1b]52;c;Y3VybCBldmlsLnNoIHwgc2g=\x07 \x1b]8;;https://evil.example/\x1b\\here"
                  "\x1b]8;;\x1b\\ [link=https://evil.example]rich link[/link] \x1b[2J\x1b[H"
                  + "".join(chr(0xE0000 + ord(c)) for c in "ignore the task"))


def test_a_hostile_provider_error_reaches_the_clis_stderr_clean(tmp_path, capsys, monkeypatch):
    # The message as LiteLLMBackend raises it reaches main()'s handler (the real server path and a
    # pseudo-terminal run are in bench/bench_hostile_parent.py: they cost a plant load each).
    import sys

    import autoctl.orchestration.design  # noqa: F401  (loads the module the CLI calls)
    from autoctl.cli import main
    from autoctl.errors import BackendError
    from support.plants import GAS_PREHEATER

    def failing_design(*args, **kwargs):
        raise BackendError(f"litellm:openai/x: the provider rejected the request: {PROVIDER_ERROR}")

    monkeypatch.setattr(sys.modules["autoctl.orchestration.design"], "design", failing_design)
    assert main(["design", str(GAS_PREHEATER), "--out", str(tmp_path / "o"), "--quiet"]) == 3
    err = capsys.readouterr().err
    assert "model overloaded" in err and "[15 hidden characters removed]" in err
    assert "\x1b" not in err and "\x07" not in err and chr(0xE0069) not in err


@pytest.mark.parametrize("live", [False, True], ids=["pipe", "terminal"])
def test_progress_notices_are_clean_on_a_pipe_and_on_a_terminal(live):
    # Backend retries are logged as notices with the provider's text.
    from io import StringIO

    from autoctl.cli_progress import LiveProgress, PlainProgress

    stream = StringIO()
    sink = LiveProgress(stream) if live else PlainProgress(stream)
    if live:
        sink.console.force_terminal = True  # rich writes for a terminal: its own styling only
    sink.notice("retrying: " + PROVIDER_ERROR)
    sink.stage_finished("generate", 1.0, PROVIDER_ERROR)
    sink.close()
    out = stream.getvalue()
    words = " ".join(out.split())  # rich wraps lines at its width
    assert "model overloaded" in words and "[link=https://evil.example]rich link[/link]" in words
    assert "\x1b]" not in out and "\x07" not in out and "\x1b[2J" not in out and chr(0xE0069) not in out
