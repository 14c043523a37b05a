"""Rows of the report (:class:`Row`): one per shown design (a fixed point; a tuned point gives
its paper row and its tuned row), with gains, metrics, margins and the point's trajectory."""
from __future__ import annotations

import os
from dataclasses import dataclass, field, replace

import numpy as np

from dobtune import GAIN_NAMES
from dobtune.errors import InputError
from dobtune.report.results import SHOWN_TUNED
from dobtune.sim.judging import RequirementLimits, requirement_cells, requirement_entries
from dobtune.sim.metrics import METRIC_NAMES, tuned_source
from dobtune.study.records import StoredDesign

# ---------------------------------------------------------------------------------------------
# The row type
# ---------------------------------------------------------------------------------------------

#: the keys of the row dicts :class:`Row` replaces, read as its attributes (by modules in flight)
_ALIASES = {"_role": "role", "_shown": "shown", "_trajectory": "trajectory", "_gain_keys": "gain_keys",
            "_metric_keys": "metric_keys", "_margin_keys": "margin_keys"}


@dataclass
class Row:
    """One row of a report table: its cells by column key and what the tables and figures need
    to know about the design it shows.

    Attributes
    ----------
    cells : dict
        Column key -> value (the names every table's JSON uses).
    role : str or None
        ``fixed``, ``paper``, ``tuned`` (a tuned or robust point), ``bound``, ``reference`` (the
        passive car beside the stationary rows); None for the robust table's rows.
    shown : bool
        Whether its metrics are shown (False: refused or failed, ``reason`` says why).
    trajectory : dobtune.sim.trajectory.Trajectory or None
        The stored trajectory of a shown design.
    gain_keys, metric_keys, margin_keys : tuple of str
        Which cells are gains, metrics and margins: the tables take their columns from these.
    """

    cells: dict
    role: str | None = None
    shown: bool = True
    trajectory: object = None
    gain_keys: tuple = ()
    metric_keys: tuple = ()
    margin_keys: tuple = field(default=())

    def __getitem__(self, key):
        """A cell (or, under its old private key, an attribute)."""
        attr = _ALIASES.get(key)
        return getattr(self, attr) if attr else self.cells[key]

    def get(self, key, default=None):
        try:
            return self[key]
        except KeyError:
            return default

    def __contains__(self, key):
        return key in _ALIASES or key in self.cells

    def with_cells(self, **cells):
        """A copy with ``cells`` added or changed."""
        return replace(self, cells={**self.cells, **cells})


# ---------------------------------------------------------------------------------------------
#: why a tuned design has no metrics in the tables of the ideal loop (their cells say "refused")
IDEAL_REFUSED = ("no ideal-loop metrics: the ideal loop's evaluation refused the tuned design (not verified at "
                 "the study's tolerances, or unstable there); its figures through the implementation are in the "
                 "'implemented' columns of the metrics table")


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


def design_fields(point, role, status, coordinates=None):
    """The cells that name a design, alike in every table (gains, metrics, comparison, bound,
    stationary): its point, case and the case's overrides, scenario, controller, type,
    ``coordinates`` and source: ``fixed``, ``paper`` (the published gains beside a tuned
    point) or, for ``role`` ``tuned`` (a tuned or robust point), what the tuning's ``status``
    makes of it (:func:`~dobtune.sim.metrics.tuned_source`)."""
    return {"point": point.hash, "case": point.case, **point.overrides, "scenario": point.scenario,
            "controller": point.controller, "type": point.spec.controller_type, "coordinates": coordinates,
            "source": tuned_source(status) if role == "tuned" else role}


def _row(point, source, result, status, metrics, reason, trajectory, implemented=None, requirements=None):
    """One table :class:`Row`; ``metrics`` None hides them (refused, failed), ``reason`` says why;
    ``requirements``: the imposed requirements judged on the design
    (:func:`dobtune.tune.verify.requirement_entries`; None: none imposed, no cells)."""
    limits = (point.spec.config or {}).get("limits")
    diag = result.diagnostics or {}
    gains = _gain_values(result.gains)
    margins = _margins(metrics, limits)
    req = requirement_cells(requirements, METRIC_NAMES) if metrics is not None else {}
    margins.update({k: v for k, v in req.items() if k.endswith("_margin")})
    req = {k: v for k, v in req.items() if not k.endswith("_margin")}
    row = {**design_fields(point, source, status, result.coordinates), "status": status,
           **gains, "theorem": result.theorem_conditions,
           "max_abs_gain": diag.get("max_abs_gain"),
           # tuned rows: {gain: 'lower' | 'upper'} on a bound of the search box ({} none; None n/a)
           "at_bounds": result.at_bounds if source == "tuned" else None}
    row.update({k: None for k in METRIC_NAMES})
    row.update(metrics or {})
    row.update(req)
    row.update(margins)
    row.update(implementation_cells(implemented))
    row["reason"] = reason
    return Row(row, role=source, shown=metrics is not None, trajectory=trajectory, gain_keys=tuple(gains),
               metric_keys=tuple(metrics or ()) + tuple(req), margin_keys=tuple(margins))


def point_rows(point, study_limits=None):
    """The table rows of one stored point.

    Parameters
    ----------
    point : dobtune.report.results.StoredPoint
    study_limits : dict or None
        The study's ``limits`` (the resolved study's); a fixed point's own configuration holds only
        travel, force and the gain cap, so the requirements a fixed design is judged under come
        from here (with the point's case overrides). None: fixed designs are judged under none.

    Returns
    -------
    list of Row
        A fixed point: one row (source ``fixed``). A tuned point: the published gains evaluated
        beside it (source ``paper``), then the tuned design (source ``tuned``). With a
        requirement on, each shown row also has its cells (:func:`_design_requirements`, from the
        values the run stored with the point).
    """
    rec = point.record
    res = rec.result
    if rec.mode == "error" or not res:
        return [_row(point, "error", StoredDesign({}), "error", None, rec.error or "the point failed", None)]
    if rec.mode not in ("tuned", "robust"):
        ok = rec.status == "simulated"
        limits = _fixed_limits(point, study_limits)
        reqs = _design_requirements(point, "fixed", limits) if ok and limits else None
        return [_row(point, "fixed", res, rec.status, res.metrics if ok else None,
                     None if ok else res.reason, rec.trajectory if ok else None, rec.implementation,
                     reqs)]
    rows = []
    paper = rec.paper
    limits = point.spec.config.get("limits")
    if paper:
        ok = bool(paper.realizable)
        reqs = _design_requirements(point, "paper", limits) if ok else None
        rows.append(_row(point, "paper", paper, "simulated" if ok else "refused",
                         paper.metrics if ok else None, None if ok else paper.reason,
                         rec.paper_trajectory if ok else None, paper.implementation, reqs))
    shown = rec.status in SHOWN_TUNED and res.metrics is not None
    reqs = _design_requirements(point, "tuned", limits) if shown and rec.trajectory is not None else None
    reason = None if rec.status == "optimal" else res.message
    if rec.status in SHOWN_TUNED and res.metrics is None:  # tuned (through an implementation), refused on the ideal loop
        reason = "; ".join(filter(None, [IDEAL_REFUSED, reason]))
    rows.append(_row(point, "tuned", res, rec.status, res.metrics if shown else None, reason,
                     rec.trajectory if shown else None, rec.implementation, reqs))
    return rows


def all_rows(results):
    """Rows of every stored point, in manifest order (fixed designs judged under the study's
    requirements)."""
    limits = (results.study or {}).get("limits")
    return [r for p in results.points for r in point_rows(p, limits)]


# ---------------------------------------------------------------------------------------------
# Requirements judged on a shown design, from the values the run stored
# ---------------------------------------------------------------------------------------------

def _fixed_limits(point, study_limits):
    """The limits a fixed point is judged under: the study's, with the point's case overrides."""
    if not study_limits:
        return None
    over = {k.split(".", 1)[1]: v for k, v in point.overrides.items() if k.startswith("limits.")}
    return dict(study_limits, **over)


def derived_of(point, role=None):
    """The point's stored :class:`~dobtune.study.records.Derived` block (with ``role``: that
    design's :class:`~dobtune.study.records.DesignData`). A point file written before `dobtune run`
    stored the block is refused with one line (InputError): the report computes nothing."""
    d = point.record.derived
    if d is None:
        raise InputError(source=os.path.join("points", f"{point.hash}.json"),
                         expected="a point result with what the report prints (its derived block)",
                         found="none: made by an older dobtune: run it again")
    return d if role is None else d.design(role)


#: the stored value each requirement judges
VALUE_OF = {"tire_load_rms": "tire_load_rms", "tire_contact": "tire_load_min", "decay_rate": "decay_rate",
            "rest_at_end": "end_state", "travel_rms": "susp_travel_rms"}


def _design_requirements(point, role, limits):
    """The imposed requirements of ``limits`` judged on a shown design (``role``) from the values
    the run stored (:func:`dobtune.study.derived.requirement_values`); None when none is imposed."""
    lim = RequirementLimits.of(limits)
    if not lim.requirements():
        return None
    values = derived_of(point, role).requirements or {}
    missing = [VALUE_OF[k] for k in lim.requirements() if values.get(VALUE_OF[k]) is None]
    if lim.tire_load_rms is not None and limits.get("stationary") and role == "fixed" \
            and "tire_load_rms_stationary" not in values:
        missing.append("tire_load_rms_stationary")
    if missing:  # the limits were changed after the run (or an older dobtune ran it)
        raise InputError(source=os.path.join("points", f"{point.hash}.json"), key=", ".join(missing),
                         expected="the requirement values the run stores under the study's limits",
                         found="none: run it again")
    if limits.get("stationary") and "tire_load_rms_stationary" in values:
        values = dict(values, tire_load_rms=values["tire_load_rms_stationary"])
    return requirement_entries(lim, values)


def comparison_rows(rows):
    """Pairs (paper, tuned) for every tuned point, with the tuned acc_rms change against paper."""
    out = []
    for paper, tuned in zip(rows, rows[1:]):
        if paper.role == "paper" and tuned.role == "tuned" and paper["point"] == tuned["point"]:
            a, b = paper["acc_rms"], tuned["acc_rms"]
            change = 100.0 * (b - a) / a if (paper.shown and tuned.shown and a) else None
            out += [paper.with_cells(acc_change=None), tuned.with_cells(acc_change=change)]
    return out


# ---------------------------------------------------------------------------------------------


def robust_rows(results):
    """Rows of the robust table: every robust point on every scenario, then mean and worst."""
    rows = []
    for p in results.points:
        evs = p.record.scenario_evaluations
        if not evs:
            continue
        res = p.result or StoredDesign({})
        names = [s["name"] for s in res.scenarios or []]
        n_all = len(evs)
        tuned_over = (f"all {n_all} scenarios" if names and len(names) == n_all > 1
                      else "+".join(names) or "-")
        base = {"case": p.case, **p.overrides, "controller": p.spec.controller, "aggregate": res.aggregate,
                "tuned_over": tuned_over, "point": p.hash, "design_status": p.status}
        gains = _gain_values(res.gains)
        base.update(gains)
        vals = []
        for e in evs:
            m = e.get("metrics")
            ok = p.status in ("optimal", "unconverged")  # verified designs
            shown = m is not None and ok
            rows.append(Row(dict(base, scenario=e["name"], status=e["status"] if ok else p.status,
                                 reason=e.get("reason"), objective=e.get("objective"), **(m or {})),
                            shown=shown, gain_keys=tuple(gains), metric_keys=tuple(m or ())))
            vals.append(e["objective"] if shown and e.get("objective") is not None else float("nan"))
        finite = [v for v in vals if v == v]
        for label, agg in (("mean", np.mean), ("worst", np.max)):
            shown = len(finite) == len(vals) and bool(vals)
            rows.append(Row(dict(base, scenario=label, status="summary" if shown else "incomplete", reason=None,
                                 **({"objective": float(agg(finite))} if shown else {})),
                            shown=shown, gain_keys=tuple(gains)))
    return rows
