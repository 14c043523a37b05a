"""Tables of the report: columns and cell formatting, the study's choice of columns, designs
and digits (:class:`TableSettings`), and the CSV, Markdown, LaTeX and JSON writers (gains,
metrics, comparison and the robust tables). Every format of a table holds the same rows and
columns; the LaTeX layout (split or transposed to fit) is :mod:`dobtune.report.latex`."""
from __future__ import annotations

import csv
import io
import json
import os
import re
from dataclasses import dataclass, field, replace

from dobtune.errors import InputError, did_you_mean
from dobtune.report import latex as _latex
from dobtune.report.columns import (Column, make_column, csv_cell, display_cell, json_cell, fmt_number,  # noqa: F401
                                    gain_columns, gain_names, gain_unit, key_columns, key_unit, latex_escape,
                                    latex_header, latex_number, latex_unit, margin_names, math_symbol,
                                    metric_columns, short_reason, table_columns, words)
from dobtune.report.rows import all_rows, comparison_rows, robust_rows
from dobtune.report.shape import (abbreviated, decision_columns, decision_rows, drop_empty, drop_swept_limits, fold_repeats,
                                  terminal_text, window_sentence, with_windows)
from dobtune.sim.metrics import METRIC_UNITS
from dobtune._files import atomic_write
from dobtune.study.nodes import REPORT_TABLES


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
        (auto | split | transpose) and the font size (normalsize | small | footnotesize, or
        auto: normalsize, the decision table as :data:`COMPACT_STYLES` allow).
    """

    columns: dict = field(default_factory=dict)
    digits: int = 4
    designs: tuple | None = None
    width: str = "auto"
    layout: str = "auto"
    font: str = "auto"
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
                   font=latex.get("font") or "auto")

    def override(self, columns=None, digits=None, designs=None, source="--columns"):
        """These settings with the command line's choices (None: unchanged); ``source`` names
        the option of ``columns``."""
        cols = dict(self.columns, **(columns or {}))
        sources = dict(self.sources, **{k: (source, None) for k in columns or {}})
        return replace(self, columns=cols, sources=sources, digits=self.digits if digits is None else digits,
                       designs=self.designs if designs is None else tuple(designs))


def _select(name, columns, rows, settings, decision=()):
    """The columns and rows of table ``name`` that ``settings`` shows. An unknown column name is
    an :class:`~dobtune.errors.InputError` naming its source (file and key, or option) and the
    table's columns. The presets: ``["all"]`` every column, ``["decision"]`` those of
    ``decision`` (:func:`~dobtune.report.shape.decision_columns`) the table has."""
    if settings.designs is not None:
        rows = [r for r in rows if r.get("controller") in settings.designs]
    wanted = settings.columns.get(name)
    if not wanted or wanted == ["all"]:
        return columns, rows
    by_key = {c.key: c for c in columns}
    if wanted == ["decision"]:  # the preset: the decision columns this table has, in its order
        keys = {f.key for c in decision for f in c.flat()}
        return [c for c in columns if c.key in keys] or columns, rows
    for k in wanted:
        if k not in by_key:
            source, key = settings.sources.get(name, ("report.tables", f"columns.{name}"))
            raise InputError(f"unknown column '{k}' of the {name} table" + did_you_mean(k, by_key),
                             source=source, key=key,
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

_TITLES = {"decision": "Every design: status, objective, ratio to the passive car, limited quantities and margins",
           "robust": "Robust against nominal tuning: every design on every scenario",
           "gains": "Gains and realizability of every design",
           "metrics": "Metrics and constraint margins of every design",
           "comparison": "Tuned gains beside the published ones (same controller, same car, road and limits)",
           "bound": "Every tuned design beside the physical limit under the same limits",
           "stationary": "Every design on the study's random roads: exact stationary RMS values",
           "front": "The comfort / road-holding front: each tuned point beside the causal limit at its tire-load limit"}

_EXPLAIN = {
    "decision": "vs passive = the objective relative to the passive car's on the same case and road "
                "(below 1: better); margin = the fraction of the limit left (negative: exceeded). "
                "Refused or failed designs show no metrics; the other tables hold every column.",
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
    "front": "Each tuned point of the tire-load RMS sweep on its stationary road (docs/causal.md): the achieved "
             "stationary tire-load, objective (Wk-weighted or plain body acceleration) and travel RMS "
             "(car: the ideal loop, or through an implementation the design car's; worst = the worst over "
             "the implementation's cars, which the limits hold on); within limits = the tire-load and travel RMS limits met; "
             "causal limit = the least objective RMS any causal full-state controller reaches on the white "
             "road within the tire-load limit and the passive car's travel; full-preview floor = the least "
             "band RMS of any controller; ratios = objective RMS over each.",
}

#: the sentence the tables with requirement columns add (limits.tire_load_rms, tire_contact, ...)
_REQUIREMENTS_EXPLAINED = ("Requirements (each design judged under the study's limits): <name> = the "
                           "achieved value, <name>_limit = its limit, <name>_margin = the fraction of the "
                           "limit left (negative: not met); tire_load_min = the least dynamic change of the "
                           "contact force, -max(Kt*(xw - r)), tire_load_min_limit = -(Mb+Mus)*g (tire contact).")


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
    body = [[display_cell(r, c, "markdown", notes, digits) for c in columns] for r in rows]
    head = [c.heading() for c in columns]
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
        text = _EXPLAIN[self.name]
        if self.name in ("metrics", "comparison") and any(c.key.endswith("_limit") for c in self.columns):
            text = f"{text} {_REQUIREMENTS_EXPLAINED}"
        if any(c.window for c in self.columns):
            text = f"{text} {window_sentence(self.results, self.rows)}"
        return text


def write_markdown(path, table):
    """Write a Markdown table with a heading and a provenance line."""
    text = (f"## {table.title}\n\n"
            f"<!-- from {table.results.provenance_text()} -->\n"
            f"Study {table.results.provenance['study']}, {len(table.results.points)} stored points. "
            f"{table.explanation}\n\n"
            + markdown_table(table.columns, table.rows, table.settings.digits) + "\n")
    atomic_write(path, text)
    return path


#: the LaTeX styles of a table that should keep every column in each part (the decision
#: table: a long one is split by rows, never by columns), tried in order: (font, abbreviated
#: heads, \tabcolsep pt); a study's ``report.tables.latex.font`` keeps only its own size
COMPACT_STYLES = (("normalsize", False, 4.0), ("small", False, 4.0), ("footnotesize", False, 4.0),
                  ("normalsize", True, 4.0), ("small", True, 4.0), ("footnotesize", True, 4.0),
                  ("footnotesize", True, 3.0))


def latex_table(columns, rows, caption, label, settings=TableSettings(), labels=None, title="Table",
                height=_latex.ROWS_HEIGHT, compact=False):
    """Booktabs tables (one float each) holding ``rows``, fitted to the settings' width by
    splitting or transposing (never shrunk), with the reasons as table notes.

    Needs ``\\usepackage{booktabs}`` only.

    Parameters
    ----------
    labels : list of int, optional
        The columns that name a design (repeated in every part); default :func:`label_columns`.
    height : float
        pt of rows one float holds (:data:`dobtune.report.latex.PAGE_ROWS_HEIGHT`: a page).
    compact : bool
        Keep every column in each part where a style of :data:`COMPACT_STYLES` allows (the
        first that does; abbreviated heads get a legend in the caption, the metrics of a design
        without any show '--' beside its status); else the layout at the settings' font.

    Returns
    -------
    str
    """
    labels = label_columns(columns, rows) if labels is None else labels
    for font, short, sep in COMPACT_STYLES if compact else ():
        if settings.font not in ("auto", font):
            continue
        cols, legend = abbreviated(columns) if short else (columns, "")
        parts, env, notes, keys = _laid_out(cols, rows, settings, labels, height, font, sep, hide=True)
        limit = _latex.WIDTHS["column" if env == "table" else "page"]
        if all(not p.transposed and len(p.head) == len(cols) and p.width <= limit for p in parts):
            heads = [legend] if legend else []
            heads += ["-- = no metrics (see the status)"] if any(not r["_shown"] for r in rows) else []
            if heads:
                caption += " Heads: " + "; ".join(heads) + "."
            return _latex.render(parts, env, caption, label, notes, font, latex_escape(title), keys, sep)
    font = "normalsize" if settings.font == "auto" else settings.font
    parts, env, notes, keys = _laid_out(columns, rows, settings, labels, height, font, _latex.TABCOLSEP)
    return _latex.render(parts, env, caption, label, notes, font, latex_escape(title), keys)


def _laid_out(columns, rows, settings, labels, height, font, sep, hide=False):
    """(parts, environment, notes {escaped text: number}, legend of keyed cells) of the table
    at ``font`` and \\tabcolsep ``sep`` (``hide``: a hidden metric is '--', not the status)."""
    notes, body, tall, keys = {}, [], [], [c.key for c in columns]
    for r in rows:  # the status cell carries a row's note
        cells = [display_cell(r, c, "latex", notes, settings.digits) for c in columns]
        body.append(["--" if hide and c.metric and not r["_shown"] else x for x, c in zip(cells, columns)])
        tall.append([latex_escape(short_reason(r["reason"]))] if r.get("reason") and "status" in keys else [])
    legend = _key_cells(columns, body)
    head = [_latex.stack(*_latex.wrap_to(c.latex_lines(), max([_latex.text_width(b[j], font) for b in body]
                                                             + [_HEAD_MIN_PT]), font))
            for j, c in enumerate(columns)]
    grid = _latex.Grid(head, body, [c.numeric for c in columns], labels, notes=tall,
                       notes_col=next((j for j, c in enumerate(columns) if c.key == "status"), None),
                       foot=[f"{k}: {t}" for k, t in legend], height=height, sep=sep)
    parts, env = _latex.choose_layout(grid, [c.latex_cell(stacked=False) for c in columns],
                                      settings.width, settings.layout, font)
    return parts, env, {latex_escape(t): k for t, k in notes.items()}, legend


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
    """Write LaTeX booktabs tables; provenance in comments, the caption free of it."""
    results, name = table.results, table.name
    cut = any(r.get("reason") and short_reason(r["reason"]) != r["reason"] for r in table.rows)
    # provenance (hash, versions, commit) in the comments above, never in the caption a paper prints
    caption = (f"{latex_escape(table.title)}. {latex_escape(table.explanation)}"
               + (" Notes: the first clause of each reason (the table's other formats hold it whole)." if cut else ""))
    head = [f"% {table.title}", f"% {results.provenance_text()}",
            f"% git commit {results.provenance['git_commit']}; written by dobtune report from stored results",
            "% needs \\usepackage{booktabs}; wide tables are split or transposed, never shrunk"]
    labels = label_columns(table.columns, table.rows, results.sweep_keys)
    height = _latex.ROWS_HEIGHT
    if name == "decision":  # the paper's table: a float may take a page of its own
        height = _latex.PAGE_ROWS_HEIGHT
    atomic_write(path, "\n".join(head) + "\n" + latex_table(table.columns, table.rows, caption,
                                                             _latex_label(results, name), table.settings,
                                                             labels, table.title, height,
                                                             compact=name == "decision") + "\n")
    return path


def _provenance(table, fmt_columns):
    """Title, provenance, columns and units of a table (the JSON table and the CSV sidecar)."""
    return {"table": table.name, "title": table.title, **table.results.provenance,
            "columns": fmt_columns, "units": {c.key: c.unit for c in _flat(table.columns) if c.unit},
            **({"rms_window": w} if (w := next((c.window for c in table.columns if c.window), None)) else {})}


def _flat(columns):
    """The columns of CSV and JSON: a paired margin (:attr:`Column.pair`) a column of its own."""
    return [f for c in columns for f in c.flat()]


def write_csv(path, table):
    """Write plain CSV (csv module; a header line, full-precision numbers, reasons) and its
    provenance beside it in ``NAME.csv.json`` (the CSV has nothing but the table); returns
    both paths."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    columns = _flat(table.columns)
    header = [c.title for c in columns] + ["reason", "point"]
    w.writerow(header)
    for r in table.rows:
        cells = ["" if (c.metric and not r["_shown"]) else csv_cell(r.get(c.key)) for c in columns]
        w.writerow(cells + [r.get("reason") or "", r["point"]])
    atomic_write(path, buf.getvalue())
    side = dict(_provenance(table, [c.key for c in columns] + ["reason", "point"]),
                file=os.path.basename(path), header=header, rows=len(table.rows))
    atomic_write(path + ".json", json.dumps(side, indent=1, allow_nan=False) + "\n")
    return [path, path + ".json"]


def write_json(path, table):
    """Write JSON: provenance, columns and units, and ``rows`` (full precision, null = not shown)."""
    out_rows = []
    for r in table.rows:
        obj = {c.key: (None if (c.metric and not r["_shown"]) else json_cell(r.get(c.key)))
               for c in _flat(table.columns)}
        obj["reason"] = r.get("reason")
        obj["point"] = r["point"]
        out_rows.append(obj)
    doc = dict(_provenance(table, [c.key for c in _flat(table.columns)] + ["reason", "point"]), rows=out_rows)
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
    cols = swept + [make_column("controller"), make_column("aggregate"), make_column("tuned_over", title="tuned over"),
                    make_column("scenario"), make_column("status")]
    cols += gain_columns(rows)
    cols += [make_column("objective", numeric=True, metric=True)]
    cols += [make_column(k, METRIC_UNITS.get(k), numeric=True, metric=True) for k in metrics]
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
    case_keys = ["case", *results.sweep_keys] if results.sweep_keys else []
    fold = (lambda rs: fold_repeats(rs, case_keys)) if case_keys else (lambda rs: rs)
    drows = decision_rows(results, fold(rows))
    decision = decision_columns(results, drows)
    cands = [("decision", decision, drows),
             ("robust", robust_columns(results, rrows) if rrows else [], rrows),
             ("gains", None, fold(rows)), ("metrics", None, fold(rows)),
             ("comparison", None, fold(comparison_rows(rows)))]
    out = []
    for name, cols, trows in cands:
        if cols is None:
            cols = table_columns(results, name, trows)
        chosen = settings.columns.get(name) not in (None, ["all"], ["decision"])
        cols, trows = _select(name, cols, trows, settings, decision)
        if not chosen:  # the columns a user names are shown; otherwise only those with a value
            cols = drop_swept_limits(drop_empty(cols, trows), results.sweep_keys)
        if trows:
            out.append(Table(name, with_windows(cols, results, trows), trows, results, settings))
    return out


def decision_text(results, settings=None, wide=False):
    """The decision table of ``results`` as plain text for a terminal: at most 100 characters
    wide unless ``wide`` (the report's decision.md, .csv, .tex hold all of it); '' without rows."""
    table = next((t for t in report_tables(results, settings) if t.name == "decision"), None)
    if table is None:
        return ""
    return terminal_text(table.columns, table.rows, table.settings.digits, wide=wide)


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
