"""The report as a list of blocks (headings, paragraphs, bullets, tables, figures), rendered twice.

:func:`render_markdown` and :func:`render_html` walk the same blocks, so the Markdown and the HTML
report always say the same thing. Block text may quote generated or provider text: the HTML
renderer passes it through :func:`~autoctl.text_safety.clean_text` and escapes it; the section
builders (:mod:`autoctl.report.sections`) escape it for Markdown.
"""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from ..text_safety import clean_text
from .tables import html_table, markdown_table

__all__ = ["Bullets", "Figure", "Heading", "Paragraph", "RawTable", "Table", "render_html", "render_markdown"]

@dataclass(frozen=True)
class Heading:
    level: int
    text: str


@dataclass(frozen=True)
class Paragraph:
    text: str  # inline `code` spans and **bold** are the only markup


@dataclass(frozen=True)
class Bullets:
    items: tuple[str, ...]


@dataclass(frozen=True)
class Table:
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    numeric: tuple[int, ...] | None = None  # right-aligned columns; default all but the first


@dataclass(frozen=True)
class RawTable:
    markdown: str
    html: str


@dataclass(frozen=True)
class Figure:
    key: str
    relpath: str
    path: Path
    caption: str


# Backslash escapes (what text_safety.markdown_inline writes for generated text), `code`, **bold**.
_INLINE = re.compile(r"\\([!-/:-@\[-`{-~])|`([^`]+)`|\*\*([^*]+)\*\*")


def _inline_html(text: str) -> str:
    text = clean_text(text)
    out, pos = [], 0
    for m in _INLINE.finditer(text):
        out.append(html.escape(text[pos:m.start()]))
        if m.group(1) is not None:
            out.append(html.escape(m.group(1)))
        else:
            out.append(f"<code>{html.escape(m.group(2))}</code>" if m.group(2) is not None
                       else f"<strong>{html.escape(m.group(3))}</strong>")
        pos = m.end()
    out.append(html.escape(text[pos:]))
    return "".join(out).replace("\n", "<br>")


def render_markdown(blocks: Sequence[Any]) -> str:
    parts = []
    for b in blocks:
        if isinstance(b, Heading):
            parts.append("#" * b.level + " " + b.text)
        elif isinstance(b, Paragraph):
            parts.append(b.text)
        elif isinstance(b, Bullets):
            parts.append("\n".join(f"- {item}" for item in b.items))
        elif isinstance(b, Table):
            parts.append(markdown_table(b.columns, b.rows, numeric=b.numeric))
        elif isinstance(b, RawTable):
            parts.append(b.markdown)
        elif isinstance(b, Figure):
            parts.append(f"![{b.caption}]({b.relpath})\n\n*{b.caption}*")
    return "\n\n".join(parts) + "\n"


_CSS = """
body{font-family:-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;max-width:1100px;margin:2em auto;
padding:0 1em;color:#222;line-height:1.45}
h1{border-bottom:2px solid #444;padding-bottom:.2em}h2{border-bottom:1px solid #ccc;margin-top:1.8em}
table.data{border-collapse:collapse;margin:.8em 0;font-size:.92em}
table.data th,table.data td{border:1px solid #ccc;padding:.25em .6em;vertical-align:top}
table.data thead th{background:#f0f0f0}td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
table.metrics tr.group-start td,table.metrics tr.group-start th{border-top:2px solid #888}
th[scope=rowgroup]{text-align:left;background:#fafafa}
figure{margin:1.5em 0}figure img{max-width:100%;border:1px solid #ddd}
figcaption{font-style:italic;color:#444;margin-top:.3em}code{background:#f4f4f4;padding:0 .2em}
"""


def render_html(blocks: Sequence[Any], title: str, *, embed: bool = True) -> str:
    parts = []
    for b in blocks:
        if isinstance(b, Heading):
            parts.append(f"<h{b.level}>{html.escape(b.text)}</h{b.level}>")
        elif isinstance(b, Paragraph):
            parts.append(f"<p>{_inline_html(b.text)}</p>")
        elif isinstance(b, Bullets):
            parts.append("<ul>" + "".join(f"<li>{_inline_html(i)}</li>" for i in b.items) + "</ul>")
        elif isinstance(b, Table):
            rows = [[_inline_html(str(c)) for c in row] for row in b.rows]
            parts.append(html_table(b.columns, rows, numeric=b.numeric, escape_cells=False))
        elif isinstance(b, RawTable):
            parts.append(b.html)
        elif isinstance(b, Figure):
            src = b.relpath
            if embed:
                src = "data:image/png;base64," + base64.b64encode(b.path.read_bytes()).decode("ascii")
            parts.append(
                f'<figure id="fig-{b.key}"><a href="{html.escape(b.relpath)}">'
                f'<img src="{src}" alt="{html.escape(b.caption)}" data-file="{html.escape(b.relpath)}"></a>'
                f"<figcaption>{html.escape(b.caption)}</figcaption></figure>"
            )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>\n"
        + "\n".join(parts) + "\n</body></html>\n"
    )
