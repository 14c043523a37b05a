"""Plain text tables of the `dobtune` commands (the report's tables live in dobtune.report)."""
from __future__ import annotations


def _fmt(v):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def format_table(header, rows):
    """A plain text table: header is a list of column titles, rows lists of cells."""
    cells = [[str(h) for h in header]] + [[_fmt(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    lines = []
    for k, r in enumerate(cells):
        lines.append("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))))
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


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


def _requirement_columns(rows):
    """(title, key) of the comparison's requirement columns (:func:`dobtune.tune.verify.requirement_cells`
    of every row's imposed requirements, the tire-load RMS itself in its metric column); none
    when no requirement is imposed."""
    from dobtune.sim.metrics import METRIC_NAMES
    from dobtune.tune.verify import requirement_cells, requirement_unit

    keys = []
    for r in rows:
        keys += [k for k in requirement_cells(r.requirements, METRIC_NAMES) if k not in keys]
    return [(k + (f" [{requirement_unit(k)}]" if requirement_unit(k) else ""), k) for k in keys]


def comparison_table(rows):
    """The tuned-versus-paper comparison: one line per design, gains beside the metrics."""
    from dobtune.sim.metrics import METRIC_NAMES
    from dobtune.sim.metrics import at_bounds_text
    from dobtune.tune.verify import requirement_cells

    reqs = _requirement_columns(rows)
    header = ["design", "gains", "status", "c1", "c2", "c3", "c4", "lambda1", "lambda2", "eps1", "eps2",
              *METRIC_NAMES, *[title for title, _ in reqs], "within limits", "at bounds"]
    body = []
    for r in rows:
        g = r.gains or {}
        gains = (g.get("c") or [None] * 4) + (g.get("lambda") or [None] * 2) + (g.get("epsilon") or [None] * 2)
        body.append([r.label, r.source, r.status] + [_gain_text(v) for v in gains]
                    + [r.metrics[k] if r.metrics else "-" for k in METRIC_NAMES]
                    + [cells.get(k, "-") for cells in [requirement_cells(r.requirements, METRIC_NAMES)]
                       for _, k in reqs]
                    + [r.within_limits]
                    + [at_bounds_text(r.at_bounds) if r.at_bounds is not None else "-"])
    text = format_table(header, body)
    notes = [f"{r.label} [{r.source}] {r.status}: {r.reason}" for r in rows if r.reason]
    return text + ("\n\n" + "\n".join(notes) if notes else "")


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
