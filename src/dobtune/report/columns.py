"""Columns of the report's tables and their cells: headers in plain text and LaTeX (symbols,
units), the columns of each table, and the formatting of a value in each format (Markdown,
LaTeX, CSV, JSON)."""
from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass

from dobtune import GAIN_NAMES
from dobtune.report import latex as _latex
from dobtune.report.results import KEY_UNITS, SHOWN_TUNED
from dobtune.sim.metrics import METRIC_LATEX, METRIC_NAMES, METRIC_UNITS, at_bounds_text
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
    window : str
        The time window of an RMS column, e.g. ``[0, 3 s]``, shown in its Markdown and LaTeX
        header ('' none; the CSV header keeps :attr:`title`, its sidecar the window).
    """

    key: str
    title: str
    latex: str
    unit: str | None = None
    numeric: bool = False
    metric: bool = False
    keyed: str = ""
    window: str = ""
    #: the column shown inside this one's cells in Markdown and LaTeX (a limited quantity's
    #: margin: ``0.05854 (27%)``); CSV and JSON keep it a column of its own (:meth:`flat`)
    pair: "Column | None" = None
    #: a fraction shown as a whole percent in Markdown, LaTeX and the terminal (``-7%``; CSV
    #: and JSON keep the fraction)
    percent: bool = False

    def flat(self):
        """This column, then its :attr:`pair` (the columns of CSV and JSON: one value a cell)."""
        return [self] + ([self.pair] if self.pair is not None else [])

    def heading(self):
        """The plain header with the RMS window (Markdown, terminal): ``acc_rms [0, 3 s] [m/s^2]``."""
        pair = " (margin)" if self.pair is not None else ""
        if not self.window:
            return self.title + pair
        name, sep, unit = self.title.partition(" [")
        return f"{name} {self.window}" + (f" [{unit}" if sep else "") + pair

    def latex_cell(self, stacked=True):
        """The LaTeX header: symbol and unit, stacked (the lines of :attr:`latex`, split at
        newlines, then the unit) or on one line."""
        lines = self.latex_lines()
        return _latex.stack(*lines) if stacked else " ".join(lines)

    def latex_lines(self):
        """The lines of the LaTeX header: those of :attr:`latex`, then the unit (if any)."""
        unit = latex_unit(self.unit)
        # one unbreakable line: [0,~3\,s]
        window = [latex_escape(self.window).replace(" s]", "\\,s]").replace(", ", ",~")] if self.window else []
        pair = ["(margin)"] if self.pair is not None else []
        return self.latex.split("\n") + window + ([unit] if unit else []) + pair


_LATEX_UNITS = {"m/s^2": "m/s$^2$", "1/s": "1/s", "m": "m", "N": "N", "kg": "kg", "N/m": "N/m",
                "N s/m": "N\\,s/m", "%": "\\%"}
#: LaTeX headers of the columns that are neither metrics (METRIC_LATEX) nor gains (math_symbol)
_HEADER_LATEX = {"travel_margin": "travel margin", "force_margin": "force margin",
                 "max_abs_gain": "$\\max|K|$", "at_bounds": "at bounds", "theorem": "theorem",
                 "acc_change": "$\\ddot x_s$ RMS vs paper", "tuned_over": "tuned over",
                 "objective": "objective", "tire_load_min": "least contact-force change", "end_state": "end state",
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


def make_column(key, unit=None, latex=None, numeric=False, metric=False, title=None, keyed=""):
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


def case_text(overrides):
    """A sweep case's values as a legend entry: each swept key's last part, its value and unit
    (``tire_load_rms 400 N, travel 0.07 m``; ``none`` for no value)."""
    def value(k, v):
        if v is None:
            return "none"
        return f"{v:g} {key_unit(k) or ''}".strip() if isinstance(v, (int, float)) else str(v)

    return ", ".join(f"{k.rsplit('.', 1)[-1]} {value(k, v)}" for k, v in overrides.items())


def key_columns(results):
    """Columns that say which design a row is: case, swept keys, scenario, controller, ..."""
    cols = []
    keys = results.sweep_keys
    if keys:
        cols.append(make_column("case", numeric=True))
    for k in keys:
        values = [p.overrides.get(k) for p in results.points]
        num = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        cols.append(make_column(k, key_unit(k), numeric=num))
    cols += [make_column(k) for k in ("scenario", "controller", "type", "coordinates", "source", "status")]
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
    return ([make_column(g, gain_unit(g), math_symbol(g), numeric=True)
             for g in gain_names(rows)]
            + [make_column("at_bounds", title="at bounds")])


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
    cols = [make_column(k, METRIC_UNITS.get(k) or requirement_unit(k), numeric=True, metric=True)
            for k in tuple(METRIC_NAMES) + tuple(extra)]
    cols += [make_column(k, numeric=True, metric=True) for k in margin_names(rows)]
    return cols


def implementation_columns(rows):
    """The implementation's verdict, spectral radius and acc RMS, when a row has them (a study
    with an ``implementation:`` block); none otherwise, so other tables are unchanged."""
    if not any(r.get("implemented") for r in rows):
        return []
    return [make_column("implemented", title="implemented"),
            make_column("implemented_spectral_radius", latex="implemented $\\rho$", numeric=True,
                 title="implemented rho"),
            make_column("implemented_acc_rms", "m/s^2", latex="implemented $\\ddot x_s$ RMS", numeric=True,
                 title="implemented acc_rms")]


def table_columns(results, name, rows=()):
    """Every column of table ``name`` (gains, metrics or comparison) for ``rows``."""
    keys = key_columns(results)
    extra = extra_metrics(rows)
    diag = [make_column("theorem"), make_column("max_abs_gain", numeric=True)]
    if name == "gains":
        return keys + gain_columns(rows) + diag
    if name == "metrics":
        return keys + metric_columns(extra, rows) + implementation_columns(rows)
    change = make_column("acc_change", "%", numeric=True, metric=True, title="acc_rms vs paper")
    return keys + gain_columns(rows) + metric_columns(extra, rows) + [change]


def _is_inf(v):
    return v == "inf" or (isinstance(v, float) and math.isinf(v) and v > 0)


def fmt_number(v, digits=4):
    """``digits`` significant digits (plain text), without an exponent from 1e-3 to 1e6
    (``1137`` to 3 digits is ``1140``, not ``1.14e+03``; trailing zeros after the point dropped,
    as ``%g`` does); outside that range ``%g``'s exponent form."""
    a = abs(v)
    if not (math.isfinite(v) and 1e-3 <= a < 1e6):
        return f"{v:.{digits}g}"
    decimals = digits - 1 - math.floor(math.log10(a))
    s = f"{round(v, decimals):.{max(decimals, 0)}f}"
    return s.rstrip("0").rstrip(".") if "." in s else s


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


def display_cell(row, col, fmt, notes, digits=4):
    """Markdown/LaTeX cell: hidden metrics say the status ("refused" for a tuned design the ideal
    loop refused: its status is the tuning's); the status cell carries the note."""
    if col.metric and not row["_shown"]:
        return "refused" if row["status"] in SHOWN_TUNED else row["status"]
    value = row.get(col.key)
    if col.key == "at_bounds" and value and fmt == "latex":  # the gains by their symbols (LaTeX)
        return at_bounds_text({math_symbol(n): side for n, side in value.items()})
    if col.key == "at_bounds" and value is not None:
        value = at_bounds_text(value)
    if col.key == "active" and fmt == "latex" and isinstance(value, str):  # under 'active limits'
        value = ", ".join(_ACTIVE_WORDS.get(n, n) for n in value.split(", "))
    pct = "\\%" if fmt == "latex" else "%"
    if col.percent and isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        pct = "" if col.unit == "%" else pct  # the unit in the head: the cells carry no sign
        return (f"${100 * value:.0f}${pct}" if value < 0 and fmt == "latex" else f"{100 * value:.0f}{pct}")
    text = _plain(value, fmt, digits)
    margin = row.get(col.pair.key) if col.pair is not None else None
    if margin is not None and math.isfinite(margin):
        text += f" ({100 * margin:.0f}{pct})"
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


def csv_cell(v):
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if _is_inf(v):
        return "inf"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, dict):  # e.g. at bounds {c1: lower}: 'c1 lower', never JSON
        sides = set(v.values()) <= {"lower", "upper"}
        if not v:
            return "none"
        return at_bounds_text(v) if sides else "; ".join(f"{k} {csv_cell(x)}" for k, x in v.items())
    if isinstance(v, (list, tuple)):
        return "; ".join(csv_cell(x) for x in v)
    return str(v)


def json_cell(v):
    if isinstance(v, float) and not math.isfinite(v):
        return "inf" if v > 0 else "-inf" if v < 0 else "nan"
    return v
