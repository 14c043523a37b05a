"""The comfort / road-holding front of a study that sweeps ``limits.tire_load_rms`` on a
stationary ISO road (issue 21 item 3, docs/causal.md): each tuned point's achieved stationary
tire-load RMS and objective (Wk-weighted, or plain, body acceleration RMS), one curve per family,
beside the causal limit and the full-preview floor the run stored at each tire-load limit and
the passive car; the data beside the figure (table ``front``) and the check that no tuned
point within its limits lies below the causal limit.

Everything is read from the stored results: the point files (a tuning on the ideal loop: its
``derived`` stationary values, :mod:`dobtune.study.derived`; a tuning through an implementation:
the stationary values its verification stored for every car) and ``bounds/`` (the causal
limits, :mod:`dobtune.study.bounds`). Nothing is computed but ratios. No matplotlib here.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from dobtune.report.results import SHOWN_TUNED
from dobtune.report.rows import Row, derived_of, design_fields
from dobtune.study.bounds import bound_hash, causal_config, read_bound

#: the swept key that makes a front
FRONT_KEY = "limits.tire_load_rms"
#: how far (relative) a point within its limits may lie below the stored causal limit before
#: the report warns: the stored value is the optimal loop's objective with the Wk problem
#: regularised (eps = 1e-4, docs/causal.md: the unregularised infimum lies up to about 2% lower)
CAUSAL_RTOL = 0.02
#: the same for the full-preview floor, a strict floor of band figures (its dual search meets
#: the limits to about 1e-10; 1e-3 covers the travel limit taken as the passive car's)
FLOOR_RTOL = 1e-3
#: relative slack on the limits when judging whether a point meets them (the tuner's own)
LIMIT_RTOL = 1e-6

#: the front table's value columns (key, unit, LaTeX header, plain title; None: the column's own)
FRONT_COLUMNS = (("tire_load_rms", "N", None, None), ("objective_rms", "m/s^2", "objective\nRMS", "objective RMS"),
                 ("susp_travel_rms", "m", "$x_s - x_w$ RMS", None),
                 ("within_limits", None, "within\nlimits", "within limits"),
                 ("causal_limit", "m/s^2", "causal\nlimit", "causal limit (white road)"),
                 ("ratio_to_causal", None, "ratio to\ncausal", "ratio to causal limit"),
                 ("preview_floor", "m/s^2", "preview\nfloor", "full-preview floor (band)"),
                 ("ratio_to_floor", None, "ratio to\nfloor", "ratio to full-preview floor"),
                 ("ratio_to_passive", None, "ratio to\npassive", "ratio to passive"),
                 ("worst_tire_load_rms", "N", "worst tire-\nload RMS", "worst tire-load RMS"),
                 ("worst_objective_rms", "m/s^2", "worst objec-\ntive RMS", "worst objective RMS"),
                 ("car", None, None, "car"))


@dataclass
class FrontPoint:
    """One tuned point on the front: its family (the study's controller name), tire-load RMS
    limit, achieved stationary values, status and the stored limits at its tire-load limit."""

    point: object
    family: str
    limit: float
    status: str
    objective: str
    values: dict = None
    car: str = ""
    within: bool = False
    causal: float = None
    floor: float = None
    causal_travel: float = None     # the travel RMS limit the causal limit holds (passive's)
    why: str = None

    @property
    def comparable(self):
        """Whether the causal limit at its tire-load limit bounds it: within its limits, and its
        travel RMS (every car) at most the one the causal limit holds."""
        v = self.values or {}
        travel = v.get("worst_susp_travel_rms", v.get("susp_travel_rms"))
        return (self.within and _number(self.y) and self.causal is not None
                and (self.causal_travel is None or (_number(travel) and travel <= self.causal_travel * (1 + LIMIT_RTOL))))

    @property
    def x(self):
        return (self.values or {}).get("tire_load_rms")

    @property
    def y(self):
        return (self.values or {}).get(self.objective)


@dataclass
class Front:
    """The front of one scenario: its points (sweep order), the passive car's stationary values,
    the causal limit and the full-preview floor at each tire-load limit, and the warnings."""

    scenario: str
    objective: str
    points: list
    passive: dict
    causal: dict = field(default_factory=dict)      # limit -> stored causal limit (objective)
    travel: dict = field(default_factory=dict)      # limit -> the causal limit's travel RMS limit
    floor: dict = field(default_factory=dict)       # limit -> stored full-preview floor
    missing: list = field(default_factory=list)     # limits without a stored causal limit, and why
    warnings: list = field(default_factory=list)


def _number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _implemented_values(point, objective):
    """(values, car) of a point tuned through an implementation: the stationary values its
    verification stored for the design car (the study's body mass), the worst over its cars."""
    cfg = point.spec.config or {}
    mass = dict(cfg.get("vehicle") or {}, **((cfg.get("scenario") or {}).get("vehicle") or {})).get("body_mass")
    rows = [r for r in point.result.get("scenarios") or [] if r.get("stationary")]
    if not rows:
        return None, "no stationary values stored (unstable on a car)"
    nominal = next((r for r in rows if mass is not None and abs(r.get("body_mass", math.nan) - mass) < 1e-9),
                   rows[len(rows) // 2])
    values = dict(nominal["stationary"])
    every = point.result.get("scenarios")
    for key in ("tire_load_rms", objective, "susp_travel_rms"):
        # a car without stationary values is unstable: its RMS is unbounded
        values[f"worst_{key}"] = max(r["stationary"][key] for r in rows) if len(rows) == len(every) else math.inf
    car = (f"{point.result.get('implementation')}, design car (body mass {nominal.get('body_mass'):g} kg; "
           f"worst_* over {len(every)} cars" + (f", {len(every) - len(rows)} unstable" if len(rows) < len(every)
                                                else "") + ")")
    return values, car


def _values(point, objective):
    """(achieved stationary values, which car, or why none) of a tuned point."""
    res = point.result
    if point.status not in SHOWN_TUNED or res is None or res.gains is None:
        return None, f"not shown ({point.status})"
    if res.get("implementation"):
        return _implemented_values(point, objective)
    st = (derived_of(point, "tuned").stationary or {}).get(point.scenario)
    return (dict(st), "ideal loop") if st else (None, "refused on this road (unstable or over the gain cap)")


def _within(fp, limits):
    """Whether a point's achieved values meet its tire-load and travel RMS limits (every car)."""
    v = fp.values or {}
    tire = v.get("worst_tire_load_rms", v.get("tire_load_rms"))
    travel = v.get("worst_susp_travel_rms", v.get("susp_travel_rms"))
    ok = _number(tire) and tire <= fp.limit * (1 + LIMIT_RTOL)
    if _number(limits.get("travel_rms")):
        ok = ok and _number(travel) and travel <= limits["travel_rms"] * (1 + LIMIT_RTOL)
    return bool(ok) and fp.status != "infeasible"


def front_points(results):
    """{scenario: [(point, causal configuration)]} of the tuned points on a stationary iso8608
    road of a study that sweeps :data:`FRONT_KEY` (empty for any other study)."""
    if FRONT_KEY not in results.sweep_keys:
        return {}
    out = {}
    for p in results.points:
        cfg = causal_config(p.spec.config) if p.mode == "tuned" else None
        if cfg is not None and _number(p.overrides.get(FRONT_KEY)):
            out.setdefault(p.scenario, []).append((p, cfg))
    return out


def fronts(results):
    """The :class:`Front` of every scenario :func:`front_points` finds, in study order."""
    out = []
    for scen, members in front_points(results).items():
        objective = members[0][1]["objective"]
        passive = (derived_of(members[0][0]).reference.stationary or {}).get(scen) or {}
        front = Front(scen, objective, [], passive)
        for p, cfg in members:
            limit = float(p.overrides[FRONT_KEY])
            doc = read_bound(results.directory, bound_hash(cfg)) or {}
            res = doc.get("result") or {}
            if _number(res.get(objective)):
                front.causal[limit] = res[objective]
                front.travel[limit] = (res.get("limits") or {}).get("travel_rms")
                floor = (res.get("preview_band") or {}).get(objective)
                if _number(floor):
                    front.floor[limit] = floor
            elif limit not in front.causal and all(m[0] != limit for m in front.missing):
                front.missing.append((limit, doc.get("error") or (f"status {doc['status']}" if doc else
                                                                  "no stored causal limit: run the study again")))
            values, car = _values(p, objective)
            fp = FrontPoint(p, p.controller, limit, p.status, objective, values, car if values else "",
                            causal=front.causal.get(limit), floor=front.floor.get(limit),
                            causal_travel=front.travel.get(limit),
                            why=None if values else car)
            fp.within = values is not None and _within(fp, (p.spec.config or {}).get("limits") or {})
            front.points.append(fp)
        front.warnings = check(front)
        out.append(front)
    return out


def check(front):
    """The warning lines of a front: every comparable point (:attr:`FrontPoint.comparable`: within
    its limits, its travel at most the causal limit's) that lies below the causal limit by more than :data:`CAUSAL_RTOL`, or below the full-preview floor by more than
    :data:`FLOOR_RTOL` (relative), named with its values."""
    out = []
    for fp in front.points:
        if not fp.comparable:
            continue
        where = (f"{fp.family} at tire-load RMS limit {fp.limit:g} N ({fp.objective} {fp.y:.4g} m/s^2, "
                 f"tire-load RMS {fp.x:.4g} N, {fp.car})")
        if fp.causal is not None and fp.y < fp.causal * (1 - CAUSAL_RTOL):
            out.append(f"{where} lies below the causal limit {fp.causal:.4g} m/s^2 (ratio {fp.y / fp.causal:.4f}, "
                       f"tolerance {CAUSAL_RTOL:g}): a wrong bound or a wrong metric, unless the design feeds "
                       "back absolute positions, whose road-band figures the causal limit does not bound "
                       "(docs/causal.md)")
        if fp.floor is not None and fp.y < fp.floor * (1 - FLOOR_RTOL):
            out.append(f"{where} lies below the full-preview floor {fp.floor:.4g} m/s^2 (ratio "
                       f"{fp.y / fp.floor:.4f}, tolerance {FLOOR_RTOL:g}): a wrong bound or a wrong metric")
    return out


def checked_sentence(front):
    """The caption's sentence on the check: how many points were compared with the causal limit
    (:attr:`FrontPoint.comparable`), and whether every one lies at or above it (else the
    warnings); the points within their limits left out of the check, and why."""
    compared = [fp for fp in front.points if fp.comparable]
    apart = [f"{fp.family} at {fp.limit:g} N" for fp in front.points
             if fp.within and fp.causal is not None and not fp.comparable]
    tail = (" Not compared (travel RMS above the passive car's, which the causal limit holds): "
            + "; ".join(apart) + ".") if apart else ""
    if front.warnings:
        return "WARNING: " + "; ".join(front.warnings) + "." + tail
    if not compared:
        return "No tuned point within its limits has a stored causal limit to be compared with." + tail
    least = min(fp.y / fp.causal for fp in compared)
    within = "" if least >= 1 else (" within its tolerance (below 1: the design's figures are on the road's "
                                    "band, the limit's travel on the white road; docs/causal.md)")
    return (f"Every tuned point compared ({len(compared)}: within its limits, travel RMS at most the passive "
            f"car's) lies at or above the causal limit at its "
            f"tire-load limit{within} (least ratio {least:.4f}; tolerance {CAUSAL_RTOL:g}) and above the "
            f"full-preview floor (tolerance {FLOOR_RTOL:g})." + tail)


def front_rows(front):
    """The front table's rows of one :class:`Front`: the passive car, then every tuned point
    (ratios to the causal limit at its tire-load limit and to the passive car)."""
    obj, passive = front.objective, front.passive
    rows = [Row({"point": None, "case": None, "scenario": front.scenario, "controller": "passive (reference)",
                 "type": "passive", "coordinates": None, "source": "reference", "status": "stationary",
                 "limit": None, "tire_load_rms": passive.get("tire_load_rms"), "objective_rms": passive.get(obj),
                 "susp_travel_rms": passive.get("susp_travel_rms"), "within_limits": None,
                 "ratio_to_passive": 1.0, "car": "ideal loop", "reason": None}, role="reference")]
    for fp in front.points:
        v = fp.values or {}
        y = v.get(obj)
        cells = dict(design_fields(fp.point, "tuned", fp.status, fp.point.result.coordinates
                                   if fp.point.result else None),
                     status=fp.status, limit=fp.limit, tire_load_rms=v.get("tire_load_rms"), objective_rms=y,
                     susp_travel_rms=v.get("susp_travel_rms"), within_limits=fp.within if fp.values else None,
                     causal_limit=fp.causal, preview_floor=fp.floor, car=fp.car, reason=fp.why,
                     worst_tire_load_rms=v.get("worst_tire_load_rms"), worst_objective_rms=v.get(f"worst_{obj}"),
                     ratio_to_causal=y / fp.causal if _number(y) and fp.causal else None,
                     ratio_to_floor=y / fp.floor if _number(y) and fp.floor else None,
                     ratio_to_passive=y / passive[obj] if _number(y) and passive.get(obj) else None)
        rows.append(Row(cells, role="tuned", shown=fp.values is not None))
    return rows


def table_rows(results):
    """The rows of the table ``front`` (:data:`FRONT_COLUMNS`): every front's, [] without one."""
    return [r for f in fronts(results) for r in front_rows(f)]


def front_warnings(results):
    """Every warning line of the study's fronts (the report's README and `dobtune report` print
    them)."""
    return [f"{f.scenario}: {w}" for f in fronts(results) for w in f.warnings]


def stem(scenario):
    """The file stem of a scenario's front: figure and data."""
    return "front_" + re.sub(r"[^A-Za-z0-9_.-]+", "-", scenario)


#: the axis labels of the front's figure
XLABEL = "dyn. tire load RMS $K_t (x_w - r)$ [N]"
YLABELS = {"acc_wk_rms": "$W_k$-weighted body acc. RMS [m/s$^2$]", "acc_rms": "body acc. RMS [m/s$^2$]"}


def _series(front, styles):
    """The families' curves of a front (points in sweep order), as the figure draws them."""
    from dobtune.report.looks import design_key

    by = {}
    for fp in sorted(front.points, key=lambda fp: fp.point.case):
        if fp.values is None:
            continue
        s = by.setdefault(fp.family, {"label": fp.family, "x": [], "y": [], "open": [], "within": [],
                                      "style": styles.get(design_key({"_role": "tuned", "controller": fp.family}),
                                                          {"color": "#332288", "marker": "o"})})
        s["x"].append(fp.x)
        s["y"].append(fp.y)
        s["open"].append(fp.status == "unconverged")
        s["within"].append(fp.within)
    return list(by.values())


def _caption(front):
    """The caption of a front's figure: what is drawn, from which stored values, and the check."""
    cars = sorted({fp.car for fp in front.points if fp.car})
    left = [f"{fp.family} at {fp.limit:g} N: {fp.why}" for fp in front.points if fp.values is None]
    outside = [f"{fp.family} at {fp.limit:g} N ({fp.status})" for fp in front.points
               if fp.values is not None and not fp.within]
    text = [f"Stationary {front.objective} against dynamic tire-load RMS on scenario {front.scenario} (exact "
            f"RMS on the road's PSD, road band), each family's tuned points in sweep order of {FRONT_KEY}; "
            f"values of: {'; '.join(cars) or '-'}.",
            "Black dashed: the causal limit at each tire-load limit (x = the limit; white road velocity, travel "
            "RMS at most the passive car's; docs/causal.md); black dotted: the full-preview floor (road band); "
            "black point: the passive car."]
    if outside:
        text.append("Outside its limits (red cross, not connected): " + "; ".join(outside) + ".")
    if left:
        text.append("Not drawn: " + "; ".join(left) + ".")
    if front.missing:
        text.append("No causal limit at: " + "; ".join(f"{lim:g} N ({why})" for lim, why in front.missing) + ".")
    text.append(checked_sentence(front))
    return " ".join(text)


def front_figure_jobs(results, folder, settings, styles, todo=None):
    """The front figure of every scenario :func:`fronts` finds (``plots.plot_front``); with
    ``todo``, queued there."""
    from dobtune.report.outputs import queue

    paths = []
    for front in fronts(results):
        series = _series(front, styles)
        refs = [{"label": label, "gid": gid, "x": sorted(values), "y": [values[k] for k in sorted(values)]}
                for label, gid, values in (("causal limit (white road)", "causal", front.causal),
                                           ("full-preview floor (road band)", "floor", front.floor)) if values]
        p = front.passive
        passive = ({"label": "passive", "x": p["tire_load_rms"], "y": p[front.objective]}
                   if _number(p.get("tire_load_rms")) and _number(p.get(front.objective)) else None)
        if not series and not refs:
            continue
        paths += queue(todo, "plot_front", series, refs, passive, XLABEL, YLABELS[front.objective], folder,
                       stem=stem(front.scenario), title=f"Comfort / road-holding front: scenario {front.scenario}",
                       note=results.provenance_text(), look=settings.look, caption=_caption(front))
    return paths
