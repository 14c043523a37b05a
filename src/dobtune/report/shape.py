"""Tables shaped for a paper: the decision columns (status, the objective, the limited
quantities with their margins, the ratio to the passive car), only the columns that hold a
value, refused designs that repeat in every sweep case shown once, the RMS window [0, T] in
the headers, and the plain text of a table fitted to a terminal's width."""
from __future__ import annotations

import json
import textwrap
from dataclasses import replace

from dobtune.report.columns import make_column, display_cell, key_columns, margin_names
from dobtune.sim.metrics import METRIC_UNITS
from dobtune.sim.judging import requirement_unit

#: column presets of ``--columns`` / ``report.tables.columns``: the decision columns or every one
PRESETS = ("decision", "all")
#: columns kept even when no row has a value (they name the design or say why it has none)
_ALWAYS = ("controller", "status")
#: width of a terminal table unless --wide
TERMINAL_WIDTH = 100


def objective_terms(results):
    """The metric names of the study's objective with a positive weight (acc_rms by default)."""
    obj = (results.study or {}).get("objective") or {"acc_rms": 1.0}
    return [t for t, w in obj.items() if w]


def rms_windows(results):
    """{scenario name: its horizon T, s} of the study (each RMS is over [0, T])."""
    return {sc.get("name"): sc.get("t_end") for sc in (results.study or {}).get("scenarios") or []
            if isinstance(sc, dict) and sc.get("t_end") is not None}


def window_text(results, rows):
    """``[0, 3 s]`` when every row's scenario has the same horizon T, else ``[0, T]``."""
    windows = rms_windows(results)
    ts = {windows.get(r.get("scenario")) for r in rows} - {None}
    return f"[0, {next(iter(ts)):g} s]" if len(ts) == 1 else "[0, T]"


def window_sentence(results, rows):
    """The caption's sentence on the RMS window: one T, or T per scenario."""
    windows = rms_windows(results)
    used = {r.get("scenario") for r in rows}
    ts = {s: t for s, t in windows.items() if s in used}
    if len(set(ts.values())) <= 1:
        return f"Every RMS value is over [0, T], T = {next(iter(ts.values())):g} s." if ts else ""
    return "Every RMS value is over [0, T] of its scenario: " + ", ".join(f"{s} T = {t:g} s" for s, t in ts.items()) + "."


def with_windows(columns, results, rows):
    """``columns`` with the RMS window in the header of each RMS column."""
    text = window_text(results, rows)
    return [replace(c, window=text) if c.key.endswith("_rms") and c.metric else c for c in columns]


def drop_empty(columns, rows):
    """The columns for which some row has a value (a skyhook row's c_sky; no empty c1..eps2
    columns where only baselines are shown), keeping those that name a design or its status."""
    return [c for c in columns if c.key in _ALWAYS
            or any(r.get(f.key) is not None for f in c.flat() for r in rows)]


def drop_swept_limits(columns, sweep_keys):
    """Without a requirement's ``X_limit`` column where ``limits.X`` is swept: the swept key's
    column holds the same limit per case (and the two had one header in LaTeX)."""
    swept = {k.split(".", 1)[1] + "_limit" for k in sweep_keys if k.startswith("limits.")}
    return [c for c in columns if c.key not in swept]


def fold_repeats(rows, case_keys):
    """Rows without metrics (refused, failed) that repeat in several sweep cases with the same
    design, status and reason (the published gains beside every case's tuning): shown once,
    their case cells 'all', and their reason saying so. Returns the new list of rows."""
    def signature(r):
        return json.dumps({k: v for k, v in r.cells.items() if k not in (*case_keys, "point")},
                          default=str, sort_keys=True)

    groups = {}
    for r in rows:
        if not r.shown and r.get("reason"):
            groups.setdefault(signature(r), []).append(r)
    out, done = [], set()
    for r in rows:
        sig = signature(r) if not r.shown and r.get("reason") else None
        same = groups.get(sig) or []
        if len(same) < 2:
            out.append(r)
        elif sig not in done:
            done.add(sig)
            folded = r.with_cells(reason=f"{r['reason']} (the same in all {len(same)} cases: shown once)",
                                  **{k: "all" for k in case_keys if k in r.cells})
            out.append(folded)
    return out


def with_vs_passive(rows, terms):
    """``rows`` with ``vs_passive``: the objective (the mean of its terms, each over the passive
    car's) relative to the passive car's on the same case and scenario (None: no passive row)."""
    passive = {(r.get("case"), r.get("scenario")): r for r in rows
               if r.get("type") == "passive" and r.role == "fixed" and r.shown}
    out = []
    for r in rows:
        p = passive.get((r.get("case"), r.get("scenario")))
        ratio = None
        if p is not None and r.shown and all(p.get(t) and r.get(t) is not None for t in terms):
            ratio = sum(r[t] / p[t] for t in terms) / len(terms)
        out.append(r.with_cells(vs_passive=ratio))
    return out


def decision_columns(results, rows):
    """The decision columns: what names a design (swept keys, scenario, controller), its
    status, the objective's metrics, the ratio to passive, then the margin of each limit
    (suspension travel, force, every imposed requirement: the fraction of the limit left)."""
    keys = {c.key: c for c in key_columns(results)}
    out = [keys[k] for k in results.sweep_keys if k in keys]
    out += [keys[k] for k in ("scenario", "controller", "status")]
    terms = objective_terms(results)
    out += [make_column(k, METRIC_UNITS.get(k) or requirement_unit(k), numeric=True, metric=True) for k in terms]
    out.append(make_column("vs_passive", numeric=True, metric=True, title="vs passive", latex="vs\npassive"))
    # each limit by its margin, in percent (the values themselves are in the metrics table): what
    # decides is how far each design is from each limit, and margins alone keep the table to a page
    out += [replace(make_column(m, numeric=True, metric=True), percent=True) for m in margin_names(rows)]
    return out


def decision_rows(results, rows):
    """The rows of the decision table: the designs to choose from (fixed and tuned; the
    published or default gains beside a tuning are in the comparison table), with
    ``vs_passive``."""
    return [r for r in with_vs_passive(rows, objective_terms(results)) if r.role != "paper"]


#: short names of limited quantities for abbreviated LaTeX heads, and what each stands for
_SHORT_NAMES = {"travel": ("travel", "suspension travel"), "force": ("force", "actuator force"),
                "tire_load_min": ("contact", "least contact-force change"),
                "decay_rate": ("decay", "decay rate"), "tire_load_rms": ("TL RMS", "tire-load RMS"),
                "end_state": ("rest", "rest at the end")}


def abbreviated(columns):
    """``columns`` with abbreviated LaTeX heads where one is known (a decision table that must
    keep every column on a page): a margin by the short name of its quantity with the unit
    [%] in its head (its cells then carry no sign), a swept limit by that name and 'limit',
    ``vs_passive`` as 'vs P'. Returns (columns, legend): the legend of the abbreviations, a
    LaTeX sentence for the caption ('' when none)."""
    out, named, margins = [], [], []
    for c in columns:
        quantity = c.key[:-len("_margin")] if c.key.endswith("_margin") else None
        limit = c.key.split(".", 1)[1] if c.key.startswith("limits.") else None
        if quantity in _SHORT_NAMES:
            short, what = _SHORT_NAMES[quantity]
            c = replace(c, latex=short, unit="%")
            margins.append(f"{short} = {what}")
        elif limit in _SHORT_NAMES:
            short, what = _SHORT_NAMES[limit]
            c = replace(c, latex=f"{short}\nlimit")
            named += [f"{short} limit = {what} limit"] if short != what else []
        elif c.key == "vs_passive":
            c = replace(c, latex="vs P")
            named.append("vs P = vs passive")
        out.append(c)
    parts = named + ([f"margins in % of the limit left ({', '.join(margins)})"] if margins else [])
    return out, "; ".join(parts).replace("%", "\\%")


def terminal_text(columns, rows, digits=4, width=TERMINAL_WIDTH, wide=False):
    """A plain text table of report rows for a terminal: at most ``width`` characters wide
    unless ``wide`` (columns past the width are left out, the design's name kept, and a last
    line says how many and how to see them); reasons numbered below it."""
    notes = {}
    body = [[display_cell(r, c, "markdown", notes, digits).replace("\\|", "|") for c in columns] for r in rows]
    window = next((c.window for c in columns if c.window), "")
    # two header lines, the name over its unit and '(margin)'; the window goes on a line below
    heads = [replace(c, window="").heading().partition(" ") for c in columns]
    heads = [(name, rest) if rest.startswith(("[", "(")) else (name + sep + rest, "") for name, sep, rest in heads]
    widths = [max([len(h[0]), len(h[1])] + [len(b[j]) for b in body]) for j, h in enumerate(heads)]
    keep, used = [], -2
    for j, w in enumerate(widths):  # in order, up to the first that does not fit
        if not (wide or used + 2 + w <= width or not keep):
            break
        keep.append(j)
        used += 2 + w
    lines = []
    two = [[h[0] for h in heads]] + ([[h[1] for h in heads]] if any(h[1] for h in heads) else [])
    for cells in two + [None] + body:
        if cells is None:
            lines.append("  ".join("-" * widths[j] for j in keep))
            continue
        lines.append("  ".join(cells[j].rjust(widths[j]) if columns[j].numeric else cells[j].ljust(widths[j])
                               for j in keep).rstrip())
    left = [columns[j].key for j in range(len(columns)) if j not in keep]
    extra = [f"RMS over {window}"] if window else []
    extra += [f"({len(left)} more column(s): {', '.join(left)}; --wide shows them)"] if left else []
    extra += [f"({k}) {text}" for text, k in notes.items()]
    for text in extra:  # wrapped, so that nothing printed is wider than the table may be
        lines += [text] if wide else textwrap.wrap(text, width, subsequent_indent="    ")
    return "\n".join(lines)
