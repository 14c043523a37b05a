"""Figures from computed results only: the paper's Figs. 2-4, sweeps, fronts.

Every function here consumes data (trajectories, or plain arrays the report extracted from
stored results) and draws; none computes or simulates. The simulate CLI and the demo call
:func:`plot_evaluations`; the study report calls the functions one by one with stored
trajectories (any object with ``time``, ``road`` and ``signals`` attributes will do).

A run is ``(label, trajectory)`` or ``(label, trajectory, style)``; ``style`` is an index
into the colour/linestyle cycle, so one controller keeps its look across the figures of a case.
"""
from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import textwrap



def _import_matplotlib():
    """Import matplotlib's figure (and with it its artists) without building the property lists
    of their ``set()`` docstrings: matplotlib makes one for every Artist class it defines
    (``matplotlib.artist.kwdoc``, an inspection of every setter's docstring), about 0.3 s of the
    0.8 s its import takes, for help text that a program drawing to files never shows. Only the
    docstrings of the classes defined during this import are left short; the hook is restored
    after it, and absent (another matplotlib) nothing is changed."""
    import sys

    if "matplotlib.figure" in sys.modules:
        return
    import matplotlib.artist as artist

    kwdoc = getattr(artist, "kwdoc", None)
    if kwdoc is None:
        return
    artist.kwdoc = lambda _artist: "Properties: see the class's set_* methods."
    try:
        import matplotlib.figure  # noqa: F401
        import matplotlib.backends.backend_agg  # noqa: F401
    finally:
        artist.kwdoc = kwdoc


_import_matplotlib()

from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from dobtune._files import cache_dir, temporary_beside
from dobtune.report.looks import (_COLORS, _MARKERS, _STYLES, FORMATS, TIME_PANELS, WIDTHS, Look,  # noqa: F401
                                  _line, _signal, _style, _windowed, line_style, style_map)

# Figures are matplotlib.figure.Figure objects saved through their own canvas (Agg for PNG, the
# PDF backend for PDF): no pyplot, no global figure state and no backend choice at import. Every
# figure is built and saved inside :func:`journal_rc` (a local rc context), so the journal
# settings (TrueType fonts in the PDF, font sizes) never leak into the caller's matplotlib.

_RC = {"pdf.fonttype": 42, "ps.fonttype": 42, "svg.fonttype": "none", "font.size": 8,
       "axes.titlesize": 8, "axes.labelsize": 8, "xtick.labelsize": 7, "ytick.labelsize": 7,
       "legend.fontsize": 7, "figure.titlesize": 9, "lines.linewidth": 1.2, "axes.linewidth": 0.6,
       "grid.linewidth": 0.4, "xtick.major.width": 0.6, "ytick.major.width": 0.6, "savefig.dpi": 300}


def journal_rc():
    """The rc context every figure is built and saved in: TrueType (Type 42) fonts embedded in
    PDF and PostScript, text kept as text in SVG, font sizes readable at a column's width."""
    import matplotlib

    return matplotlib.rc_context(_RC)


def _runs(runs):
    """Normalise runs to (label, trajectory, style keywords)."""
    out = []
    for i, run in enumerate(runs):
        label, tr = run[0], run[1]
        out.append((label, tr, _line(run[2] if len(run) > 2 else i)))
    return out


def _metadata(note, ext):
    if not note:
        return None
    if ext == "png":
        return {"Title": note.split("\n")[0], "Description": note, "Software": "dobtune"}
    if ext == "svg":
        return {"Title": note.split("\n")[0], "Description": note}
    return {"Title": note.split("\n")[0], "Subject": note, "Creator": "dobtune"}


#: layout tables of a font file (OpenType's and the old TrueType kerning), useless in a PDF: it
#: places every glyph itself (matplotlib kerns from the font file it measures with)
LAYOUT_TABLES = ("GSUB", "GPOS", "GDEF", "kern")
#: subsets made in this process (:func:`_lean_fonts`): (font file, face, glyphs) -> (font file
#: bytes, glyph index map)
_SUBSETS = {}


class _Subset:
    """A subset made earlier (:data:`_SUBSETS`), as matplotlib's PDF backend reads one."""

    def __init__(self, data, glyph_index_map):
        self.font, self.glyph_index_map = self, glyph_index_map
        self._data = data

    def save(self, fh, reorderTables=False):  # what _backend_pdf_ps.font_as_file calls
        fh.write(self._data)

    @contextlib.contextmanager
    def cm(self):
        yield self


#: most font subsets kept on disk (:class:`_SubsetStore`); the oldest are removed beyond it
MAX_STORED_SUBSETS = 256


class _SubsetStore:
    """A font subset (:func:`_lean_fonts`) kept on disk between processes, in
    :func:`dobtune._files.cache_dir` ``/pdf-font-subsets``: one file per (font file, its size
    and modification time, face, glyphs, fontTools and matplotlib versions, the tables left
    out), holding the glyph index map with the font's length and sha256 (one JSON line) and
    the subset font's bytes.

    A report draws the same characters in every run (labels, ticks, legends), and making a
    subset is most of embedding a font: about 0.08 s of CPU for DejaVu Sans, where reading it
    back is well under a millisecond. Nothing here is required: an unreadable, unwritable or
    damaged store makes the subset again (and the figure is the same)."""

    def __init__(self, fontfile, gids):
        import hashlib

        import matplotlib

        try:
            from fontTools import version as ft_version
        except ImportError:
            ft_version = "?"
        path = os.fspath(fontfile)
        try:
            st = os.stat(path)
            stamp = [os.path.realpath(path), st.st_size, st.st_mtime_ns]
        except (OSError, TypeError):
            stamp = [str(fontfile)]
        ident = json.dumps([stamp, getattr(fontfile, "face_index", 0), sorted(int(g) for g in gids),
                            ft_version, matplotlib.__version__, list(LAYOUT_TABLES)])
        self.folder = os.path.join(cache_dir(), "pdf-font-subsets")
        self.path = os.path.join(self.folder, hashlib.sha256(ident.encode()).hexdigest()[:32] + ".subset")

    def read(self):
        """(font bytes, glyph index map) or None (missing, or not what was written: its length
        and sha256 are checked)."""
        import hashlib

        try:
            with open(self.path, "rb") as fh:
                head, data = fh.read().split(b"\n", 1)
            doc = json.loads(head)
            if doc["length"] != len(data) or doc["sha256"] != hashlib.sha256(data).hexdigest():
                return None
            return data, {int(k): int(v) for k, v in doc["map"].items()}
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            return None

    def write(self, data, mapping):
        import hashlib

        tmp = None
        try:
            os.makedirs(self.folder, exist_ok=True)
            head = {"length": len(data), "sha256": hashlib.sha256(data).hexdigest(),
                    "map": {str(int(k)): int(v) for k, v in mapping.items()}}
            fd, tmp = temporary_beside(self.path)
            with os.fdopen(fd, "wb") as fh:
                fh.write(json.dumps(head).encode() + b"\n" + data)
            os.replace(tmp, self.path)
            tmp = None
            self._prune()
        except OSError:
            pass
        finally:
            if tmp is not None:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)

    def _prune(self):
        """Keep the newest :data:`MAX_STORED_SUBSETS` subsets (other processes' temporary files
        are left alone)."""
        ages = []
        for name in os.listdir(self.folder):
            if name.endswith(".subset"):
                with contextlib.suppress(OSError):
                    ages.append((os.path.getmtime(os.path.join(self.folder, name)), name))
        for _, name in sorted(ages)[:max(len(ages) - MAX_STORED_SUBSETS, 0)]:
            with contextlib.suppress(OSError):
                os.unlink(os.path.join(self.folder, name))


@contextlib.contextmanager
def _lean_fonts():
    """While a PDF is written: the fonts matplotlib embeds (TrueType, subset by fontTools) are
    subset without their layout tables (:data:`LAYOUT_TABLES`), and a subset of the same glyphs
    of a font made earlier in this process (the figures of a sweep's cases use the same
    characters) is used again.

    The PDF positions every glyph by itself, so no reader consults the layout tables, and
    subsetting them is most of the cost of embedding DejaVu Sans (about 0.36 s of CPU a font
    without this, 0.11 s with it). The glyphs, metrics and character maps embedded are
    unchanged. The hooks are ``fontTools.subset.load_font`` (what matplotlib's subsetter reads
    the font file with) and matplotlib's ``get_glyphs_subset`` (where its subset is made),
    restored on exit; without them (another fontTools or matplotlib) the fonts are embedded as
    they are."""
    try:
        from fontTools import subset
    except ImportError:
        yield
        return
    load = getattr(subset, "load_font", None)
    if load is None:
        yield
        return
    try:
        from matplotlib.backends import _backend_pdf_ps as pdf_ps
    except ImportError:
        pdf_ps = None
    make = getattr(pdf_ps, "get_glyphs_subset", None) if hasattr(pdf_ps, "SubsetResults") else None

    def lean(*args, **kwargs):
        font = load(*args, **kwargs)
        for tag in LAYOUT_TABLES:
            if tag in font:
                del font[tag]
        return font

    def shared(fontfile, glyphs):
        gids = frozenset(glyphs)
        key = (str(fontfile), getattr(fontfile, "face_index", 0), gids)
        if key not in _SUBSETS:
            if len(_SUBSETS) >= 64:  # a bound on the memory kept (a subset is some 10 kB)
                _SUBSETS.clear()
            stored = _SubsetStore(fontfile, gids)
            _SUBSETS[key] = stored.read()
            if _SUBSETS[key] is None:
                with make(fontfile, gids) as res:
                    _SUBSETS[key] = (pdf_ps.font_as_file(res.font).getvalue(), dict(res.glyph_index_map))
                stored.write(*_SUBSETS[key])
        return _Subset(*_SUBSETS[key]).cm()

    subset.load_font = lean
    if make is not None:
        pdf_ps.get_glyphs_subset = shared
    try:
        yield
    finally:
        subset.load_font = load
        if make is not None:
            pdf_ps.get_glyphs_subset = make


PAD = 0.02   # inches of white round the drawn area of a saved figure
GAP = 0.07   # inches between the decorations of neighbouring panels, the title, legend and note
NOTE_GID = "dobtune-note"  # the note line(s) under a figure


def _canvas(fig):
    """The figure's Agg canvas at the PNG's resolution (its text measurements are reused when
    the PNG is drawn) and its renderer."""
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
    """Fill a note's paragraphs (:func:`_note`) to fewer characters a line until the note is at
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


def _arrange(fig):
    """Lay out a figure of panels (:func:`_grid`) in one measuring pass: the panels at the
    figure's width in a grid whose margins and gaps are the decorations' measured reach plus
    :data:`GAP`, the title above, the legend row and the note under them.

    No layout engine runs. The figure's size is fixed first (its rows, and the title, legend
    and note lines estimated from their font sizes), so one Agg renderer at the PNG's
    resolution measures everything once and draws the PNG with those measurements cached; the
    ticks are frozen at a provisional size close to the final one (:func:`_freeze_ticks`) so
    the tick labels measured are the ones drawn; the panels' height takes up what the
    measured decorations leave. Constrained layout measures everything on each of its passes
    and draws the figure once more; the saved file here is the whole figure (no tight box to
    find per format)."""
    row_h, (nrow, ncol) = fig._dobtune_grid
    axes = [ax for ax in fig.axes if ax.get_visible()]
    cell = {ax: (ax.get_subplotspec().rowspan.start, ax.get_subplotspec().colspan.start) for ax in axes}
    title = fig._suptitle if fig._suptitle is not None and fig._suptitle.get_text() else None
    legend = fig.legends[0] if fig.legends else None
    notes = [t for t in fig.texts if t.get_gid() == NOTE_GID]
    width = fig.get_figwidth()
    # the size: rows, then the text lines above and under them (1.25 x their font size)
    extra = 2 * PAD + GAP * ((title is not None) + (legend is not None) + len(notes))
    extra += _lines(title) * 1.25 * title.get_fontsize() / 72 if title is not None else 0.0
    if legend is not None:
        rows = -(-len(legend.get_texts()) // max(getattr(legend, "_ncols", 1), 1))
        extra += rows * 1.8 * legend.prop.get_size() / 72
    extra += sum(_lines(t) * 1.25 * t.get_fontsize() / 72 for t in notes)
    height = row_h * nrow + extra
    fig.set_size_inches(width, height, forward=False)
    renderer = _canvas(fig)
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
    y = place(left, right, bottom, top, head, axes_h)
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
    fig._dobtune_laid_out = True
    return renderer


def _fixed_layout(fig):
    """Lay the figure out once for every format it is saved in and return the box to save
    (inches).

    A figure of panels (:func:`_grid`) is laid out by :func:`_arrange` and saved whole. Any
    other figure is laid out by its own engine (or ``tight_layout``) with a renderer that draws
    nothing, the result frozen (no layout engine from here on), and saved in its drawn area
    padded by :data:`PAD`: ``savefig(bbox_inches="tight")`` would run the layout twice per
    format (once to find the tight box, once to draw), measuring every text each time."""
    from matplotlib.transforms import Bbox

    if getattr(fig, "_dobtune_grid", None) is not None:
        if not getattr(fig, "_dobtune_laid_out", False):
            _arrange(fig)
        return Bbox.from_bounds(0.0, 0.0, *fig.get_size_inches())
    renderer = _canvas(fig)
    fig.draw_without_rendering()
    fig.set_layout_engine("none")
    return fig.get_tightbbox(renderer).padded(PAD)


def _note(fig, note, look, remark):
    """The note line(s) under the figure: ``remark`` always, the provenance ``note`` when the
    look has a footer; wrapped to the figure's width (6 pt text, about 0.5 em a character)."""
    chars = max(40, int(fig.get_figwidth() * 72 / 3.3))
    paragraphs = [line for t in (remark, note if look.footer else None) if t for line in t.split("\n")]
    text = "\n".join(textwrap.fill(line, chars) for line in paragraphs)
    if text and not any(t.get_gid() == NOTE_GID for t in fig.texts):
        if getattr(fig, "_dobtune_grid", None) is not None:  # placed (and wrapped again) by _arrange
            t = fig.text(0.0, 0.0, text, fontsize=6, color="0.3", ha="left", va="top", gid=NOTE_GID)
            t._dobtune_paragraphs = paragraphs
        else:  # under the figure (and its legend row), a few points below
            from matplotlib.transforms import ScaledTranslation

            fig.text(0.0, 0.0, text, fontsize=6, color="0.3", ha="left", va="top", gid=NOTE_GID,
                     transform=fig.transFigure + ScaledTranslation(0, -6 / 72, fig.dpi_scale_trans))


#: zlib level of the PNGs written by :func:`_write_png` (unfiltered rows: a few times faster to
#: write than Pillow's adaptive filters at its level 6, files about 1.2 times larger)
PNG_COMPRESSION = 3


def _write_png(path, rgba, dpi, metadata=None):
    """Write an RGBA image (h x w x 4 uint8) as a PNG: rows unfiltered, zlib at
    :data:`PNG_COMPRESSION`, the resolution (pHYs) and ``metadata`` as text chunks (tEXt, iTXt
    where the text is not Latin-1), as matplotlib's own PNG would carry them."""
    import struct
    import zlib

    import numpy as np

    h, w = rgba.shape[:2]
    raw = np.zeros((h, w * 4 + 1), np.uint8)  # filter byte 0 (none) before every row
    raw[:, 1:] = np.ascontiguousarray(rgba).reshape(h, w * 4)

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    ppm = round(dpi / 0.0254)  # pixels a metre
    out = [b"\x89PNG\r\n\x1a\n", chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0)),
           chunk(b"pHYs", struct.pack(">IIB", ppm, ppm, 1))]
    for key, value in (metadata or {}).items():
        try:
            out.append(chunk(b"tEXt", key.encode("latin-1") + b"\0" + value.encode("latin-1")))
        except UnicodeEncodeError:
            out.append(chunk(b"iTXt", key.encode("latin-1") + b"\0\0\0\0\0" + value.encode("utf-8")))
    out += [chunk(b"IDAT", zlib.compress(raw.tobytes(), PNG_COMPRESSION)), chunk(b"IEND", b"")]
    with open(path, "wb") as fh:
        fh.write(b"".join(out))


def _save(fig, directory, stem, note=None, look=None, remark=None, place=None):
    """Write ``stem.<format>`` for each of the look's formats atomically (temporary name in the
    folder, rename); must be called inside :func:`journal_rc`.

    ``note`` (provenance) is stored in the files' metadata and printed under the axes when the
    look has a footer; ``remark`` (e.g. designs left out, and why) is always printed.
    ``place(renderer)``, when given, runs once the layout is final, before the first format is
    drawn (e.g. labels placed in display coordinates).
    """
    look = look or Look(footer=True)
    os.makedirs(directory, exist_ok=True)
    _note(fig, note, look, remark)
    import matplotlib

    paths = []
    bbox = _fixed_layout(fig)
    # the whole figure at the PNG's resolution, nothing to crop: the PNG is the canvas's pixels
    whole = (getattr(fig, "_dobtune_grid", None) is not None and not isinstance(bbox, str)
             and matplotlib.rcParams["savefig.dpi"] in (fig.dpi, "figure")
             and tuple(bbox.bounds) == (0.0, 0.0, *fig.get_size_inches()))
    if place is not None:
        place(fig.canvas.get_renderer())
    for ext in look.formats:
        path = os.path.join(directory, f"{stem}.{ext}")
        fd, tmp = temporary_beside(path)
        os.close(fd)
        try:
            if ext == "png" and whole:  # the Agg canvas the layout measured with draws it
                import numpy as np

                fig.canvas.draw()
                _write_png(tmp, np.asarray(fig.canvas.buffer_rgba()), fig.dpi, _metadata(note, ext)
                           or {"Software": f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/"})
            else:
                with _lean_fonts() if ext == "pdf" else contextlib.nullcontext():
                    fig.savefig(tmp, bbox_inches=bbox, format=ext, metadata=_metadata(note, ext))
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        paths.append(path)
    return paths


def _subplots(*grid, figsize=None, layout=None, **kw):
    """(figure, axes) as ``pyplot.subplots`` gives them, without pyplot's global state."""
    fig = Figure(figsize=figsize, layout=layout)
    return fig, fig.subplots(*grid, **kw)


def _grid(n, look, max_cols, row_height, **kw):
    """(figure, axes) of ``n`` panels at the look's width: stacked in one column, else up to
    ``max_cols`` a row; ``row_height`` (one column, more columns): inches a row of panels takes
    with its tick labels and axis labels. Laid out when saved (:func:`_arrange`)."""
    ncol = 1 if look.size == "one" or n == 1 else min(n, max_cols)
    nrow = -(-n // ncol)
    rh = row_height[0 if ncol == 1 else 1]
    fig, axes = _subplots(nrow, ncol, figsize=(look.width, rh * nrow + 0.5), squeeze=False, **kw)
    fig._dobtune_grid = (rh, (nrow, ncol))
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return fig, axes


def _legend_entries(axes):
    """{label: handle} over the axes, each label once, in drawing order."""
    labels = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            labels.setdefault(lab, h)
    return labels


def _legend_row(fig, handles, labels, width):
    """The legend in a row of its own under the panels (never over the data), in as many
    columns as fit the figure's width (entries estimated at 0.55 em a character, 7 pt)."""
    entry = max([len(lab) for lab in labels] or [1]) * 0.55 * 7 / 72 + 0.55  # inches
    ncol = max(1, min(len(labels), int(width / entry)))
    return fig.legend(handles, labels, loc="upper center", ncol=ncol, frameon=False,
                      handlelength=2.6, columnspacing=1.2, borderaxespad=0.0)


def _limit_lines(ax, values, unit):
    """Dashed grey lines at +-value for each limit value (symmetric limits on |signal|)."""
    for v in values:
        for sign in (1.0, -1.0):
            ax.axhline(sign * v, color="0.35", linestyle=(0, (4, 2)), linewidth=0.8, zorder=1.5,
                       label=f"limit \u00b1{v:g} {unit}")


def _title(fig, title, width):
    """The figure title, wrapped to the figure's width (9 pt, about 0.55 em a character)."""
    if title:
        fig.suptitle(textwrap.fill(title, max(30, int(width * 72 / (9 * 0.55)))))


def plot_time(runs, panels, directory, stem, title=None, note=None, look=None, window=None,
              limits=None, remark=None):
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
        A note line always printed under the figure (e.g. which design is not drawn and why).

    Returns
    -------
    list of str
        The written paths.
    """
    look = look or Look(footer=True)
    runs = _runs(runs)
    limits = limits or {}
    with journal_rc():
        fig, axes = _grid(len(panels), look, 2, (1.15, 1.55), sharex=True)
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
        labels = _legend_entries(axes.flat[:len(panels)])
        _legend_row(fig, list(labels.values()), list(labels), look.width)
        _title(fig, title, look.width)
        return _save(fig, directory, stem, note, look, remark)


def plot_responses(runs, directory, stem="responses", title="Bump response", note=None, **kw):
    """Fig. 2: body acceleration, body travel, suspension travel, wheel travel (keywords as
    :func:`plot_time`, ``panels`` to choose others)."""
    panels = kw.pop("panels", None) or ["acc", "body", "travel", "wheel"]
    return plot_time(runs, panels, directory, stem, title, note, **kw)


def plot_estimates(runs, directory, stem="disturbance", title="Observer estimation errors", note=None, **kw):
    """Fig. 3, as estimation errors: d_j - d_hat_j of the observer-based designs (d1 = d2 = r),
    one panel per channel (keywords as :func:`plot_time`)."""
    return plot_time(runs, ["err1", "err2"], directory, stem, title, note, **kw)


def plot_force(runs, directory, stem="force", title="Actuator force", note=None, **kw):
    """Fig. 4: the actuator force u of each controller (keywords as :func:`plot_time`)."""
    return plot_time(runs, ["force"], directory, stem, title, note, **kw)


def plot_sweep(lines, panels, xlabel, directory, stem="sweep", title="Sweep", note=None,
               categories=None, look=None, ticks=None, remark=None):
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
    with journal_rc():
        n = len(panels)
        fig, axes = _grid(n, look, 3, (1.6, 2.1))
        flagged = False
        xs = sorted({x for ln in lines for x in ln["x"]}) if ticks is None else list(ticks)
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
        labels = _legend_entries(axes.flat[:n])
        if flagged:
            labels["infeasible (limits not met)"] = Line2D([], [], marker="x", color="red",
                                                           linestyle="none", mew=1.5)
        _legend_row(fig, list(labels.values()), list(labels), look.width)
        _title(fig, title, look.width)
        return _save(fig, directory, stem, note, look, remark)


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


def plot_pareto(series, directory, stem="pareto", title="Pareto front", note=None,
                xlabel="peak suspension travel $|x_s - x_w|_{\\max}$ [m]",
                ylabel="body acceleration RMS [m/s$^2$]", look=None, remark=None):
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
    look = look or Look(footer=True)
    with journal_rc():
        h = 2.3 if look.size == "one" else 3.1
        fig, axes = _grid(1, look, 1, (h, h))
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
        _legend_row(fig, *ax.get_legend_handles_labels(), look.width)
        _title(fig, title, look.width)
        return _save(fig, directory, stem, note, look, remark)


def plot_tradeoff(points, panels, ylabel, directory, stem="tradeoff", title=None, note=None,
                  look=None, remark=None):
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

    look = look or Look(footer=True)
    with journal_rc():
        fig, axes = _grid(len(panels), look, len(panels), (2.4, 2.9), sharey=True)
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
        _legend_row(fig, list(legend.values()), list(legend), look.width)
        _title(fig, title, look.width)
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

        return _save(fig, directory, stem, note, look, remark, place=place)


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
              colors=None):
    """Grouped bars: one group per category (scenario), one bar per series (design).

    Parameters
    ----------
    categories : list of str
    series : dict label -> {category: value}
    reference : dict category -> value, optional
        Drawn as black markers (e.g. the passive car).
    colors : dict label -> colour, optional
        The report's colour of each series' design (default: the colour cycle).
    """
    import numpy as np

    fig, ax = _subplots(figsize=(max(6, 1.4 * len(categories) + 2), 4.2))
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
        ax.set_title(title)
    if note:
        fig.text(0.01, 0.005, note, fontsize=6, alpha=0.7)
    fig.tight_layout()
    return _save(fig, directory, stem)


def plot_transmissibility(results, directory, stem="transmissibility", reference=None, note=None, look=None):
    """Log-log |H| from road height to body acceleration, Wk-weighted acceleration, suspension
    travel, tire load and force, the wheel-hop frequency marked; panels at the look's width, the
    legend in a row of its own under them (never over the data), laid out in one pass.

    Parameters
    ----------
    results : list of Transmissibility
        (:func:`dobtune.analysis.frequency.transmissibility`), drawn in order.
    reference : Transmissibility, optional
        Drawn first in black (the passive car), when ``results`` does not contain it.
    """
    import numpy as np
    from matplotlib.ticker import NullLocator

    look = look or Look(footer=True)
    panels = [("acc", "body acceleration [m/s$^2$/m]"),
              ("acc_wk", "Wk-weighted acc. [m/s$^2$/m]"),
              ("travel", "suspension travel [m/m]"), ("tire_load", "dynamic tire load [N/m]"),
              ("force", "actuator force [N/m]")]
    lines = ([(reference, {"color": "black", "linestyle": "-", "linewidth": 1.2})] if reference else [])
    lines += [(r, _style(i)) for i, r in enumerate(results)]
    f0 = (reference or results[0]).wheel_hop_hz
    with journal_rc():
        fig, axes = _grid(len(panels), look, 2, (1.3, 1.6), sharex=True)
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
        labels = _legend_entries(axes.flat[:len(panels)])
        _legend_row(fig, list(labels.values()), list(labels), look.width)
        _title(fig, "Transmissibility from road height", look.width)
        return _save(fig, directory, stem, note, look)
