"""How many lines a panel may carry, and small multiples past that: the one rule every figure
of a report follows (no matplotlib here; :mod:`dobtune.report.plots` draws what it decides).

A reader tells apart about six lines in one panel, each by its own colour (the report's six,
:data:`dobtune.report.looks.COLORS`). A figure with more designs (or, overlaid, more cases)
than that draws small multiples: one row of panels per group of at most :data:`MOST_LINES`,
with shared axes, the reference (the passive car) drawn in every panel in a neutral style, and
colours that are never repeated within a panel."""
from __future__ import annotations

from dataclasses import dataclass

from dobtune.report.looks import COLORS, MARKERS, STYLES

#: the most lines (besides the reference) one panel carries
MOST_LINES = len(COLORS)
#: the reference's look in every panel: black, solid, behind the designs
REFERENCE_STYLE = {"color": "black", "linestyle": "-", "linewidth": 1.0, "zorder": 1.8}


@dataclass(frozen=True)
class Group:
    """One row of small multiples: its title ('' when there is one group) and the indices of
    the items it draws."""

    title: str
    members: tuple


def _runs(members, most):
    """``members`` cut into consecutive runs of at most ``most``, as even as possible."""
    n = -(-len(members) // most) if members else 1
    size, extra = divmod(len(members), n)
    out, at = [], 0
    for k in range(n):
        take = size + (k < extra)
        out.append(tuple(members[at:at + take]))
        at += take
    return out


def groups(n, keys=(), most=MOST_LINES):
    """The rows of panels that ``n`` items (designs, or cases overlaid) are drawn in.

    Parameters
    ----------
    n : int
        How many items (the reference not counted).
    keys : sequence of (name, list of str)
        Groupings to try, in order: a name ('family', 'case') and each item's group under it.
    most : int
        The most items one panel carries.

    Returns
    -------
    list of Group
        One group of every item when ``n <= most``. Else the first grouping in ``keys`` whose
        every group holds at most ``most`` items and that makes at most twice the fewest rows
        possible (a row per group, titled by its name); else the items in order, in runs of at
        most ``most`` (as even as possible; untitled).
    """
    items = tuple(range(n))
    if n <= most:
        return [Group("", items)]
    fewest = -(-n // most)
    for _, of in keys:
        names = list(dict.fromkeys(of))
        members = [tuple(i for i in items if of[i] == name) for name in names]
        if all(len(m) <= most for m in members) and len(members) <= 2 * fewest:
            return [Group(str(name), m) for name, m in zip(names, members)]
    return [Group("", m) for m in _runs(items, most)]


def panel_styles(styles, row=0, taken=()):
    """The looks of one panel's lines: ``styles`` (``Axes.plot`` keywords, the report's look of
    each design) where their colours are all different, none of ``taken`` (the colours of the
    reference drawn beside them), and there are at most
    :data:`MOST_LINES`, else each line by its place ``i`` in the panel (colour ``i``, line style
    ``i + row``: a line of another row with the same colour has another style). Raises ValueError past
    :data:`MOST_LINES` lines."""
    if len(styles) > MOST_LINES:
        raise ValueError(f"{len(styles)} lines in one panel: at most {MOST_LINES} (use groups())")
    colors = {s.get("color") for s in styles}
    if len(colors) == len(styles) and not colors & set(taken):
        return [dict(s) for s in styles]
    free = [c for c in COLORS if c not in set(taken)]
    if len(styles) > len(free):
        raise ValueError(f"{len(styles)} lines beside the colours {sorted(taken)}: at most {len(free)}")
    out = [dict(s, color=free[i], linestyle=STYLES[(i + row) % len(STYLES)]) for i, s in enumerate(styles)]
    for i, s in enumerate(out):
        if "marker" in s:  # a marker only where the look had one (a sweep's points, not a time trace)
            s["marker"] = MARKERS[i % len(MARKERS)]
    return out


def case_styles(n):
    """The look of each of ``n`` cases overlaid (:func:`groups` in order): case ``k`` of run
    ``r`` has colour ``k`` and line style ``k + r``, so that every case differs from every other
    in the figure (colour or style) and no colour repeats in a panel."""
    out = []
    for r, g in enumerate(groups(n)):
        out += [{"color": COLORS[i], "linestyle": STYLES[(i + r) % len(STYLES)],
                 "marker": MARKERS[i % len(MARKERS)], "linewidth": 1.2} for i in range(len(g.members))]
    return out
