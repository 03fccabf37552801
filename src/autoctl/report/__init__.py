"""Reports of a design run: figures, Tables I and II, and the Markdown/HTML report.

``write_report(run_dir)`` is the entry point; matplotlib is imported only when figures are drawn.
"""

from .figures import FIGURE_CAPTIONS, FIGURE_FILES, FigureSet, write_figures
from .tables import (MetricRow, ParameterRow, error_metrics_table, format_number, parameter_table,
                     percent_change, to_html, to_markdown)
from .writer import ReportFiles, load_run, write_report

__all__ = [
    "FIGURE_CAPTIONS", "FIGURE_FILES", "FigureSet", "MetricRow", "ParameterRow", "ReportFiles",
    "error_metrics_table", "format_number", "load_run", "parameter_table", "percent_change", "to_html",
    "to_markdown", "write_figures", "write_report",
]
