"""Drawing the comfort / road-holding front (:mod:`dobtune.report.front` extracts its data):
the objective RMS against the tire-load RMS, a curve per family, the causal limit (black,
dashed), the full-preview floor (black, dotted) and the passive car (a black point) in every
panel; past :data:`~dobtune.report.multiples.MOST_LINES` families, small multiples."""
from __future__ import annotations

from matplotlib.lines import Line2D

from dobtune.report.layout import legend_row, panel_grid
from dobtune.report.looks import Look
from dobtune.report.multiples import groups, panel_styles

#: the references' looks: black only (the report keeps black for the passive car and references)
CAUSAL_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.1, "zorder": 1.8}
FLOOR_STYLE = {"color": "black", "linestyle": ":", "linewidth": 1.1, "zorder": 1.8}
PASSIVE_STYLE = {"color": "black", "marker": "o", "linestyle": "none", "markersize": 5.5, "zorder": 3}
#: a point outside its limits (infeasible): a red cross, never connected to its family's curve
OUTSIDE_STYLE = {"marker": "x", "color": "red", "linestyle": "none", "markersize": 6, "mew": 1.4, "zorder": 4}


def _references(ax, references, passive):
    for ref in references:
        ax.plot(ref["x"], ref["y"], label=ref["label"], gid=ref["gid"],
                **(CAUSAL_STYLE if ref["gid"] == "causal" else FLOOR_STYLE))
    if passive:
        ax.plot([passive["x"]], [passive["y"]], label=passive["label"], gid="passive", **PASSIVE_STYLE)


def _family(ax, s, style):
    """One family: its points within their limits connected in sweep order (unconverged ones
    with an open marker), those outside as red crosses."""
    st = {k: v for k, v in style.items() if k in ("color", "linestyle", "marker", "linewidth")}
    inside = [(x, y, o) for x, y, o, w in zip(s["x"], s["y"], s["open"], s["within"]) if w]
    if inside:
        ax.plot([p[0] for p in inside], [p[1] for p in inside], label=s["label"], gid=f"family:{s['label']}",
                markersize=4.5, **st)
        opened = [p for p in inside if p[2]]
        if opened:
            ax.plot([p[0] for p in opened], [p[1] for p in opened], linestyle="none", marker=st.get("marker", "o"),
                    markersize=4.5, markerfacecolor="white", markeredgecolor=st["color"], zorder=3.5,
                    gid=f"unconverged:{s['label']}")
    outside = [(x, y) for x, y, w in zip(s["x"], s["y"], s["within"]) if not w]
    if outside:
        ax.plot([p[0] for p in outside], [p[1] for p in outside], gid=f"outside:{s['label']}", **OUTSIDE_STYLE)
    return bool(inside and any(p[2] for p in inside)), bool(outside)


def front_figure(series, references, passive, xlabel, ylabel, look=None):
    """The front's figure: a panel per group of at most six families (one panel for six or
    fewer), the references in every panel, shared axes, the legend in a row under the panels.

    Parameters
    ----------
    series : list of dict
        One per family: ``label``, ``x``, ``y`` (achieved tire-load and objective RMS, sweep
        order), ``open`` (bool each: unconverged), ``within`` (bool each: limits met),
        ``style`` (``Axes.plot`` keywords, the report's look of the family).
    references : list of dict
        ``label``, ``x``, ``y``, ``gid`` (``causal`` or ``floor``): curves drawn in black.
    passive : dict or None
        ``label``, ``x``, ``y``: the passive car, a black point.
    xlabel, ylabel : str
    look : Look, optional

    Returns
    -------
    (matplotlib.figure.Figure, array of Axes)
    """
    look = look or Look()
    rows = groups(len(series))
    size = look if len(rows) == 1 else Look("two", look.formats, look.footer, look.annotate)
    h = 2.4 if size.size == "one" else 3.0
    fig, axes = panel_grid(len(rows), size, 2, (h, h if len(rows) == 1 else 2.6), sharex=True, sharey=True)
    flags = [False, False]
    for ax, g in zip(axes.flat, rows):
        members = [series[i] for i in g.members]
        _references(ax, references, passive)
        for s, st in zip(members, panel_styles([s["style"] for s in members], taken={"black"})):
            for k, f in enumerate(_family(ax, s, st)):
                flags[k] = flags[k] or f
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    handles = {}
    for ax in axes.flat[:len(rows)]:
        for hd, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, hd)
    if flags[0]:
        handles["unconverged (open marker)"] = Line2D([], [], marker="o", color="0.3", markerfacecolor="white",
                                                      linestyle="none")
    if flags[1]:
        handles["outside its limits (not connected)"] = Line2D([], [], **{k: v for k, v in OUTSIDE_STYLE.items()
                                                                          if k != "zorder"})
    legend_row(fig, list(handles.values()), list(handles), size.width)
    return fig, axes
