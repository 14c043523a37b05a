"""Which figures a report draws from its rows (time histories, sweeps, Pareto fronts, the robust
bars); the drawing itself is :mod:`dobtune.report.plots`."""
from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field

import numpy as np

from dobtune import GAIN_NAMES
from dobtune.report.pool import draw, drawn, figure_pool, submit  # noqa: F401  (the drawing processes)
from dobtune.report.results import KEY_UNITS, PARETO_KEYS
from dobtune.report.rows import all_rows, point_rows
from dobtune.study.records import stored_trajectory

# ---------------------------------------------------------------------------------------------
# Settings, design names and looks (one of each per report)
# ---------------------------------------------------------------------------------------------

#: the time traces a responses figure can draw (``report.figures.traces``)
TRACES = ("road", "acc", "acc_wk", "body", "travel", "wheel", "tire_load")
DEFAULT_TRACES = ("acc", "body", "travel", "wheel")
#: limit keys drawn on a time panel other than their own name (others: the panel of that name)
LIMIT_PANELS = {}


@dataclass(frozen=True)
class FigureSettings:
    """The report's figure settings (``report.figures`` of the study, see docs/study-format.md).

    Attributes
    ----------
    window : "auto" or (t0, t1)
        Time axis of the time histories; ``auto`` follows the road's events (from the first
        departure of the road, less a margin, to when every drawn response has settled).
    traces : tuple of str
        Panels of the responses figure (:data:`TRACES`).
    footer : bool
        Print the provenance line under each figure (default off: it is always in the files'
        metadata and in the README).
    size : "one" or "two"
        Figure width: one column (3.5 in) or two columns (7.2 in).
    formats : tuple of str
    """

    window: object = "auto"
    traces: tuple = DEFAULT_TRACES
    footer: bool = False
    size: str = "two"
    formats: tuple = ("png", "pdf")

    @classmethod
    def of(cls, study, **overrides):
        """The settings of a resolved study (missing keys: the defaults), then ``overrides``
        (keys given as None are left alone)."""
        doc = dict(((study or {}).get("report") or {}).get("figures") or {})
        doc.update({k: v for k, v in overrides.items() if v is not None})
        base = cls()
        window = doc.get("window") or base.window
        return cls(window=window if window == "auto" else tuple(float(t) for t in window),
                   traces=tuple(doc.get("traces") or base.traces),
                   footer=bool(doc.get("footer", base.footer)),
                   size=doc.get("size") or base.size,
                   formats=tuple(doc.get("formats") or base.formats))

    @property
    def look(self):
        from dobtune.report.looks import Look

        return Look(size=self.size, formats=self.formats, footer=self.footer)


def design_key(row):
    """What identifies a design across the figures of a report: the study's controller name, or
    the published gains of a controller type in its coordinates."""
    if row["_role"] == "paper":
        return ("published", row["type"], row.get("coordinates"))
    return ("design", row["controller"])


def design_name(row):
    """The one name of a design in every figure: the study's controller name, or the published
    gains of its type."""
    if row["_role"] == "paper":
        if row.get("c1") is None:  # a baseline (named gains, no c1..c4) has no published gains
            return f"{row['type']}, default gains"
        return f"{row['type']}, published gains ({row.get('coordinates')})"
    return row["controller"]


def _status_note(row):
    return f" ({row['status']})" if row["_role"] == "tuned" and row["status"] != "optimal" else ""


def design_label(row):
    """:func:`design_name`, with the tuning status when it did not end optimal."""
    return design_name(row) + _status_note(row)


def design_styles(rows):
    """The report's style map: one look per design (:func:`design_key`), in the order the rows
    name them, the passive car in black."""
    from dobtune.report.looks import style_map

    keys = [design_key(r) for r in rows]
    passive = {design_key(r) for r in rows if r["type"] == "passive"}
    return style_map(keys, passive)


def _robust_figure(results, rows, folder, todo=None):
    """Bar chart: the objective metric of every robust design on every scenario; with ``todo``,
    queued there (:func:`_draw`)."""
    obj = results.study.get("objective") or {}
    term = "acc_wk_rms" if obj.get("acc_wk_rms") else "acc_rms"
    scen = [r["scenario"] for r in rows if r["scenario"] not in ("mean", "worst")]
    scen = list(dict.fromkeys(scen))
    styles = design_styles(all_rows(results))
    series, colors = {}, {}
    for r in rows:
        if r["scenario"] in ("mean", "worst"):
            continue
        label = r["controller"]
        colors[label] = styles.get(("design", label), {}).get("color")
        series.setdefault(label, {})[r["scenario"]] = r.get(term) if r["_shown"] else float("nan")
    passive = {}
    for p in results.points:
        if p.spec.controller_type == "passive" and (p.result or {}).get("metrics"):
            passive[p.spec.scenario] = p.result["metrics"].get(term)
    ylabel = ("Wk-weighted body acceleration RMS [m/s$^2$]" if term == "acc_wk_rms"
              else "body acceleration RMS [m/s$^2$]")
    return _draw(todo, "plot_bars", scen, series, ylabel, folder, "robust_scenarios",
                 title="Every design on every scenario", note=results.provenance_text(),
                 reference=passive or None, colors={k: v for k, v in colors.items() if v})


# ---------------------------------------------------------------------------------------------
# What each (case, scenario) can draw: every design, robust ones on every scenario
# ---------------------------------------------------------------------------------------------

@dataclass
class Entry:
    """One design on one (case, scenario): its name, stored trajectory and metrics, or why it
    cannot be drawn."""

    key: tuple
    label: str
    case: int
    scenario: str
    type: str
    trajectory: object = None      # a stored Trajectory, or None
    metrics: dict = None
    limits: dict = None
    overrides: dict = field(default_factory=dict)
    why: str = None                # not None: not drawable, and why
    row: dict = None


def _same_design(a, b):
    keys = ("type", "coordinates") + GAIN_NAMES
    return all(a.get(k) == b.get(k) for k in keys)


def _robust_entries(p, r):
    """The design of robust point ``p`` (its tuned row ``r``) on every scenario it was evaluated on."""
    out = []
    base = dict(key=design_key(r), label=design_label(r), case=p.case, type=r["type"],
                limits=(p.spec.config or {}).get("limits"), overrides=p.overrides, row=r)
    for e in p.record.scenario_evaluations:
        tr = stored_trajectory(e.get("trajectory"))
        if tr is None and "trajectory" not in e and e["name"] == p.scenario:
            tr = r["_trajectory"]  # stored by an earlier dobtune: the tuning scenario's only
        why = None
        if not r["_shown"]:
            why = r["status"]
        elif e.get("status") != "simulated":
            why = f"refused on this scenario ({e.get('reason')})"
        elif tr is None:
            why = ("no trajectory stored for this scenario (stored by an earlier dobtune; "
                   "rerun the study with --force)")
        shown = r["_shown"] and e.get("status") == "simulated"
        out.append(Entry(scenario=e["name"], trajectory=None if why else tr,
                         metrics=e.get("metrics") if shown else None, why=why, **base))
    return out


def design_entries(results):
    """Every design of the report on every (case, scenario) it has a stored result for.

    Returns
    -------
    dict
        (case, scenario) -> list of :class:`Entry`, in manifest order; a published design that
        is the same as a fixed design of the group, or repeated, appears once.
    """
    groups = {}
    for p in results.points:
        for r in point_rows(p):
            if p.mode == "robust" and r["_role"] == "tuned" and p.record.scenario_evaluations:
                new = _robust_entries(p, r)
            else:
                new = [Entry(design_key(r), design_label(r), p.case, p.scenario, r["type"],
                             trajectory=r["_trajectory"], metrics={k: r[k] for k in r["_metric_keys"]}
                             if r["_shown"] else None, limits=(p.spec.config or {}).get("limits"),
                             overrides=p.overrides, why=None if r["_trajectory"] else r["status"], row=r)]
            for e in new:
                group = groups.setdefault((e.case, e.scenario), [])
                if e.row["_role"] == "paper" and any(
                        o.key == e.key or (o.row["_role"] == "fixed" and _same_design(o.row, e.row))
                        for o in group):
                    continue  # already drawn as a design of the study
                group.append(e)
    return groups


def _left_out(group, groups, case):
    """Lines naming the designs of ``case`` this group cannot draw, and why."""
    mine = {e.key for e in group}
    lines = [f"{e.label}: {e.why}" for e in group if e.why]
    others = {}
    for (c, scen), g in groups.items():
        if c == case:
            for e in g:
                if e.key not in mine:
                    others.setdefault(e.key, (e.label, []))[1].append(scen)
    lines += [f"{label}: no result on this scenario (stored on {', '.join(scens)} only)"
              for label, scens in others.values()]
    return lines


def _limit_values(group):
    """panel key -> the distinct limits of the group's points (travel, force, and any other
    numeric limit that names a time panel)."""
    from dobtune.report.looks import TIME_PANELS

    out = {}
    for e in group:
        for k, v in (e.limits or {}).items():
            panel = LIMIT_PANELS.get(k, k)
            if panel in TIME_PANELS and isinstance(v, (int, float)) and not isinstance(v, bool) \
                    and math.isfinite(v) and v not in out.setdefault(panel, []):
                out[panel].append(v)
    return out


# ---------------------------------------------------------------------------------------------
# Time histories
# ---------------------------------------------------------------------------------------------

def _trace(rec):
    """A stored trajectory (:class:`~dobtune.sim.trajectory.Trajectory`, read back with numpy
    arrays) as the plotting functions take it."""
    return rec


SETTLE_FRACTION = 0.02   # settled: within 2 % of its largest deviation from its final value
WINDOW_MARGIN = 0.1      # margin either side of the auto window, as a fraction of its span


def auto_window(traces, keys):
    """The time window that follows the road's events.

    From the last sample before the road first leaves its initial value to the last sample
    where any of ``keys`` (signals of any trace, or ``err1``/``err2``) is farther from its final
    value than :data:`SETTLE_FRACTION` of its largest such deviation, widened by
    :data:`WINDOW_MARGIN` of that span either side and clipped to the horizon. A road that
    never moves gives the whole horizon.

    Parameters
    ----------
    traces : list of objects with ``time``, ``road``, ``signals`` (arrays)
    keys : list of str

    Returns
    -------
    (t0, t1) : floats, s
    """
    from dobtune.report.looks import _signal

    t = np.asarray(traces[0].time, float)
    r = np.asarray(traces[0].road, float)
    dev = np.abs(r - r[0])
    if not traces or not np.any(dev > 0):
        return float(t[0]), float(t[-1])
    i = int(np.argmax(dev > 0))
    start = float(t[max(i - 1, 0)])
    end = start
    for tr in traces:
        for key in keys:
            try:
                y = np.asarray(_signal(tr, key), float)
            except KeyError:
                continue
            d = np.abs(y - y[-1])
            peak = float(np.max(d)) if len(d) else 0.0
            if peak > 0:
                end = max(end, float(tr.time[np.nonzero(d > SETTLE_FRACTION * peak)[0][-1]]))
    m = WINDOW_MARGIN * (end - start)
    return max(float(t[0]), start - m), min(float(t[-1]), end + m)


def _case_title(kind, case, scenario, overrides):
    what = {"responses": "Responses", "force": "Actuator force",
            "disturbance": "Observer estimation errors"}[kind]
    over = ", ".join(f"{k} = {v}" for k, v in overrides.items())
    return f"{what}: scenario {scenario}" + (f", case {case} ({over})" if over else "")


def _draw(todo, name, *args, **kwargs):
    """``plots.<name>(*args, **kwargs)`` now (its paths), or, with a ``todo`` list, queued there
    as a job (:func:`dobtune.report.pool.submit`) and no paths yet."""
    if todo is None:
        return drawn(name, *args, **kwargs)
    todo.append((drawn, (name, *args), kwargs, 1))
    return []


def write_time_figures(results, groups, folder, kinds, settings, styles, pool=None, todo=None):
    """responses / force / disturbance figures for every (case, scenario) with drawable designs,
    started by :func:`submit` in ``pool``; returns the function that waits for their paths.
    With ``todo``, their jobs are added to it instead (and None is returned)."""
    overrides = {p.case: p.overrides for p in results.points}
    note = results.provenance_text() + "; stored trajectories"
    look = settings.look
    queue, todo = todo, ([] if todo is None else todo)
    for (case, scen), group in groups.items():
        runs = [(e.label, _trace(e.trajectory), styles[e.key], e.type) for e in group if not e.why]
        if not runs:
            continue
        left_out = _left_out(group, groups, case)
        traces = [r[1] for r in runs]
        panels = [k for k in settings.traces if all(k == "road" or k in tr.signals for tr in traces)]
        missing = [k for k in settings.traces if k not in panels]
        obs = [(lab, tr, st) for lab, tr, st, t in runs if t == "dobc"]
        keys = [k for k in panels if k != "road"] + ["force"] + (["err1", "err2"] if obs else [])
        window = auto_window(traces, keys) if settings.window == "auto" else tuple(settings.window)
        limits = _limit_values(group)
        stem = f"case{case}_{re.sub(r'[^A-Za-z0-9_.-]+', '-', scen)}"
        plain = [(lab, tr, st) for lab, tr, st, _ in runs]
        for kind, func, data in (("responses", "plot_responses", plain),
                                 ("force", "plot_force", plain),
                                 ("disturbance", "plot_estimates", obs)):
            if kind not in kinds or not data:
                continue
            notes = list(left_out)
            if kind == "responses" and missing:
                notes.append(f"traces not stored: {', '.join(missing)}")
            remark = ("not drawn: " + "; ".join(notes)) if notes else None
            title = _case_title(kind, case, scen, overrides.get(case, {}))
            kw = {"panels": panels} if kind == "responses" else {}
            todo.append((drawn, (func, data, folder),
                         dict(stem=f"{kind}_{stem}", title=title, note=note, look=look, window=window,
                              limits=limits, remark=remark, **kw),
                         {"responses": len(panels), "disturbance": 2}.get(kind, 1)))
    return submit(todo, pool) if queue is None else None


def _axis_label(key):
    return key + (f" [{KEY_UNITS[key]}]" if key in KEY_UNITS else "")


def _hashable(v):
    return json.dumps(v) if isinstance(v, (list, dict)) else v


def _xvalues(values):
    """x coordinate of each swept value: numbers as they are, anything else a category index.

    Returns
    -------
    xmap : dict
        :func:`_hashable` value -> x.
    categories : list of str or None
        Tick labels when the values are categories.
    """
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return {v: v for v in values}, None
    cats = list(dict.fromkeys(str(_hashable(v)) for v in values))
    return {_hashable(v): cats.index(str(_hashable(v))) for v in values}, cats


def _same(a, b):
    return all((x == y) or (x != x and y != y) for x, y in zip(a, b)) and len(a) == len(b)


def _constant(values):
    finite = [v for v in values if v == v]
    return len(finite) == len(values) and len(finite) > 1 and all(
        abs(v - finite[0]) <= 1e-12 * max(1.0, abs(finite[0])) for v in finite)


SWEEP_PANELS = ("acc_rms", "travel_margin", "force_margin")


def sweep_lines(rows, keys, styles):
    """Series for the sweep figure: per panel, one line per design and value of the other swept
    keys where those change it.

    In each panel, the series of one design that are the same for several values of the other
    swept keys are one line (labelled with those values only when the design has other lines
    there); a series that is one value at every swept value is drawn as a horizontal reference
    line (``constant``): the swept key does not change it.

    Parameters
    ----------
    rows : list of dict
        Rows of one scenario; only fixed and tuned rows are drawn.
    keys : list of str
        Swept keys; the first is the x axis.
    styles : dict
        The report's style map (:func:`design_styles`).

    Returns
    -------
    lines : list of dict
        For :func:`dobtune.report.plots.plot_sweep` (with ``panels``: the panels each is drawn in).
    categories : list of str or None
    """
    rows = [r for r in rows if r["_role"] in ("fixed", "tuned")]
    xmap, cats = _xvalues([r.get(keys[0]) for r in rows])
    series = {}
    for r in rows:
        rest = tuple((k, _hashable(r.get(k))) for k in keys[1:])
        series.setdefault(design_key(r), {}).setdefault(rest, []).append(r)
    lines = {}
    for key, by_rest in series.items():
        curves = []
        for rest, members in by_rest.items():
            members.sort(key=lambda r: xmap[_hashable(r.get(keys[0]))])
            curves.append((rest, [xmap[_hashable(r.get(keys[0]))] for r in members], members,
                           {k: [r[k] if r["_shown"] else math.nan for r in members] for k in SWEEP_PANELS}))
        for panel in SWEEP_PANELS:
            groups = []  # curves alike in this panel
            for c in curves:
                if not any(v == v for v in c[3][panel]):
                    continue  # nothing to draw (refused or failed everywhere): named in the note
                g = next((g for g in groups if g[0][1] == c[1] and _same(g[0][3][panel], c[3][panel])), None)
                if g is None:
                    groups.append([c])
                else:
                    g.append(c)
            for g in groups:
                rest, x, members, y = g[0]
                label = design_label(members[0])
                if len(groups) > 1:
                    label += "".join(f", {k} = " + "/".join(str(dict(c[0])[k]) for c in g) for k, _ in rest)
                ln = lines.setdefault(label, {"label": label, "x": x, "y": {}, "style": styles[key],
                                              "constant": [], "panels": [],
                                              "flag": [r["status"] == "infeasible" for r in members]})
                ln["y"][panel] = y[panel]
                ln["panels"].append(panel)
                if _constant(y[panel]):
                    ln["constant"].append(panel)
    for ln in lines.values():
        ln["y"] = {k: ln["y"].get(k, [math.nan] * len(ln["x"])) for k in SWEEP_PANELS}
    return list(lines.values()), cats


def write_sweep_figures(results, rows, folder, settings, styles, todo=None):
    """Objective and margins against the swept keys, one figure per scenario (sweeps only);
    with ``todo``, queued there (:func:`_draw`)."""
    keys = results.sweep_keys
    if not keys or len({r["case"] for r in rows}) < 2:
        return []
    panels = [("acc_rms", "body acc. RMS [m/s$^2$]", None),
              ("travel_margin", "travel margin (limit $-$ peak)/limit", 0.0),
              ("force_margin", "force margin (limit $-$ peak)/limit", 0.0)]
    paths = []
    for scen in dict.fromkeys(r["scenario"] for r in rows):
        lines, cats = sweep_lines([r for r in rows if r["scenario"] == scen], keys, styles)
        if not lines:
            continue
        _dashes(lines)
        const = sorted({ln["label"] for ln in lines if "acc_rms" in ln["constant"]})
        notes = [f"not changed by {keys[0]} (horizontal line): " + ", ".join(const)] if const else []
        drawn = {re.sub(r" \(.*$", "", ln["label"].split(", ")[0]) for ln in lines}
        gone = {design_name(r): r["status"] for r in rows if r["scenario"] == scen
                and r["_role"] in ("fixed", "tuned") and design_name(r) not in drawn}
        if gone:
            notes.append("not drawn: " + "; ".join(f"{k}: {v}" for k, v in gone.items()))
        remark = "\n".join(notes) or None
        paths += _draw(todo, "plot_sweep", lines, panels, _axis_label(keys[0]), folder, stem=f"sweep_{scen}",
                       title=f"Objective and constraint margins over the sweep: scenario {scen}",
                       note=results.provenance_text(), categories=cats, look=settings.look, remark=remark)
    return paths


def _dashes(lines):
    """Lines that share a design's colour (one per value of another swept key) get distinct
    line styles and markers, in order."""
    from dobtune.report.looks import _MARKERS, _STYLES

    seen = {}
    for ln in lines:
        k = seen.setdefault(ln["style"]["color"], [])
        if k:
            j = len(k)
            ln["style"] = dict(ln["style"], linestyle=_STYLES[j % len(_STYLES)], marker=_MARKERS[j % len(_MARKERS)])
        k.append(ln)


def write_pareto_figures(results, rows, folder, settings, styles, todo=None):
    """acc_rms against peak suspension travel of the tuned designs (sweeps over limits only);
    with ``todo``, queued there (:func:`_draw`)."""
    keys = results.sweep_keys
    if not keys or not set(keys) <= set(PARETO_KEYS):
        return []
    paths = []
    for scen in dict.fromkeys(r["scenario"] for r in rows):
        tuned = [r for r in rows if r["scenario"] == scen and r["_role"] == "tuned"
                 and r["status"] == "optimal" and r["_shown"]]
        series = []
        for key in dict.fromkeys(design_key(r) for r in tuned):
            mine = [r for r in tuned if design_key(r) == key]
            series.append({"label": design_label(mine[0]), "x": [r["susp_travel_peak"] for r in mine],
                           "y": [r["acc_rms"] for r in mine], "style": styles[key]})
        if series:
            note = results.provenance_text() + f"; tuned designs within their limits over {', '.join(keys)}"
            paths += _draw(todo, "plot_pareto", series, folder, stem=f"pareto_{scen}",
                           title=f"Objective against suspension travel: scenario {scen}",
                           note=note, look=settings.look)
    return paths


def _short(overrides):
    """A case's swept values as a point label: '0.06 m, 1500 N'."""
    return ", ".join(f"{v:g} {KEY_UNITS[k]}" if k in KEY_UNITS and isinstance(v, (int, float))
                     else f"{k.split('.')[-1]}={v}" for k, v in overrides.items())


def _grouped(items, all_cases):
    """Note text of ``(design, why, case, case values)`` items, one entry a design and reason:
    'design: why' (in every case), else 'design: why (values; values)'."""
    groups = {}
    for name, why, case, values in items:
        groups.setdefault((name, why), {})[case] = values
    out = []
    for (name, why), by_case in groups.items():
        values = [v for _, v in sorted(by_case.items()) if v]
        every = set(by_case) == all_cases and len(all_cases) > 1
        out.append(f"{name}: {why}" + (" (every case)" if every else f" ({'; '.join(values)})" if values else ""))
    return "; ".join(out)


def write_tradeoff_figures(results, groups, folder, settings, styles, todo=None):
    """Comfort against suspension travel and tire load over every design of the study (every
    case), one figure per scenario, each point labelled; with ``todo``, queued there
    (:func:`_draw`)."""
    obj = results.study.get("objective") or {}
    term = "acc_wk_rms" if obj.get("acc_wk_rms") else "acc_rms"
    ylabel = ("$W_k$-weighted body acc. RMS [m/s$^2$]" if term == "acc_wk_rms"
              else "body acc. RMS [m/s$^2$]")
    panels = [("susp_travel_peak", "peak susp. travel $|x_s - x_w|_{\\max}$ [m]"),
              ("tire_load_rms", "dyn. tire load RMS [N]")]
    keys = results.sweep_keys
    paths = []
    for scen in dict.fromkeys(s for _, s in groups):
        entries = [e for (c, s), g in groups.items() if s == scen for e in g]
        cases = {e.key: {x.case for x in entries if x.key == e.key} for e in entries}
        points, left, at = [], [], {}
        for e in entries:
            m = e.metrics or {}
            if all(m.get(k) is not None for k in (term,) + tuple(k for k, _ in panels)):
                where = (e.key, m[term]) + tuple(m[k] for k, _ in panels)
                if where in at:  # the same design with the same result in another case
                    at[where]["cases"].add(e.case)
                    at[where]["labels"].append(_short(e.overrides))
                    continue
                at[where] = {"label": None, "y": m[term], "x": {k: m[k] for k, _ in panels},
                             "style": styles[e.key], "design": design_name(e.row), "cases": {e.case},
                             "labels": [_short(e.overrides)], "status": _status_note(e.row), "name": e.label,
                             "style_key": e.key}
                points.append(at[where])
            else:
                left.append((e.label, e.why or "no metrics", e.case, _short(e.overrides) if keys else ""))
        if not points:
            continue
        status = []
        for p in points:  # the case's values; the design's name when it is one point for every case
            by_case = keys and p["cases"] != cases[p["style_key"]]
            p["label"] = " / ".join(p["labels"]) if by_case else p["design"]
            if p["status"]:
                status.append((p["design"], p["status"].strip(" ()"), min(p["cases"]),
                               p["label"] if by_case else ""))
        all_cases = {e.case for e in entries}
        notes = (["not drawn: " + _grouped(left, all_cases)] if left else []) + (
            ["not optimal: " + _grouped(status, all_cases)] if status else [])
        remark = "\n".join(notes) or None
        paths += _draw(todo, "plot_tradeoff", points, panels, ylabel, folder, stem=f"tradeoff_{scen}",
                       title=f"Comfort, suspension travel and tire load: scenario {scen}"
                       + (f" (points labelled with {', '.join(keys)})" if keys else ""),
                       note=results.provenance_text(), look=settings.look, remark=remark)
    return paths


def write_figures(results, folder, kinds, settings=None, jobs=1, pool=None, extra=None):
    """Every figure of ``kinds`` that makes sense for the study; returns the paths.

    Parameters
    ----------
    results : StoredResults
    folder : str
    kinds : collection of str
        Of :data:`dobtune.study.FIGURES`.
    settings : FigureSettings, optional
        Default: the study's ``report.figures`` (:meth:`FigureSettings.of`).
    jobs : int
        Processes drawing the time histories (:func:`draw`; default 1: this one), when no
        ``pool`` is given.
    pool : optional
        A :func:`figure_pool` the time histories are drawn in; then the function that waits
        for every path is returned instead of the paths (the sweep, Pareto and trade-off
        figures are drawn here meanwhile), so that the caller can work while they are drawn.
    """
    if pool is not None:
        return _write_figures(results, folder, kinds, settings, pool, extra)
    with figure_pool(jobs) as own:
        return _write_figures(results, folder, kinds, settings, own, extra)()


def _write_figures(results, folder, kinds, settings, pool, extra=None):
    """Every figure's job (and ``extra`` jobs after them), started by :func:`submit` in
    ``pool``; returns the function that waits for their paths."""
    settings = settings or FigureSettings.of(results.study)
    rows = all_rows(results)
    styles = design_styles(rows)
    groups = design_entries(results)
    todo = []
    write_time_figures(results, groups, folder, kinds, settings, styles, todo=todo)
    if "sweep" in kinds:
        write_sweep_figures(results, rows, folder, settings, styles, todo)
    if "pareto" in kinds:
        write_pareto_figures(results, rows, folder, settings, styles, todo)
    if "tradeoff" in kinds:
        write_tradeoff_figures(results, groups, folder, settings, styles, todo)
    return submit(todo + list(extra or []), pool)
