"""How a report's figures are laid out and written: the journal rc, a grid of panels at a
column's width laid out in one measuring pass (:func:`arrange`: no decoration runs into a
neighbouring panel, the title above, the legend row and the note under the panels), the note
lines, the legend row and the files' metadata. The figures themselves are drawn in
:mod:`dobtune.report.plots`."""
from __future__ import annotations

import textwrap

from matplotlib.figure import Figure

_RC = {"pdf.fonttype": 42, "ps.fonttype": 42, "svg.fonttype": "none", "font.size": 8,
       "axes.titlesize": 8, "axes.labelsize": 8, "xtick.labelsize": 7, "ytick.labelsize": 7,
       "legend.fontsize": 7, "figure.titlesize": 9, "lines.linewidth": 1.2, "axes.linewidth": 0.6,
       "grid.linewidth": 0.4, "xtick.major.width": 0.6, "ytick.major.width": 0.6, "savefig.dpi": 300}


def journal_rc():
    """The rc context every figure is built and saved in: TrueType (Type 42) fonts embedded in
    PDF and PostScript, text kept as text in SVG, font sizes readable at a column's width."""
    import matplotlib

    return matplotlib.rc_context(_RC)


def metadata(note, ext):
    if not note:
        return None
    if ext == "png":
        return {"Title": note.split("\n")[0], "Description": note, "Software": "dobtune"}
    if ext == "svg":
        return {"Title": note.split("\n")[0], "Description": note}
    return {"Title": note.split("\n")[0], "Subject": note, "Creator": "dobtune"}


PAD = 0.02   # inches of white round the drawn area of a saved figure
GAP = 0.07   # inches between the decorations of neighbouring panels, the title, legend and note
NOTE_GID = "dobtune-note"  # the note line(s) under a figure


def canvas(fig):
    """The figure's renderer: an Agg canvas at the PNG's resolution (``savefig.dpi``), the one
    the layout measures its text with."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    import matplotlib

    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    dpi = matplotlib.rcParams["savefig.dpi"]
    if dpi != "figure" and fig.dpi != dpi:
        fig.set_dpi(dpi)
    return fig.canvas.get_renderer()


def _freeze_ticks(ax):
    """Keep the ticks the locators chose at the axes' present size (FixedLocator), so that the
    tick labels measured for the layout are the ones drawn, whatever size the layout gives."""
    from matplotlib.ticker import FixedLocator, NullLocator

    for axis in (ax.xaxis, ax.yaxis):
        if isinstance(axis.get_major_locator(), (FixedLocator, NullLocator)):
            continue
        lo, hi = sorted(axis.get_view_interval())
        tol = 1e-9 * max(abs(lo), abs(hi), 1e-300)
        axis.set_major_locator(FixedLocator([v for v in axis.get_majorticklocs() if lo - tol <= v <= hi + tol]))


def _math_spans(text):
    """Character ranges of ``text`` inside $...$ (never split there)."""
    spans, start = [], None
    for i, ch in enumerate(text):
        if ch == "$" and (i == 0 or text[i - 1] != "\\"):
            if start is None:
                start = i
            else:
                spans.append((start, i))
                start = None
    return spans


def _two_lines(text):
    """``text`` broken at the space nearest its middle outside math (and outside parentheses
    where there is one), or None."""
    spans = _math_spans(text)
    depth = [text[:i].count("(") - text[:i].count(")") for i in range(len(text))]
    cuts = [i for i, ch in enumerate(text) if ch == " " and not any(a < i < b for a, b in spans)]
    cuts = [i for i in cuts if depth[i] == 0] or cuts  # not inside parentheses when it can
    if not cuts:
        return None
    i = min(cuts, key=lambda i: abs(i - len(text) / 2))
    return text[:i] + "\n" + text[i + 1:]


def _fit_ylabel(ax, renderer, height):
    """A y label longer than the axes' ``height`` (pixels) is set on two lines (True then)."""
    label = ax.yaxis.label
    text = label.get_text()
    if text and "\n" not in text and label.get_window_extent(renderer).height > height:
        two = _two_lines(text)
        if two:
            label.set_text(two)
            return True
    return False


def _rewrap(text, renderer, width):
    """Fill a note's paragraphs (:func:`add_note`) to fewer characters a line until the note is at
    most ``width`` pixels wide."""
    paragraphs = getattr(text, "_dobtune_paragraphs", None) or text.get_text().split("\n")
    for _ in range(5):
        have = text.get_window_extent(renderer).width
        if have <= width:
            return
        longest = max(len(ln) for ln in text.get_text().split("\n"))
        chars = max(20, int(longest * width / have * 0.97))
        text.set_text("\n".join(textwrap.fill(p, chars) for p in paragraphs))


def _overhangs(ax, renderer):
    """How far the axes' decorations (ticks, tick labels, axis labels) reach out of its box
    on each side: (left, right, bottom, top), pixels."""
    box, tight = ax.get_window_extent(renderer), ax.get_tightbbox(renderer)
    return (max(box.x0 - tight.x0, 0.0), max(tight.x1 - box.x1, 0.0),
            max(box.y0 - tight.y0, 0.0), max(tight.y1 - box.y1, 0.0))


def _lines(artist):
    return artist.get_text().count("\n") + 1 if artist is not None else 0


def _text_height(title, legend, notes):
    """Inches the title, the legend row and the note lines take besides the rows of panels,
    estimated from their lines (1.25 x their font size; 1.8 x for a legend row) and the gaps."""
    extra = 2 * PAD + GAP * ((title is not None) + (legend is not None) + len(notes))
    extra += _lines(title) * 1.25 * title.get_fontsize() / 72 if title is not None else 0.0
    if legend is not None:
        rows = -(-len(legend.get_texts()) // max(getattr(legend, "_ncols", 1), 1))
        extra += rows * 1.8 * legend.prop.get_size() / 72
    return extra + sum(_lines(t) * 1.25 * t.get_fontsize() / 72 for t in notes)


def arrange(fig):
    """Lay out a figure of panels (:func:`panel_grid`) in one measuring pass: the panels at the
    figure's width in a grid whose margins and gaps are the decorations' measured reach plus
    :data:`GAP`, the title above, the legend row and the note under them.

    No layout engine runs. The figure's size is fixed first (its rows, and the title, legend
    and note lines estimated from their font sizes), then one Agg renderer at the PNG's
    resolution measures the decorations; the ticks are frozen at a provisional size close to
    the final one (:func:`_freeze_ticks`) so that the tick labels measured are the ones drawn;
    the panels' height takes up what the measured decorations leave. The figure is then saved
    whole in every format, each drawn by ``savefig``."""
    row_h, (nrow, ncol) = fig._dobtune_grid
    axes = [ax for ax in fig.axes if ax.get_visible()]
    cell = {ax: (ax.get_subplotspec().rowspan.start, ax.get_subplotspec().colspan.start) for ax in axes}
    title = fig._suptitle if fig._suptitle is not None and fig._suptitle.get_text() else None
    legend = fig.legends[0] if fig.legends else None
    notes = [t for t in fig.texts if t.get_gid() == NOTE_GID]
    width = fig.get_figwidth()
    extra = _text_height(title, legend, notes)
    height = row_h * nrow + extra
    fig.set_size_inches(width, height, forward=False)
    renderer = canvas(fig)
    dpi = fig.dpi

    def place(left, right, bottom, top, head, axes_h):
        """Positions from per-column (left, right) and per-row (bottom, top) reach, inches;
        returns the bottom of the panels' decorations, inches from the top."""
        w = (width - 2 * PAD - sum(left) - sum(right) - (ncol - 1) * GAP) / ncol
        xs = [PAD + sum(left[:c + 1]) + sum(right[:c]) + c * (w + GAP) for c in range(ncol)]
        y, tops = head, []
        for r in range(nrow):
            y += top[r]
            tops.append(y)
            y += axes_h + bottom[r] + (GAP if r < nrow - 1 else 0.0)
        for ax in axes:
            r, c = cell[ax]
            ax.set_position([xs[c] / width, 1.0 - (tops[r] + axes_h) / height, w / width, axes_h / height])
        return y

    # provisional: typical reach (the ticks are chosen, then frozen, at about the final size)
    guess = (height - extra - 0.4 - 0.1 * (nrow - 1)) / nrow
    place([0.55] * ncol, [0.1] * ncol, [0.05] * (nrow - 1) + [0.35], [0.05] * nrow, PAD, guess)
    for ax in axes:
        _freeze_ticks(ax)
    reach = {ax: [v / dpi for v in _overhangs(ax, renderer)] for ax in axes}

    def most(i, j, k):
        return [max([reach[a][i] for a in axes if cell[a][j] == n] or [0.0]) for n in range(k)]

    if legend is not None:  # as many columns as fit the width
        while getattr(legend, "_ncols", 1) > 1 and legend.get_window_extent(renderer).width / dpi > width - 2 * PAD:
            legend.set_ncols(legend._ncols - 1)
    for t in notes:  # wrapped again where the estimate of its characters' width was short
        _rewrap(t, renderer, (width - 2 * PAD) * dpi)
    ext = {a: a.get_window_extent(renderer).height / dpi for a in [title, legend] + notes if a is not None}
    head = PAD + (ext[title] + GAP if title else 0.0)
    foot = sum(GAP + ext[a] for a in [legend] + notes if a is not None) + PAD
    for again in (True, False):
        left, right, bottom, top = most(0, 1, ncol), most(1, 1, ncol), most(2, 0, nrow), most(3, 0, nrow)
        axes_h = (height - head - foot - sum(top) - sum(bottom) - (nrow - 1) * GAP) / nrow
        # a y label longer than its panel is set on two lines, and its axes measured again
        longer = [ax for ax in axes if again and _fit_ylabel(ax, renderer, axes_h * dpi)]
        reach.update({ax: [v / dpi for v in _overhangs(ax, renderer)] for ax in longer})
        if not longer:
            break
    if axes_h < 0.5 * row_h:  # far more text than estimated: a taller figure
        axes_h = 0.5 * row_h
        height = head + foot + sum(top) + sum(bottom) + (nrow - 1) * GAP + nrow * axes_h
        fig.set_size_inches(width, height, forward=False)
    _place_texts(fig, title, legend, notes, ext, place(left, right, bottom, top, head, axes_h))
    fig._dobtune_laid_out = True
    return renderer


def _place_texts(fig, title, legend, notes, ext, y):
    """The title at the top, then the legend row and the note lines from ``y`` (inches from the
    top: the bottom of the panels' decorations) down, :data:`GAP` apart; ``ext``: their heights."""
    width, height = fig.get_size_inches()
    if title:
        title.set_y(1.0 - PAD / height)
        title.set_verticalalignment("top")
    if legend is not None:
        y += GAP
        legend.set_loc("upper center")
        legend.set_bbox_to_anchor((0.5, 1.0 - y / height), transform=fig.transFigure)
        y += ext[legend]
    for t in notes:
        y += GAP
        t.set_transform(fig.transFigure)
        t.set_position((PAD / width, 1.0 - y / height))
        t.set_verticalalignment("top")
        y += ext[t]


def lay_out(fig):
    """Lay a figure out for every format it is saved in; returns what ``savefig`` takes as
    ``bbox_inches``: None for a figure of panels (:func:`panel_grid`, laid out by
    :func:`arrange` and saved whole), ``"tight"`` for any other (laid out by its own engine or
    ``tight_layout``)."""
    if getattr(fig, "_dobtune_grid", None) is None:
        return "tight"
    if not getattr(fig, "_dobtune_laid_out", False):
        arrange(fig)
    return None


def add_note(fig, note, look, remark):
    """The note line(s) under the figure: ``remark`` always, the provenance ``note`` when the
    look has a footer; wrapped to the figure's width (6 pt text, about 0.5 em a character)."""
    chars = max(40, int(fig.get_figwidth() * 72 / 3.3))
    paragraphs = [line for t in (remark, note if look.footer else None) if t for line in t.split("\n")]
    text = "\n".join(textwrap.fill(line, chars) for line in paragraphs)
    if text and not any(t.get_gid() == NOTE_GID for t in fig.texts):
        if getattr(fig, "_dobtune_grid", None) is not None:  # placed (and wrapped again) by arrange
            t = fig.text(0.0, 0.0, text, fontsize=6, color="0.3", ha="left", va="top", gid=NOTE_GID)
            t._dobtune_paragraphs = paragraphs
        else:  # under the figure (and its legend row), a few points below
            from matplotlib.transforms import ScaledTranslation

            fig.text(0.0, 0.0, text, fontsize=6, color="0.3", ha="left", va="top", gid=NOTE_GID,
                     transform=fig.transFigure + ScaledTranslation(0, -6 / 72, fig.dpi_scale_trans))


def subplots(*grid, figsize=None, layout=None, **kw):
    """(figure, axes) as ``pyplot.subplots`` gives them, without pyplot's global state."""
    fig = Figure(figsize=figsize, layout=layout)
    return fig, fig.subplots(*grid, **kw)


def panel_grid(n, look, max_cols, row_height, **kw):
    """(figure, axes) of ``n`` panels at the look's width: stacked in one column, else up to
    ``max_cols`` a row; ``row_height`` (one column, more columns): inches a row of panels takes
    with its tick labels and axis labels. Laid out when saved (:func:`arrange`)."""
    ncol = 1 if look.size == "one" or n == 1 else min(n, max_cols)
    nrow = -(-n // ncol)
    rh = row_height[0 if ncol == 1 else 1]
    fig, axes = subplots(nrow, ncol, figsize=(look.width, rh * nrow + 0.5), squeeze=False, **kw)
    fig._dobtune_grid = (rh, (nrow, ncol))
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return fig, axes


def legend_entries(axes):
    """{label: handle} over the axes, each label once, in drawing order."""
    labels = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            labels.setdefault(lab, h)
    return labels


def legend_row(fig, handles, labels, width):
    """The legend in a row of its own under the panels (never over the data), in as many
    columns as fit the figure's width (entries estimated at 0.55 em a character, 7 pt)."""
    entry = max([len(lab) for lab in labels] or [1]) * 0.55 * 7 / 72 + 0.55  # inches
    ncol = max(1, min(len(labels), int(width / entry)))
    return fig.legend(handles, labels, loc="upper center", ncol=ncol, frameon=False,
                      handlelength=2.6, columnspacing=1.2, borderaxespad=0.0)

def set_title(fig, title, width):
    """The figure title, wrapped to the figure's width (9 pt, about 0.55 em a character)."""
    if title:
        fig.suptitle(textwrap.fill(title, max(30, int(width * 72 / (9 * 0.55)))))


