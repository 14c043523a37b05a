"""The report layer: tables and figures from a study's stored results (results, rows, tables, figures, looks, plots, pool, write); it never simulates or tunes.

May import: every layer before it (base to study); matplotlib only in plots.py; never cli or argparse.

The public names are imported from their module on first use (PEP 562, as in :mod:`dobtune`),
so that a process importing only :mod:`dobtune.report.plots` (the one that draws a report's
figures, :mod:`dobtune.report.pool`) does not import the tables, the bound and CasADi.
"""
from __future__ import annotations

import importlib

#: public name -> the module of this package that defines it
_API = {
    "write_figures": "figures",
    **dict.fromkeys(("REPORT_DIR", "ReportProgress", "StoredResults", "load_results"), "results"),
    **dict.fromkeys(("all_rows", "comparison_rows", "point_rows", "robust_rows"), "rows"),
    **dict.fromkeys(("Column", "Table", "TableSettings", "fmt_number", "latex_escape", "latex_header",
                     "latex_number", "markdown_table", "math_symbol", "report_tables", "table_columns",
                     "write_tables"), "tables"),
    **dict.fromkeys(("write_readme", "write_report"), "write"),
}

__all__ = sorted(_API)


def __getattr__(name):
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'dobtune.report' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"dobtune.report.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_API))
