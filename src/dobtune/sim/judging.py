"""Requirements judged on achieved values, beside the metrics they judge: the constraint-table
entries and the table cells of the requirements a design is held to. Pure arithmetic on stored
numbers: the tuner's verification and a report of stored results use the same functions, and
neither needs CasADi here.
"""
from __future__ import annotations

from dataclasses import dataclass

#: the limits beyond travel and force (:class:`dobtune.tune.Limits` has the same names)
REQUIREMENT_NAMES = ("tire_load_rms", "tire_contact", "decay_rate", "rest_at_end", "travel_rms")


@dataclass(frozen=True)
class RequirementLimits:
    """The requirements of a ``limits`` mapping (a study's or a stored point's), as the fields
    of :class:`dobtune.tune.Limits` that :func:`requirement_entries` reads (None / False: off)."""

    tire_load_rms: float | None = None
    tire_contact: bool = False
    decay_rate: float | None = None
    rest_at_end: float | None = None
    travel_rms: float | None = None

    @classmethod
    def of(cls, limits):
        """From a validated ``limits`` mapping (absent keys: off)."""
        limits = limits or {}
        return cls(limits.get("tire_load_rms"), bool(limits.get("tire_contact")), limits.get("decay_rate"),
                   limits.get("rest_at_end"), limits.get("travel_rms"))

    def requirements(self):
        """The active requirements: {name: value}."""
        return {k: getattr(self, k) for k in REQUIREMENT_NAMES if getattr(self, k) not in (None, False)}


def requirement_entries(limits, values):
    """The imposed requirements of ``limits`` as constraint-table entries {name: {'value', 'limit'
    [, 'sense': '>']}}, from achieved ``values`` (:func:`achieved` with ``static_load``); {} when
    none is imposed."""
    out = {}
    if limits.tire_load_rms is not None:
        out["tire_load_rms"] = {"value": values["tire_load_rms"], "limit": limits.tire_load_rms}
    if getattr(limits, "travel_rms", None) is not None:
        out["susp_travel_rms"] = {"value": values["susp_travel_rms"], "limit": limits.travel_rms}
    if limits.tire_contact:  # tire_load_min: the least contact-force change (model.vehicle.least_contact_change)
        out["tire_load_min"] = {"value": values["tire_load_min"], "limit": -values["static_load"],
                                "sense": ">"}
    if limits.decay_rate is not None:
        out["decay_rate"] = {"value": values["decay_rate"], "limit": limits.decay_rate, "sense": ">"}
    if limits.rest_at_end is not None:
        out["end_state"] = {"value": values["end_state"], "limit": limits.rest_at_end}
    return out


#: units of the requirement entries (:func:`requirement_entries`) and of their table cells
REQUIREMENT_UNITS = {"tire_load_rms": "N", "susp_travel_rms": "m", "tire_load_min": "N", "decay_rate": "1/s", "end_state": None}


def requirement_unit(key):
    """The unit of a requirement cell (``<name>``, ``<name>_limit``; margins have none), or None."""
    return REQUIREMENT_UNITS.get(key[:-len("_limit")] if key.endswith("_limit") else key)


def requirement_cells(entries, metric_names=()):
    """The table cells of requirement entries (:func:`requirement_entries`), in order: per entry
    ``<name>`` (the achieved value; left out when ``metric_names`` holds it, a metric column shows
    it), ``<name>_limit`` and ``<name>_margin``, the fraction of the limit left (> 0: met)."""
    out = {}
    for name, e in (entries or {}).items():
        v, lim = e["value"], e["limit"]
        if name not in metric_names:
            out[name] = v
        out[name + "_limit"] = lim
        out[name + "_margin"] = (v - lim if e.get("sense") == ">" else lim - v) / abs(lim)
    return out
