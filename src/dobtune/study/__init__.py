"""The study layer: study files (schema, loader, validation, sweeps, points), the runner and the point records.

May import: base, model, sim, analysis and tune, and yaml; never report or cli (nor matplotlib, argparse).
"""
from __future__ import annotations

from dobtune.study.loader import load_study, parse_override, read_study_file
from dobtune.study.points import Point, Study, content_hash, make_road, road_file, scenario_vehicle
from dobtune.study.schema import (
    FIGURES, METRICS, NAME_RE, OBJECTIVE_TERMS, ROAD, ROAD_TYPES, STUDY, TABLE_FORMATS, VEHICLE,
    StudyError, json_schema)
from dobtune.study.sweeps import (MAX_POINT_FILE_BYTES, MAX_POINTS, MAX_SAMPLES, check_sizes,
                                  count_points, expand_sweep, point_file_bytes, samples, sweep_size)
from dobtune.study.validate import _Checker

__all__ = [
    "FIGURES", "MAX_POINTS", "MAX_POINT_FILE_BYTES", "MAX_SAMPLES", "METRICS", "NAME_RE",
    "OBJECTIVE_TERMS", "Point", "ROAD", "ROAD_TYPES", "STUDY", "Study", "StudyError", "TABLE_FORMATS",
    "VEHICLE", "_Checker", "check_sizes", "content_hash", "count_points", "expand_sweep", "json_schema",
    "load_study", "make_road", "parse_override", "point_file_bytes", "read_study_file", "road_file",
    "samples", "scenario_vehicle", "sweep_size",
]
