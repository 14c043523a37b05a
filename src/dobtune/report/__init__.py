"""The report layer: tables and figures from a study's stored results (results, rows, tables, figures, plots, write); it never simulates or tunes.

May import: every layer before it (base to study); matplotlib only in plots.py; never cli or argparse.
"""
from __future__ import annotations

from dobtune.report.figures import write_figures
from dobtune.report.results import REPORT_DIR, ReportProgress, StoredResults, load_results
from dobtune.report.rows import all_rows, comparison_rows, point_rows, robust_rows
from dobtune.report.tables import (Column, Table, TableSettings, fmt_number, latex_escape, latex_header,
                                   latex_number, markdown_table, math_symbol, report_tables, table_columns,
                                   write_tables)
from dobtune.report.write import write_readme, write_report

__all__ = [
    "Column", "REPORT_DIR", "ReportProgress", "StoredResults", "Table", "TableSettings", "all_rows",
    "comparison_rows", "fmt_number", "latex_escape", "latex_header", "latex_number", "load_results",
    "markdown_table", "math_symbol", "point_rows", "report_tables", "robust_rows", "table_columns",
    "write_figures", "write_readme", "write_report", "write_tables",
]
