"""The parent's first look at an answer: size cap, undecodable and invisible text, linear fence stripping."""

from __future__ import annotations

import re
import time

import pytest

from autoctl.errors import ArtifactRejected
from autoctl.generation.answers import MAX_ANSWER_BYTES, check_answer, quoted_answer, strip_code_fence

# The fence rule autoctl used before: it backtracks catastrophically on an unclosed fence (N^3).
_BACKTRACKING_FENCE = re.compile(r"^\s*```[a-zA-Z0-9_+-]*\s*\n(?P<body>.*?)\n\s*```\s*$", re.DOTALL)


def _reference(text: str) -> str:
    match = _BACKTRACKING_FENCE.match(text)
    return match.group("body") + "\n" if match else text


@pytest.mark.parametrize("text", [
    "```python\nx = 1\n```", "```\nx = 1\ny = 2\n```\n", "  ```py\nx = 1\n  ```  ", "x = 1\n",
    "Here you go:\n```python\nx = 1\n```", "```python\n\n\nx = 1   \n\n\n```\n\n", "```python x\nx = 1\n```",
    "```python\nprint('```')\n```", "```c++\n  indented\n```", "```\n```", "``` \t\n\tx\n```",
])
def test_fence_stripping_matches_the_old_rule_on_ordinary_answers(text):
    assert strip_code_fence(text) == _reference(text)


def _min_time(function, *args, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        function(*args)
        best = min(best, time.perf_counter() - t0)
    return best


@pytest.mark.parametrize("size", [6_000, 1_000_000])
def test_an_unclosed_fence_costs_a_linear_scan(size):
    # The attack: an opened fence, then only newlines (900 of them cost the old regex 0.49 s, 6 KB > 150 s).
    hostile = "```python\n" + "\n" * size
    assert strip_code_fence(hostile) == hostile
    # Compared with linear work over the same text in the same moment (so machine load cancels out):
    # copying and splitting it. The old rule is more than 10^4 times slower than this at 6 KB.
    linear = _min_time(lambda t: (t.rstrip(), t.lstrip(), t.splitlines()), hostile)
    assert _min_time(strip_code_fence, hostile) < 50 * linear + 1e-3


def test_the_size_cap_is_checked_first_and_named():
    big = "x = 1\n" * (MAX_ANSWER_BYTES // 6 + 1)
    with pytest.raises(ArtifactRejected, match=rf"more than the {MAX_ANSWER_BYTES} bytes \(MAX_ANSWER_BYTES\)") as info:
        check_answer(big + "\x00\ud800")  # too large wins over what else is wrong
    assert info.value.stage == "answer"
    # Multi-byte characters count as bytes.
    with pytest.raises(ArtifactRejected, match="bytes"):
        check_answer("é" * (MAX_ANSWER_BYTES // 2 + 1))
    assert check_answer("x = 1\n") == "x = 1\n"


@pytest.mark.parametrize(("text", "what"), [
    ("x = '\ud800'\n", r"lone surrogate \(U\+D800\) on line 1"),
    ("x = 1\ny = '\x00'\n", r"NUL character \(U\+0000\) on line 2"),
    ("x = 1  # \x1b]52;c;aGk=\x07\n", r"control character \(U\+001B\)"),
    ("ok = True  # \u202e } \u2066\n", r"text-reordering character \(U\+202E\)"),
    ("x = 1  # \U000e0069\U000e0067\U000e006e\n", r"\(U\+E0069\)"),
    ("x\u200b = 1\n", r"\(U\+200B\)"),
])
def test_undecodable_and_invisible_text_is_a_rejected_attempt(text, what):
    with pytest.raises(ArtifactRejected, match=what) as info:
        check_answer(text)
    assert info.value.stage == "answer"


def test_bytes_that_are_not_utf8_are_rejected_not_decoded_loosely():
    with pytest.raises(ArtifactRejected, match="not valid UTF-8"):
        check_answer(b"x = '\xff\xfe'\n")
    assert check_answer("x = 'é'\n".encode()) == "x = 'é'\n"


def test_a_quoted_answer_is_bounded_and_clean():
    quoted = quoted_answer("x\x1b[2J\U000e0041" * 200_000)
    assert len(quoted.encode()) <= MAX_ANSWER_BYTES + 100
    assert quoted.endswith(f"[answer truncated at {MAX_ANSWER_BYTES} bytes]\n")
    assert "\x1b" not in quoted and "\U000e0041" not in quoted
    assert quoted_answer("x = '\ud800'") == "x = '\ufffd'"
