"""A backend's answer, checked before the parent does anything with it.

The answer is hostile text: whoever steers the LLM (a prompt injection, a compromised provider)
chooses it. Before it is stored, parsed or sent back in a repair prompt, the parent

1. bounds its size (:data:`MAX_ANSWER_BYTES`, the one place to change it): a larger answer is a
   rejected attempt, and only its first :data:`MAX_ANSWER_BYTES` (with a marker) are ever stored
   or quoted;
2. refuses undecodable or invisible text (lone surrogates, invalid UTF-8, NUL and other control
   characters, bidi overrides, zero-width and tag characters): generated code has no use for
   them, and they hide text from the reviewer (Trojan Source) or from the evidence;
3. strips one wrapping Markdown code fence in linear time (no regular expression that could
   backtrack on an unclosed fence).
"""

from __future__ import annotations

from ..errors import ArtifactRejected
from ..text_safety import clean_text, find_hidden

__all__ = ["MAX_ANSWER_BYTES", "check_answer", "quoted_answer", "strip_code_fence"]

#: Largest answer (UTF-8 bytes) the parent accepts, stores or quotes back. A strategy module is a
#: few KiB; 256 KiB leaves room for a verbose model and bounds what one answer costs the parent.
MAX_ANSWER_BYTES = 256 * 1024
_FENCE_LANGUAGE = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_+-")
_WHITESPACE = " \t\r\n\f\v"


def check_answer(text: object, *, max_bytes: int = MAX_ANSWER_BYTES) -> str:
    """The answer as text, or :class:`ArtifactRejected` (stage ``answer``) naming what is wrong.

    The size is checked first, before the text is scanned, decoded or copied.
    """
    if isinstance(text, (bytes, bytearray)):
        if len(text) > max_bytes:
            raise _too_large(len(text), max_bytes)
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ArtifactRejected("answer", f"the answer is not valid UTF-8 (byte {exc.start}); answer plain "
                                   "UTF-8 Python source") from None
    if not isinstance(text, str):
        raise ArtifactRejected("answer", f"the answer is not text ({type(text).__name__}); answer Python source")
    # Each character is at most 4 UTF-8 bytes: a cheap bound before encoding anything.
    if len(text) > max_bytes or len(text.encode("utf-8", errors="surrogatepass")) > max_bytes:
        raise _too_large(len(text.encode("utf-8", errors="surrogatepass")), max_bytes)
    hidden = find_hidden(text)
    if hidden is not None:
        index, code = hidden
        line = text.count("\n", 0, index) + 1
        kind = ("an undecodable lone surrogate" if 0xD800 <= ord(text[index]) <= 0xDFFF
                else "a NUL character" if text[index] == "\x00"
                else "a control character" if ord(text[index]) < 0xA0
                else "an invisible or text-reordering character")
        raise ArtifactRejected("answer", f"the answer contains {kind} ({code}) on line {line}; generated code must "
                               "be plain printable text (tabs and newlines only)")
    return text


def _too_large(size: int, limit: int) -> ArtifactRejected:
    return ArtifactRejected("answer", f"the answer is {size} bytes, more than the {limit} bytes "
                            f"(MAX_ANSWER_BYTES) a strategy module may have; answer one short module")


def quoted_answer(text: object, *, max_bytes: int = MAX_ANSWER_BYTES) -> str:
    """What of a (possibly rejected) answer may be stored or sent back: cleaned, at most ``max_bytes`` + a marker."""
    if isinstance(text, (bytes, bytearray)):
        text = bytes(text[: max_bytes + 4]).decode("utf-8", errors="replace")
    text = str(text)
    # A character is at least one byte: what lies past max_bytes characters is never needed.
    cleaned = clean_text(text[: max_bytes + 1])
    data = cleaned.encode("utf-8")
    if len(text) <= max_bytes and len(data) <= max_bytes:
        return cleaned
    return data[:max_bytes].decode("utf-8", errors="ignore") + f"\n# ...[answer truncated at {max_bytes} bytes]\n"


def strip_code_fence(text: str) -> str:
    """The module inside a single wrapping Markdown fence, or the text unchanged.

    ``"```python\\n<body>\\n```"`` (any language tag, surrounding whitespace allowed) gives
    ``"<body>\\n"``. Linear in the length of the text: string scans only.
    """
    start = len(text) - len(text.lstrip(_WHITESPACE))
    end = len(text.rstrip(_WHITESPACE))
    if not text.startswith("```", start) or end - start < 6 or text[end - 3:end] != "```":
        return text
    position = start + 3
    while position < end and text[position] in _FENCE_LANGUAGE:
        position += 1
    # After the language tag only whitespace up to a newline; the body starts after the last
    # newline of that whitespace run (blank lines before the body are dropped).
    body_start = position
    while body_start < end and text[body_start] in _WHITESPACE:
        body_start += 1
    opening = text.rfind("\n", position, body_start)
    if opening < 0:
        return text
    # Before the closing fence: whitespace that holds a newline; the body ends at its first newline.
    closing_fence = end - 3
    body_end = len(text[:closing_fence].rstrip(_WHITESPACE))
    if body_end <= opening:
        return text
    closing = text.find("\n", body_end, closing_fence)
    if closing < 0:
        return text
    return text[opening + 1:body_end] + text[body_end:closing] + "\n"
