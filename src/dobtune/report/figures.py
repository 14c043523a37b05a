"""Which figures a report draws from its rows (time histories, sweeps, Pareto fronts, the robust
bars); the drawing itself is :mod:`dobtune.report.plots`."""
from __future__ import annotations

import json
import math
import re
from types import SimpleNamespace

import numpy as np

from dobtune import GAIN_NAMES
from dobtune.report.results import KEY_UNITS, PARETO_KEYS
from dobtune.report.rows import all_rows

def _robust_figure(results, rows, folder):
    """Bar chart: the objective metric of every robust design on every scenario."""
    obj = results.study.get("objective") or {}
    term = "acc_wk_rms" if obj.get("acc_wk_rms") else "acc_rms"
    scen = [r["scenario"] for r in rows if r["scenario"] not in ("mean", "worst")]
    scen = list(dict.fromkeys(scen))
    series = {}
    for r in rows:
        if r["scenario"] in ("mean", "worst"):
            continue
        key = f"{r['controller']} ({r['aggregate']} over {r['tuned_over']})"
        series.setdefault(key, {})[r["scenario"]] = r.get(term) if r["_shown"] else float("nan")
    passive = {}
    for p in results.points:
        if p.spec.controller_type == "passive" and (p.result or {}).get("metrics"):
            passive[p.spec.scenario] = p.result["metrics"].get(term)
    ylabel = ("Wk-weighted body acceleration RMS [m/s$^2$]" if term == "acc_wk_rms"
              else "body acceleration RMS [m/s$^2$]")
    from dobtune.report.plots import plot_bars

    return plot_bars(scen, series, ylabel, folder, "robust_scenarios",
                     title="Every design on every scenario", note=results.provenance_text(),
                     reference=passive or None)


# ---------------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------------

def _trace(rec):
    """A stored trajectory (:class:`~dobtune.study.records.TrajectoryRecord`) as arrays, as the
    plotting functions take them."""
    return SimpleNamespace(time=np.asarray(rec.time, float), road=np.asarray(rec.road, float),
                           signals={k: np.asarray(v, float) for k, v in rec.signals.items()})


def _same_design(a, b):
    keys = ("type", "coordinates") + GAIN_NAMES
    return all(a.get(k) == b.get(k) for k in keys)


def case_runs(rows, controllers):
    """Drawable runs of one (case, scenario) and the designs left out.

    Parameters
    ----------
    rows : list of dict
        Rows of the case (from :func:`point_rows`).
    controllers : list of str
        Controller names in study order (their index fixes the line style).

    Returns
    -------
    runs : list of (label, trajectory, style index, controller type)
    left_out : list of str
    """
    runs, left_out = [], []
    fixed = [r for r in rows if r["_role"] == "fixed" and r["_trajectory"]]
    extra = len(controllers)
    for r in rows:
        idx = controllers.index(r["controller"]) if r["controller"] in controllers else extra
        if r["_role"] == "paper":
            label = f"{r['type']}, paper gains ({r['coordinates']})"
            if any(_same_design(r, f) for f in fixed):
                continue  # already drawn as a fixed point of the study
            idx = extra = extra + 1
        elif r["_role"] == "tuned":
            label = f"{r['controller']} ({'tuned' if r['status'] == 'optimal' else r['status']})"
        else:
            label = r["controller"]
        if r["_trajectory"]:
            runs.append((label, _trace(r["_trajectory"]), idx, r["type"]))
        else:
            left_out.append(f"{label}: {r['status']}")
    return runs, left_out


def _groups(rows):
    """Rows grouped by (case, scenario), in order."""
    out = {}
    for r in rows:
        out.setdefault((r["case"], r["scenario"]), []).append(r)
    return out


def _case_title(kind, case, scenario, overrides):
    what = {"responses": "Responses", "force": "Actuator force", "disturbance": "Disturbance estimates"}[kind]
    over = ", ".join(f"{k} = {v}" for k, v in overrides.items())
    return f"{what}: scenario {scenario}" + (f", case {case} ({over})" if over else "")


def write_time_figures(results, rows, folder, kinds):
    """responses / force / disturbance figures for every (case, scenario) with drawable runs."""
    from dobtune.report import plots

    ctrl = [c["name"] for c in results.study.get("controllers") or []]
    overrides = {p.case: p.overrides for p in results.points}
    paths = []
    for (case, scen), group in _groups(rows).items():
        runs, left_out = case_runs(group, ctrl)
        note = results.provenance_text() + "; stored trajectories"
        if left_out:
            note += "\nnot drawn (no trajectory): " + "; ".join(left_out)
        stem = f"case{case}_{re.sub(r'[^A-Za-z0-9_.-]+', '-', scen)}"
        plain = [(lab, tr, k) for lab, tr, k, _ in runs]
        obs = [(lab, tr, k) for lab, tr, k, t in runs if t == "dobc"]
        for kind, func, data in (("responses", plots.plot_responses, plain),
                                 ("force", plots.plot_force, plain),
                                 ("disturbance", plots.plot_estimates, obs)):
            if kind in kinds and data:
                title = _case_title(kind, case, scen, overrides.get(case, {}))
                paths += func(data, folder, stem=f"{kind}_{stem}", title=title, note=note)
    return paths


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


def sweep_lines(rows, keys, controllers):
    """Series for the sweep figure: one per controller (and value of the other swept keys).

    Parameters
    ----------
    rows : list of dict
        Rows of one scenario; only fixed and tuned rows are drawn.
    keys : list of str
        Swept keys; the first is the x axis.
    controllers : list of str

    Returns
    -------
    lines : list of dict
        For :func:`dobtune.report.plots.plot_sweep`.
    categories : list of str or None
    """
    from dobtune.report.plots import line_style

    rows = [r for r in rows if r["_role"] in ("fixed", "tuned")]
    xmap, cats = _xvalues([r.get(keys[0]) for r in rows])
    groups = []
    series = {}
    for r in rows:
        rest = tuple((k, _hashable(r.get(k))) for k in keys[1:])
        if rest not in groups:
            groups.append(rest)
        series.setdefault((r["controller"], rest), []).append(r)
    lines = []
    for (name, rest), members in series.items():
        members.sort(key=lambda r: xmap[_hashable(r.get(keys[0]))])
        ci = controllers.index(name) if name in controllers else len(controllers)
        label = name + ("".join(f", {k} = {v}" for k, v in rest))
        y = {k: [r[k] if r["_shown"] else math.nan for r in members]
             for k in ("acc_rms", "travel_margin", "force_margin")}
        lines.append({"label": label, "x": [xmap[_hashable(r.get(keys[0]))] for r in members], "y": y,
                      "style": line_style(ci, groups.index(rest) if len(groups) > 1 else ci),
                      "flag": [r["status"] == "infeasible" for r in members]})
    return lines, cats


def write_sweep_figures(results, rows, folder):
    """Objective and margins against the swept keys, one figure per scenario (sweeps only)."""
    from dobtune.report import plots

    keys = results.sweep_keys
    if not keys or len({r["case"] for r in rows}) < 2:
        return []
    ctrl = [c["name"] for c in results.study.get("controllers") or []]
    panels = [("acc_rms", "body acceleration RMS [m/s$^2$]", None),
              ("travel_margin", "travel margin (limit - peak)/limit", 0.0),
              ("force_margin", "force margin (limit - peak)/limit", 0.0)]
    paths = []
    for scen in dict.fromkeys(r["scenario"] for r in rows):
        lines, cats = sweep_lines([r for r in rows if r["scenario"] == scen], keys, ctrl)
        if not lines:
            continue
        paths += plots.plot_sweep(lines, panels, _axis_label(keys[0]), folder, stem=f"sweep_{scen}",
                                  title=f"Objective and constraint margins over the sweep: scenario {scen}",
                                  note=results.provenance_text(), categories=cats)
    return paths


def write_pareto_figures(results, rows, folder):
    """acc_rms against peak suspension travel of the tuned designs (sweeps over limits only)."""
    from dobtune.report import plots

    keys = results.sweep_keys
    if not keys or not set(keys) <= set(PARETO_KEYS):
        return []
    ctrl = [c["name"] for c in results.study.get("controllers") or []]
    paths = []
    for scen in dict.fromkeys(r["scenario"] for r in rows):
        tuned = [r for r in rows if r["scenario"] == scen and r["_role"] == "tuned"
                 and r["status"] == "optimal" and r["_shown"]]
        series = []
        for name in dict.fromkeys(r["controller"] for r in tuned):
            mine = [r for r in tuned if r["controller"] == name]
            series.append({"label": name, "x": [r["susp_travel_peak"] for r in mine],
                           "y": [r["acc_rms"] for r in mine],
                           "color": ctrl.index(name) if name in ctrl else len(ctrl)})
        if series:
            note = results.provenance_text() + f"; tuned designs within their limits over {', '.join(keys)}"
            paths += plots.plot_pareto(series, folder, stem=f"pareto_{scen}",
                                       title=f"Objective against suspension travel: scenario {scen}",
                                       note=note)
    return paths


def write_figures(results, folder, kinds):
    """Every figure of ``kinds`` that makes sense for the study; returns the paths."""
    rows = all_rows(results)
    paths = write_time_figures(results, rows, folder, kinds)
    if "sweep" in kinds:
        paths += write_sweep_figures(results, rows, folder)
    if "pareto" in kinds:
        paths += write_pareto_figures(results, rows, folder)
    return paths


# ---------------------------------------------------------------------------------------------
