"""Tables of the report: columns and cell formatting, the study's choice of columns, designs
and digits (:class:`TableSettings`), and the CSV, Markdown, LaTeX and JSON writers (gains,
metrics, comparison and the robust tables). Every format of a table holds the same rows and
columns; the LaTeX layout (split or transposed to fit) is :mod:`dobtune.report.latex`."""
from __future__ import annotations

import csv
import difflib
import io
import json
import math
import os
import re
from dataclasses import dataclass, field, replace

from dobtune import GAIN_NAMES
from dobtune.errors import InputError
from dobtune.report import latex as _latex
from dobtune.report.results import KEY_UNITS
from dobtune.report.rows import all_rows, comparison_rows, robust_rows
from dobtune.sim.metrics import METRIC_LATEX, METRIC_NAMES, METRIC_UNITS, at_bounds_text
from dobtune._files import atomic_write
from dobtune.study.nodes import REPORT_TABLES
from dobtune.sim.judging import requirement_unit

# Columns and cell formatting
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Column:
    """A table column.

    Attributes
    ----------
    key : str
        Row key (and JSON key).
    title : str
        Plain header (CSV, Markdown), units in brackets.
    latex : str
        LaTeX header without the unit (see :meth:`latex_cell`); a newline breaks it into lines.
    unit : str or None
    numeric : bool
        Right-aligned, numbers formatted to 4 significant digits.
    metric : bool
        Hidden ('refused', 'failed') for rows whose metrics are not shown.
    keyed : str
        A long text column: LaTeX shows a short key per distinct text (``keyed`` and a number,
        e.g. L1) with a legend under the table; the other formats show the text ('': no key).
    """

    key: str
    title: str
    latex: str
    unit: str | None = None
    numeric: bool = False
    metric: bool = False
    keyed: str = ""

    def latex_cell(self, stacked=True):
        """The LaTeX header: symbol and unit, stacked (the lines of :attr:`latex`, split at
        newlines, then the unit) or on one line."""
        lines = self.latex_lines()
        return _latex.stack(*lines) if stacked else " ".join(lines)

    def latex_lines(self):
        """The lines of the LaTeX header: those of :attr:`latex`, then the unit (if any)."""
        unit = latex_unit(self.unit)
        return self.latex.split("\n") + ([unit] if unit else [])


_LATEX_UNITS = {"m/s^2": "m/s$^2$", "1/s": "1/s", "m": "m", "N": "N", "kg": "kg", "N/m": "N/m",
                "N s/m": "N\\,s/m", "%": "\\%"}
#: LaTeX headers of the columns that are neither metrics (METRIC_LATEX) nor gains (math_symbol)
_HEADER_LATEX = {"travel_margin": "travel margin", "force_margin": "force margin",
                 "max_abs_gain": "$\\max|K|$", "at_bounds": "at bounds", "theorem": "theorem",
                 "acc_change": "$\\ddot x_s$ RMS vs paper", "tuned_over": "tuned over",
                 "objective": "objective", "tire_load_min": "min tire load", "end_state": "end state",
                 "decay_rate": "decay rate", "travel": "travel", "force": "force"}
_GREEK = {"lambda": "\\lambda", "lam": "\\lambda", "eps": "\\varepsilon", "epsilon": "\\varepsilon",
          "omega": "\\omega", "alpha": "\\alpha", "beta": "\\beta", "gamma": "\\gamma",
          "delta": "\\delta", "zeta": "\\zeta", "eta": "\\eta", "theta": "\\theta", "kappa": "\\kappa",
          "mu": "\\mu", "nu": "\\nu", "rho": "\\rho", "sigma": "\\sigma", "tau": "\\tau", "phi": "\\phi"}


#: LaTeX symbols of the baseline families' parameters (the paper's Ka, Ca for the passive car)
_GAIN_LATEX = {"spring_stiffness": "$K_\\mathrm{a}$", "damping": "$C_\\mathrm{a}$"}
#: the car's file keys -> their symbols in the paper (eq. 1)
_VEHICLE_LATEX = {"body_mass": "$M_\\mathrm{b}$", "wheel_mass": "$M_\\mathrm{us}$",
                  "spring_stiffness": "$K_\\mathrm{a}$", "tire_stiffness": "$K_\\mathrm{t}$",
                  "damping": "$C_\\mathrm{a}$"}


def math_symbol(name):
    """The math-mode symbol of a gain name: ``c1`` -> ``$c_1$``, ``lambda2`` -> ``$\\lambda_2$``,
    ``eps1`` -> ``$\\varepsilon_1$``, ``k_p`` -> ``$k_\\mathrm{p}$``, ``k_body_rate`` ->
    ``$k_\\mathrm{body\\,rate}$``; a name that is no symbol (none of its parts a letter or
    a Greek name) as words."""
    if name in _GAIN_LATEX:
        return _GAIN_LATEX[name]
    m = re.fullmatch(r"([A-Za-z]+?)_?(\d+|[A-Za-z]+)?", name)
    base, index = (m.group(1), m.group(2)) if m else (None, None)
    if m and index and base.isalpha() and not (base + index).lower() in _GREEK:
        sym = _GREEK.get(base.lower()) or (base if len(base) == 1 else f"\\mathit{{{base}}}")
        sub = (index if len(index) == 1 else f"{{{index}}}") if index.isdigit() else f"\\mathrm{{{index}}}"
        return f"${sym}_{sub}$"
    if name.lower() in _GREEK:
        return f"${_GREEK[name.lower()]}$"
    parts = name.split("_")
    if len(parts) > 2 and all(re.fullmatch(r"[A-Za-z]+", x) for x in parts) and (
            len(parts[0]) == 1 or parts[0].lower() in _GREEK):  # k_body_rate: k with a worded index
        sym = _GREEK.get(parts[0].lower(), parts[0])
        return "$" + sym + "_\\mathrm{" + "\\,".join(parts[1:]) + "}$"
    return words(name)


def words(key):
    """A key as a header in words: its last dotted part, underscores as spaces (escaped)."""
    return latex_escape(str(key).rsplit(".", 1)[-1].replace("_", " "))


#: the suffixes of requirement cells (:func:`dobtune.tune.verify.requirement_cells`)
_SUFFIXES = ("_limit", "_margin")


def latex_header(key, gain=False):
    """The one LaTeX header of a column key, without its unit: metrics from
    :data:`dobtune.sim.metrics.METRIC_LATEX`, gains as math symbols, a swept key by what it
    sets (:func:`sweep_key_latex`), a requirement's limit and margin as its name and the word,
    the rest from a short map (else the key in words: never a raw key)."""
    if key in METRIC_LATEX:
        return METRIC_LATEX[key]
    if gain:
        return math_symbol(key)
    if key in _HEADER_LATEX:
        return _HEADER_LATEX[key]
    if "." in key:
        return sweep_key_latex(key)
    for suffix in _SUFFIXES:
        if key.endswith(suffix) and len(key) > len(suffix):
            return f"{latex_header(key[:-len(suffix)])}\n{suffix[1:]}"
    return words(key)


def sweep_key_latex(key):
    """The header of a swept dotted key: ``limits.travel`` -> travel limit, ``vehicle.body_mass``
    -> $M_\\mathrm{b}$ (the paper's symbol), anything else its last part in words."""
    group, _, name = key.partition(".")
    if group == "vehicle" and name in _VEHICLE_LATEX:
        return _VEHICLE_LATEX[name]
    if group == "limits":
        return f"{latex_header(name)}\nlimit"
    return words(key)


def gain_unit(name):
    """The unit a controller family declares for gain ``name`` (its registry entry), or None."""
    from dobtune.model.parameters import parameter_unit

    return parameter_unit(name)


def _col(key, unit=None, latex=None, numeric=False, metric=False, title=None, keyed=""):
    title = (title or key) + (f" [{unit}]" if unit else "")
    tex = latex or latex_header(key)
    return Column(key, title, tex, unit, numeric, metric, keyed)


def latex_unit(unit):
    """``[unit]`` in LaTeX ('' without a unit)."""
    return f"[{_LATEX_UNITS.get(unit, latex_escape(unit))}]" if unit else ""


def key_unit(key):
    """The unit of a swept dotted key (:data:`~dobtune.report.results.KEY_UNITS`, else a limit's
    requirement or metric unit), or None."""
    if key in KEY_UNITS:
        return KEY_UNITS[key]
    group, _, name = key.partition(".")
    return (requirement_unit(name) or METRIC_UNITS.get(name)) if group == "limits" else None


def key_columns(results):
    """Columns that say which design a row is: case, swept keys, scenario, controller, ..."""
    cols = []
    keys = results.sweep_keys
    if keys:
        cols.append(_col("case", numeric=True))
    for k in keys:
        values = [p.overrides.get(k) for p in results.points]
        num = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        cols.append(_col(k, key_unit(k), numeric=num))
    cols += [_col(k) for k in ("scenario", "controller", "type", "coordinates", "source", "status")]
    return cols


def gain_names(rows=()):
    """The gain keys of ``rows`` in order (the paper's eight first; others, e.g. of another
    controller family, as the rows declare them), then nothing else."""
    names = list(GAIN_NAMES)
    for r in rows:
        names += [k for k in (r.get("_gain_keys") or ()) if k not in names]
    return names


def gain_columns(rows=()):
    """The gains (in the units their family declares), and which tuned gains are at a search
    bound."""
    return ([_col(g, gain_unit(g), math_symbol(g), numeric=True)
             for g in gain_names(rows)]
            + [_col("at_bounds", title="at bounds")])


def extra_metrics(rows):
    """Metric names stored beside the eight standard ones (e.g. a weighted RMS), in order."""
    known = set(METRIC_NAMES) | set(margin_names(rows))
    out = []
    for r in rows:
        out += [k for k in (r.get("_metric_keys") or ()) if k not in known and k not in out]
    return out


def margin_names(rows=()):
    """The constraint margins of ``rows`` (travel and force, then any the rows declare)."""
    names = ["travel_margin", "force_margin"]
    for r in rows:
        names += [k for k in (r.get("_margin_keys") or ()) if k not in names]
    return names


def metric_columns(extra=(), rows=()):
    """The eight metrics, any ``extra`` stored metrics, and the constraint margins."""
    cols = [_col(k, METRIC_UNITS.get(k) or requirement_unit(k), numeric=True, metric=True)
            for k in tuple(METRIC_NAMES) + tuple(extra)]
    cols += [_col(k, numeric=True, metric=True) for k in margin_names(rows)]
    return cols


def implementation_columns(rows):
    """The implementation's verdict, spectral radius and acc RMS, when a row has them (a study
    with an ``implementation:`` block); none otherwise, so other tables are unchanged."""
    if not any(r.get("implemented") for r in rows):
        return []
    return [_col("implemented", title="implemented"),
            _col("implemented_spectral_radius", latex="implemented $\\rho$", numeric=True,
                 title="implemented rho"),
            _col("implemented_acc_rms", "m/s^2", latex="implemented $\\ddot x_s$ RMS", numeric=True,
                 title="implemented acc_rms")]


def table_columns(results, name, rows=()):
    """Every column of table ``name`` (gains, metrics or comparison) for ``rows``."""
    keys = key_columns(results)
    extra = extra_metrics(rows)
    diag = [_col("theorem"), _col("max_abs_gain", numeric=True)]
    if name == "gains":
        return keys + gain_columns(rows) + diag
    if name == "metrics":
        return keys + metric_columns(extra, rows) + implementation_columns(rows)
    change = _col("acc_change", "%", numeric=True, metric=True, title="acc_rms vs paper")
    return keys + gain_columns(rows) + metric_columns(extra, rows) + [change]


def _is_inf(v):
    return v == "inf" or (isinstance(v, float) and math.isinf(v) and v > 0)


def fmt_number(v, digits=4):
    """``digits`` significant digits (plain text)."""
    return f"{v:.{digits}g}"


def latex_escape(text):
    """Escape LaTeX's special characters in plain text."""
    rep = {"\\": "\\textbackslash{}", "_": "\\_", "%": "\\%", "&": "\\&", "#": "\\#", "$": "\\$",
           "{": "\\{", "}": "\\}", "~": "\\textasciitilde{}", "^": "\\textasciicircum{}",
           "<": "\\textless{}", ">": "\\textgreater{}", "|": "\\textbar{}"}
    out = "".join(rep.get(ch, ch) for ch in str(text))
    return out.replace("--", "-{}-")


def latex_number(v, digits=4):
    """``digits`` significant digits; exponents as ``\\times 10^{n}``, negatives in math mode."""
    s = fmt_number(v, digits)
    if "e" in s:
        mant, exp = s.split("e")
        return f"${mant}\\times10^{{{int(exp)}}}$"
    return f"${s}$" if s.startswith("-") else s


def _plain(v, fmt, digits=4):
    """A cell value in format ``fmt`` (markdown or latex), no notes."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if _is_inf(v):
        return "$\\infty$" if fmt == "latex" else "inf"
    if isinstance(v, float):
        return latex_number(v, digits) if fmt == "latex" else fmt_number(v, digits)
    if isinstance(v, (list, dict)):
        v = json.dumps(v)
    return latex_escape(v) if fmt == "latex" else str(v).replace("|", "\\|")


#: the bound table's active limits (dobtune.analysis.bound) in the words of the LaTeX table
_ACTIVE_WORDS = {"travel_limit": "travel", "force_limit": "force", "tire_load_rms_limit": "tire load RMS",
                 "tire_contact": "tire contact"}


def _display_cell(row, col, fmt, notes, digits=4):
    """Markdown/LaTeX cell: hidden metrics say the status; the status cell carries the note."""
    if col.metric and not row["_shown"]:
        return row["status"]
    value = row.get(col.key)
    if col.key == "at_bounds" and value and fmt == "latex":  # the gains by their symbols (LaTeX)
        return at_bounds_text({math_symbol(n): side for n, side in value.items()})
    if col.key == "at_bounds" and value is not None:
        value = at_bounds_text(value)
    if col.key == "active" and fmt == "latex" and isinstance(value, str):  # under 'active limits'
        value = ", ".join(_ACTIVE_WORDS.get(n, n) for n in value.split(", "))
    text = _plain(value, fmt, digits)
    if col.key == "status" and row.get("reason"):
        k = notes.setdefault(short_reason(row["reason"]) if fmt == "latex" else row["reason"], len(notes) + 1)
        text += f"\\textsuperscript{{{k}}}" if fmt == "latex" else f" ({k})"
    return text


def short_reason(reason):
    """A LaTeX table note: the reason's first clause (up to its first '; '), which designs
    that failed alike share (their numbers, e.g. how closely a verification agreed, come
    after); the CSV, JSON and Markdown tables hold the whole reason."""
    head = str(reason).split("; ", 1)[0].rstrip(". ")
    return head + "."


def _csv_cell(v):
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if _is_inf(v):
        return "inf"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return str(v)


def _json_cell(v):
    if isinstance(v, float) and not math.isfinite(v):
        return "inf" if v > 0 else "-inf" if v < 0 else "nan"
    return v


# ---------------------------------------------------------------------------------------------
# The study's choice: columns, designs, digits, LaTeX layout (report.tables)
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TableSettings:
    """What the tables show (the study's ``report.tables`` block, or ``dobtune report``'s options).

    Attributes
    ----------
    columns : dict
        {table: [column key, ...]}: the columns of that table in that order (absent: all).
    digits : int
        Significant digits in Markdown and LaTeX (CSV and JSON keep full precision).
    designs : tuple of str or None
        Controller names whose rows are shown (None: all).
    width, layout, font : str
        LaTeX: the width to fit (auto | column | page), the layout of a table too wide for it
        (auto | split | transpose) and the font size (normalsize | small | footnotesize).
    """

    columns: dict = field(default_factory=dict)
    digits: int = 4
    designs: tuple | None = None
    width: str = "auto"
    layout: str = "auto"
    font: str = "normalsize"
    #: where each table's column choice came from (named by the error of an unknown column)
    sources: dict = field(default_factory=dict)

    @classmethod
    def from_study(cls, study, source="study.resolved.yaml"):
        """The settings of a resolved study (its ``report.tables`` block; absent: the defaults),
        checked against the schema again (the file may have been edited since the run)."""
        from dobtune.study import StudyError, _Checker

        raw = ((study or {}).get("report") or {}).get("tables") or {}
        chk = _Checker(source, {})
        block = chk.mapping(raw, REPORT_TABLES, ["report", "tables"])
        if chk.problems:
            raise StudyError(chk.problems)
        latex = block.get("latex") or {}
        designs = block.get("designs")
        columns = {k: list(v) for k, v in (block.get("columns") or {}).items() if v is not None}
        return cls(columns=columns, sources={k: (source, f"report.tables.columns.{k}") for k in columns},
                   digits=block.get("digits") or 4, designs=None if designs is None else tuple(designs),
                   width=latex.get("width") or "auto", layout=latex.get("layout") or "auto",
                   font=latex.get("font") or "normalsize")

    def override(self, columns=None, digits=None, designs=None, source="--columns"):
        """These settings with the command line's choices (None: unchanged); ``source`` names
        the option of ``columns``."""
        cols = dict(self.columns, **(columns or {}))
        sources = dict(self.sources, **{k: (source, None) for k in columns or {}})
        return replace(self, columns=cols, sources=sources, digits=self.digits if digits is None else digits,
                       designs=self.designs if designs is None else tuple(designs))


def _select(name, columns, rows, settings):
    """The columns and rows of table ``name`` that ``settings`` shows. An unknown column name is
    an :class:`~dobtune.errors.InputError` naming its source (file and key, or option) and the
    table's columns."""
    if settings.designs is not None:
        rows = [r for r in rows if r.get("controller") in settings.designs]
    wanted = settings.columns.get(name)
    if not wanted:
        return columns, rows
    by_key = {c.key: c for c in columns}
    for k in wanted:
        if k not in by_key:
            close = difflib.get_close_matches(str(k), list(by_key), n=1)
            source, key = settings.sources.get(name, ("report.tables", f"columns.{name}"))
            raise InputError(f"unknown column '{k}' of the {name} table"
                             + (f" (did you mean '{close[0]}'?)" if close else ""), source=source, key=key,
                             expected="one of " + ", ".join(by_key), found=repr(k))
    return [by_key[k] for k in wanted], rows


#: LaTeX header lines are wrapped to their column's cells, but not below this width (pt)
_HEAD_MIN_PT = 30.0


def label_columns(columns, rows, sweep_keys=()):
    """Indices of the columns that say which design a row is (repeated in every part of a split
    LaTeX table): the swept keys (else the case) and the scenario where they vary, the
    controller, and the source only where the others leave two rows with the same name (a
    tuned point's paper and tuned rows)."""
    keys = [c.key for c in columns]
    swept = [k for k in sweep_keys if k in keys] or ["case"]

    def varies(key):
        return len({json.dumps(r.get(key), default=str) for r in rows}) > 1

    def unique(names):
        return len({json.dumps([r.get(k) for k in names], default=str) for r in rows}) == len(rows)

    names = [k for k in swept + ["scenario"] if k in keys and varies(k)] + ["controller"]
    if "source" in keys and varies("source") and not unique(names):
        names.append("source")
    out = [i for i, c in enumerate(columns) if c.key in names]
    return out or [0]


# ---------------------------------------------------------------------------------------------
# Table writers
# ---------------------------------------------------------------------------------------------

_TITLES = {"robust": "Robust against nominal tuning: every design on every scenario",
           "gains": "Gains and realizability of every design",
           "metrics": "Metrics and constraint margins of every design",
           "comparison": "Tuned gains beside the published ones (same controller, same car, road and limits)",
           "bound": "Every tuned design beside the physical limit under the same limits",
           "stationary": "Every design on the study's random roads: exact stationary RMS values"}

_EXPLAIN = {
    "robust": "Each robust point was tuned over the scenarios in 'tuned over' (aggregate: mean or max "
              "of the per-scenario objective) and is evaluated here on every scenario of the study; "
              "rows 'mean' and 'worst' summarise each design.",
    "gains": "source: fixed = the study's gains, tuned = the tuned design (unconverged: within the limits "
             "and verified but no start converged to it; least-violating or unverified when the tuning "
             "did not end optimal: not a tuned design), paper = the published gains "
             "evaluated beside a tuned point; '-' = gain not used; theorem = the theorem's conditions hold; "
             "at bounds = tuned gains on the lower/upper bound of their search box (the optimum would "
             "go further: widen the box or accept it).",
    "metrics": "Margins are (limit - value)/limit for suspension travel and force (negative: limit "
               "exceeded). Refused or failed designs show no metrics.",
    "comparison": "Each tuned point: the published gains (paper) and the tuned gains, same metrics; "
                  "acc_rms vs paper = relative change of the body acceleration RMS.",
    "bound": "bound = the least body-acceleration RMS any force history achieves with the same car, road, "
             "horizon and limits, knowing the whole road (a convex QP; piecewise-linear force on the "
             "scenario's grid dt; acc_rms at dt/2 shows its discretisation error, converged: the two agree "
             "within 1%). ratio to bound = acc_rms / bound; active = limits met within 0.1%. "
             "limits.tire_load enters the bound as tire contact (a relaxation: still a lower bound).",
    "stationary": "Each design (whatever scenario it was tuned on) on each iso8608 road of the study and "
                  "that scenario's car: RMS values from the road's PSD through the transmissibility "
                  "(seed-free, no simulation); / passive = ratio to the passive car on the same road.",
}

#: the sentence the tables with requirement columns add (limits.tire_load_rms, tire_contact, ...)
_REQUIREMENTS_EXPLAINED = ("Requirements (each design judged under the study's limits): <name> = the "
                           "achieved value, <name>_limit = its limit, <name>_margin = the fraction of the "
                           "limit left (negative: not met); tire_load_min_limit = -(Mb+Mus)*g (tire contact).")


def markdown_table(columns, rows, digits=4):
    """A GitHub pipe table and its notes (reasons), as text.

    Parameters
    ----------
    columns : list of Column
    rows : list of dict
    digits : int
        Significant digits of the numbers.

    Returns
    -------
    str
    """
    notes = {}
    body = [[_display_cell(r, c, "markdown", notes, digits) for c in columns] for r in rows]
    head = [c.title for c in columns]
    widths = [max([len(h), 4] + [len(b[i]) for b in body]) for i, h in enumerate(head)]

    def line(cells):
        return "| " + " | ".join(x.rjust(w) if c.numeric else x.ljust(w)
                                 for x, w, c in zip(cells, widths, columns)) + " |"

    sep = "| " + " | ".join(("-" * (w - 1) + ":") if c.numeric else ("-" * w)
                            for w, c in zip(widths, columns)) + " |"
    lines = [line(head), sep] + [line(b) for b in body]
    if notes:
        lines += ["", "Notes:", ""] + [f"{k}. {text.replace('|', chr(92) + '|')}" for text, k in notes.items()]
    return "\n".join(lines)


@dataclass
class Table:
    """One table of the report as every format writes it: its name, shown columns and rows."""

    name: str
    columns: list
    rows: list
    results: object
    settings: TableSettings

    @property
    def title(self):
        return _TITLES[self.name]

    @property
    def explanation(self):
        """What the table's columns mean (and its requirement columns, when it has any)."""
        if self.name in ("metrics", "comparison") and any(c.key.endswith("_limit") for c in self.columns):
            return f"{_EXPLAIN[self.name]} {_REQUIREMENTS_EXPLAINED}"
        return _EXPLAIN[self.name]


def write_markdown(path, table):
    """Write a Markdown table with a heading and a provenance line."""
    text = (f"## {table.title}\n\n"
            f"From {table.results.provenance_text()}; {len(table.results.points)} stored points.\n"
            f"{table.explanation}\n\n"
            + markdown_table(table.columns, table.rows, table.settings.digits) + "\n")
    atomic_write(path, text)
    return path


def latex_table(columns, rows, caption, label, settings=TableSettings(), labels=None, title="Table"):
    """Booktabs tables (one float each) holding ``rows``, fitted to the settings' width by
    splitting or transposing (never shrunk), with the reasons as table notes.

    Needs ``\\usepackage{booktabs}`` only.

    Parameters
    ----------
    labels : list of int, optional
        The columns that name a design (repeated in every part); default :func:`label_columns`.

    Returns
    -------
    str
    """
    notes, body, tall, keys = {}, [], [], [c.key for c in columns]
    for r in rows:  # the status cell carries a row's note
        body.append([_display_cell(r, c, "latex", notes, settings.digits) for c in columns])
        tall.append([latex_escape(short_reason(r["reason"]))] if r.get("reason") and "status" in keys else [])
    legend = _key_cells(columns, body)
    head = [_latex.stack(*_latex.wrap_to(c.latex_lines(), max([_latex.text_width(b[j], settings.font) for b in body]
                                                             + [_HEAD_MIN_PT]), settings.font))
            for j, c in enumerate(columns)]
    grid = _latex.Grid(head, body, [c.numeric for c in columns],
                       label_columns(columns, rows) if labels is None else labels, notes=tall,
                       notes_col=next((j for j, c in enumerate(columns) if c.key == "status"), None),
                       foot=[f"{k}: {t}" for k, t in legend])
    parts, env = _latex.choose_layout(grid, [c.latex_cell(stacked=False) for c in columns],
                                      settings.width, settings.layout, settings.font)
    return _latex.render(parts, env, caption, label, {latex_escape(t): k for t, k in notes.items()},
                         settings.font, latex_escape(title), legend)


def _key_cells(columns, body):
    """Replace the cells of keyed columns (:attr:`Column.keyed`) in ``body`` by their keys, in
    place; returns the legend [(key, cell text)], keys numbered in order of appearance."""
    legend = []
    for j, c in enumerate(columns):
        if not c.keyed:
            continue
        keys = {}
        for b in body:
            if b[j] != "-":
                if b[j] not in keys:
                    keys[b[j]] = f"{c.keyed}{len(keys) + 1}"
                    legend.append((keys[b[j]], b[j]))
                b[j] = keys[b[j]]
    return legend


def _latex_label(results, name):
    return "tab:" + re.sub(r"[^A-Za-z0-9]+", "-", f"{results.provenance['study']}-{name}")


def write_latex(path, table):
    """Write LaTeX booktabs tables, provenance in comments and in the caption."""
    results, name = table.results, table.name
    p = results.provenance
    cut = any(r.get("reason") and short_reason(r["reason"]) != r["reason"] for r in table.rows)
    caption = (f"{latex_escape(table.title)}. {latex_escape(table.explanation)} "
               + ("Notes: the first clause of each reason (the table's other formats hold it whole). " if cut else "")
               +
               f"Study {latex_escape(p['study'])} (study hash {latex_escape(p['study_hash'])}), "
               f"dobtune {latex_escape(p['dobtune'])}, CasADi {latex_escape(p['casadi'])}.")
    head = [f"% {table.title}", f"% {results.provenance_text()}",
            f"% git commit {p['git_commit']}; written by dobtune report from stored results",
            "% needs \\usepackage{booktabs}; wide tables are split or transposed, never shrunk"]
    labels = label_columns(table.columns, table.rows, results.sweep_keys)
    atomic_write(path, "\n".join(head) + "\n" + latex_table(table.columns, table.rows, caption,
                                                             _latex_label(results, name), table.settings,
                                                             labels, table.title) + "\n")
    return path


def _provenance(table, fmt_columns):
    """Title, provenance, columns and units of a table (the JSON table and the CSV sidecar)."""
    return {"table": table.name, "title": table.title, **table.results.provenance,
            "columns": fmt_columns, "units": {c.key: c.unit for c in table.columns if c.unit}}


def write_csv(path, table):
    """Write plain CSV (csv module; a header line, full-precision numbers, reasons) and its
    provenance beside it in ``NAME.csv.json`` (the CSV has nothing but the table); returns
    both paths."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    header = [c.title for c in table.columns] + ["reason", "point"]
    w.writerow(header)
    for r in table.rows:
        cells = ["" if (c.metric and not r["_shown"]) else _csv_cell(r.get(c.key)) for c in table.columns]
        w.writerow(cells + [r.get("reason") or "", r["point"]])
    atomic_write(path, buf.getvalue())
    side = dict(_provenance(table, [c.key for c in table.columns] + ["reason", "point"]),
                file=os.path.basename(path), header=header, rows=len(table.rows))
    atomic_write(path + ".json", json.dumps(side, indent=1, allow_nan=False) + "\n")
    return [path, path + ".json"]


def write_json(path, table):
    """Write JSON: provenance, columns and units, and ``rows`` (full precision, null = not shown)."""
    out_rows = []
    for r in table.rows:
        obj = {c.key: (None if (c.metric and not r["_shown"]) else _json_cell(r.get(c.key)))
               for c in table.columns}
        obj["reason"] = r.get("reason")
        obj["point"] = r["point"]
        out_rows.append(obj)
    doc = dict(_provenance(table, [c.key for c in table.columns] + ["reason", "point"]), rows=out_rows)
    atomic_write(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    return path


#: format -> (file extension, writer); CSV also writes NAME.csv.json
_WRITERS = {"csv": ("csv", write_csv), "markdown": ("md", write_markdown),
            "latex": ("tex", write_latex), "json": ("json", write_json)}


def robust_columns(results, rows):
    """Columns of the robust table."""
    obj = results.study.get("objective") or {}
    metrics = (["acc_wk_rms"] if obj.get("acc_wk_rms") else []) + ["acc_rms", "susp_travel_peak",
                                                                      "force_peak", "tire_load_rms"]
    swept = [c for c in key_columns(results) if c.key == "case" or c.key in results.sweep_keys]
    cols = swept + [_col("controller"), _col("aggregate"), _col("tuned_over", title="tuned over"),
                    _col("scenario"), _col("status")]
    cols += gain_columns(rows)
    cols += [_col("objective", numeric=True, metric=True)]
    cols += [_col(k, METRIC_UNITS.get(k), numeric=True, metric=True) for k in metrics]
    return cols


def report_tables(results, settings=None):
    """The tables of the report (gains, metrics, comparison; robust when the study has robust
    points), each with the columns and rows ``settings`` shows; tables without rows are left out.

    Parameters
    ----------
    results : StoredResults
    settings : TableSettings, optional
        Default: the study's ``report.tables`` block.

    Returns
    -------
    list of Table
    """
    settings = settings or TableSettings.from_study(
        results.study, os.path.join(results.directory, "study.resolved.yaml"))
    rows = all_rows(results)
    rrows = robust_rows(results)
    cands = [("robust", robust_columns(results, rrows) if rrows else [], rrows),
             ("gains", None, rows), ("metrics", None, rows), ("comparison", None, comparison_rows(rows))]
    out = []
    for name, cols, trows in cands:
        if cols is None:
            cols = table_columns(results, name, trows)
        cols, trows = _select(name, cols, trows, settings)
        if trows:
            out.append(Table(name, cols, trows, results, settings))
    return out


def write_tables(results, folder, formats, settings=None, tables=None):
    """Write the report's tables (:func:`report_tables`) in ``formats``; returns the paths.

    The comparison table is skipped when the study tunes nothing; the robust table and
    ``robust_summary.md`` are written when the study has robust points.
    """
    tables = report_tables(results, settings) if tables is None else tables
    paths = []
    for t in tables:
        for fmt in formats:
            ext, writer = _WRITERS[fmt]
            written = writer(os.path.join(folder, f"{t.name}.{ext}"), t)
            paths += written if isinstance(written, list) else [written]
        if t.name == "robust":
            paths.append(_robust_summary(results, t.rows, folder, t.settings.digits))
    return paths


def _robust_summary(results, rows, folder, digits=4):
    """robust_summary.md: each design's worst and mean case, and how much each beats the others."""
    obj = results.study.get("objective") or {"acc_rms": 1.0}
    summ = {}
    for r in rows:
        if r["scenario"] in ("mean", "worst"):
            key = f"{r['controller']} ({r['aggregate']} over {r['tuned_over']})"
            summ.setdefault(key, {})[r["scenario"]] = r.get("objective") if r["_shown"] else None
    terms = " + ".join(f"{w:g}*{t}/{t}(passive)" for t, w in obj.items() if w)
    lines = ["## Robust tuning summary", "", f"From {results.provenance_text()}.", "",
             f"Per-scenario objective: {terms} on the same scenario (below 1: better than the passive car).",
             ""]
    for k, v in summ.items():
        w, m = v.get("worst"), v.get("mean")
        lines.append(f"- {k}: worst case {fmt_number(w, digits) if w is not None else 'n/a'}, "
                     f"mean {fmt_number(m, digits) if m is not None else 'n/a'}")
    names = [k for k in summ if summ[k].get("worst") is not None]
    lines.append("")
    for a in names:
        for b in names:
            if a == b:
                continue
            wa, wb = summ[a]["worst"], summ[b]["worst"]
            if wa <= wb:
                lines.append(f"- worst case of {a} is {100 * (wb - wa) / wb:.1f}% better than that of {b}"
                             f" ({fmt_number(wa, digits)} against {fmt_number(wb, digits)}).")
    path = os.path.join(folder, "robust_summary.md")
    atomic_write(path, "\n".join(lines) + "\n")
    return path
