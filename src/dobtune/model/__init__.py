"""The model layer: the quarter car, road profiles, disturbance observers, the synthesis recursion of the laws, comfort filters.

May import: the base modules (errors, _casadi, _files, interrupt) only; CasADi and numpy, never yaml, matplotlib or argparse.

Its public names are imported from their module on first use (:mod:`dobtune._api`).
"""
from __future__ import annotations

from dobtune._api import lazy_api

_API = {
    **dict.fromkeys(("GRAVITY", "Vehicle", "car_vector"), "dobtune.model.vehicle"),
    **dict.fromkeys(("ROADS", "Bump", "ISO8608", "Road", "SineSweep", "SmoothStep", "TableRoad", "read_road_csv",
                     "road_type"), "dobtune.model.road"),
    **dict.fromkeys(("OBSERVERS", "Observer"), "dobtune.model.observer"),
    **dict.fromkeys(("CONTROLLERS", "COORDINATES", "PARAMETER_NAMES", "TUNABLE", "Design", "check_levelling"),
                    "dobtune.model.design"),
    **dict.fromkeys(("ControllerFamily", "FamilyGains", "Gains", "Parameter"), "dobtune.model.family"),
    **dict.fromkeys(("RECURSION_PARAMETERS", "bryson_weights", "parameter_unit"), "dobtune.model.parameters"),
    **dict.fromkeys(("wk_filter", "wk_magnitude"), "dobtune.model.comfort"),
}

__all__ = sorted(_API)
__getattr__, __dir__ = lazy_api(globals(), _API)
