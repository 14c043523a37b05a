"""Rows of the report: one per shown design (a fixed point; a tuned point gives its paper row
and its tuned row), with gains, metrics, margins and the point's trajectory."""
from __future__ import annotations

import numpy as np

from dobtune import GAIN_NAMES
from dobtune.report.results import SHOWN_TUNED
from dobtune.sim.metrics import METRIC_NAMES, tuned_source

# ---------------------------------------------------------------------------------------------
# Rows: one per shown design (a fixed point; a tuned point gives its paper row and its tuned row)
# ---------------------------------------------------------------------------------------------

def _gain_values(gains):
    """The 8 gains as a flat dict (None where the controller does not use a gain), then a
    baseline family's gains by name."""
    g = gains or {}
    vals = (g.get("c") or [None] * 4) + (g.get("lambda") or [None] * 2) + (g.get("epsilon") or [None] * 2)
    out = dict(zip(GAIN_NAMES, vals))
    out.update({k: v for k, v in g.items() if k not in ("c", "lambda", "epsilon")})
    return out


def _margins(metrics, limits):
    """(limit - value)/limit for suspension travel and force; None without metrics."""
    if not metrics or not limits:
        return {"travel_margin": None, "force_margin": None}
    return {"travel_margin": (limits["travel"] - metrics["susp_travel_peak"]) / limits["travel"],
            "force_margin": (limits["force"] - metrics["force_peak"]) / limits["force"]}


#: the columns a study with an implementation adds: its verdict, spectral radius and acc RMS
IMPLEMENTATION_KEYS = ("implemented", "implemented_spectral_radius", "implemented_acc_rms")


def implementation_cells(implemented):
    """The :data:`IMPLEMENTATION_KEYS` cells of a design run through the study's implementation
    (``implemented``: the stored :func:`dobtune.study.runner._implemented` dict; None: no
    implementation, the cells stay empty)."""
    d = implemented or {}
    return {"implemented": d.get("status"), "implemented_spectral_radius": d.get("spectral_radius"),
            "implemented_acc_rms": (d.get("metrics") or {}).get("acc_rms")}


def _row(point, source, result, status, metrics, reason, trajectory, implemented=None):
    """One flat table row; ``metrics`` None hides them (refused, failed), ``reason`` says why."""
    limits = (point.spec.config or {}).get("limits")
    diag = result.get("diagnostics") or {}
    gains = _gain_values(result.get("gains"))
    margins = _margins(metrics, limits)
    row = {"point": point.hash, "case": point.case, **{k: v for k, v in point.overrides.items()},
           "scenario": point.scenario, "controller": point.controller, "type": point.spec.controller_type,
           "coordinates": result.get("coordinates"), "source": tuned_source(status) if source == "tuned" else source,
           "_role": source, "status": status,
           **gains, "theorem": result.get("theorem_conditions"),
           "max_abs_gain": diag.get("max_abs_gain"),
           # tuned rows: {gain: 'lower' | 'upper'} on a bound of the search box ({} none; None n/a)
           "at_bounds": result.get("at_bounds") if source == "tuned" else None}
    row.update({k: None for k in METRIC_NAMES})
    row.update(metrics or {})
    row.update(margins)
    row.update(implementation_cells(implemented))
    row["reason"] = reason
    row["_shown"] = metrics is not None
    # which keys are gains, metrics and margins: the tables take their columns from these
    row["_gain_keys"], row["_margin_keys"] = tuple(gains), tuple(margins)
    row["_metric_keys"] = tuple(metrics or ())
    row["_trajectory"] = trajectory
    return row


def point_rows(point):
    """The table rows of one stored point.

    Parameters
    ----------
    point : dobtune.report.results.StoredPoint

    Returns
    -------
    list of dict
        A fixed point: one row (source ``fixed``). A tuned point: the published gains evaluated
        beside it (source ``paper``), then the tuned design (source ``tuned``).
    """
    rec = point.record
    res = rec.result or {}
    if rec.mode == "error" or not res:
        return [_row(point, "error", {}, "error", None, rec.error or "the point failed", None)]
    if rec.mode not in ("tuned", "robust"):
        ok = rec.status == "simulated"
        return [_row(point, "fixed", res, rec.status, res.get("metrics") if ok else None,
                     None if ok else res.get("reason"), rec.trajectory if ok else None, rec.implementation)]
    rows = []
    paper = rec.paper
    if paper:
        ok = bool(paper.get("realizable"))
        rows.append(_row(point, "paper", paper, "simulated" if ok else "refused",
                         paper.get("metrics") if ok else None, None if ok else paper.get("reason"),
                         rec.paper_trajectory if ok else None, paper.get("implementation")))
    shown = rec.status in SHOWN_TUNED and res.get("metrics") is not None
    rows.append(_row(point, "tuned", res, rec.status, res.get("metrics") if shown else None,
                     None if rec.status == "optimal" else res.get("message"),
                     rec.trajectory if shown else None, rec.implementation))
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


def robust_rows(results):
    """Rows of the robust table: every robust point on every scenario, then mean and worst."""
    rows = []
    for p in results.points:
        evs = p.record.scenario_evaluations
        if not evs:
            continue
        res = p.result or {}
        names = [s["name"] for s in res.get("scenarios") or []]
        n_all = len(evs)
        tuned_over = (f"all {n_all} scenarios" if names and len(names) == n_all > 1
                      else "+".join(names) or "-")
        base = {"case": p.spec.case, "controller": p.spec.controller, "aggregate": res.get("aggregate"),
                "tuned_over": tuned_over, "point": p.hash, "design_status": p.status}
        gains = _gain_values(res.get("gains") or {})
        base.update(gains, _gain_keys=tuple(gains))
        vals = []
        for e in evs:
            m = e.get("metrics")
            ok = p.status in ("optimal", "unconverged")  # verified designs
            shown = m is not None and ok
            row = dict(base, scenario=e["name"], status=e["status"] if ok else p.status,
                       reason=e.get("reason"), _shown=shown, objective=e.get("objective"),
                       _metric_keys=tuple(m or ()), **(m or {}))
            rows.append(row)
            vals.append(e["objective"] if shown and e.get("objective") is not None else float("nan"))
        finite = [v for v in vals if v == v]
        for label, agg in (("mean", np.mean), ("worst", np.max)):
            shown = len(finite) == len(vals) and bool(vals)
            rows.append(dict(base, scenario=label, status="summary" if shown else "incomplete",
                             reason=None, _shown=shown, **({"objective": float(agg(finite))} if shown else {})))
    return rows
