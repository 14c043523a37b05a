"""Labels of the trade-off figure's points: markers that would hide each other drawn apart
(:func:`side_by_side`), each point labelled where its label overlaps nothing (:func:`place_labels`)."""
from __future__ import annotations

import math


_OFFSETS = [(round(r * math.cos(math.radians(a)), 1), round(r * math.sin(math.radians(a)), 1))
            for r in (5, 9, 14, 20, 27, 35, 44, 54, 65, 77, 90, 104, 119)
            for a in (45, -45, 135, -135, 0, 180, 90, -90, 22.5, -22.5, 157.5, -157.5, 67.5, -67.5, 112.5, -112.5)]


#: marker size of the trade-off figure, points
MARKER = 5.0


def side_by_side(points, apart=MARKER + 2.5):
    """Offsets that draw apart markers which would hide each other.

    Points closer than ``apart`` to another (transitively: a cluster) are moved onto a ring
    round the cluster's centre whose neighbours are ``apart`` from each other, in the order of
    their angle from the centre (index order for points at one place); every other point stays.

    Parameters
    ----------
    points : list of (x, y)
        Positions in points (1/72 in).
    apart : float
        Least distance between marker centres, points.

    Returns
    -------
    list of (dx, dy)
        Offset of each point, points.
    """
    n = len(points)
    root = list(range(n))

    def find(i):
        while root[i] != i:
            root[i] = root[root[i]]
            i = root[i]
        return i

    for i in range(n):
        for j in range(i + 1, n):
            if math.dist(points[i], points[j]) < apart:
                root[find(i)] = find(j)
    clusters = {}
    for i in range(n):
        clusters.setdefault(find(i), []).append(i)
    out = [(0.0, 0.0)] * n
    for members in clusters.values():
        k = len(members)
        if k < 2:
            continue
        cx = sum(points[i][0] for i in members) / k
        cy = sum(points[i][1] for i in members) / k
        members.sort(key=lambda i: (round(math.atan2(points[i][1] - cy, points[i][0] - cx), 9)
                                    if math.dist(points[i], (cx, cy)) > 1e-9 else -10.0, i))
        r = apart / (2.0 * math.sin(math.pi / k))
        for m, i in enumerate(members):
            a = 2.0 * math.pi * m / k
            out[i] = (cx + r * math.cos(a) - points[i][0], cy + r * math.sin(a) - points[i][1])
    return out


def _align(o):
    """Text alignment away from its point for an offset component ``o``: start, end or centre."""
    return "start" if o > 1e-9 else "end" if o < -1e-9 else "center"


def place_labels(ax, points, texts, renderer, fontsize=6, shifts=None):
    """Annotate each point with its text at the nearest offset (:data:`_OFFSETS`, a leader line
    beyond 12 points) where the label overlaps no earlier label and no marker and stays inside
    the axes (display coordinates); where none is free, the offset with the fewest overlaps.

    Each label is measured once; the candidate boxes follow from its size and alignment.

    Parameters
    ----------
    ax : Axes
    points : list of (x, y)
        Data coordinates.
    texts : list of str
    renderer
        The figure canvas's renderer (text extents).
    shifts : list of (dx, dy), optional
        Where each marker is drawn from its point, points (:func:`side_by_side`): the label
        points at the marker.

    Returns
    -------
    list of Annotation
    """
    from matplotlib.transforms import Bbox, offset_copy

    shifts = shifts or [(0.0, 0.0)] * len(points)
    scale = ax.figure.dpi / 72.0
    disp = [(x + dx * scale, y + dy * scale)
            for (x, y), (dx, dy) in zip(ax.transData.transform(points) if points else [], shifts)]
    half = MARKER / 2 * scale + 0.5
    markers = [Bbox.from_bounds(x - half, y - half, 2 * half, 2 * half) for x, y in disp]
    frame = ax.get_window_extent(renderer)
    placed, out = [], []
    ha = {"start": "left", "end": "right", "center": "center"}
    va = {"start": "bottom", "end": "top", "center": "center"}

    def label(text, xy, shift, ox, oy):
        coords = offset_copy(ax.transData, fig=ax.figure, x=shift[0], y=shift[1], units="points") \
            if shift != (0.0, 0.0) else "data"
        return ax.annotate(text, xy, xycoords=coords, xytext=(ox, oy), textcoords="offset points",
                           fontsize=fontsize, ha=ha[_align(ox)], va=va[_align(oy)],
                           arrowprops=dict(arrowstyle="-", color="0.5", linewidth=0.4)
                           if abs(ox) + abs(oy) > 12 else None)

    for (x, y), text, shift, (px, py) in zip(points, texts, shifts, disp):
        probe = label(text, (x, y), shift, 1.0, 1.0)
        size = probe.get_window_extent(renderer)
        probe.remove()
        w, h = size.width, size.height
        best = None
        for ox, oy in _OFFSETS:
            ax0 = px + ox * scale
            ay0 = py + oy * scale
            x0 = {"start": ax0, "end": ax0 - w, "center": ax0 - w / 2}[_align(ox)]
            y0 = {"start": ay0, "end": ay0 - h, "center": ay0 - h / 2}[_align(oy)]
            box = Bbox.from_bounds(x0, y0, w, h)
            inside = frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1
            hits = sum(box.overlaps(b) for b in placed + markers) + (0 if inside else 1)
            if best is None or hits < best[0]:
                best = (hits, ox, oy, box)
            if hits == 0:
                break
        _, ox, oy, box = best
        placed.append(box)
        out.append(label(text, (x, y), shift, ox, oy))
    return out
