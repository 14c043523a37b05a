"""Tables of the report: columns and cell formatting, and the CSV, Markdown, LaTeX and JSON
writers (gains, metrics, comparison and the robust tables)."""
from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from dataclasses import dataclass

from dobtune import GAIN_NAMES
from dobtune.report.figures import _robust_figure
from dobtune.report.results import KEY_UNITS
from dobtune.report.rows import all_rows, comparison_rows, robust_rows
from dobtune.sim.metrics import METRIC_LATEX as _METRIC_LATEX
from dobtune.sim.metrics import METRIC_NAMES, METRIC_UNITS, at_bounds_text
from dobtune.study.runner import atomic_write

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
        LaTeX header.
    unit : str or None
    numeric : bool
        Right-aligned, numbers formatted to 4 significant digits.
    metric : bool
        Hidden ('refused', 'failed') for rows whose metrics are not shown.
    """

    key: str
    title: str
    latex: str
    unit: str | None = None
    numeric: bool = False
    metric: bool = False


_LATEX_UNITS = {"m/s^2": "m/s$^2$", "1/s": "1/s", "m": "m", "N": "N", "kg": "kg", "N/m": "N/m",
                "N s/m": "N\\,s/m", "%": "\\%"}
_GAIN_LATEX = {"c1": "$c_1$", "c2": "$c_2$", "c3": "$c_3$", "c4": "$c_4$", "lambda1": "$\\lambda_1$",
               "lambda2": "$\\lambda_2$", "eps1": "$\\varepsilon_1$", "eps2": "$\\varepsilon_2$"}


def _col(key, unit=None, latex=None, numeric=False, metric=False, title=None):
    title = (title or key) + (f" [{unit}]" if unit else "")
    tex = (latex or latex_escape(key)) + (f" [{_LATEX_UNITS.get(unit, latex_escape(unit))}]" if unit else "")
    return Column(key, title, tex, unit, numeric, metric)


def key_columns(results):
    """Columns that say which design a row is: case, swept keys, scenario, controller, ..."""
    cols = []
    keys = results.sweep_keys
    if keys:
        cols.append(_col("case", numeric=True))
    for k in keys:
        values = [p.overrides.get(k) for p in results.points]
        num = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        cols.append(_col(k, KEY_UNITS.get(k), numeric=num))
    cols += [_col(k) for k in ("scenario", "controller", "type", "coordinates", "source", "status")]
    return cols


def gain_columns():
    """c1..c4, lambda1, lambda2 (1/s), eps1, eps2, and which tuned gains are at a search bound."""
    return ([_col(g, "1/s" if g[0] in "cl" else None, _GAIN_LATEX[g], numeric=True) for g in GAIN_NAMES]
            + [_col("at_bounds", latex="at bounds", title="at bounds")])


def extra_metrics(rows):
    """Metric names stored beside the eight standard ones (e.g. a weighted RMS), in order."""
    known = set(METRIC_NAMES) | {"travel_margin", "force_margin"}
    out = []
    for r in rows:
        out += [k for k in (r.get("_metric_keys") or ()) if k not in known and k not in out]
    return out


def metric_columns(extra=()):
    """The eight metrics, any ``extra`` stored metrics, and the two constraint margins."""
    cols = [_col(k, METRIC_UNITS.get(k), _METRIC_LATEX.get(k), numeric=True, metric=True)
            for k in tuple(METRIC_NAMES) + tuple(extra)]
    cols.append(_col("travel_margin", latex="travel margin", numeric=True, metric=True))
    cols.append(_col("force_margin", latex="force margin", numeric=True, metric=True))
    return cols


def table_columns(results, name, rows=()):
    """The columns of table ``name`` (gains, metrics or comparison) for ``rows``."""
    keys = key_columns(results)
    extra = extra_metrics(rows)
    diag = [_col("theorem", latex="theorem"), _col("max_abs_gain", latex="$\\max|K|$", numeric=True)]
    if name == "gains":
        return keys + gain_columns() + diag
    if name == "metrics":
        return keys + metric_columns(extra)
    change = _col("acc_change", "%", latex="$\\ddot x_s$ RMS vs paper", numeric=True, metric=True,
                  title="acc_rms vs paper")
    return keys + gain_columns() + metric_columns(extra) + [change]


def _is_inf(v):
    return v == "inf" or (isinstance(v, float) and math.isinf(v) and v > 0)


def fmt_number(v):
    """4 significant digits (plain text)."""
    return f"{v:.4g}"


def latex_escape(text):
    """Escape LaTeX's special characters in plain text."""
    rep = {"\\": "\\textbackslash{}", "_": "\\_", "%": "\\%", "&": "\\&", "#": "\\#", "$": "\\$",
           "{": "\\{", "}": "\\}", "~": "\\textasciitilde{}", "^": "\\textasciicircum{}",
           "<": "\\textless{}", ">": "\\textgreater{}", "|": "\\textbar{}"}
    out = "".join(rep.get(ch, ch) for ch in str(text))
    return out.replace("--", "-{}-")


def latex_number(v):
    """4 significant digits; exponents as ``\\times 10^{n}``, negatives in math mode."""
    s = fmt_number(v)
    if "e" in s:
        mant, exp = s.split("e")
        return f"${mant}\\times10^{{{int(exp)}}}$"
    return f"${s}$" if s.startswith("-") else s


def _plain(v, fmt):
    """A cell value in format ``fmt`` (markdown or latex), no notes."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if _is_inf(v):
        return "$\\infty$" if fmt == "latex" else "inf"
    if isinstance(v, float):
        return latex_number(v) if fmt == "latex" else fmt_number(v)
    if isinstance(v, (list, dict)):
        v = json.dumps(v)
    return latex_escape(v) if fmt == "latex" else str(v).replace("|", "\\|")


def _display_cell(row, col, fmt, notes):
    """Markdown/LaTeX cell: hidden metrics say the status; the status cell carries the note."""
    if col.metric and not row["_shown"]:
        return row["status"]
    value = row.get(col.key)
    if col.key == "at_bounds" and value is not None:
        value = at_bounds_text(value)
    text = _plain(value, fmt)
    if col.key == "status" and row.get("reason"):
        k = notes.setdefault(row["reason"], len(notes) + 1)
        text += f"\\textsuperscript{{{k}}}" if fmt == "latex" else f" ({k})"
    return text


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


def markdown_table(columns, rows):
    """A GitHub pipe table and its notes (reasons), as text.

    Parameters
    ----------
    columns : list of Column
    rows : list of dict

    Returns
    -------
    str
    """
    notes = {}
    body = [[_display_cell(r, c, "markdown", notes) for c in columns] for r in rows]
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


def write_markdown(path, name, columns, rows, results):
    """Write a Markdown table with a heading and a provenance line."""
    text = (f"## {_TITLES[name]}\n\n"
            f"From {results.provenance_text()}; {len(results.points)} stored points.\n"
            f"{_EXPLAIN[name]}\n\n" + markdown_table(columns, rows) + "\n")
    atomic_write(path, text)
    return path


def latex_table(columns, rows, caption, label):
    """A booktabs table (table environment, caption, label) with the reasons as a table note.

    Needs ``\\usepackage{booktabs}`` and ``\\usepackage{graphicx}`` (the tabular is shrunk to
    the line width when wider).

    Returns
    -------
    str
    """
    notes = {}
    body = [[_display_cell(r, c, "latex", notes) for c in columns] for r in rows]
    spec = "".join("r" if c.numeric else "l" for c in columns)
    lines = ["\\begin{table}[htbp]", "\\centering", f"\\caption{{{caption}}}", f"\\label{{{label}}}",
             "\\resizebox{\\ifdim\\width>\\linewidth\\linewidth\\else\\width\\fi}{!}{%",
             f"\\begin{{tabular}}{{{spec}}}", "\\toprule",
             " & ".join(c.latex for c in columns) + " \\\\", "\\midrule"]
    lines += [" & ".join(b) + " \\\\" for b in body]
    lines += ["\\bottomrule", "\\end{tabular}%", "}"]
    if notes:
        lines += ["\\par\\smallskip", "{\\footnotesize"]
        lines += [f"\\textsuperscript{{{k}}}~{latex_escape(text)}\\par" for text, k in notes.items()]
        lines.append("}")
    lines.append("\\end{table}")
    return "\n".join(lines)


def _latex_label(results, name):
    return "tab:" + re.sub(r"[^A-Za-z0-9]+", "-", f"{results.provenance['study']}-{name}")


def write_latex(path, name, columns, rows, results):
    """Write a LaTeX booktabs table, provenance in comments and in the caption."""
    p = results.provenance
    caption = (f"{latex_escape(_TITLES[name])}. {latex_escape(_EXPLAIN[name])} "
               f"Study {latex_escape(p['study'])} (study hash {latex_escape(p['study_hash'])}), "
               f"dobtune {latex_escape(p['dobtune'])}, CasADi {latex_escape(p['casadi'])}.")
    head = [f"% {_TITLES[name]}", f"% {results.provenance_text()}",
            f"% git commit {p['git_commit']}; written by dobtune report from stored results",
            "% needs \\usepackage{booktabs} and \\usepackage{graphicx}"]
    atomic_write(path, "\n".join(head) + "\n" + latex_table(columns, rows, caption,
                                                             _latex_label(results, name)) + "\n")
    return path


def write_csv(path, name, columns, rows, results):
    """Write CSV (csv module): '#' provenance lines, a header, full-precision numbers, reasons."""
    buf = io.StringIO()
    buf.write(f"# {_TITLES[name]}\n# {results.provenance_text()}\n")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([c.title for c in columns] + ["reason", "point"])
    for r in rows:
        cells = ["" if (c.metric and not r["_shown"]) else _csv_cell(r.get(c.key)) for c in columns]
        w.writerow(cells + [r.get("reason") or "", r["point"]])
    atomic_write(path, buf.getvalue())
    return path


def write_json(path, name, columns, rows, results):
    """Write JSON: provenance, columns and units, and ``rows`` (full precision, null = not shown)."""
    out_rows = []
    for r in rows:
        obj = {c.key: (None if (c.metric and not r["_shown"]) else _json_cell(r.get(c.key))) for c in columns}
        obj["reason"] = r.get("reason")
        obj["point"] = r["point"]
        out_rows.append(obj)
    doc = {"table": name, "title": _TITLES[name], **results.provenance,
           "columns": [c.key for c in columns] + ["reason", "point"],
           "units": {c.key: c.unit for c in columns if c.unit}, "rows": out_rows}
    atomic_write(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    return path


_WRITERS = {"csv": ("csv", write_csv), "markdown": ("md", write_markdown),
            "latex": ("tex", write_latex), "json": ("json", write_json)}


def robust_columns(results, rows):
    """Columns of the robust table."""
    obj = results.study.get("objective") or {}
    metrics = (["acc_wk_rms"] if obj.get("acc_wk_rms") else []) + ["acc_rms", "susp_travel_peak",
                                                                      "force_peak", "tire_load_rms"]
    cols = [_col("controller"), _col("aggregate"), _col("tuned_over", title="tuned over"),
            _col("scenario"), _col("status")]
    cols += gain_columns()
    cols += [_col("objective", None, "objective", numeric=True, metric=True)]
    cols += [_col(k, METRIC_UNITS.get(k), _METRIC_LATEX.get(k, latex_escape(k)), numeric=True, metric=True)
             for k in metrics]
    return cols


def write_tables(results, folder, formats):
    """Write the gains, metrics and comparison tables in ``formats``; returns the paths.

    The comparison table is skipped when the study tunes nothing; the robust table is written
    when the study has robust points.
    """
    rows = all_rows(results)
    tables = {"gains": rows, "metrics": rows, "comparison": comparison_rows(rows)}
    rrows = robust_rows(results)
    if rrows:
        cols = robust_columns(results, rrows)
        paths = []
        for fmt in formats:
            ext, writer = _WRITERS[fmt]
            paths.append(writer(os.path.join(folder, f"robust.{ext}"), "robust", cols, rrows, results))
        paths += _robust_figure(results, rrows, folder)
        paths.append(_robust_summary(results, rrows, folder))
    else:
        paths = []
    for name, trows in tables.items():
        if not trows:
            continue
        cols = table_columns(results, name, trows)
        for fmt in formats:
            ext, writer = _WRITERS[fmt]
            paths.append(writer(os.path.join(folder, f"{name}.{ext}"), name, cols, trows, results))
    return paths


def _robust_summary(results, rows, folder):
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
        lines.append(f"- {k}: worst case {fmt_number(w) if w is not None else 'n/a'}, "
                     f"mean {fmt_number(m) if m is not None else 'n/a'}")
    names = [k for k in summ if summ[k].get("worst") is not None]
    lines.append("")
    for a in names:
        for b in names:
            if a == b:
                continue
            wa, wb = summ[a]["worst"], summ[b]["worst"]
            if wa <= wb:
                lines.append(f"- worst case of {a} is {100 * (wb - wa) / wb:.1f}% better than that of {b}"
                             f" ({fmt_number(wa)} against {fmt_number(wb)}).")
    path = os.path.join(folder, "robust_summary.md")
    atomic_write(path, "\n".join(lines) + "\n")
    return path
