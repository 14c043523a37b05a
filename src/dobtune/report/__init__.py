"""Tables and figures from a study's stored results; never simulates or tunes anything.

:func:`write_report` reads ``manifest.json``, ``study.resolved.yaml`` and ``points/*.json`` (as
written by :mod:`dobtune.study.runner`) and writes ``<results>/report/``:

- ``gains``, ``metrics`` and ``comparison`` tables, each in the formats of the study's
  ``outputs.tables`` (csv, markdown, latex, json);
- the figures of ``outputs.figures`` (PNG and PDF): time histories per sweep case and scenario
  (``responses``, ``force``, ``disturbance``), ``sweep`` and ``pareto`` plots;
- ``README.md`` listing the files.

Every file says where it came from (study name, study hash, dobtune and CasADi versions).
A design that was refused (or a tuning that failed) never shows metrics: its cells say so and
the reason is given beside the table. Every file is written atomically.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import sys
import time
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from dobtune import GAIN_NAMES
from dobtune.errors import InputError
from dobtune.sim.metrics import METRIC_LATEX as _METRIC_LATEX
from dobtune.sim.metrics import METRIC_NAMES, METRIC_UNITS, at_bounds_text, tuned_source
from dobtune.study.runner import atomic_write
from dobtune.study import FIGURES, TABLE_FORMATS, expand_sweep

REPORT_DIR = "report"
#: units of the sweep keys users commonly sweep (others are shown without a unit)
KEY_UNITS = {"limits.travel": "m", "limits.force": "N", "vehicle.body_mass": "kg",
             "vehicle.wheel_mass": "kg", "vehicle.spring_stiffness": "N/m",
             "vehicle.tire_stiffness": "N/m", "vehicle.damping": "N s/m"}
#: limit keys whose sweep makes the objective-versus-travel front meaningful
PARETO_KEYS = ("limits.travel", "limits.force")
#: tuning outcomes whose re-simulated design is shown (unconverged and infeasible: flagged)
SHOWN_TUNED = ("optimal", "unconverged", "infeasible")
_STALE = re.compile(r"^(gains|metrics|comparison)\.(csv|md|tex|json)$"
                    r"|^(responses|force|disturbance|sweep|pareto)_.*\.(png|pdf)$")


# ---------------------------------------------------------------------------------------------
# Reading stored results
# ---------------------------------------------------------------------------------------------

@dataclass
class StoredResults:
    """What a results folder holds, read once.

    Attributes
    ----------
    directory : str
    manifest : dict
    study : dict
        The resolved study (``study.resolved.yaml``).
    points : list of dict
        Point documents in manifest order, each with ``_layout`` (case, overrides, scenario,
        controller name) added.
    missing : list of str
        Manifest entries without a readable, matching point file (label: why).
    unreadable : list of str
        The same entries naming their file: ``<path>: <label>: why``, one per missing,
        corrupt or mismatched point file.
    """

    directory: str
    manifest: dict
    study: dict
    points: list
    missing: list = field(default_factory=list)
    unreadable: list = field(default_factory=list)

    @property
    def provenance(self):
        """Study name, study hash, versions and commit, from the manifest."""
        m = self.manifest
        return {"study": m.get("study"), "study_hash": m.get("study_hash"), "dobtune": m.get("dobtune"),
                "casadi": m.get("casadi"), "git_commit": m.get("git_commit"),
                "run_finished": m.get("finished"), "run_status": m.get("status")}

    def provenance_text(self):
        """One line: study, hash, versions."""
        p = self.provenance
        return (f"study {p['study']} (study hash {p['study_hash']}), dobtune {p['dobtune']}, "
                f"CasADi {p['casadi']}")

    @property
    def sweep_keys(self):
        """Swept dotted keys, in the study's order."""
        keys = []
        for combo in expand_sweep(self.study):
            keys += [k for k in combo if k not in keys]
        return keys


def _read_json(path, what):
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except OSError as err:
        raise InputError(source=path, expected=what, found=err.strerror or "unreadable") from None
    except ValueError as err:
        raise InputError(source=path, expected=what, found=f"invalid JSON ({err})") from None


def _read_study(directory):
    import yaml

    path = os.path.join(directory, "study.resolved.yaml")
    try:
        with open(path, encoding="utf-8") as fh:
            doc = yaml.safe_load(fh)
    except OSError as err:
        raise InputError(source=path, expected="the resolved study written by dobtune run",
                         found=err.strerror or "unreadable") from None
    except yaml.YAMLError:
        raise InputError(source=path, expected="the resolved study (YAML)", found="invalid YAML") from None
    if not isinstance(doc, dict):
        raise InputError(source=path, expected="a mapping", found=type(doc).__name__)
    return doc


def load_results(directory, progress=None):
    """Read a study's results folder (no simulation).

    Parameters
    ----------
    directory : str
        ``<results root>/<study>``, holding ``manifest.json``.
    progress : ReportProgress, optional
        Told after each point file read.

    Returns
    -------
    StoredResults
    """
    mpath = os.path.join(directory, "manifest.json")
    manifest = _read_json(mpath, "the manifest written by dobtune run")
    entries = manifest.get("points") if isinstance(manifest, dict) else None
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise InputError(source=mpath, expected="the manifest written by dobtune run (a points list)",
                         found="another JSON document")
    study = _read_study(directory)
    points, missing, unreadable, cache = [], [], [], {}
    for k, entry in enumerate(entries):
        if progress is not None:
            progress("reading point files", k, len(entries))
        path = os.path.join(directory, str(entry.get("file") or f"points/{entry.get('hash')}.json"))
        if path not in cache:
            try:
                cache[path] = _read_json(path, "a point result")
            except InputError as err:
                cache[path] = err
        doc = cache[path]
        why = _point_problem(doc, entry, path)
        if why:
            missing.append(f"{entry.get('label')}: {why}")
            unreadable.append(f"{path}: point '{entry.get('label')}': {why}")
            continue
        doc = dict(doc)
        # the manifest entry says which case, scenario and controller it is (entries that are
        # the same point share one file); the point file says the same for its first entry
        src = entry if "controller" in entry and "case" in entry else doc
        case, over, scen, ctrl = src["case"], src.get("overrides") or {}, src["scenario"], src["controller"]
        doc["_layout"] = {"case": case, "overrides": over, "scenario": scen, "controller": ctrl}
        points.append(doc)
    return StoredResults(directory, manifest, study, points, missing, unreadable)


_POINT_KEYS = ("hash", "status", "mode", "case", "scenario", "controller")


def _point_problem(doc, entry, path):
    """Why a stored point cannot be used for its manifest entry (None: it can)."""
    if isinstance(doc, InputError):
        return "no result file (not run yet)" if not os.path.exists(path) else f"unreadable ({doc.found})"
    if not isinstance(doc, dict) or any(k not in doc for k in _POINT_KEYS):
        return "corrupt (not a point result: " + ("missing " + ", ".join(
            k for k in _POINT_KEYS if k not in doc) if isinstance(doc, dict) else type(doc).__name__) + ")"
    if doc.get("hash") != entry.get("hash"):
        return "result file of another configuration"
    return None


class ReportProgress:
    """A progress line on ``stream`` once the report has taken more than a second, then at
    most one a second: ``report: <stage> k/n, elapsed s``."""

    def __init__(self, stream=None, clock=time.monotonic, after=1.0):
        self.stream, self.clock, self.after = stream or sys.stderr, clock, after
        self.start = clock()
        self.last = None

    def __call__(self, stage, done, total):
        now = self.clock()
        if now - self.start < self.after or (self.last is not None and now - self.last < 1.0):
            return
        self.last = now
        print(f"report: {stage} {done}/{total}, elapsed {now - self.start:.0f} s",
              file=self.stream, flush=True)


# ---------------------------------------------------------------------------------------------
# Rows: one per shown design (a fixed point; a tuned point gives its paper row and its tuned row)
# ---------------------------------------------------------------------------------------------

def _gain_values(gains):
    """The 8 gains as a flat dict; None where the controller does not use a gain."""
    g = gains or {}
    vals = (g.get("c") or [None] * 4) + (g.get("lambda") or [None] * 2) + (g.get("epsilon") or [None] * 2)
    return dict(zip(GAIN_NAMES, vals))


def _margins(metrics, limits):
    """(limit - value)/limit for suspension travel and force; None without metrics."""
    if not metrics or not limits:
        return {"travel_margin": None, "force_margin": None}
    return {"travel_margin": (limits["travel"] - metrics["susp_travel_peak"]) / limits["travel"],
            "force_margin": (limits["force"] - metrics["force_peak"]) / limits["force"]}


def _row(point, source, result, status, metrics, reason, trajectory):
    """One flat table row; ``metrics`` None hides them (refused, failed), ``reason`` says why."""
    lay = point["_layout"]
    limits = (point.get("config") or {}).get("limits")
    diag = result.get("diagnostics") or {}
    row = {"point": point["hash"], "case": lay["case"], **{k: v for k, v in lay["overrides"].items()},
           "scenario": lay["scenario"], "controller": lay["controller"], "type": point["controller_type"],
           "coordinates": result.get("coordinates"), "source": tuned_source(status) if source == "tuned" else source,
           "_role": source, "status": status,
           **_gain_values(result.get("gains")), "theorem": result.get("theorem_conditions"),
           "max_abs_gain": diag.get("max_abs_gain"),
           # tuned rows: {gain: 'lower' | 'upper'} on a bound of the search box ({} none; None n/a)
           "at_bounds": result.get("at_bounds") if source == "tuned" else None}
    row.update({k: None for k in METRIC_NAMES})
    row.update(metrics or {})
    row.update(_margins(metrics, limits))
    row["reason"] = reason
    row["_shown"] = metrics is not None
    row["_metric_keys"] = tuple(metrics or ())
    row["_trajectory"] = trajectory
    return row


def point_rows(point):
    """The table rows of one stored point.

    Parameters
    ----------
    point : dict
        A point document (runner format) with ``_layout``.

    Returns
    -------
    list of dict
        A fixed point: one row (source ``fixed``). A tuned point: the published gains evaluated
        beside it (source ``paper``), then the tuned design (source ``tuned``).
    """
    res = point.get("result") or {}
    if point.get("mode") == "error" or not res:
        return [_row(point, "error", {}, "error", None, point.get("error") or "the point failed", None)]
    if point["mode"] not in ("tuned", "robust"):
        ok = point["status"] == "simulated"
        return [_row(point, "fixed", res, point["status"], res.get("metrics") if ok else None,
                     None if ok else res.get("reason"), point.get("trajectory") if ok else None)]
    rows = []
    paper = point.get("paper")
    if paper:
        ok = bool(paper.get("realizable"))
        rows.append(_row(point, "paper", paper, "simulated" if ok else "refused",
                         paper.get("metrics") if ok else None, None if ok else paper.get("reason"),
                         paper.get("trajectory") if ok else None))
    status = point["status"]
    shown = status in SHOWN_TUNED and res.get("metrics") is not None
    rows.append(_row(point, "tuned", res, status, res.get("metrics") if shown else None,
                     None if status == "optimal" else res.get("message"),
                     point.get("trajectory") if shown else None))
    return rows


def all_rows(results):
    """Rows of every stored point, in manifest order."""
    return [r for p in results.points for r in point_rows(p)]


def comparison_rows(rows):
    """Pairs (paper, tuned) for every tuned point, with the tuned acc_rms change against paper."""
    out = []
    for paper, tuned in zip(rows, rows[1:]):
        if paper["_role"] == "paper" and tuned["_role"] == "tuned" and paper["point"] == tuned["point"]:
            a, b = paper["acc_rms"], tuned["acc_rms"]
            change = 100.0 * (b - a) / a if (paper["_shown"] and tuned["_shown"] and a) else None
            out += [dict(paper, acc_change=None), dict(tuned, acc_change=change)]
    return out


# ---------------------------------------------------------------------------------------------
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
        values = [p["_layout"]["overrides"].get(k) for p in results.points]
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
           "comparison": "Tuned gains beside the published ones (same controller, same car, road and limits)"}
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


def robust_rows(results):
    """Rows of the robust table: every robust point on every scenario, then mean and worst."""
    rows = []
    for p in results.points:
        evs = p.get("scenario_evaluations")
        if not evs:
            continue
        res = p.get("result") or {}
        names = [s["name"] for s in res.get("scenarios") or []]
        n_all = len(p.get("scenario_evaluations") or [])
        tuned_over = (f"all {n_all} scenarios" if names and len(names) == n_all > 1
                      else "+".join(names) or "-")
        base = {"case": p.get("case"), "controller": p.get("controller"), "aggregate": res.get("aggregate"),
                "tuned_over": tuned_over, "point": p.get("hash"), "design_status": p.get("status")}
        base.update(_gain_values(res.get("gains") or {}))
        vals = []
        for e in evs:
            m = e.get("metrics")
            ok = p.get("status") in ("optimal", "unconverged")  # verified designs
            shown = m is not None and ok
            row = dict(base, scenario=e["name"], status=e["status"] if ok else p.get("status"),
                       reason=e.get("reason"), _shown=shown, objective=e.get("objective"), **(m or {}))
            rows.append(row)
            vals.append(e["objective"] if shown and e.get("objective") is not None else float("nan"))
        finite = [v for v in vals if v == v]
        for label, agg in (("mean", np.mean), ("worst", np.max)):
            shown = len(finite) == len(vals) and bool(vals)
            rows.append(dict(base, scenario=label, status="summary" if shown else "incomplete",
                             reason=None, _shown=shown, **({"objective": float(agg(finite))} if shown else {})))
    return rows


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


def _robust_figure(results, rows, folder):
    """Bar chart: the objective metric of every robust design on every scenario."""
    obj = results.study.get("objective") or {}
    term = "acc_wk_rms" if obj.get("acc_wk_rms") else "acc_rms"
    scen = [r["scenario"] for r in rows if r["scenario"] not in ("mean", "worst")]
    scen = list(dict.fromkeys(scen))
    series = {}
    for r in rows:
        if r["scenario"] in ("mean", "worst"):
            continue
        key = f"{r['controller']} ({r['aggregate']} over {r['tuned_over']})"
        series.setdefault(key, {})[r["scenario"]] = r.get(term) if r["_shown"] else float("nan")
    passive = {}
    for p in results.points:
        if p.get("controller_type") == "passive" and (p.get("result") or {}).get("metrics"):
            passive[p.get("scenario")] = p["result"]["metrics"].get(term)
    ylabel = ("Wk-weighted body acceleration RMS [m/s$^2$]" if term == "acc_wk_rms"
              else "body acceleration RMS [m/s$^2$]")
    from dobtune.report.plots import plot_bars

    return plot_bars(scen, series, ylabel, folder, "robust_scenarios",
                     title="Every design on every scenario", note=results.provenance_text(),
                     reference=passive or None)


# ---------------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------------

def _trace(doc):
    """A stored trajectory as an object the plotting functions accept."""
    return SimpleNamespace(time=np.asarray(doc["time"], float), road=np.asarray(doc["road"], float),
                           signals={k: np.asarray(v, float) for k, v in doc["signals"].items()})


def _same_design(a, b):
    keys = ("type", "coordinates") + GAIN_NAMES
    return all(a.get(k) == b.get(k) for k in keys)


def case_runs(rows, controllers):
    """Drawable runs of one (case, scenario) and the designs left out.

    Parameters
    ----------
    rows : list of dict
        Rows of the case (from :func:`point_rows`).
    controllers : list of str
        Controller names in study order (their index fixes the line style).

    Returns
    -------
    runs : list of (label, trajectory, style index, controller type)
    left_out : list of str
    """
    runs, left_out = [], []
    fixed = [r for r in rows if r["_role"] == "fixed" and r["_trajectory"]]
    extra = len(controllers)
    for r in rows:
        idx = controllers.index(r["controller"]) if r["controller"] in controllers else extra
        if r["_role"] == "paper":
            label = f"{r['type']}, paper gains ({r['coordinates']})"
            if any(_same_design(r, f) for f in fixed):
                continue  # already drawn as a fixed point of the study
            idx = extra = extra + 1
        elif r["_role"] == "tuned":
            label = f"{r['controller']} ({'tuned' if r['status'] == 'optimal' else r['status']})"
        else:
            label = r["controller"]
        if r["_trajectory"]:
            runs.append((label, _trace(r["_trajectory"]), idx, r["type"]))
        else:
            left_out.append(f"{label}: {r['status']}")
    return runs, left_out


def _groups(rows):
    """Rows grouped by (case, scenario), in order."""
    out = {}
    for r in rows:
        out.setdefault((r["case"], r["scenario"]), []).append(r)
    return out


def _case_title(kind, case, scenario, overrides):
    what = {"responses": "Responses", "force": "Actuator force", "disturbance": "Disturbance estimates"}[kind]
    over = ", ".join(f"{k} = {v}" for k, v in overrides.items())
    return f"{what}: scenario {scenario}" + (f", case {case} ({over})" if over else "")


def write_time_figures(results, rows, folder, kinds):
    """responses / force / disturbance figures for every (case, scenario) with drawable runs."""
    from dobtune.report import plots

    ctrl = [c["name"] for c in results.study.get("controllers") or []]
    overrides = {p["_layout"]["case"]: p["_layout"]["overrides"] for p in results.points}
    paths = []
    for (case, scen), group in _groups(rows).items():
        runs, left_out = case_runs(group, ctrl)
        note = results.provenance_text() + "; stored trajectories"
        if left_out:
            note += "\nnot drawn (no trajectory): " + "; ".join(left_out)
        stem = f"case{case}_{re.sub(r'[^A-Za-z0-9_.-]+', '-', scen)}"
        plain = [(lab, tr, k) for lab, tr, k, _ in runs]
        obs = [(lab, tr, k) for lab, tr, k, t in runs if t == "dobc"]
        for kind, func, data in (("responses", plots.plot_responses, plain),
                                 ("force", plots.plot_force, plain),
                                 ("disturbance", plots.plot_estimates, obs)):
            if kind in kinds and data:
                title = _case_title(kind, case, scen, overrides.get(case, {}))
                paths += func(data, folder, stem=f"{kind}_{stem}", title=title, note=note)
    return paths


def _axis_label(key):
    return key + (f" [{KEY_UNITS[key]}]" if key in KEY_UNITS else "")


def _hashable(v):
    return json.dumps(v) if isinstance(v, (list, dict)) else v


def _xvalues(values):
    """x coordinate of each swept value: numbers as they are, anything else a category index.

    Returns
    -------
    xmap : dict
        :func:`_hashable` value -> x.
    categories : list of str or None
        Tick labels when the values are categories.
    """
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return {v: v for v in values}, None
    cats = list(dict.fromkeys(str(_hashable(v)) for v in values))
    return {_hashable(v): cats.index(str(_hashable(v))) for v in values}, cats


def sweep_lines(rows, keys, controllers):
    """Series for the sweep figure: one per controller (and value of the other swept keys).

    Parameters
    ----------
    rows : list of dict
        Rows of one scenario; only fixed and tuned rows are drawn.
    keys : list of str
        Swept keys; the first is the x axis.
    controllers : list of str

    Returns
    -------
    lines : list of dict
        For :func:`dobtune.report.plots.plot_sweep`.
    categories : list of str or None
    """
    from dobtune.report.plots import line_style

    rows = [r for r in rows if r["_role"] in ("fixed", "tuned")]
    xmap, cats = _xvalues([r.get(keys[0]) for r in rows])
    groups = []
    series = {}
    for r in rows:
        rest = tuple((k, _hashable(r.get(k))) for k in keys[1:])
        if rest not in groups:
            groups.append(rest)
        series.setdefault((r["controller"], rest), []).append(r)
    lines = []
    for (name, rest), members in series.items():
        members.sort(key=lambda r: xmap[_hashable(r.get(keys[0]))])
        ci = controllers.index(name) if name in controllers else len(controllers)
        label = name + ("".join(f", {k} = {v}" for k, v in rest))
        y = {k: [r[k] if r["_shown"] else math.nan for r in members]
             for k in ("acc_rms", "travel_margin", "force_margin")}
        lines.append({"label": label, "x": [xmap[_hashable(r.get(keys[0]))] for r in members], "y": y,
                      "style": line_style(ci, groups.index(rest) if len(groups) > 1 else ci),
                      "flag": [r["status"] == "infeasible" for r in members]})
    return lines, cats


def write_sweep_figures(results, rows, folder):
    """Objective and margins against the swept keys, one figure per scenario (sweeps only)."""
    from dobtune.report import plots

    keys = results.sweep_keys
    if not keys or len({r["case"] for r in rows}) < 2:
        return []
    ctrl = [c["name"] for c in results.study.get("controllers") or []]
    panels = [("acc_rms", "body acceleration RMS [m/s$^2$]", None),
              ("travel_margin", "travel margin (limit - peak)/limit", 0.0),
              ("force_margin", "force margin (limit - peak)/limit", 0.0)]
    paths = []
    for scen in dict.fromkeys(r["scenario"] for r in rows):
        lines, cats = sweep_lines([r for r in rows if r["scenario"] == scen], keys, ctrl)
        if not lines:
            continue
        paths += plots.plot_sweep(lines, panels, _axis_label(keys[0]), folder, stem=f"sweep_{scen}",
                                  title=f"Objective and constraint margins over the sweep: scenario {scen}",
                                  note=results.provenance_text(), categories=cats)
    return paths


def write_pareto_figures(results, rows, folder):
    """acc_rms against peak suspension travel of the tuned designs (sweeps over limits only)."""
    from dobtune.report import plots

    keys = results.sweep_keys
    if not keys or not set(keys) <= set(PARETO_KEYS):
        return []
    ctrl = [c["name"] for c in results.study.get("controllers") or []]
    paths = []
    for scen in dict.fromkeys(r["scenario"] for r in rows):
        tuned = [r for r in rows if r["scenario"] == scen and r["_role"] == "tuned"
                 and r["status"] == "optimal" and r["_shown"]]
        series = []
        for name in dict.fromkeys(r["controller"] for r in tuned):
            mine = [r for r in tuned if r["controller"] == name]
            series.append({"label": name, "x": [r["susp_travel_peak"] for r in mine],
                           "y": [r["acc_rms"] for r in mine],
                           "color": ctrl.index(name) if name in ctrl else len(ctrl)})
        if series:
            note = results.provenance_text() + f"; tuned designs within their limits over {', '.join(keys)}"
            paths += plots.plot_pareto(series, folder, stem=f"pareto_{scen}",
                                       title=f"Objective against suspension travel: scenario {scen}",
                                       note=note)
    return paths


def write_figures(results, folder, kinds):
    """Every figure of ``kinds`` that makes sense for the study; returns the paths."""
    rows = all_rows(results)
    paths = write_time_figures(results, rows, folder, kinds)
    if "sweep" in kinds:
        paths += write_sweep_figures(results, rows, folder)
    if "pareto" in kinds:
        paths += write_pareto_figures(results, rows, folder)
    return paths


# ---------------------------------------------------------------------------------------------
# README and entry point
# ---------------------------------------------------------------------------------------------

_DESCRIBE = [("gains_", "gains, source, status, theorem conditions and max |gain| of every design"),
             ("metrics_", "the eight metrics and the travel/force margins of every design"),
             ("comparison_", "each tuned design beside the published gains of the same controller"),
             ("responses_", "body acceleration, body, suspension and wheel travel (paper Fig. 2)"),
             ("disturbance_", "road disturbance and observer estimates (paper Fig. 3)"),
             ("force_", "actuator force (paper Fig. 4)"),
             ("sweep_", "objective and constraint margins against the swept keys"),
             ("pareto_", "acc_rms against peak suspension travel, non-dominated designs marked")]


def _describe(name):
    return next((d for prefix, d in _DESCRIBE if name.startswith(prefix)), "").replace("|", "\\|")


def _file_lines(paths):
    """README table rows: one per file stem, its formats as links."""
    stems = {}
    for p in paths:
        stem, ext = os.path.splitext(os.path.basename(p))
        stems.setdefault(stem, []).append(ext[1:])
    return [f"| {stem} | " + " ".join(f"[{e}]({stem}.{e})" for e in exts) + f" | {_describe(stem + '_')} |"
            for stem, exts in stems.items()]


def write_readme(results, folder, paths, skipped):
    """A short README.md listing the report's files."""
    counts = {}
    for p in results.points:
        counts[p["status"]] = counts.get(p["status"], 0) + 1
    lines = [f"# Report: {results.provenance['study']}", "",
             f"From {results.provenance_text()}, git commit {results.provenance['git_commit']}; "
             f"run {results.provenance['run_status']}, finished {results.provenance['run_finished']}.",
             f"Read from {len(results.points)} stored points ("
             + ", ".join(f"{n} {s}" for s, n in counts.items()) + "); nothing was re-simulated.", ""]
    if results.missing:
        lines += ["Not in this report (no stored result):", ""] + [f"- {m}" for m in results.missing] + [""]
    lines += ["CSV files start with '#' provenance lines (pandas: `read_csv(path, comment='#')`).",
              "LaTeX tables need `\\usepackage{booktabs}` and `\\usepackage{graphicx}`.", "",
              "| file | formats | contents |", "| --- | --- | --- |"]
    lines += _file_lines(paths)
    if skipped:
        lines += ["", "Skipped: " + "; ".join(skipped) + "."]
    path = os.path.join(folder, "README.md")
    atomic_write(path, "\n".join(lines) + "\n")
    return path


def _remove_stale(folder, keep):
    """Delete report files of an earlier report that this one did not write."""
    keep = {os.path.abspath(p) for p in keep}
    for name in os.listdir(folder):
        path = os.path.abspath(os.path.join(folder, name))
        if _STALE.match(name) and path not in keep and os.path.isfile(path):
            os.unlink(path)


def _skipped(results, tables, figures, paths):
    names = {os.path.basename(p).split("_")[0].split(".")[0] for p in paths}
    out = []
    if tables and "comparison" not in names:
        out.append("comparison table (the study tunes nothing)")
    for kind, why in (("sweep", "the study has no sweep"),
                      ("pareto", "the study does not sweep only limits.travel / limits.force, "
                                 "or no tuned design met its limits"),
                      ("disturbance", "no observer-based design was drawable")):
        if kind in figures and kind not in names:
            out.append(f"{kind} figure ({why})")
    return out


def _listed(outputs, key, default):
    value = outputs.get(key)
    return list(default) if value is None else list(value)


def write_report(directory, progress=None, results=None):
    """Write the tables, figures and README of a study's stored results.

    Reads only ``manifest.json``, ``study.resolved.yaml`` and ``points/*.json``; nothing is
    simulated or tuned. Missing or unreadable point files are left out and listed in the
    README (``results.unreadable`` names their files).

    Parameters
    ----------
    directory : str
        ``<results root>/<study>``.
    progress : ReportProgress, optional
        Told before each stage (reading, tables, figures).
    results : StoredResults, optional
        Already read by :func:`load_results` (else read here).

    Returns
    -------
    list of str
        The written paths (README.md last).
    """
    progress = progress or (lambda stage, done, total: None)
    results = results if results is not None else load_results(directory, progress)
    folder = os.path.join(directory, REPORT_DIR)
    os.makedirs(folder, exist_ok=True)
    outputs = results.study.get("outputs") or {}
    tables = [t for t in _listed(outputs, "tables", TABLE_FORMATS) if t in TABLE_FORMATS]
    figures = [f for f in _listed(outputs, "figures", FIGURES) if f in FIGURES]
    progress("writing tables", 0, 2)
    paths = write_tables(results, folder, tables) if results.points else []
    progress("writing figures", 1, 2)
    paths += write_figures(results, folder, figures) if results.points else []
    progress("writing figures", 2, 2)
    _remove_stale(folder, paths)
    return paths + [write_readme(results, folder, paths, _skipped(results, tables, figures, paths))]
