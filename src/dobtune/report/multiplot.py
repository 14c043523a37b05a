"""Small multiples drawn (:mod:`dobtune.report.multiples` decides them): a row of panels per
group of lines, one panel per quantity, axes shared (x by all, y by each column), the reference
drawn in every panel, each row's legend at its right, titled by its group."""
from __future__ import annotations

from dobtune.report.layout import legend_entries, subplots
from dobtune.report.looks import WIDTHS
from dobtune.report.multiples import REFERENCE_STYLE, groups, panel_styles


def limit_lines(ax, values, unit):
    """Dashed grey lines at +-value for each limit value (symmetric limits on |signal|)."""
    for v in values:
        for sign in (1.0, -1.0):
            ax.axhline(sign * v, color="0.35", linestyle=(0, (4, 2)), linewidth=0.8, zorder=1.5,
                       label=f"limit \u00b1{v:g} {unit}")


def split(items, reference=(), keys=()):
    """(reference items, the other items, their rows :func:`~dobtune.report.multiples.groups`).

    Parameters
    ----------
    items : list
        Each ending with its look (``Axes.plot`` keywords).
    reference : collection of int
        The indices of ``items`` drawn in every panel (the passive car).
    keys : sequence of (name, list)
        Groupings of ``items`` to try (a value per item, the reference's included).
    """
    ref = [it for i, it in enumerate(items) if i in reference]
    keep = [i for i in range(len(items)) if i not in reference]
    rows = groups(len(keep), [(name, [of[i] for i in keep]) for name, of in keys])
    return ref, [items[i] for i in keep], rows


def row_height(base, rows, ref, extra=0):
    """Inches a row of small multiples takes: ``base``, or more where its legend (the reference,
    the largest group and ``extra`` entries, about 0.12 in each) is taller."""
    return max(base, 0.12 * (len(ref) + max(len(g.members) for g in rows) + extra) + 0.35)


def grid(nrow, ncol, row_height):
    """(figure, axes) of ``nrow`` x ``ncol`` small multiples at two columns' width, x shared by
    every panel and y by each column; laid out when saved (:func:`dobtune.report.layout.arrange`)."""
    fig, axes = subplots(nrow, ncol, figsize=(WIDTHS["two"], row_height * nrow + 0.5), squeeze=False,
                         sharex=True, sharey="col")
    fig._dobtune_grid = (row_height, (nrow, ncol))
    return fig, axes


def draw_rows(axes, rows, ref, items, draw):
    """Each row of ``axes`` draws the reference items (:data:`REFERENCE_STYLE`) and its group's
    items (:func:`~dobtune.report.multiples.panel_styles`: no colour twice in a panel):
    ``draw(ax, column, item, style)`` for each panel of the row."""
    for r, g in enumerate(rows):
        styles = panel_styles([items[i][-1] for i in g.members], r, {REFERENCE_STYLE["color"]} if ref else ())
        for c, ax in enumerate(axes[r]):
            for it in ref:
                draw(ax, c, it, dict(REFERENCE_STYLE, **{k: v for k, v in it[-1].items()
                                                         if k not in ("color", "linestyle", "marker")}))
            for i, st in zip(g.members, styles):
                draw(ax, c, items[i], st)


def row_legends(axes, rows):
    """Each row's legend to the right of its last panel, titled by its group (the layout leaves
    room for it: it is part of that panel's decorations)."""
    for r, g in enumerate(rows):
        labels = legend_entries(axes[r])
        axes[r, -1].legend(list(labels.values()), list(labels), loc="center left", bbox_to_anchor=(1.03, 0.5),
                           frameon=False, fontsize=6, title=g.title or None, title_fontsize=6,
                           handlelength=2.4, borderaxespad=0.0)


def _finish(axes, rows, titles, xlabel):
    """Column titles (the quantity and its unit) over the first row, the x label under the
    last, each row's legend at its right, a light grid in every panel."""
    for c, t in enumerate(titles):
        axes[0, c].set_title(t, fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel(xlabel)
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    row_legends(axes, rows)


def time_multiples(ref, runs, rows, panels, window=None, limits=None):
    """The figure of time histories as small multiples: a row per group of ``rows`` (runs
    ``(label, trajectory, style)``), a column per panel key (:data:`~dobtune.report.looks.TIME_PANELS`),
    the reference runs in every panel, limit lines where given."""
    from dobtune.report.looks import TIME_PANELS, signal_of as _signal, windowed as _windowed

    limits = limits or {}
    fig, axes = grid(len(rows), len(panels), row_height(1.25, rows, ref, sum(len(v) for v in limits.values())))

    def draw(ax, c, run, st):
        label, tr, _ = run
        sl = _windowed(tr, window)
        ax.plot(tr.time[sl], _signal(tr, panels[c])[sl], label=label, **{k: v for k, v in st.items() if k != "marker"})

    draw_rows(axes, rows, ref, runs, draw)
    for c, key in enumerate(panels):
        for ax in axes[:, c]:
            limit_lines(ax, limits.get(key) or (), TIME_PANELS[key][1])
            if window is not None:
                ax.set_xlim(*window)
    _finish(axes, rows, [TIME_PANELS[k][2] for k in panels], "time $t$ [s]")
    return fig, axes


def transmissibility_multiples(ref, curves, rows, panels, names=None):
    """The transmissibility figure as small multiples: a row per group of ``rows`` (curves
    ``(Transmissibility, style)``), a column per ``panels`` (key, label), log-log, the reference
    in every panel, the wheel-hop frequency marked; ``names``: {id(curve): legend entry}."""
    import numpy as np
    from matplotlib.ticker import NullLocator

    fig, axes = grid(len(rows), len(panels), row_height(1.15, rows, ref))

    def draw(ax, c, curve, st):
        r = curve[0]
        m = np.asarray(r.magnitude[panels[c][0]], dtype=float)
        if np.any(m > 0):  # the passive car has no force: nothing to draw on a log axis
            ax.loglog(r.frequency_hz, np.where(m > 0, m, np.nan), label=(names or {}).get(id(r), r.label),
                      **{k: v for k, v in st.items() if k != "marker"})

    draw_rows(axes, rows, ref, curves, draw)
    f0 = (ref[0][0] if ref else curves[0][0]).wheel_hop_hz
    for ax in axes.flat:
        ax.axvline(f0, color="0.5", linestyle=":", linewidth=1)
        ax.xaxis.set_minor_locator(NullLocator())  # as in the one-row figure: drawing time
        ax.yaxis.set_minor_locator(NullLocator())
    _finish(axes, rows, [label for _, label in panels], "$f$ [Hz]")
    return fig, axes


def caption(n, rows, what="designs", reference=True):
    """The caption's sentence on small multiples ('' for one row)."""
    if len(rows) < 2:
        return ""
    return (f"Small multiples: the {n} {what} in {len(rows)} rows of at most {max(len(g.members) for g in rows)} "
            f"(shared axes)" + (", the passive car in black in every panel." if reference else "."))


def overlay_figure(designs, signal, cases, reference=None, window=None, limits=()):
    """Every case of a sweep overlaid for one ``signal``: a panel per design (``designs``:
    [(name, {case index: trajectory})]), a line per case (``cases``: their legend entries, the
    looks of :func:`~dobtune.report.multiples.case_styles`), ``reference`` (name, trajectory)
    in every panel; more cases than a panel carries: a column per run of cases. Axes shared by
    every panel (one signal); the legend in a row under the panels."""
    from dobtune.report.layout import legend_row
    from dobtune.report.looks import TIME_PANELS, signal_of as _signal, windowed as _windowed
    from dobtune.report.multiples import case_styles

    styles, runs = case_styles(len(cases)), groups(len(cases))
    cells = [(d, r) for d in range(len(designs)) for r in range(len(runs))]
    ncol = len(runs) if len(runs) > 1 else min(3, len(designs))
    nrow = -(-len(cells) // ncol)
    h = 1.35
    fig, axes = subplots(nrow, ncol, figsize=(WIDTHS["two"], h * nrow + 0.5), squeeze=False, sharex=True,
                         sharey=True)
    fig._dobtune_grid = (h, (nrow, ncol))
    for ax, (d, r) in zip(axes.flat, cells):
        name, by_case = designs[d]
        if reference is not None:
            sl = _windowed(reference[1], window)
            ax.plot(reference[1].time[sl], _signal(reference[1], signal)[sl], label=reference[0],
                    **{k: v for k, v in REFERENCE_STYLE.items()})
        for k in runs[r].members:
            tr = by_case.get(k)
            if tr is not None:
                sl = _windowed(tr, window)
                ax.plot(tr.time[sl], _signal(tr, signal)[sl], label=cases[k],
                        **{x: v for x, v in styles[k].items() if x != "marker"})
        limit_lines(ax, limits or (), TIME_PANELS[signal][1])
        ax.set_title(name + (f" ({runs[r].members[0] + 1}-{runs[r].members[-1] + 1} of {len(cases)} cases)"
                             if len(runs) > 1 else ""), fontsize=7)
        ax.grid(True, alpha=0.3)
        if window is not None:
            ax.set_xlim(*window)
    for ax in axes.flat[len(cells):]:
        ax.set_visible(False)
    for i, ax in enumerate(axes.flat[:len(cells)]):
        if i + ncol >= len(cells):  # nothing drawn under it: its own time axis
            ax.set_xlabel("time $t$ [s]")
            ax.xaxis.set_tick_params(labelbottom=True)
        if i % ncol == 0:
            ax.set_ylabel(TIME_PANELS[signal][2])
    labels = legend_entries(axes.flat[:len(cells)])
    legend_row(fig, list(labels.values()), list(labels), WIDTHS["two"])
    return fig, axes


def sweep_multiples(ref, lines, rows, panels, xlabel, ticks, categories=None):
    """The sweep figure as small multiples: a row per group of ``rows`` (sweep lines, as
    :func:`dobtune.report.plots.plot_sweep` takes them, each with its look), a column per
    quantity of ``panels`` (key, y label, reference value), the reference lines in every row."""
    fig, axes = grid(len(rows), len(panels), row_height(1.5, rows, ref, 1))

    def draw(ax, c, item, st):
        ln, key = item[0], panels[c][0]
        if key not in ln.get("panels", (key,)):
            return
        if key in (ln.get("constant") or ()):
            y0 = next((y for y in ln["y"][key] if y == y), None)
            if y0 is not None:
                ax.axhline(y0, label=ln["label"], **{k: v for k, v in st.items() if k not in ("marker", "zorder")})
            return
        ax.plot(ln["x"], ln["y"][key], label=ln["label"], **dict(st, markersize=4))
        for x, y, f in zip(ln["x"], ln["y"][key], ln.get("flag") or ()):
            if f and y == y:
                ax.plot([x], [y], "x", color="red", markersize=7, mew=1.5, zorder=4, label="infeasible (limits not met)")

    draw_rows(axes, rows, ref, lines, draw)
    for c, (_, _, value) in enumerate(panels):
        for ax in axes[:, c]:
            if value is not None:
                ax.axhline(value, color="0.35", linewidth=0.7, linestyle=(0, (4, 2)))
            ax.set_xticks(range(len(categories)) if categories else list(ticks))
            ax.set_xticklabels(categories or [f"{x:g}" for x in ticks], rotation=30 if categories else 0)
    _finish(axes, rows, [label for _, label, _ in panels], xlabel)
    return fig, axes
