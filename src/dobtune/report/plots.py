"""Figures from computed results only: the paper's Figs. 2-4, sweeps, fronts.

Every function here consumes data (trajectories, or plain arrays the report extracted from
stored results) and draws; none computes or simulates. The simulate CLI and the demo call
:func:`plot_evaluations`; the study report calls the functions one by one with stored
trajectories (any object with ``time``, ``road`` and ``signals`` attributes will do).

A run is ``(label, trajectory)`` or ``(label, trajectory, style)``; ``style`` is an index
into the colour/linestyle cycle, so one controller keeps its look across the figures of a case.
"""
import contextlib
import functools
import os

from matplotlib.lines import Line2D

from dobtune._files import temporary_beside
from dobtune.report.labels import MARKER, place_labels, side_by_side  # noqa: F401  (side_by_side: API)
from dobtune.report.layout import (NOTE_GID, PAD, add_note, journal_rc, lay_out, legend_entries,  # noqa: F401
                                   legend_row, metadata, panel_grid, set_title, subplots)
from dobtune.report import multiplot
from dobtune.report.looks import (_COLORS, FORMATS, TIME_PANELS, WIDTHS, Look, _line,  # noqa: F401
                                  _signal, _style, _windowed, line_style, style_map)
from dobtune.report.frontplot import front_figure
from dobtune.report.multiples import panel_styles

# Figures are matplotlib.figure.Figure objects saved through their own canvas (Agg for PNG, the
# PDF backend for PDF): no pyplot, no global figure state and no backend choice at import. Every
# figure is built and saved inside :func:`journal_rc` (a local rc context), so the journal
# settings (TrueType fonts in the PDF, font sizes) never leak into the caller's matplotlib.


@contextlib.contextmanager
def _drawing(look):
    """Inside :func:`journal_rc`, the figure's look (default: with the provenance footer)."""
    with journal_rc():
        yield look or Look(footer=True)


def _save_two(build, directory, stem, title, note, look, remark, caption):
    """Draw ``build()`` (a two-column figure: small multiples, overlays; it returns (fig, axes))
    inside :func:`journal_rc`, title it and save it at two-column width in the look's formats."""
    look = look or Look(footer=True)
    with journal_rc():
        fig, _ = build()
        set_title(fig, title, WIDTHS["two"])
        return _save(fig, directory, stem, note, Look("two", look.formats, look.footer, look.annotate), remark,
                     caption=caption)


def _runs(runs):
    """Normalise runs to (label, trajectory, style keywords)."""
    out = []
    for i, run in enumerate(runs):
        label, tr = run[0], run[1]
        out.append((label, tr, _line(run[2] if len(run) > 2 else i)))
    return out


def _save(fig, directory, stem, note=None, look=None, remark=None, place=None, caption=None):
    """Write ``stem.<format>`` for each of the look's formats atomically (temporary name in the
    folder, then renamed) with matplotlib's ``savefig``, and the caption file ``stem.txt``; must
    be called inside :func:`journal_rc`.

    The caption holds the figure's title, ``remark`` (e.g. designs left out, and why) and
    ``caption`` (e.g. the RMS window); the title and the remark are drawn in the figure only
    when the look says ``annotate``. ``note`` (provenance) is stored in the files' metadata and
    printed under the axes when the look has a footer. ``place(renderer)``, when given, runs
    once the layout is final, before the first format is drawn (e.g. labels placed in display
    coordinates).
    """
    look = look or Look(footer=True)
    os.makedirs(directory, exist_ok=True)
    heading = fig._suptitle if fig._suptitle is not None and fig._suptitle.get_text() else None
    title = heading.get_text().replace("\n", " ") if heading is not None else ""
    if heading is not None and not look.annotate:
        heading.set_text("")  # in the caption only
    add_note(fig, note, look, remark if look.annotate else None)
    bbox = lay_out(fig)
    if place is not None:
        place(fig.canvas.get_renderer())
    paths = []
    for ext in look.formats:
        path = os.path.join(directory, f"{stem}.{ext}")
        fd, tmp = temporary_beside(path)
        os.close(fd)
        try:
            fig.savefig(tmp, format=ext, bbox_inches=bbox, pad_inches=PAD, metadata=metadata(note, ext))
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        paths.append(path)
    return paths + [write_caption(directory, stem, title, remark, caption)]


def write_caption(directory, stem, title=None, remark=None, caption=None):
    """The caption file ``stem.txt`` of a figure: its title as a sentence, then ``remark`` and
    ``caption``, one paragraph each; returns its path."""
    from dobtune._files import atomic_write

    first = title.strip() if title else ""
    if first and not first.endswith("."):
        first += "."
    text = "\n\n".join(t.strip() for t in (first, remark, caption) if t and t.strip())
    path = os.path.join(directory, f"{stem}.txt")
    atomic_write(path, text + "\n")
    return path


def _limit_lines(ax, values, unit):
    """Dashed grey lines at +-value for each limit value (symmetric limits on |signal|)."""
    multiplot.limit_lines(ax, values, unit)


def plot_time(runs, panels, directory, stem, title=None, note=None, look=None, window=None,
              limits=None, remark=None, reference=(), keys=()):
    """Time histories: one panel per key of ``panels`` (:data:`TIME_PANELS`), one line per run,
    the legend in a row of its own, limit lines where given.

    Parameters
    ----------
    runs : list of (label, Trajectory) or (label, Trajectory, style)
        ``style``: an index into the colour/line style cycle, or ``Axes.plot`` keywords (from
        :func:`style_map`).
    panels : list of str
    directory, stem : str
        Written as ``stem.<format>`` for each format of ``look``.
    title : str, optional
    note : str, optional
        Provenance, stored in the metadata (and printed when ``look.footer``).
    look : Look, optional
    window : (t0, t1), optional
        The time axis range, s (default: the whole horizon).
    limits : dict, optional
        panel key -> list of limit values drawn at +-value.
    remark : str, optional
        A note (e.g. which design is not drawn and why): in the caption file, and printed under
        the figure when ``look.annotate``.
    caption : str, optional
        More of the caption (e.g. the window of the RMS values).
    reference : collection of int
        The runs drawn in every panel (the passive car) when there are more runs than a panel
        carries (:data:`~dobtune.report.multiples.MOST_LINES`): small multiples then, a row of
        panels per group of runs (:func:`~dobtune.report.multiples.groups` over ``keys``).
    keys : sequence of (name, list)
        The groupings of the runs to try (a value per run: its family, its case).

    Returns
    -------
    list of str
        The written paths.
    """
    runs = _runs(runs)
    limits = limits or {}
    look = look or Look(footer=True)
    ref, designs, rows = multiplot.split(runs, reference, keys)
    if len(rows) > 1:
        return _save_two(lambda: multiplot.time_multiples(ref, designs, rows, panels, window, limits),
                         directory, stem, title, note, look, remark,
                         multiplot.caption(len(designs), rows, reference=bool(ref)))
    fresh = iter(panel_styles([st for i, (_, _, st) in enumerate(runs) if i not in reference],
                              taken={st.get("color") for _, _, st in ref}))
    runs = [(lab, tr, st if i in reference else next(fresh)) for i, (lab, tr, st) in enumerate(runs)]
    with journal_rc():
        fig, axes = panel_grid(len(panels), look, 2, (1.15, 1.55), sharex=True)
        ncol = axes.shape[1]
        for ax, key in zip(axes.flat, panels):
            for label, tr, st in runs:
                sl = _windowed(tr, window)
                ax.plot(tr.time[sl], _signal(tr, key)[sl], label=label, **st)
            if limits.get(key):
                _limit_lines(ax, limits[key], TIME_PANELS[key][1])
            ax.set_ylabel(TIME_PANELS[key][2 if look.size == "one" else 0])
            ax.grid(True, alpha=0.3)
            if window is not None:
                ax.set_xlim(*window)
        fig.align_ylabels(axes[:, 0])
        for ax in axes[-1]:
            ax.set_xlabel("time $t$ [s]")
        if ncol == 2 and len(panels) % 2:
            axes[-2, 1].set_xlabel("time $t$ [s]")
            axes[-2, 1].xaxis.set_tick_params(labelbottom=True)
        labels = legend_entries(axes.flat[:len(panels)])
        legend_row(fig, list(labels.values()), list(labels), look.width)
        set_title(fig, title, look.width)
        return _save(fig, directory, stem, note, look, remark)


def plot_responses(runs, directory, stem="responses", title="Bump response", note=None, **kw):
    """Fig. 2: body acceleration, body travel, suspension travel, wheel travel (keywords as
    :func:`plot_time`, ``panels`` to choose others)."""
    panels = kw.pop("panels", None) or ["acc", "body", "travel", "wheel"]
    return plot_time(runs, panels, directory, stem, title, note, **kw)


def plot_overlay(designs, signal, cases, directory, stem="overlay", title=None, note=None, look=None,
                 window=None, reference=None, limits=None, remark=None):
    """A sweep's cases overlaid for one ``signal`` (:data:`TIME_PANELS`): a panel per design, a
    line per case (:func:`dobtune.report.multiplot.overlay_figure`), two columns wide.

    Parameters
    ----------
    designs : list of (name, {case index: Trajectory})
    cases : list of str
        Each case's legend entry (its swept values).
    reference : (name, Trajectory), optional
        Drawn in every panel (the passive car, one design for every case).
    limits : list of float, optional
        Limit values drawn at +-value.
    directory, stem, title, note, look, window, remark
        As in :func:`plot_time`.
    """
    look = look or Look(footer=True)
    return _save_two(lambda: multiplot.overlay_figure(designs, signal, cases, reference, window, limits),
                     directory, stem, title, note, look, remark,
                     f"Every case of the sweep overlaid ({len(cases)} cases, a line each)"
                     + (f"; {reference[0]} in black in every panel." if reference else "."))


def plot_estimates(runs, directory, stem="disturbance", title="Observer estimation errors", note=None, **kw):
    """Fig. 3, as estimation errors: d_j - d_hat_j of the observer-based designs (d1 = d2 = r),
    one panel per channel (keywords as :func:`plot_time`)."""
    return plot_time(runs, ["err1", "err2"], directory, stem, title, note, **kw)


def plot_force(runs, directory, stem="force", title="Actuator force", note=None, **kw):
    """Fig. 4: the actuator force u of each controller (keywords as :func:`plot_time`)."""
    return plot_time(runs, ["force"], directory, stem, title, note, **kw)


def plot_sweep(lines, panels, xlabel, directory, stem="sweep", title="Sweep", note=None,
               categories=None, look=None, ticks=None, remark=None, caption=None):
    """Quantities against a swept value: one panel per quantity, one line per series, ticks at
    the swept values, the legend in a row of its own.

    Parameters
    ----------
    lines : list of dict
        Each with ``label``, ``x`` (sequence), ``y`` ({panel key: sequence, NaN for gaps}),
        ``style`` (``Axes.plot`` keywords, e.g. from :func:`style_map`) and optionally
        ``flag`` (sequence of bool: points drawn with a red cross, e.g. infeasible designs) and
        ``constant`` (collection of panel keys where the series is one value for every x: drawn
        as a horizontal reference line without markers) and ``panels`` (the panel keys it is
        drawn in; default all).
    panels : list of (key, ylabel, reference)
        ``reference`` is a y value drawn as a dashed horizontal line (e.g. 0 for margins), or None.
    xlabel : str
    categories : list of str, optional
        Tick labels when x holds category indices.
    ticks : sequence of float, optional
        The swept values (ticks are put there; default: every x of the lines).
    directory, stem, title, note, look, remark
        As in :func:`plot_time`.

    Returns
    -------
    list of str
    """
    look = look or Look(footer=True)
    xs = sorted({x for ln in lines for x in ln["x"]}) if ticks is None else list(ticks)
    lines, (ref, designs, rows) = _sweep_looks(lines)
    if len(rows) > 1:
        return _save_two(lambda: multiplot.sweep_multiples(ref, designs, rows, panels, xlabel, xs, categories),
                         directory, stem, title, note, look, remark,
                         " ".join(filter(None, [caption, multiplot.caption(len(designs), rows, reference=bool(ref))])))
    with journal_rc():
        n = len(panels)
        fig, axes = panel_grid(n, look, 3, (1.6, 2.1))
        flagged = False
        for ax, (key, ylabel, ref) in zip(axes.flat, panels):
            for ln in lines:
                if key not in ln.get("panels", (key,)):
                    continue
                if key in (ln.get("constant") or ()):
                    st = {k: v for k, v in ln["style"].items() if k not in ("marker", "markersize")}
                    y0 = next((y for y in ln["y"][key] if y == y), None)
                    if y0 is not None:
                        ax.axhline(y0, label=ln["label"], **dict(st, linewidth=0.9))
                    continue
                ax.plot(ln["x"], ln["y"][key], label=ln["label"], **dict(ln["style"], markersize=4))
                for x, y, f in zip(ln["x"], ln["y"][key], ln.get("flag") or ()):
                    if f and y == y:
                        ax.plot([x], [y], "x", color="red", markersize=7, mew=1.5, zorder=4)
                        flagged = True
            if ref is not None:
                ax.axhline(ref, color="0.35", linewidth=0.7, linestyle=(0, (4, 2)))
            ax.set_xlabel(xlabel)
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
            if categories:
                ax.set_xticks(range(len(categories)))
                ax.set_xticklabels(categories, rotation=30, ha="right")
            else:
                ax.set_xticks(xs)
                ax.set_xticklabels([f"{x:g}" for x in xs])
        labels = legend_entries(axes.flat[:n])
        if flagged:
            labels["infeasible (limits not met)"] = Line2D([], [], marker="x", color="red",
                                                           linestyle="none", mew=1.5)
        legend_row(fig, list(labels.values()), list(labels), look.width)
        set_title(fig, title, look.width)
        return _save(fig, directory, stem, note, look, remark, caption=caption)


def _sweep_looks(lines):
    """(lines, small multiples): the sweep ``lines`` recoloured so that no two designs share a
    colour in a panel (a design's lines over another swept key keep its colour, told apart by
    their dashes), and :func:`dobtune.report.multiplot.split` of them, the passive car's (black)
    lines the reference drawn in every row when they are more than a panel carries."""
    black = [i for i, ln in enumerate(lines) if ln["style"].get("color") == "black"]
    split = multiplot.split([(ln, ln["style"]) for ln in lines], black)
    design = [ln.get("design", ln["label"]) for ln in lines]
    names = list(dict.fromkeys(d for i, d in enumerate(design) if i not in black))
    if len(split[2]) > 1:
        return lines, split
    fresh = dict(zip(names, panel_styles([lines[design.index(d)]["style"] for d in names],
                                         taken={"black"} if black else ())))
    return [ln if i in black else dict(ln, style=dict(ln["style"], color=fresh[design[i]]["color"]))
            for i, ln in enumerate(lines)], split


def pareto_front(x, y):
    """Mask of the non-dominated points when both x and y are minimised.

    Parameters
    ----------
    x, y : sequence of float

    Returns
    -------
    list of bool
    """
    pts = list(zip(x, y))
    return [not any((a <= xi and b <= yi) and (a < xi or b < yi) for a, b in pts) for xi, yi in pts]


# label offsets from a point, points: nearest first, in sixteen directions at growing distances


def plot_pareto(series, directory, stem="pareto", title="Pareto front", note=None,
                xlabel="peak suspension travel $|x_s - x_w|_{\\max}$ [m]",
                ylabel="body acceleration RMS [m/s$^2$]", look=None, remark=None, caption=None):
    """Objective against a constraint value, the non-dominated front of each series marked.

    Parameters
    ----------
    series : list of dict
        Each with ``label``, ``x``, ``y`` (sequences) and ``style`` (``Axes.plot`` keywords).
    directory, stem, title, note, look, remark
        As in :func:`plot_time`.
    xlabel, ylabel : str

    Returns
    -------
    list of str
    """
    with _drawing(look) as look:
        h = 2.3 if look.size == "one" else 3.1
        fig, axes = panel_grid(1, look, 1, (h, h))
        ax = axes[0, 0]
        for s in series:
            st = dict(s["style"], markersize=4)
            front = pareto_front(s["x"], s["y"])
            fx = sorted((x, y) for x, y, f in zip(s["x"], s["y"], front) if f)
            dom = [(x, y) for x, y, f in zip(s["x"], s["y"], front) if not f]
            ax.plot([p[0] for p in fx], [p[1] for p in fx], label=f"{s['label']}: non-dominated", **st)
            if dom:
                ax.plot([p[0] for p in dom], [p[1] for p in dom], linestyle="none", marker=st["marker"],
                        markerfacecolor="none", markeredgecolor=st["color"], markersize=5,
                        label=f"{s['label']}: dominated")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        legend_row(fig, *ax.get_legend_handles_labels(), look.width)
        set_title(fig, title, look.width)
        return _save(fig, directory, stem, note, look, remark, caption=caption)


def plot_tradeoff(points, panels, ylabel, directory, stem="tradeoff", title=None, note=None,
                  look=None, remark=None, caption=None):
    """The comfort / road-holding / travel trade-off: the objective (body acceleration) against
    each of ``panels``, one marker per design, each labelled.

    Markers closer than a marker's width to each other (e.g. designs with the same results)
    are drawn side by side round their common place (:func:`side_by_side`), each with its own
    label pointing at it; the note under the figure says so.

    Parameters
    ----------
    points : list of dict
        Each with ``label`` (the point's text), ``y`` (float), ``x`` ({panel key: float}) and
        ``style`` (``Axes.plot`` keywords: colour and marker of its design), ``design`` (legend
        entry of that style).
    panels : list of (key, xlabel)
    ylabel : str
    directory, stem, title, note, look, remark
        As in :func:`plot_time`.

    Returns
    -------
    list of str
    """
    from matplotlib.transforms import offset_copy

    with _drawing(look) as look:
        fig, axes = panel_grid(len(panels), look, len(panels), (2.4, 2.9), sharey=True)
        legend, drawn, moved = {}, [], False
        for ax, (key, xlabel) in zip(axes.flat, panels):
            marks = []
            for p in points:
                st = {k: v for k, v in p["style"].items() if k in ("color", "marker")}
                h, = ax.plot([p["x"][key]], [p["y"]], linestyle="none", markersize=MARKER, **st)
                legend.setdefault(p["design"], h)
                marks.append(h)
            ax.set_xlabel(xlabel)
            ax.grid(True, alpha=0.3)
            ax.margins(0.25)
            drawn.append((ax, key, marks))
        axes.flat[0].set_ylabel(ylabel)
        legend_row(fig, list(legend.values()), list(legend), look.width)
        set_title(fig, title, look.width)
        # markers that would hide each other, found in axes fractions (the limits are the data's)
        # at the panels' approximate size, drawn apart by offsets in points (any resolution)
        shifts = []
        for ax, key, marks in drawn:
            ax.get_xlim(), ax.get_ylim()  # the limits autoscaled now (transLimits reads them)
            frac = ax.transLimits.transform([(p["x"][key], p["y"]) for p in points])
            size = (0.8 * look.width / len(panels), 2.0)  # inches, about a panel
            sh = side_by_side([(fx * size[0] * 72, fy * size[1] * 72) for fx, fy in frac])
            for h, (dx, dy) in zip(marks, sh):
                if dx or dy:
                    h.set_transform(offset_copy(ax.transData, fig=fig, x=dx, y=dy, units="points"))
                    moved = True
            shifts.append(sh)
        if moved:
            remark = "\n".join(filter(None, [remark, "markers at (nearly) the same values are drawn side "
                                               "by side round them, each labelled"]))

        def place(renderer):  # once the layout is final: labels in display coordinates
            for (ax, key, _), sh in zip(drawn, shifts):
                place_labels(ax, [(p["x"][key], p["y"]) for p in points], [p["label"] for p in points],
                             renderer, shifts=sh)

        return _save(fig, directory, stem, note, look, remark, place=place, caption=caption)


def plot_front(series, references, passive, xlabel, ylabel, directory, stem="front", title=None, note=None,
               look=None, remark=None, caption=None):
    """The comfort / road-holding front (:func:`~dobtune.report.frontplot.front_figure`), saved."""
    with _drawing(look) as look:
        fig, _ = front_figure(series, references, passive, xlabel, ylabel, look)
        set_title(fig, title, fig.get_figwidth())
        return _save(fig, directory, stem, note, look, remark, caption=caption)


def plot_evaluations(evaluations, directory):
    """All three figures for the realizable evaluations; returns the written paths."""
    good = [e for e in evaluations if e.realizable]
    runs = [(e.label, e.assessment.trajectory, i) for i, e in enumerate(good)]
    paths = plot_responses(runs, directory) + plot_force(runs, directory)
    est = [run for run, e in zip(runs, good) if e.loop.design.uses_observer]
    if est:
        paths += plot_estimates(est, directory)
    return paths


def _in_journal_rc(func):
    """Run a plotting function inside :func:`journal_rc`."""
    @functools.wraps(func)
    def wrapped(*args, **kwargs):
        with journal_rc():
            return func(*args, **kwargs)
    return wrapped


@_in_journal_rc
def plot_bars(categories, series, ylabel, directory, stem, title=None, note=None, reference=None,
              colors=None, look=None, caption=None):
    """Grouped bars: one group per category (scenario), one bar per series (design).

    Parameters
    ----------
    categories : list of str
    series : dict label -> {category: value}
    reference : dict category -> value, optional
        Drawn as black markers (e.g. the passive car).
    colors : dict label -> colour, optional
        The report's colour of each series' design (default: the colour cycle).
    look, caption
        As in :func:`plot_time` (the formats are PNG and PDF).
    """
    import numpy as np

    look = Look(footer=True) if look is None else Look(footer=look.footer, annotate=look.annotate)

    fig, ax = subplots(figsize=(max(6, 1.4 * len(categories) + 2), 4.2))
    n = max(len(series), 1)
    width = 0.8 / n
    x = np.arange(len(categories))
    hatches = ["", "//", "..", "xx", "\\\\"]
    for k, (label, vals) in enumerate(series.items()):
        ys = [vals.get(c, float("nan")) for c in categories]
        ax.bar(x - 0.4 + width * (k + 0.5), ys, width, label=label,
               color=(colors or {}).get(label, _COLORS[k % len(_COLORS)]),
               hatch=hatches[k % len(hatches)], edgecolor="black", linewidth=0.5)
    if reference:
        ys = [reference.get(c, float("nan")) for c in categories]
        ax.plot(x, ys, "k_", markersize=30, markeredgewidth=2, label="passive")
    ax.set_xticks(x)
    ax.set_xticklabels(categories, rotation=20, ha="right")
    ax.set_ylabel(ylabel)
    ax.set_xlabel("scenario")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title)  # drawn when the look says annotate, else in the caption only
    if note and look.footer:
        fig.text(0.01, 0.005, note, fontsize=6, alpha=0.7)
    fig.tight_layout()
    return _save(fig, directory, stem, look=Look(formats=look.formats, annotate=look.annotate),
                 caption=caption)


def plot_transmissibility(results, directory, stem="transmissibility", reference=None, note=None, look=None,
                          keys=(), passive=None, labels=None):
    """Log-log |H| from road height to body acceleration, Wk-weighted acceleration, suspension
    travel, tire load and force, the wheel-hop frequency marked; panels at the look's width, the
    legend in a row of its own under them (never over the data), laid out in one pass.

    Parameters
    ----------
    results : list of Transmissibility
        (:func:`dobtune.analysis.frequency.transmissibility`), drawn in order.
    reference : Transmissibility, optional
        Drawn first in black (the passive car), when ``results`` does not contain it.
    keys : sequence of (name, list)
        Groupings of ``results`` (a value each: its family, its case) for small multiples, when
        there are more designs than a panel carries (:func:`plot_time`); the passive car
        (``reference`` and the results at indices ``passive``, default those of controller
        passive) is drawn in every panel.
    labels : list of str, optional
        The legend entry of each result in small multiples (default: its label).
    """
    import numpy as np
    from matplotlib.ticker import NullLocator

    look = look or Look(footer=True)
    panels = [("acc", "body acceleration [m/s$^2$/m]"),
              ("acc_wk", "Wk-weighted acc. [m/s$^2$/m]"),
              ("travel", "suspension travel [m/m]"), ("tire_load", "dynamic tire load [N/m]"),
              ("force", "actuator force [N/m]")]
    black = {"color": "black", "linestyle": "-", "linewidth": 1.2}
    if passive is None:
        passive = [i for i, r in enumerate(results) if r.controller == "passive"]
    lines = [(r, black if i in passive else _style(i)) for i, r in enumerate(results)]
    ref, designs, rows = multiplot.split(lines, set(passive), [(n, list(of)) for n, of in keys])
    ref = ([(reference, black)] if reference else []) + ref
    if len(rows) > 1:
        names = dict(zip(map(id, results), labels or [r.label for r in results]))
        if reference is not None:
            names[id(reference)] = reference.label
        short = ["body acc. [m/s$^2$/m]", "$W_k$ acc. [m/s$^2$/m]", "susp. travel [m/m]", "tire load [N/m]",
                 "force [N/m]"]
        with journal_rc():
            fig, _ = multiplot.transmissibility_multiples(ref, designs, rows, [(k, t) for (k, _), t in zip(panels, short)],
                                                          names)
            set_title(fig, "Transmissibility from road height", WIDTHS["two"])
            return _save(fig, directory, stem, note, Look("two", look.formats, look.footer, look.annotate),
                         caption=multiplot.caption(len(designs), rows))
    lines = ref + list(zip([r for r, _ in designs], panel_styles([st for _, st in designs],
                                                                 taken={st["color"] for _, st in ref})))
    f0 = (reference or results[0]).wheel_hop_hz
    with journal_rc():
        fig, axes = panel_grid(len(panels), look, 2, (1.3, 1.6), sharex=True)
        for ax, (key, ylabel) in zip(axes.flat, panels):
            for r, style in lines:
                m = np.asarray(r.magnitude[key], dtype=float)
                if np.any(m > 0):  # the passive car has no force: nothing to draw on a log axis
                    ax.loglog(r.frequency_hz, np.where(m > 0, m, np.nan), label=r.label, **style)
            ax.axvline(f0, color="0.5", linestyle=":", linewidth=1)
            ax.set_ylabel(ylabel)
            ax.grid(True, which="major", alpha=0.3)
            # no minor ticks: eight a decade on both log axes of five panels were most of the
            # figure's drawing time (each a line and a label, laid out for every format)
            ax.xaxis.set_minor_locator(NullLocator())
            ax.yaxis.set_minor_locator(NullLocator())
        axes[0, 0].text(f0, 0.03, f" wheel hop {f0:.2f} Hz", transform=axes[0, 0].get_xaxis_transform(),
                        fontsize=6, color="0.4")
        fig.align_ylabels(axes[:, 0])
        for ax in axes[-1]:
            ax.set_xlabel("frequency $f$ [Hz]")
        if axes.shape[1] == 2:  # five panels: the last row's empty cell leaves the one above bare
            axes[-2, 1].set_xlabel("frequency $f$ [Hz]")
            axes[-2, 1].xaxis.set_tick_params(labelbottom=True)
        labels = legend_entries(axes.flat[:len(panels)])
        legend_row(fig, list(labels.values()), list(labels), look.width)
        set_title(fig, "Transmissibility from road height", look.width)
        return _save(fig, directory, stem, note, look)
