"""Which figures a report draws from its rows (time histories, sweeps, Pareto fronts, the robust
bars); the drawing itself is :mod:`dobtune.report.plots`."""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from dobtune import GAIN_NAMES
from dobtune.report.columns import case_text
from dobtune.report.looks import design_key, design_label, design_name, design_styles, status_note  # noqa: F401
from dobtune.report.outputs import draw, queue
from dobtune.report.front import front_figure_jobs
from dobtune.report.sweeps import rms_window, write_pareto_figures, write_sweep_figures
from dobtune.report.results import KEY_UNITS
from dobtune.report.rows import all_rows, point_rows, robust_rows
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
    annotate : bool
        Draw the title and the notes in the figure (default off: they are in its caption file,
        ``<stem>.txt``; ``dobtune report --annotate``).
    size : "one" or "two"
        Figure width: one column (3.5 in) or two columns (7.2 in).
    formats : tuple of str
    overlay : bool
        A sweep's cases overlaid, one figure per signal and scenario (``dobtune report
        --overlay``; :func:`write_overlay_figures`).
    """

    window: object = "auto"
    traces: tuple = DEFAULT_TRACES
    footer: bool = False
    size: str = "two"
    formats: tuple = ("png", "pdf")
    annotate: bool = False
    overlay: bool = False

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
                   formats=tuple(doc.get("formats") or base.formats),
                   annotate=bool(doc.get("annotate", base.annotate)),
                   overlay=bool(doc.get("overlay", base.overlay)))

    @property
    def look(self):
        from dobtune.report.looks import Look

        return Look(size=self.size, formats=self.formats, footer=self.footer, annotate=self.annotate)


def _robust_figure(results, rows, folder, todo=None, look=None):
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
    return queue(todo, "plot_bars", scen, series, ylabel, folder, stem="robust_scenarios",
                 title="Every design on every scenario", note=results.provenance_text(),
                 reference=passive or None, colors={k: v for k, v in colors.items() if v}, look=look,
                 caption=rms_window(results))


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


def write_time_figures(results, groups, folder, kinds, settings, styles, todo=None):
    """responses / force / disturbance figures for every (case, scenario) with drawable designs;
    returns their paths, or with ``todo``, queues their jobs there (:func:`_draw`)."""
    overrides = {p.case: p.overrides for p in results.points}
    note = results.provenance_text() + "; stored trajectories"
    look = settings.look
    paths = []
    for (case, scen), group in groups.items():
        drawn = [e for e in group if not e.why]
        runs = [(e.label, _trace(e.trajectory), styles[e.key], e.type) for e in drawn]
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
        # the passive car (fixed: not a tuned passive design) in every panel of small multiples
        passive = [i for i, e in enumerate(drawn) if e.type == "passive" and e.row["_role"] == "fixed"]
        types = [t for *_, t in runs]
        for kind, func, data, ref, kinds_of in (("responses", "plot_responses", plain, passive, types),
                                                ("force", "plot_force", plain, passive, types),
                                                ("disturbance", "plot_estimates", obs, [], ["dobc"] * len(obs))):
            if kind not in kinds or not data:
                continue
            notes = list(left_out)
            if kind == "responses" and missing:
                notes.append(f"traces not stored: {', '.join(missing)}")
            remark = ("not drawn: " + "; ".join(notes)) if notes else None
            title = _case_title(kind, case, scen, overrides.get(case, {}))
            kw = {"panels": panels} if kind == "responses" else {}
            # more designs than a panel carries: small multiples, the passive car in every panel
            kw.update(reference=ref, keys=[("family", kinds_of)])
            paths += queue(todo, func, data, folder, stem=f"{kind}_{stem}", title=title, note=note,
                           look=look, window=window, limits=limits, remark=remark, **kw)
    return paths


def write_overlay_figures(results, groups, folder, settings, todo=None):
    """overlay_<scenario>_<signal>: every case of a sweep overlaid, one figure per signal (the
    responses figure's traces and the force) and scenario, a panel per design and a line per
    case (its swept values in the legend); the passive car drawn in every panel when it is one
    stored design for every case. Returns their paths, or with ``todo``, queues their jobs."""
    cases = {p.case: p.overrides for p in results.points}
    paths = []
    for scen in dict.fromkeys(s for _, s in groups):
        entries = [e for (c, s), g in sorted(groups.items(), key=lambda kv: kv[0][0]) if s == scen
                   for e in g if not e.why]
        order = sorted({e.case for e in entries})
        if len(order) < 2:
            continue
        designs, reference = {}, None
        for e in entries:
            designs.setdefault(e.key, (e.label.split(" (")[0], {}))[1][order.index(e.case)] = e.trajectory
        passive = [k for k in designs if k[0] == "design" and any(
            e.key == k and e.type == "passive" and e.row["_role"] == "fixed" for e in entries)]
        if len(passive) == 1 and len({e.row.get("point") for e in entries if e.key == passive[0]}) == 1:
            name, by_case = designs.pop(passive[0])
            reference = (name, next(iter(by_case.values())))
        traces = [tr for _, by_case in designs.values() for tr in by_case.values()]
        if not traces:
            continue
        signals = [k for k in settings.traces if all(k == "road" or k in tr.signals for tr in traces)] + ["force"]
        window = auto_window(traces, signals) if settings.window == "auto" else tuple(settings.window)
        labels = [case_text(cases[c]) or f"case {c}" for c in order]
        for sig in signals:
            stem = f"overlay_{re.sub(r'[^A-Za-z0-9_.-]+', '-', scen)}_{sig}"
            paths += queue(todo, "plot_overlay", list(designs.values()), sig, labels, folder, stem=stem,
                           title=f"Every case overlaid: {sig}, scenario {scen}", note=results.provenance_text(),
                           look=settings.look, window=window, reference=reference,
                           limits=_limit_values([e for e in entries]).get(sig))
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
                             "labels": [_short(e.overrides)], "status": status_note(e.row), "name": e.label,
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
        paths += queue(todo, "plot_tradeoff", points, panels, ylabel, folder, stem=f"tradeoff_{scen}",
                       title=f"Comfort, suspension travel and tire load: scenario {scen}"
                       + (f" (points labelled with {', '.join(keys)})" if keys else ""),
                       note=results.provenance_text(), look=settings.look, remark=remark,
                       caption=rms_window(results))
    return paths


def write_figures(results, folder, kinds, settings=None, jobs=1):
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
        Processes drawing the figures (:func:`dobtune.report.outputs.draw`; default 1: this one).
    """
    return draw(figure_jobs(results, folder, kinds, settings), jobs)


def figure_jobs(results, folder, kinds, settings=None):
    """The :class:`~dobtune.report.outputs.FigureJob` of every figure of ``kinds`` that makes
    sense for the study (as :func:`write_figures` draws them), the robust bars last when the
    study has robust points."""
    settings = settings or FigureSettings.of(results.study)
    rows = all_rows(results)
    styles = design_styles(rows)
    groups = design_entries(results)
    todo = []
    write_time_figures(results, groups, folder, kinds, settings, styles, todo)
    if settings.overlay and results.sweep_keys and "responses" in kinds:
        write_overlay_figures(results, groups, folder, settings, todo)
    if "sweep" in kinds:
        write_sweep_figures(results, rows, folder, settings, styles, todo)
    if "pareto" in kinds:
        write_pareto_figures(results, rows, folder, settings, styles, todo)
    if "tradeoff" in kinds:
        write_tradeoff_figures(results, groups, folder, settings, styles, todo)
    if "front" in kinds:
        front_figure_jobs(results, folder, settings, styles, todo)
    rrows = robust_rows(results)
    if rrows:
        _robust_figure(results, rrows, folder, todo, settings.look)
    return todo
