"""Plain text tables of the `dobtune` commands (the report's tables live in dobtune.report)."""
from __future__ import annotations

import textwrap


def _fmt(v):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def format_table(header, rows, width=100):
    """A plain text table: header is a list of column titles, rows lists of cells. Wider than
    ``width`` characters (None: never), it is printed as several tables one under the other,
    each repeating the first column and taking as many of the next as fit."""
    cells = [[str(h) for h in header]] + [[_fmt(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    groups, used = [[]], widths[0]
    for i in range(1, len(header)):
        if width is not None and groups[-1] and used + 2 + widths[i] > width:
            groups.append([])
            used = widths[0]
        groups[-1].append(i)
        used += 2 + widths[i]
    blocks = []
    for group in groups:
        cols = [0] + group
        lines = []
        for k, r in enumerate(cells):
            lines.append("  ".join(r[i].ljust(widths[i]) if i == 0 else r[i].rjust(widths[i]) for i in cols))
            if k == 0:
                lines.append("  ".join("-" * widths[i] for i in cols))
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


def simulation_table(evaluations):
    """One column per controller: metrics, then diagnostics; refusals listed below."""
    from dobtune.sim.metrics import METRIC_NAMES, METRIC_UNITS

    header = ["metric"] + [e.label for e in evaluations]
    rows = []
    for k in METRIC_NAMES:
        rows.append([f"{k} [{METRIC_UNITS[k]}]"] +
                    [e.metrics[k] if e.metrics else _no_metrics(e) for e in evaluations])
    rows.append(["theorem conditions"] + [e.theorem_conditions for e in evaluations])
    rows.append(["max |gain|"] + [e.assessment.diagnostics.max_abs_gain for e in evaluations])
    rows.append(["fastest pole [rad/s]"] + [e.assessment.diagnostics.fastest_pole for e in evaluations])
    rows.append(["slowest pole [rad/s]"] + [e.assessment.diagnostics.slowest_pole for e in evaluations])
    rows.append(["stable"] + [e.assessment.diagnostics.stable for e in evaluations])
    text = format_table(header, rows)
    notes = [f"{e.label} {_no_metrics(e)}: {e.assessment.reason}" for e in evaluations if not e.realizable]
    return text + ("\n\n" + "\n".join(notes) if notes else "")


def _no_metrics(evaluation):
    """What a table shows for a design without metrics: 'unverified' or 'refused'."""
    return getattr(evaluation, "status", "refused")


def _rung_cells(r):
    """Stability, margins, noise and two metrics of an assessed rung, for a table."""
    if r is None:
        return ["refused"] + ["-"] * 9
    m, mg = r.metrics or {}, r.margins
    return ["yes" if r.stable else "unstable", r.spectral_radius, mg["crossover"], mg["gain_margin"],
            mg["phase_margin"], None if mg["delay_margin"] is None else 1e3 * mg["delay_margin"],
            r.noise_force_rms, m.get("acc_rms"), m.get("force_peak"), m.get("susp_travel_peak")]


RUNG_HEADER = ["stable", "spectral radius", "crossover [rad/s]", "gain margin", "phase margin [deg]",
               "delay margin [ms]", "noise force RMS [N]", "acc_rms [m/s^2]", "force_peak [N]",
               "susp_travel_peak [m]"]


def implemented_table(evals, rungs):
    """One row per controller: its assessment on one implementation."""
    return format_table(["controller"] + RUNG_HEADER, [[e.label] + _rung_cells(r) for e, r in zip(evals, rungs)])


def _gain_text(v):
    if v is None:
        return "-"
    if v == "inf" or v == float("inf"):
        return "inf"
    return f"{v:.4g}"


def flat_gains(gains):
    """{name: value} of a design's gains: the recursion's lists as c1..c4, lambda1, lambda2,
    eps1, eps2, a baseline family's by its own names (c_sky, ...); unused gains left out."""
    out = {}
    for key, vals in (gains or {}).items():
        if isinstance(vals, (list, tuple)):
            prefix = {"epsilon": "eps"}.get(key, key)
            out.update({f"{prefix}{i + 1}": v for i, v in enumerate(vals)})
        elif vals is not None:
            out[key] = vals
    return out


def _comparison_rows(rows, limits):
    """The comparison's rows (:class:`~dobtune.tune.comparison.ComparisonRow`) as report
    :class:`~dobtune.report.rows.Row` s (what :mod:`dobtune.report.shape` takes): gains by name,
    metrics, margins of the travel and force limits and of each requirement; the passive car
    (source '-') typed ``passive``, what 'vs passive' divides by."""
    from dobtune.report.rows import Row
    from dobtune.sim.metrics import METRIC_NAMES
    from dobtune.tune.verify import requirement_cells

    out = []
    for r in rows:
        m = r.metrics or {}
        d = {"controller": r.label, "source": r.source, "status": r.status, "reason": r.reason,
             "within_limits": r.within_limits, **flat_gains(r.gains), **m}
        if m and limits is not None:
            d["travel_margin"] = (limits.travel - m["susp_travel_peak"]) / limits.travel
            d["force_margin"] = (limits.force - m["force_peak"]) / limits.force
        cells = requirement_cells(r.requirements, METRIC_NAMES) if m else {}
        d.update({k: v for k, v in cells.items() if not k.endswith("_limit")})
        d["type"] = "passive" if r.controller == "passive" and r.source == "-" else None
        out.append(Row(d, role="fixed", shown=r.metrics is not None, gain_keys=tuple(flat_gains(r.gains)),
                       margin_keys=("travel_margin", "force_margin", *[k for k in cells if k.endswith("_margin")])))
    return out


def comparison_table(rows, problem=None, columns="decision", wide=False, digits=4):
    """The tuned-versus-paper comparison, one line per design, at most 100 characters wide
    unless ``wide``. ``columns`` decision (default): status, the objective, its ratio to the
    passive car, each limited quantity with its margin, and each design's own gains by name on
    a line below; all: every metric and gain column that has a value for some row."""
    from dataclasses import replace

    from dobtune.report.columns import make_column, gain_columns, gain_unit, margin_names
    from dobtune.report.shape import TERMINAL_WIDTH, drop_empty, terminal_text, with_vs_passive
    from dobtune.sim.metrics import METRIC_NAMES, METRIC_UNITS
    from dobtune.tune.verify import requirement_unit

    terms = [t for t, w in (problem.weights if problem is not None else (("acc_rms", 1.0),)) if w]
    body = with_vs_passive(_comparison_rows(rows, getattr(problem, "limits", None)), terms)
    unit = (lambda k: METRIC_UNITS.get(k) or requirement_unit(k))
    cols = [make_column("controller", title="design"), make_column("source"), make_column("status")]
    cols += [make_column(t, unit(t), numeric=True, metric=True) for t in terms]
    cols.append(make_column("vs_passive", numeric=True, metric=True, title="vs passive"))
    for margin in margin_names(body):
        name = margin[:-len("_margin")]
        value = {"travel": "susp_travel_peak", "force": "force_peak"}.get(name, name)
        cols.append(replace(make_column(value, unit(value), numeric=True, metric=True),
                            pair=make_column(margin, numeric=True, metric=True)))
    if columns == "all":
        shown = {c.key for c in cols}
        cols += [make_column(k, unit(k), numeric=True, metric=True) for k in METRIC_NAMES if k not in shown]
        cols += [c for c in gain_columns(body) if c.key != "at_bounds"] + [make_column("within_limits", title="within limits")]
    cols = drop_empty(cols, body)
    if problem is not None:
        cols = [replace(c, window=f"[0, {problem.options.t_end:g} s]") if c.key.endswith("_rms") else c for c in cols]
    text = terminal_text(cols, body, digits, wide=wide)
    if columns != "all":
        lines = []
        for d, r in zip(body, rows):
            parts = []  # the recursion's lists as one group each (c = 40, 40, 40, 40 1/s)
            for key, vals in (r.gains or {}).items():
                if vals is None:
                    continue
                unit = gain_unit(f"{key}1" if key in ("c", "lambda") else key)
                shown = ", ".join(_gain_text(v) for v in vals) if isinstance(vals, (list, tuple)) else _gain_text(vals)
                parts.append(f"{key} = {shown}" + (f" {unit}" if unit else ""))
            if parts:
                lines.append(f"  {r.label} [{r.source}]: " + "; ".join(parts))
            if r.at_bounds:
                from dobtune.sim.metrics import at_bounds_text
                lines.append(f"    at a bound of the search box: {at_bounds_text(r.at_bounds)}")
        if lines:
            wrapped = lines if wide else [w for ln in lines for w in textwrap.wrap(
                ln, TERMINAL_WIDTH, subsequent_indent="      ", break_on_hyphens=False)]
            text += "\ngains:\n" + "\n".join(wrapped)
    return text


def tuning_summary(res):
    """A readable summary of a TuningResult."""
    from dobtune.sim.metrics import at_bounds_text

    lines = [f"status: {res.status} ({res.message})"]
    if res.status == "unconverged":
        lines.append("NOT AN OPTIMUM: the gains below are within the limits and verified, but no "
                     "start converged to them.")
    elif res.status != "optimal":
        lines.append("NOT A TUNED DESIGN: the gains below are the least-violating point found.")
    g = res.evaluation.gains_dict() if res.evaluation else None
    if g:
        # c/lambda/epsilon are lists (None where the family has none); a baseline's gains are numbers
        parts = [f"{k} = " + (", ".join(_gain_text(v) for v in vals) if isinstance(vals, (list, tuple))
                              else _gain_text(vals)) for k, vals in g.items() if vals is not None and vals != []]
        lines.append("gains: " + "; ".join(parts))
        lines.append("at a bound of the search box: " + at_bounds_text(res.at_bounds)
                     + ("  (the optimum would go further: widen --bound or accept it)" if res.at_bounds else ""))
    if res.constraints:
        lines.append("constraints (re-simulated):")
        for name, c in res.constraints.items():
            sense = c.get("sense", "<=")
            v, lim = c["value"], c["limit"]
            ok = (v > lim) if sense == ">" else (v <= lim)
            margin = ((v - lim) if sense == ">" else (lim - v)) / abs(lim)  # tire_load_min's limit is < 0
            lines.append(f"  {name:18s} {v:.5g} {sense} {lim:.5g}   margin {100 * margin:+.1f}%"
                         f"{'' if ok else '   VIOLATED'}")
    if res.metrics:
        lines.append("metrics: " + ", ".join(f"{k} {v:.4g}" for k, v in res.metrics.items()))
    if res.metrics and res.requirements:
        lines.append("requirements (achieved): " + ", ".join(
            f"{k} {v:.4g}" for k, v in res.requirements.items() if isinstance(v, float)))
    lines.append(f"{len(res.starts)} starts in {res.seconds:.1f} s")
    return "\n".join(lines)
