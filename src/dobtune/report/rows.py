"""Rows of the report: one per shown design (a fixed point; a tuned point gives its paper row
and its tuned row), with gains, metrics, margins and the point's trajectory."""
from __future__ import annotations

import numpy as np

from dobtune import GAIN_NAMES, PAPER_GAINS
from dobtune.report.results import SHOWN_TUNED
from dobtune.sim.metrics import METRIC_NAMES, tuned_source
from dobtune.tune.verify import requirement_cells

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


def design_fields(point, role, status, coordinates=None):
    """The cells that name a design, alike in every table (gains, metrics, comparison, bound,
    stationary): its point, case and the case's overrides, scenario, controller, type,
    ``coordinates`` and source: ``fixed``, ``paper`` (the published gains beside a tuned
    point) or, for ``role`` ``tuned`` (a tuned or robust point), what the tuning's ``status``
    makes of it (:func:`~dobtune.sim.metrics.tuned_source`); ``_role`` keeps ``role``."""
    return {"point": point.hash, "case": point.case, **point.overrides, "scenario": point.scenario,
            "controller": point.controller, "type": point.spec.controller_type, "coordinates": coordinates,
            "source": tuned_source(status) if role == "tuned" else role, "_role": role}


def _row(point, source, result, status, metrics, reason, trajectory, implemented=None, requirements=None):
    """One flat table row; ``metrics`` None hides them (refused, failed), ``reason`` says why;
    ``requirements``: the imposed requirements judged on the design
    (:func:`dobtune.tune.verify.requirement_entries`; None: none imposed, no cells)."""
    limits = (point.spec.config or {}).get("limits")
    diag = result.get("diagnostics") or {}
    gains = _gain_values(result.get("gains"))
    margins = _margins(metrics, limits)
    req = requirement_cells(requirements, METRIC_NAMES) if metrics is not None else {}
    margins.update({k: v for k, v in req.items() if k.endswith("_margin")})
    req = {k: v for k, v in req.items() if not k.endswith("_margin")}
    row = {**design_fields(point, source, status, result.get("coordinates")), "status": status,
           **gains, "theorem": result.get("theorem_conditions"),
           "max_abs_gain": diag.get("max_abs_gain"),
           # tuned rows: {gain: 'lower' | 'upper'} on a bound of the search box ({} none; None n/a)
           "at_bounds": result.get("at_bounds") if source == "tuned" else None}
    row.update({k: None for k in METRIC_NAMES})
    row.update(metrics or {})
    row.update(req)
    row.update(margins)
    row.update(implementation_cells(implemented))
    row["reason"] = reason
    row["_shown"] = metrics is not None
    # which keys are gains, metrics and margins: the tables take their columns from these
    row["_gain_keys"], row["_margin_keys"] = tuple(gains), tuple(margins)
    row["_metric_keys"] = tuple(metrics or ()) + tuple(req)
    row["_trajectory"] = trajectory
    return row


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
    list of dict
        A fixed point: one row (source ``fixed``). A tuned point: the published gains evaluated
        beside it (source ``paper``), then the tuned design (source ``tuned``). With a
        requirement on, each shown row also has its cells (:func:`_design_requirements`).
    """
    rec = point.record
    res = rec.result or {}
    if rec.mode == "error" or not res:
        return [_row(point, "error", {}, "error", None, rec.error or "the point failed", None)]
    if rec.mode not in ("tuned", "robust"):
        ok = rec.status == "simulated"
        limits = _fixed_limits(point, study_limits)
        reqs = _design_requirements(point, limits, res, rec.trajectory, None) if ok and limits else None
        return [_row(point, "fixed", res, rec.status, res.get("metrics") if ok else None,
                     None if ok else res.get("reason"), rec.trajectory if ok else None, rec.implementation,
                     reqs)]
    rows = []
    paper = rec.paper
    limits = point.spec.config.get("limits")
    if paper:
        ok = bool(paper.get("realizable"))
        reqs = (_design_requirements(point, limits, paper, rec.paper_trajectory, paper.get("requirements"))
                if ok else None)
        rows.append(_row(point, "paper", paper, "simulated" if ok else "refused",
                         paper.get("metrics") if ok else None, None if ok else paper.get("reason"),
                         rec.paper_trajectory if ok else None, paper.get("implementation"), reqs))
    shown = rec.status in SHOWN_TUNED and res.get("metrics") is not None
    reqs = (_design_requirements(point, limits, res, rec.trajectory, res.get("requirements"))
            if shown and rec.trajectory is not None else None)
    rows.append(_row(point, "tuned", res, rec.status, res.get("metrics") if shown else None,
                     None if rec.status == "optimal" else res.get("message"),
                     rec.trajectory if shown else None, rec.implementation, reqs))
    return rows


def all_rows(results):
    """Rows of every stored point, in manifest order (fixed designs judged under the study's
    requirements)."""
    limits = (results.study or {}).get("limits")
    return [r for p in results.points for r in point_rows(p, limits)]


# ---------------------------------------------------------------------------------------------
# Requirements judged on a shown design, from stored data
# ---------------------------------------------------------------------------------------------

def _fixed_limits(point, study_limits):
    """The limits a fixed point is judged under: the study's, with the point's case overrides."""
    if not study_limits:
        return None
    over = {k.split(".", 1)[1]: v for k, v in point.overrides.items() if k.startswith("limits.")}
    return dict(study_limits, **over)


def _design_requirements(point, limits, result, trajectory, stored):
    """The imposed requirements of ``limits`` judged on a shown design
    (:func:`dobtune.tune.verify.requirement_entries`), None when none is imposed.

    From the stored data: the decay rate from the stored gains (numpy eigenvalues of the loop,
    :func:`dobtune.tune.requirements.decay_rate`), the least tire load from the stored trajectory
    (on its grid) and the plant's static load, the tire-load RMS from the stored metrics; what
    the stored point does not determine comes from ``stored`` (the achieved values kept with a
    tuned design or the paper's gains on its problem: the stationary or worst-scenario tire-load
    RMS and the end state) or, for a fixed design, a re-simulation (the end state only).
    A robust design's values are its stored worst-scenario ones.
    """
    from dobtune.study.points import limits_of
    from dobtune.tune.verify import requirement_entries

    lim = limits_of(dict({"tire_load": False}, **limits))
    if not lim.requirements():
        return None
    plant = _plant(point)
    static = plant.static_load
    if stored and "scenarios" in stored:  # robust: the worst over its scenarios
        return requirement_entries(lim, dict(stored, static_load=static))
    values = {"static_load": static, "tire_load_rms": (stored or {}).get("tire_load_rms")}
    if lim.tire_contact:
        values["tire_load_min"] = float(np.min(np.asarray(trajectory.signals["tire_load"], dtype=float)))
    if values["tire_load_rms"] is None and lim.tire_load_rms is not None:
        values["tire_load_rms"] = _tire_load_rms(point, limits, result, plant)
    if lim.decay_rate is not None:
        values["decay_rate"] = _decay_rate(point, result, plant)
    if lim.rest_at_end is not None:
        values["end_state"] = (stored or {}).get("end_state")
        if values["end_state"] is None:
            values["end_state"] = _resimulated(point, result, plant)["end_state"]
    return requirement_entries(lim, values)


def _plant(point):
    """The car the point drives: the study's vehicle with its scenario's overrides."""
    from dobtune.model.vehicle import Vehicle
    from dobtune.study.points import scenario_vehicle

    cfg = point.spec.config
    scenario = cfg.get("scenario") or {}  # a robust point has none of its own: the study's car
    return scenario_vehicle(cfg["vehicle"], scenario, None) if scenario.get("vehicle") \
        else Vehicle.from_mapping(cfg["vehicle"])


def stored_gains(result, controller):
    """The gains of a stored design (its ``gains`` block): a baseline family's
    :class:`~dobtune.model.design.FamilyGains` from its named values; else the recursion's
    :class:`~dobtune.model.design.Gains` (groups the controller does not use, stored as None,
    take the published values)."""
    from dobtune.model.design import CONTROLLERS, Gains

    g = result.get("gains") or {}
    family = CONTROLLERS[controller]
    if not family.recursion:
        named = {k: float(v) for k, v in g.items() if k in family.names and v is not None}
        if named:
            return family.gains_from_mapping(named)

    def vals(key, default):
        v = g.get(key)
        return tuple(float(x) for x in v) if v else tuple(default)

    return Gains(vals("c", PAPER_GAINS[:4]), vals("lambda", PAPER_GAINS[4:6]), vals("epsilon", PAPER_GAINS[6:8]))


def judged_design(point, result, plant):
    """A stored design judged (no simulation) on ``plant``: its loop, no metrics
    (:func:`dobtune.analysis.frequency.judge`)."""
    from dobtune.analysis.frequency import judge
    from dobtune.model.vehicle import Vehicle

    cfg = point.spec.config
    ctrl = cfg["controller"]
    return judge(ctrl["type"], stored_gains(result, ctrl["type"]), result.get("coordinates") or "physical",
                 observer=ctrl.get("observer") or "nominal", vehicle=Vehicle.from_mapping(cfg["vehicle"]),
                 omega=ctrl.get("omega"), plant=plant, levelling=ctrl.get("levelling"))


def _decay_rate(point, result, plant):
    """-max Re(pole) of the stored design's loop on ``plant`` (numpy eigenvalues)."""
    from dobtune.model.vehicle import car_vector
    from dobtune.tune.requirements import decay_rate

    ev = judged_design(point, result, plant)
    return decay_rate(ev.loop, ev.loop.design.loop_vector(ev.gains), car_vector(plant))


def _tire_load_rms(point, limits, result, plant):
    """The tire-load RMS a requirement judges: the stored metric, or with ``stationary`` the
    stationary value on the scenario's ISO road."""
    if not limits.get("stationary"):
        return (result.get("metrics") or {}).get("tire_load_rms")
    from dobtune.analysis.frequency import stationary_metrics
    from dobtune.study.points import make_road

    road = make_road(point.spec.config["scenario"]["road"], None)
    return stationary_metrics(judged_design(point, result, plant), road)["tire_load_rms"]


def _resimulated(point, result, plant):
    """:func:`dobtune.tune.verify.achieved` of a fixed design re-simulated on its car and road
    (the stored trajectory has no velocities, which the end state needs)."""
    from dobtune.model.vehicle import Vehicle
    from dobtune.sim.evaluation import evaluate
    from dobtune.sim.simulate import SimOptions
    from dobtune.study.points import make_road
    from dobtune.tune import Scenario
    from dobtune.tune.verify import Judging, design_values

    cfg = point.spec.config
    sc, solver, ctrl = cfg["scenario"], cfg.get("solver") or {}, cfg["controller"]
    road = make_road(sc["road"], None)
    options = SimOptions(t_end=sc["t_end"], dt=sc["dt"], **{k: solver[k] for k in ("reltol", "abstol") if k in solver})
    vehicle = Vehicle.from_mapping(cfg["vehicle"])
    kw = dict(vehicle=vehicle, road=road, options=options, plant=plant if sc.get("vehicle") else None)
    ev = evaluate(ctrl["type"], stored_gains(result, ctrl["type"]), result.get("coordinates") or "physical",
                  observer=ctrl.get("observer") or "nominal", omega=ctrl.get("omega"), **kw)
    passive = evaluate("passive", **kw)
    return design_values(Judging(False, ctrl.get("observer") or "nominal"), ev,
                         Scenario(point.scenario, plant, road), passive.assessment.trajectory)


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
        base = {"case": p.case, **p.overrides, "controller": p.spec.controller, "aggregate": res.get("aggregate"),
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
