"""The figures of a sweep: the objective and the constraint margins against the swept keys
(:func:`write_sweep_figures`) and, over limits only, the Pareto front of the tuned designs
(:func:`write_pareto_figures`); the drawing itself is :mod:`dobtune.report.plots`."""
from __future__ import annotations

import json
import math
import re

from dobtune.report.looks import MARKERS, STYLES, design_key, design_label, design_name
from dobtune.report.outputs import queue
from dobtune.report.results import KEY_UNITS, PARETO_KEYS


def rms_window(results):
    """The caption sentence saying over which window every RMS value is taken: [0, T] of its
    scenario (the T of each scenario of the study)."""
    ends = {}
    for sc in results.study.get("scenarios") or []:
        if isinstance(sc, dict) and sc.get("t_end") is not None:
            ends.setdefault(f"{float(sc['t_end']):g} s", []).append(str(sc.get("name")))
    if not ends:
        return "Every RMS value is over the whole horizon [0, T] of its scenario."
    if len(ends) == 1:
        return f"Every RMS value is over the whole horizon [0, T] of its scenario, T = {next(iter(ends))}."
    each = "; ".join(f"T = {t} ({', '.join(names)})" for t, names in ends.items())
    return f"Every RMS value is over the whole horizon [0, T] of its scenario: {each}."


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
                ln = lines.setdefault(label, {"label": label, "x": x, "y": {}, "style": styles[key], "design": key,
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
        paths += queue(todo, "plot_sweep", lines, panels, _axis_label(keys[0]), folder, stem=f"sweep_{scen}",
                       title=f"Objective and constraint margins over the sweep: scenario {scen}",
                       note=results.provenance_text(), categories=cats, look=settings.look, remark=remark,
                       caption=rms_window(results))
    return paths


def _dashes(lines):
    """Lines that share a design's colour (one per value of another swept key) get distinct
    line styles and markers, in order."""
    seen = {}
    for ln in lines:
        k = seen.setdefault(ln["style"]["color"], [])
        if k:
            j = len(k)
            ln["style"] = dict(ln["style"], linestyle=STYLES[j % len(STYLES)], marker=MARKERS[j % len(MARKERS)])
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
            paths += queue(todo, "plot_pareto", series, folder, stem=f"pareto_{scen}",
                           title=f"Objective against suspension travel: scenario {scen}",
                           note=note, look=settings.look, caption=rms_window(results))
    return paths
