"""LaTeX tables that fit a column or a page at a readable size, never shrunk: estimated widths
of cells (Computer Modern metrics), a split layout (several tables, each repeating the design's
name columns) and a transposed one (designs as columns), and their booktabs text.

The width rule: a column is as wide as its widest cell (header lines included) at the table's
font size, plus ``2 * TABCOLSEP``; a table fits when the sum over its columns is at most the
target width (:data:`WIDTHS`). Estimates use the widths of Computer Modern Roman at 10 pt
(:data:`_CM10`), scaled to the font size with the design-size correction of the smaller CM
fonts, and rounded up by :data:`SAFETY`.
"""
from __future__ import annotations

import functools
import re
from dataclasses import dataclass, field

#: target widths, pt: \columnwidth and \textwidth of a two-column 10 pt article on A4 paper
#: (the narrower of A4 and letter: 221.5 pt and 453 pt)
WIDTHS = {"column": 221.0, "page": 452.0}
#: the table font sizes a report may use, in a 10 pt class (pt); nothing smaller is emitted
FONT_PT = {"normalsize": 10.0, "small": 9.0, "footnotesize": 8.0}
#: pt on either side of a cell (set inside each table, LaTeX's default is 6 pt)
TABCOLSEP = 4.0
#: the estimate is rounded up by this factor (kerning, rounding of the metrics)
SAFETY = 1.08
#: body rows of one table: at most this height (pt) of rows, a column and a caption below a page
ROWS_HEIGHT = _ROWS_HEIGHT = 300.0
#: rows (and notes) of a float that takes a page of its own: the text height of a two-column
#: 10 pt article on A4 (598 pt, measured by pdflatex) less a header of 4 lines, a caption of
#: up to 7 lines and the rules (about 175 pt)
PAGE_ROWS_HEIGHT = 420.0
_ROW_PT = {"normalsize": 12.0, "small": 11.0, "footnotesize": 9.5}

# widths of cmr10 glyphs in pt (the TFM widths, rounded to 0.01 pt)
_CM10 = dict(zip("abcdefghijklmnopqrstuvwxyz",
                 (5.0, 5.56, 4.44, 5.56, 4.44, 3.06, 5.0, 5.56, 2.78, 3.06, 5.28, 2.78, 8.33, 5.56,
                  5.0, 5.56, 5.28, 3.92, 3.94, 3.89, 5.56, 5.28, 7.22, 5.28, 5.28, 4.44)))
_CM10.update(zip("ABCDEFGHIJKLMNOPQRSTUVWXYZ",
                 (7.5, 7.08, 7.22, 7.64, 6.81, 6.53, 7.85, 7.5, 3.61, 5.14, 7.78, 6.25, 9.17, 7.5,
                  7.78, 6.81, 7.78, 7.36, 5.56, 7.22, 7.5, 7.5, 10.28, 7.5, 7.5, 6.11)))
_CM10.update({d: 5.0 for d in "0123456789"})
_CM10.update({".": 2.78, ",": 2.78, ":": 2.78, ";": 2.78, "-": 3.33, "+": 7.78, "=": 7.78,
              "(": 3.89, ")": 3.89, "[": 2.78, "]": 2.78, "/": 5.0, " ": 3.33, "'": 2.78,
              "|": 2.78, "*": 5.0, "!": 2.78, "?": 4.72, "<": 7.78, ">": 7.78, "~": 3.33})
_DEFAULT_GLYPH = 7.5  # anything else: as wide as a capital
# width at 10 pt of the commands the report writes
_COMMANDS = {"_": 5.0, "%": 8.33, "&": 7.78, "#": 8.33, "$": 5.0, "{": 5.0, "}": 5.0, ",": 1.67,
             "textbackslash": 5.0, "textasciitilde": 5.0, "textasciicircum": 5.0, "textless": 7.78,
             "textgreater": 7.78, "textbar": 2.78, "times": 7.78, "infty": 10.0, "lambda": 5.83,
             "varepsilon": 4.66, "epsilon": 4.06, "omega": 6.22, "alpha": 6.4, "beta": 5.66,
             "gamma": 5.18, "delta": 4.44, "zeta": 4.38, "eta": 4.97, "theta": 4.69, "kappa": 5.76,
             "mu": 6.03, "nu": 4.85, "xi": 4.38, "pi": 5.7, "rho": 5.17, "sigma": 5.71, "tau": 4.37,
             "phi": 5.96, "chi": 6.26, "psi": 6.51, "max": 17.22, "min": 13.89, "cdot": 2.78,
             "quad": 10.0, "ldots": 13.33}
_BINARY = ("times", "cdot", "pm")  # math binary operators: 2 x 2.22 pt of space around them
_OPERATORS = ("max", "min")  # math operators: a thin space (1.67 pt) after them
_ACCENTS = ("ddot", "dot", "hat", "bar", "tilde", "vec")
_TEXT_GROUPS = ("mathrm", "text", "mathit", "textrm", "textit", "mathbf")


def _size_factor(pt):
    """Glyph width at ``pt`` relative to cmr10 scaled: the smaller CM fonts are wider per pt
    (cmr8 digits 4.25 pt, cmr7 4.05 pt, cmr6 3.5 pt against 5 pt in cmr10)."""
    return pt / 10.0 * {10: 1.0, 9: 1.028, 8: 1.0625, 7: 1.157, 6: 1.167, 5: 1.2}.get(round(pt), 1.2)


def _script_pt(pt):
    """The math script size of a text size (LaTeX's 10 pt class: 10->7, 9->6, 8->6, 7->5, 6->5)."""
    return {10: 7.0, 9: 6.0, 8: 6.0, 7: 5.0}.get(round(pt), 5.0)


def _group(text, i):
    """(content, next index) of the braced group or single token starting at ``text[i]``."""
    if i < len(text) and text[i] == "{":
        depth, j = 0, i
        while j < len(text):
            if text[j] == "\\":
                j += 2
                continue
            depth += text[j] == "{"
            depth -= text[j] == "}"
            if depth == 0:
                return text[i + 1:j], j + 1
            j += 1
        return text[i + 1:], len(text)
    if i < len(text) and text[i] == "\\":
        m = re.match(r"\\([A-Za-z]+|.)", text[i:])
        return m.group(0), i + len(m.group(0))
    return text[i:i + 1], i + 1


def _width10(text, pt, math=False):
    """Width in pt of LaTeX ``text`` set at ``pt`` (one line)."""
    w, i, f = 0.0, 0, _size_factor(pt)
    while i < len(text):
        ch = text[i]
        if ch == "$":
            math = not math
            i += 1
        elif ch == "\\":
            m = re.match(r"\\([A-Za-z]+|.)", text[i:])
            name = m.group(1)
            i += len(m.group(0))
            if name in ("textsuperscript",):
                arg, i = _group(text, i)
                w += _width10(arg, _script_pt(pt), math)
            elif name in _TEXT_GROUPS:
                arg, i = _group(text, i)
                w += _width10(arg, pt, False)
            elif name in _ACCENTS:
                arg, i = _group(text, i)
                w += _width10(arg, pt, math)
            elif name == "shortstack":
                if i < len(text) and text[i] == "[":
                    i = text.index("]", i) + 1
                arg, i = _group(text, i)
                w += max(_width10(line, pt, math) for line in re.split(r"\\\\(?:\\relax ?)?", arg))
            else:
                space = 4.44 if name in _BINARY else 1.67 if name in _OPERATORS else 0.0
                w += (_COMMANDS.get(name, _DEFAULT_GLYPH) + (space if math else 0.0)) * f
        elif ch in "^_" and math:
            arg, i = _group(text, i + 1)
            w += _width10(arg, _script_pt(pt), True)
        elif ch in "{}":
            i += 1
        elif math and ch == " ":
            i += 1
        elif math and ch in "-+=":
            w += (7.78 + 2 * 2.22) * f  # binary operator with its spaces
            i += 1
        else:
            base = _CM10.get(ch, _DEFAULT_GLYPH)
            italic = (1.1 if ch.isupper() else 1.05) if math and ch.isalpha() else 1.0  # cmmi vs cmr
            w += base * italic * f
            i += 1
    return w


@functools.lru_cache(maxsize=65536)  # layouts measure the same cells and notes many times
def text_width(tex, font="normalsize"):
    """Estimated width in pt of the LaTeX cell ``tex`` at table font ``font`` (the widest line of
    a ``\\shortstack``), rounded up by :data:`SAFETY`."""
    return SAFETY * _width10(tex, FONT_PT[font])


def column_width(cells, font="normalsize", sep=TABCOLSEP):
    """The width rule for one column: its widest cell plus 2 * ``sep`` (the table's \\tabcolsep)."""
    return max(text_width(c, font) for c in cells) + 2 * sep


def stack(*lines):
    """A cell of several centred lines (no package needed); one line stays as it is."""
    lines = [x for x in lines if x]
    if len(lines) <= 1:
        return lines[0] if lines else ""
    return "\\shortstack{" + "\\\\\\relax ".join(lines) + "}"  # \\relax: '[' after it is no option


def _words(line):
    """The words of a LaTeX line: split at spaces outside math and braces."""
    out, cur, math, depth, i = [], "", False, 0, 0
    while i < len(line):
        ch = line[i]
        if ch == "\\":
            cur += line[i:i + 2]
            i += 2
            continue
        math ^= ch == "$"
        depth += (ch == "{") - (ch == "}")
        if ch == " " and not math and depth == 0:
            out += [cur] if cur else []
            cur = ""
        else:
            cur += ch
        i += 1
    return out + ([cur] if cur else [])


def wrap(lines, target, font="normalsize"):
    """``lines`` of a header wrapped at spaces to lines of at most ``target`` pt where the words
    allow (a longer word keeps a line of its own); the given breaks stay."""
    out = []
    for line in lines:
        cur = ""
        for w in _words(line):
            joined = f"{cur} {w}" if cur else w
            if cur and text_width(joined, font) > target:
                out.append(cur)
                joined = w
            cur = joined
        out.append(cur)
    return [x for x in out if x]


def wrap_to(lines, cells, font="normalsize", most=4):
    """A header's ``lines`` wrapped (:func:`wrap`) to its column's ``cells`` width (pt), widened
    (if need be) until it takes at most ``most`` lines or as many as it is given."""
    target, longest = cells, text_width(" ".join(lines), font)
    while len(wrap(lines, target, font)) > max(most, len(lines)) and target < longest:
        target += 4.0
    return wrap(lines, target, font)


# ---------------------------------------------------------------------------------------------
# Layouts
# ---------------------------------------------------------------------------------------------

@dataclass
class Part:
    """One tabular of a table: column spec, header cells, body rows, estimated width (pt);
    ``transposed``: designs as columns (the first column names the field)."""

    spec: str
    head: list
    body: list
    width: float = 0.0
    widths: list = field(default_factory=list)
    transposed: bool = False


@dataclass
class Grid:
    """A table before layout: header cells, body cells (rows of strings), which columns are
    numbers (right-aligned) and which name the design (repeated in every part)."""

    head: list
    body: list
    numeric: list
    labels: list
    transposed: bool = False
    #: per body row, the (escaped) texts of its notes (split layout), or per column (transposed)
    notes: list = None
    col_notes: list = None
    #: the column whose cells carry the notes' markers (None: any)
    notes_col: int = None
    #: the texts below every float of the table (the legend of keyed cells)
    foot: list = field(default_factory=list)
    #: pt of rows (and their notes) one float may hold: :data:`_ROWS_HEIGHT` (a float beside
    #: text), :data:`PAGE_ROWS_HEIGHT` for a table meant to take a page of its own
    height: float = _ROWS_HEIGHT
    #: pt on either side of a cell (the table's \\tabcolsep)
    sep: float = TABCOLSEP


def _greedy(sizes, cap, fits=None):
    """Contiguous groups of ``sizes`` (in order) each summing to at most ``cap`` (and passing
    ``fits(group)``, when given); an item too large on its own gets a group of its own."""
    groups, cur, used = [], [], 0.0
    for k, w in enumerate(sizes):
        if cur and (used + w > cap or (fits is not None and not fits(cur + [k]))):
            groups.append(cur)
            cur, used = [], 0.0
        cur.append(k)
        used += w
    return groups + [cur] if cur else groups


def _balanced(sizes, cap, fits=None):
    """As few groups as :func:`_greedy` packs into ``cap``, as even as possible: the smallest
    cap that still gives that many (so no last group of one item beside full ones)."""
    if not sizes:
        return []
    n = len(_greedy(sizes, cap, fits))
    lo, hi = max(max(sizes), sum(sizes) / n), cap
    if lo >= hi:
        return _greedy(sizes, cap, fits)
    for _ in range(24):  # to a few millionths of the cap
        mid = 0.5 * (lo + hi)
        if len(_greedy(sizes, mid, fits)) <= n:
            hi = mid
        else:
            lo = mid
    return _greedy(sizes, hi, fits)


def _distinct(lists, group):
    """The distinct texts of ``lists`` at the indices of ``group``, in order."""
    return list(dict.fromkeys(t for i in group for t in lists[i]))


def _pack(widths, fixed, limit, notes=None, hfixed=0.0, font="normalsize", width=WIDTHS["column"],
          height=_ROWS_HEIGHT):
    """Groups of column indices (in order, as even as possible) whose widths plus ``fixed``
    fit ``limit`` (and, given ``notes`` per column, whose distinct notes below ``hfixed`` pt of
    rows fit the height of a float's rows); a column too wide on its own gets a group of its
    own."""
    keys = [k for k, _ in widths]
    fits = None
    if notes:
        def fits(group):
            return hfixed + notes_height(_distinct(notes, [keys[i] for i in group]), font, width) <= height
    groups = _balanced([w for _, w in widths], limit - fixed, fits)
    return [[keys[i] for i in g] for g in groups]


def _chunks(rows, font, notes=None, foot_pt=0.0, width=WIDTHS["column"], height=_ROWS_HEIGHT):
    """Runs of rows (as even as possible) whose height, that of their distinct notes
    (``notes``: the texts of each row's notes) and ``foot_pt`` below the table fit one float."""
    row = _ROW_PT[font]
    fits = None
    if notes:
        def fits(group):
            return foot_pt + row * len(group) + notes_height(_distinct(notes, group), font, width) <= height
    groups = _balanced([row] * len(rows), max(height - foot_pt, row), fits)
    return [[rows[i] for i in g] for g in groups] or [[]]


def notes_height(texts, font="normalsize", width=WIDTHS["column"]):
    """pt that notes of these (escaped) texts take below a table ``width`` pt wide."""
    lines = sum(-(-text_width(t, font) // (width - 10.0)) for t in texts)
    return lines * _ROW_PT[font]


def split_layout(grid, limit, font):
    """Parts of ``grid`` at most ``limit`` pt wide: the label columns and as many of the other
    columns as fit, in their order; long tables also split by rows."""
    cols = list(range(len(grid.head)))
    wid = [column_width([grid.head[k]] + [r[k] for r in grid.body], font, grid.sep) for k in cols]
    labels = [k for k in cols if k in grid.labels]
    fixed = sum(wid[k] for k in labels)
    others = [(k, wid[k]) for k in cols if k not in labels]
    foot = notes_height(grid.foot, font, limit)
    chunks = _chunks(grid.body, font, grid.notes, foot, limit, grid.height)
    bare = _chunks(grid.body, font, None, foot, limit, grid.height) if grid.notes_col is not None else chunks
    hfixed = 0.0
    if grid.col_notes:  # transposed: a design's notes go with its column, below its fields
        hfixed = foot + max(len(c) for c in chunks) * _ROW_PT[font]
    groups = _pack(others, fixed, limit, grid.col_notes, hfixed, font, limit, grid.height) if others else [[]]
    parts = []
    for g in groups:
        ks = sorted(labels + g)  # the columns keep their order; the labels are in every part
        # the notes go below the parts that show the column whose cells carry their markers
        for rows in (bare if grid.notes_col is not None and grid.notes_col not in ks else chunks):
            parts.append(Part("".join("r" if grid.numeric[k] else "l" for k in ks),
                              [grid.head[k] for k in ks], [[r[k] for k in ks] for r in rows],
                              sum(wid[k] for k in ks), [wid[k] for k in ks], grid.transposed))
    return parts


#: the narrowest a transposed design's column is made by breaking its name (pt)
_NARROWEST = 30.0


def hyphen_lines(cell, target, font="normalsize"):
    """A plain-text cell as lines broken after its hyphens (``skyhook-`` / ``groundhook``), each
    at most ``target`` pt where the parts allow; math or commands stay on one line."""
    if "$" in cell or "\\" in cell or "-" not in cell.strip("-"):
        return [cell]
    pieces = [p + "-" for p in cell.split("-")[:-1]] + [cell.split("-")[-1]]
    lines = [""]
    for p in pieces:
        if lines[-1] and text_width(lines[-1] + p, font) > target:
            lines.append("")
        lines[-1] += p
    return lines


def transpose(grid, heads_inline, font="normalsize", hyphens=False):
    """The grid with designs as columns: the first column names the field (``heads_inline``: the
    one-line header of each non-label column), each design's column is headed by its label
    cells stacked (``hyphens``: broken after their hyphens where wider than its values)."""
    fields = [k for k in range(len(grid.head)) if k not in grid.labels]

    def lines(r, k):
        if not hyphens:
            return [r[k]]
        return hyphen_lines(r[k], max([text_width(r[j], font) for j in fields] + [_NARROWEST]), font)

    head = [stack(*[heads_inline[k] for k in grid.labels])] + [
        stack(*[line for k in grid.labels for line in lines(r, k)]) for r in grid.body]
    body = [[heads_inline[k]] + [r[k] for r in grid.body] for k in fields]
    return Grid(head, body, [False] + [True] * len(grid.body), [0], transposed=True,
                col_notes=[[]] + list(grid.notes or [[]] * len(grid.body)), foot=grid.foot, height=grid.height,
                sep=grid.sep)


def transposed_layout(grid, heads_inline, limit, font):
    """Parts of the transposed grid at most ``limit`` pt wide (designs split into groups); the
    designs' names are broken after their hyphens only where that saves parts."""
    whole = split_layout(transpose(grid, heads_inline, font), limit, font)
    broken = split_layout(transpose(grid, heads_inline, font, hyphens=True), limit, font)
    return broken if len(broken) < len(whole) else whole


def choose_layout(grid, heads_inline, width="auto", layout="auto", font="normalsize"):
    """(parts, environment) for ``grid``: the layout that fits ``width`` (column, page or auto:
    column when one table fits it, else page) in the fewest tables (``layout`` auto), or the
    layout asked for. The environment is ``table`` at column width, ``table*`` at page width
    (also for ``width`` column when no part can fit a column: the name columns are too wide)."""
    def fit(limit):
        cands = []
        if layout in ("auto", "split"):
            cands.append(split_layout(grid, limit, font))
        if layout in ("auto", "transpose") and grid.labels:
            cands.append(transposed_layout(grid, heads_inline, limit, font))
        # no part with a single design while another layout has none; then the fewest parts
        # (ties: the first, the split (conventional) layout)
        return min(cands, key=lambda parts: (lonely(parts), len(parts)))

    def lonely(parts):
        """Whether a part shows one design of several (a row, or a transposed column)."""
        if len(grid.body) < 2:
            return False
        return any((len(p.head) - 1 if p.transposed else len(p.body)) < 2 for p in parts)

    if width in ("auto", "column"):
        parts = fit(WIDTHS["column"])
        fits = all(p.width <= WIDTHS["column"] for p in parts)
        if (width == "column" and fits) or (len(parts) == 1 and fits):
            return parts, "table"
    return fit(WIDTHS["page"]), "table*"  # also when the design's name alone overfills a column


# ---------------------------------------------------------------------------------------------
# booktabs text
# ---------------------------------------------------------------------------------------------

def render(parts, env, caption, label, notes, font="normalsize", title="Table", legend=(), sep=TABCOLSEP):
    """The booktabs text of ``parts`` (one float each): the caption and label on the first, a
    short caption ``(continued, part k of n)`` on the others; each part ends with the legend
    of the keys it shows, then the notes whose marker it shows. ``notes``: {text: number},
    ``text`` already escaped; ``legend``: [(key, text)] of keyed cells, LaTeX; ``sep``: the
    tables' \\tabcolsep, pt."""
    out = []
    n = len(parts)
    for k, p in enumerate(parts, 1):
        cap = caption if k == 1 else f"{title} (continued, part {k} of {n})."
        if k == 1 and n > 1:
            cap += f" In {n} parts."
        lines = [f"\\begin{{{env}}}[htbp]", "\\centering", f"\\{font}",
                 f"\\setlength{{\\tabcolsep}}{{{sep:g}pt}}", f"\\caption{{{cap}}}",
                 f"\\label{{{label}{'' if k == 1 else f'-part{k}'}}}",
                 *(["% transposed: one column per design"] if p.transposed else []),
                 f"\\begin{{tabular}}{{{p.spec}}}", "\\toprule", " & ".join(p.head) + " \\\\", "\\midrule"]
        lines += [" & ".join(r) + " \\\\" for r in p.body]
        lines += ["\\bottomrule", "\\end{tabular}"]
        text = "\n".join(p.head + [c for r in p.body for c in r])
        cells = set(p.head) | {c for r in p.body for c in r}
        keys = [(k, t) for k, t in legend if k in cells]
        shown = [(t, m) for t, m in notes.items() if f"\\textsuperscript{{{m}}}" in text]
        if keys or shown:
            lines += ["\\par\\smallskip\\raggedright"]
            lines += [f"{k}: {t}\\par" for k, t in keys]
            lines += [f"\\textsuperscript{{{m}}}~{t}\\par" for t, m in shown]
        lines.append(f"\\end{{{env}}}")
        out.append("\n".join(lines))
    return "\n".join(out)
