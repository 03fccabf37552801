"""One rule for outward text: strings that came from outside autoctl, made safe to show and store.

Every string that came from a backend (an LLM's answer, a provider's error text), from the
sandbox child (reasons, printed output, strings in a result such as a ``rationale``) or that echoes
either (a policy message quoting a source line) passes :func:`clean_text` before it reaches a
terminal, a log, the evidence, a report or a repair prompt sent back to the provider:

* terminal escape sequences (CSI, OSC such as OSC 52 clipboard writes and OSC 8 links, DCS, APC,
  other ``ESC`` sequences and their 8-bit C1 forms) are removed;
* C0 and C1 control characters are removed (tab and newline stay; CR LF becomes LF);
* invisible characters that can hide or reorder text are replaced by a visible marker: bidi
  controls (Trojan Source), zero-width marks, variation selectors and Unicode tag characters
  (an invisible "ignore the task..." written in U+E0000..U+E007F);
* lone surrogates (undecodable text) become U+FFFD, so encoding the text never raises;
* the text is cut to a limit, with a marker.

The renderers add their own escaping on top: :func:`rich_text` (rich console markup),
:func:`markdown_inline`, :func:`markdown_code` and :func:`markdown_cell` (report.md: HTML escaped,
links, images and headings neutralized). All of it runs in linear time (no backtracking).
"""

from __future__ import annotations

import html
import re

__all__ = ["HIDDEN_CHARACTERS", "clean_text", "find_hidden", "markdown_cell", "markdown_code", "markdown_inline",
           "rich_text"]

#: Character ranges that are invisible or reorder text when displayed (besides C0/C1 controls).
HIDDEN_CHARACTERS = (
    "\u00ad"  # soft hyphen
    "\u034f"  # combining grapheme joiner
    "\u061c"  # Arabic letter mark (bidi)
    "\u115f\u1160\u3164\uffa0"  # Hangul fillers (render as blanks)
    "\u180e"  # Mongolian vowel separator
    "\u200b-\u200f"  # zero-width space/non-joiner/joiner, LRM, RLM
    "\u2028\u2029"  # line and paragraph separators
    "\u202a-\u202e"  # bidi embeddings and overrides
    "\u2060-\u2064"  # word joiner, invisible operators
    "\u2066-\u2069"  # bidi isolates
    "\u206a-\u206f"  # deprecated format characters
    "\ufe00-\ufe0f"  # variation selectors
    "\ufeff"  # zero-width no-break space (BOM)
    "\U000e0000-\U000e007f"  # tag characters
    "\U000e0100-\U000e01ef"  # variation selectors supplement
)

# Escape sequences, 7-bit and 8-bit: CSI; string commands (OSC, DCS, SOS, PM, APC) up to their
# terminator (BEL or ST) or the end; any other ESC sequence. Each alternative is a run of disjoint
# character classes, so matching is linear in the text's length.
_SEQUENCES = re.compile(
    r"(?:\x1b\[|\x9b)[0-?]*[ -/]*[@-~]?"
    r"|(?:\x1b[\]PX^_]|[\x90\x98\x9d\x9e\x9f])[^\x07\x1b\x9c]*(?:\x07|\x1b\\|\x9c)?"
    r"|\x1b[ -/]*[0-~]?"
)
_CONTROLS = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]+")
_HIDDEN = re.compile(f"[{HIDDEN_CHARACTERS}]+")
_SURROGATES = re.compile("[\ud800-\udfff]")
_SUSPECT = re.compile(f"[\ud800-\udfff\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f{HIDDEN_CHARACTERS}]")
_TRUNCATED = " ...[truncated]"


def _hidden_marker(match: re.Match) -> str:
    count = len(match.group())
    return f"[{count} hidden character{'s' if count > 1 else ''} removed]"


def clean_text(text: object, limit: int | None = None) -> str:
    """``text`` made safe to print, store and send to a provider (see the module docstring).

    Args:
        text: any object; non-strings are converted with ``str`` (bytes are decoded as UTF-8 with
            replacement).
        limit: maximum characters of the result (a marker included), or ``None``.

    Example:
        >>> clean_text("ok\\x1b]52;c;cHduZWQ=\\x07 done\\U000e0069")
        'ok done[1 hidden character removed]'
    """
    if isinstance(text, (bytes, bytearray)):
        text = bytes(text).decode("utf-8", errors="replace")
    elif not isinstance(text, str):
        text = str(text)
    if limit is not None and len(text) > 4 * limit + 64:
        text = text[: 4 * limit + 64]  # bound the work on a huge input; the result is cut below anyway
    text = _SURROGATES.sub("\ufffd", text)
    text = text.replace("\r\n", "\n")
    text = _SEQUENCES.sub("", text)
    text = _CONTROLS.sub("", text)
    text = _HIDDEN.sub(_hidden_marker, text)
    if limit is not None and len(text) > limit:
        text = text[: max(limit - len(_TRUNCATED), 0)] + _TRUNCATED
    return text


def find_hidden(text: str) -> tuple[int, str] | None:
    """The first character of ``text`` that :func:`clean_text` would remove or mark, as ``(index, "U+XXXX")``.

    Tab, newline and carriage return are not reported (source code has them).
    """
    match = _SUSPECT.search(text)
    return None if match is None else (match.start(), f"U+{ord(match.group()):04X}")


def rich_text(text: object, limit: int | None = None) -> str:
    """Cleaned text with rich console markup escaped (``[link=...]`` prints as text)."""
    from rich.markup import escape

    return escape(clean_text(text, limit))


# Characters that start Markdown constructs inline: emphasis, code, links and images, raw HTML
# (escaped as entities below), headings, block quotes, tables, strike-through, autolinks.
_MARKDOWN_PUNCTUATION = re.compile(r"([\\`*_\[\]{}()#+!|~>-])")


def markdown_inline(text: object, limit: int | None = None) -> str:
    """Generated text as inert Markdown prose: one line, HTML escaped, no link, image or heading."""
    flat = " ".join(clean_text(text, limit).split())
    return _MARKDOWN_PUNCTUATION.sub(r"\\\1", html.escape(flat, quote=False))


def markdown_code(text: object, limit: int | None = None) -> str:
    """Generated text (a name) as one Markdown code span; its content is never interpreted."""
    flat = " ".join(clean_text(text, limit).split())
    longest = max((len(run) for run in re.findall(r"`+", flat)), default=0)
    fence = "`" * (longest + 1)
    pad = " " if flat.startswith("`") or flat.endswith("`") or not flat else ""
    return f"{fence}{pad}{flat}{pad}{fence}"


def markdown_cell(text: object) -> str:
    """A table cell: cleaned, one line, pipes escaped, HTML escaped, links and images neutralized.

    Code spans and ``**bold**`` written by the report itself keep working.
    """
    flat = " ".join(clean_text(text).split())
    escaped = html.escape(flat, quote=False).replace("|", "\\|")
    # A link or image needs "](" (a reference definition cannot start inside a cell); raw HTML and
    # autolinks need "<", escaped above.
    return escaped.replace("](", "]\\(").replace("![", "!\\[")
