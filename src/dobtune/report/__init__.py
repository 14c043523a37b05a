"""The report layer: tables and figures from a study's stored results (results, rows, tables, figures, looks, layout, labels, plots, outputs, write); it never simulates or tunes.

May import: every layer before it (base to study); matplotlib only in plots.py, layout.py and
labels.py (imported when a figure is drawn); never cli or argparse.
"""
from __future__ import annotations

from dobtune.report.figures import write_figures
from dobtune.report.outputs import FiguresFailed
from dobtune.report.results import REPORT_DIR, ReportProgress, StoredResults, load_results
from dobtune.report.rows import all_rows, comparison_rows, point_rows, robust_rows
from dobtune.report.tables import (Column, Table, TableSettings, fmt_number, latex_escape, latex_header,
                                   latex_number, markdown_table, math_symbol, report_tables, table_columns,
                                   write_tables)
from dobtune.report.write import write_readme, write_report

__all__ = ["write_figures", "FiguresFailed", "REPORT_DIR", "ReportProgress", "StoredResults", "load_results",
           "all_rows", "comparison_rows", "point_rows", "robust_rows", "Column", "Table", "TableSettings",
           "fmt_number", "latex_escape", "latex_header", "latex_number", "markdown_table", "math_symbol",
           "report_tables", "table_columns", "write_tables", "write_readme", "write_report"]
