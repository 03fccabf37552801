"""``autoctl export RUN --to c|st --out DIR``: a run folder's controller written as files."""

from __future__ import annotations

from pathlib import Path

from ..errors import ExportError
from .run_folder import load_law

__all__ = ["EXPORT_FORMATS", "export_run"]

EXPORT_FORMATS = ("c", "st")


def export_run(run_dir: str | Path, *, to: str, out_dir: str | Path, name: str | None = None,
               plant=None) -> list[Path]:
    """Export the best controller of ``run_dir`` as ``to`` (``"c"`` or ``"st"``) into ``out_dir``.

    Returns the written files. A failed run, a changed model or an unknown format is an
    :class:`~autoctl.errors.ExportError` naming the fix; nothing is written then.
    """
    if to not in EXPORT_FORMATS:
        raise ExportError("to", f"{to!r} is not an export format.", f"use one of {', '.join(EXPORT_FORMATS)}.")
    law = load_law(run_dir, plant=plant)
    if to == "c":
        from .c_code import write_c

        files = write_c(law, out_dir, name=name)
        return [files.header, files.source, files.law_header, files.law_source]
    from .structured_text import write_st

    files = write_st(law, out_dir, name=name)
    return [files.structured_text, files.plcopen_xml]
