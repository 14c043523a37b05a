"""How a report's figures look, without matplotlib: the colours, line styles and markers of its
designs, figure widths and formats, the time panels and how their traces are read.

The report's own process builds its figures' jobs from these (:mod:`dobtune.report.figures`)
and leaves the drawing, and the import of matplotlib, to :mod:`dobtune.report.plots`, in worker
processes where there are idle cores."""
from __future__ import annotations

from dataclasses import dataclass

#: six line styles, one a colour (so that two designs differ in style too, and in grey print)
STYLES = ["-", "--", ":", "-.", (0, (5, 1, 1, 1)), (0, (3, 1, 1, 1, 1, 1))]
#: Paul Tol's muted scheme (distinct for colour-blind readers) without its three pale colours
#: (sand, cyan, teal: under 3:1 against white); each has a WCAG contrast ratio of at least 3:1
#: on white. Black is kept for the passive car.
_COLORS = COLORS = ["#332288", "#CC6677", "#117733", "#999933", "#AA4499", "#882255"]
MARKERS = ["o", "s", "^", "D", "v", "P"]
#: figure widths, inches: one column and two columns of a two-column journal page
WIDTHS = {"one": 3.5, "two": 7.2}
#: the formats a figure can be written in
FORMATS = ("png", "pdf", "svg")


@dataclass(frozen=True)
class Look:
    """How a figure is laid out and written: ``size`` one | two (column widths, :data:`WIDTHS`),
    ``formats`` (of :data:`FORMATS`), whether the provenance ``footer`` is printed (it is always
    stored in the files' metadata) and whether the title and the notes are drawn in the figure
    (``annotate``; by default they are only in its caption file, as a manuscript wants them)."""

    size: str = "two"
    formats: tuple = ("png", "pdf")
    footer: bool = False
    annotate: bool = False

    @property
    def width(self):
        return WIDTHS[self.size]


def _style(i):
    return {"linestyle": STYLES[(i + i // len(_COLORS)) % len(STYLES)], "color": _COLORS[i % len(_COLORS)],
            "linewidth": 1.4}


def line_style(color, dash=None):
    """Colour from index ``color``; linestyle and marker from ``dash`` (default: same index).

    Parameters
    ----------
    color : int
    dash : int, optional

    Returns
    -------
    dict
        Keyword arguments for ``Axes.plot``.
    """
    d = color if dash is None else dash
    return {"color": _COLORS[color % len(_COLORS)], "linestyle": STYLES[d % len(STYLES)],
            "marker": MARKERS[d % len(MARKERS)], "linewidth": 1.2, "markersize": 4}


def style_map(designs, reference=()):
    """One look per design, fixed for every figure of a report.

    Parameters
    ----------
    designs : list of hashable
        The report's designs in order (each gets the next colour, line style and marker).
    reference : collection
        Designs drawn in black, solid (e.g. the passive car).

    Returns
    -------
    dict
        design -> ``Axes.plot`` keywords (``color``, ``linestyle``, ``marker``, ``linewidth``).
    """
    out, k = {}, 0
    for d in dict.fromkeys(designs):
        if d in reference:
            out[d] = {"color": "black", "linestyle": "-", "marker": "P", "linewidth": 1.0}
        else:
            # past the sixth design the colours come round again, each with another line style
            out[d] = {"color": _COLORS[k % len(_COLORS)], "linestyle": STYLES[(k + k // len(_COLORS)) % len(STYLES)],
                      "marker": MARKERS[k % len(MARKERS)], "linewidth": 1.2}
            k += 1
    return out


def _line(style):
    """``style`` (a style index or ``Axes.plot`` keywords) as keywords for a time trace."""
    st = _style(style) if isinstance(style, int) else dict(style)
    st.pop("marker", None)
    return st


def _windowed(tr, window):
    """Index slice of ``tr.time`` covering ``window`` (one sample either side), or all."""
    import numpy as np

    if window is None:
        return slice(None)
    t = np.asarray(tr.time)
    i0 = max(int(np.searchsorted(t, window[0], side="right")) - 1, 0)
    i1 = min(int(np.searchsorted(t, window[1], side="left")) + 1, len(t))
    return slice(i0, i1)


#: time-history panels: key -> (y label, unit of its limit, short y label for one column)
TIME_PANELS = {
    "road": ("road $r$ [m]", "m", "$r$ [m]"),
    "acc": ("body acc. $\\ddot x_s$ [m/s$^2$]", "m/s$^2$", "$\\ddot x_s$ [m/s$^2$]"),
    "acc_wk": ("$W_k$-weighted acc. [m/s$^2$]", "m/s$^2$", "$a_\\mathrm{w}$ [m/s$^2$]"),
    "body": ("body travel $x_s$ [m]", "m", "$x_s$ [m]"),
    "travel": ("susp. travel $x_s - x_w$ [m]", "m", "$x_s - x_w$ [m]"),
    "wheel": ("wheel travel $x_w$ [m]", "m", "$x_w$ [m]"),
    "tire_load": ("dyn. tire load [N]", "N", "$F_t$ [N]"),
    "force": ("control force $u$ [N]", "N", "$u$ [N]"),
    "err1": ("$d_1 - \\hat d_1$ [m]", "m", "$d_1 - \\hat d_1$ [m]"),
    "err2": ("$d_2 - \\hat d_2$ [m]", "m", "$d_2 - \\hat d_2$ [m]"),
}


def _signal(tr, key):
    """A drawable time trace: a stored signal, the road, or an observer estimation error d_j - d_hat_j
    (d1 = d2 = r, DESIGN.md section 1)."""
    import numpy as np

    if key == "road":
        return np.asarray(tr.road)
    if key in ("err1", "err2"):
        return np.asarray(tr.road) - np.asarray(tr.signals[f"dhat{key[-1]}"])
    return np.asarray(tr.signals[key])


# ---------------------------------------------------------------------------------------------
# One name and one look per design, in every figure of a report
# ---------------------------------------------------------------------------------------------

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


def status_note(row):
    """' (status)' of a tuned design that did not end optimal, else ''."""
    return f" ({row['status']})" if row["_role"] == "tuned" and row["status"] != "optimal" else ""


def design_label(row):
    """:func:`design_name`, with the tuning status when it did not end optimal."""
    return design_name(row) + status_note(row)


def design_styles(rows):
    """The report's style map: one look per design (:func:`design_key`), in the order the rows
    name them, the passive car in black."""
    keys = [design_key(r) for r in rows]
    passive = {design_key(r) for r in rows if r["type"] == "passive"}
    return style_map(keys, passive)


#: public names of the trace readers (:mod:`dobtune.report.multiplot` draws with them)
signal_of = _signal
windowed = _windowed
