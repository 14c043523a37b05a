"""The study layer: study files (schema, loader, validation, sweeps, points), the runner, the point records and what a run derives for the report.

May import: base, model, sim, analysis and tune, and yaml; never report or cli (nor matplotlib, argparse).

The public names below are imported from their module on first use (:mod:`dobtune._api`), so a
reader of stored results (the report) imports the records without the schema and the core.
"""
from __future__ import annotations

from dobtune._api import lazy_api

_API = {
    **dict.fromkeys(("load_study", "parse_override", "read_study_file"), "dobtune.study.loader"),
    **dict.fromkeys(("Point", "Study", "make_road", "road_file", "scenario_vehicle"), "dobtune.study.points"),
    "content_hash": "dobtune.study.records",
    **dict.fromkeys(("METRICS", "NAME_RE", "OBJECTIVE_TERMS", "ROAD", "ROAD_TYPES", "STUDY", "VEHICLE",
                     "json_schema"), "dobtune.study.schema"),
    **dict.fromkeys(("FIGURES", "TABLE_FORMATS", "StudyError"), "dobtune.study.nodes"),
    **dict.fromkeys(("MAX_POINT_FILE_BYTES", "MAX_POINTS", "MAX_SAMPLES", "check_sizes", "count_points",
                     "expand_sweep", "point_file_bytes", "samples", "sweep_size"), "dobtune.study.sweeps"),
    "Checker": "dobtune.study.validate",
    # the old name, which others' modules in flight still import (report/tables.py, cli/options.py)
    "_Checker": "dobtune.study.validate",
}

__all__ = sorted(k for k in _API if not k.startswith("_"))
__getattr__, __dir__ = lazy_api(globals(), _API)
