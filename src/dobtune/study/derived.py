"""What a report prints beyond a point's own result, computed by `dobtune run` and stored with the
point (its ``derived`` block, :class:`~dobtune.study.records.Derived`): the requirement values of
each shown design, its transmissibility on the scenario's car (and the passive car's beside it),
its stationary RMS values on every iso8608 road of the study (and the passive car's), and the
bound limits a tuned design meets.

A report only reads these (:mod:`dobtune.report.rows`, :mod:`dobtune.report.benchmark`). They are
computed from the stored result and the point's core objects (:meth:`dobtune.study.Point.build`,
the one builder), after the points ran; a point whose stored block was made in another context
(another set of random roads, another requirement set of a fixed design) gets a new one, without
its design being simulated or tuned again (except a fixed design under ``rest_at_end``, whose
end state needs the velocities a stored trajectory does not keep: it is re-simulated once).
"""
from __future__ import annotations

from dobtune import PAPER_GAINS
from dobtune.sim.judging import RequirementLimits
from dobtune.study.bounds import bound_limits
from dobtune.study.records import DERIVED_FORMAT, Derived, StoredDesign, clean, content_hash

#: the shown tuning outcomes (the report shows their re-simulated design)
SHOWN_TUNED = ("optimal", "unconverged", "infeasible")


def stored_gains(result, controller):
    """The gains of a stored design (:class:`~dobtune.study.records.StoredDesign`, its ``gains``): a baseline family's
    :class:`~dobtune.model.design.FamilyGains` from its named values; else the recursion's
    :class:`~dobtune.model.design.Gains` (groups the controller does not use, stored as None,
    take the published values)."""
    from dobtune.model.design import CONTROLLERS, Gains

    g = result.gains or {}
    family = CONTROLLERS[controller]
    if not family.recursion:
        named = {k: float(v) for k, v in g.items() if k in family.names and v is not None}
        if named:
            return family.gains_from_mapping(named)

    def vals(key, default):
        v = g.get(key)
        return tuple(float(x) for x in v) if v else tuple(default)

    return Gains(vals("c", PAPER_GAINS[:4]), vals("lambda", PAPER_GAINS[4:6]), vals("epsilon", PAPER_GAINS[6:8]))


def random_roads(study):
    """The study's iso8608 scenarios: [(name, Road, car driven there)] (the stationary table's
    roads, on the study's own vehicle with the scenario's overrides)."""
    from dobtune.study.points import make_road, scenario_vehicle

    doc = study.doc
    return [(sc["name"], make_road(sc["road"], study.source), scenario_vehicle(doc["vehicle"], sc, study.source))
            for sc in doc.get("scenarios") or [] if (sc.get("road") or {}).get("type") == "iso8608"]


def context_key(record, roads, fixed_limits):
    """What a point's derived block depends on beyond its own configuration (hashed): the
    study's random roads and, for a fixed point, the requirements its cases judge it under."""
    # a fixed design's values are all stored but the end state (a re-simulation) and the
    # stationary tire-load RMS (on the point's own random road), each when a case asks for it
    reqs = sorted({"rest_at_end" for lim in fixed_limits if lim.get("rest_at_end") is not None}
                  | {"stationary" for lim in fixed_limits if lim.get("stationary")})
    return content_hash({"format": DERIVED_FORMAT, "roads": [(n, r.describe(), c.to_mapping()) for n, r, c in roads],
                         "fixed_requirements": reqs if record.mode == "fixed" else None})


def judge_stored(vehicle, controller, result, plant=None):
    """A stored design judged without simulating it
    (:func:`dobtune.analysis.frequency.judge`): ``result``'s gains and coordinates (a mapping or
    a :class:`~dobtune.study.records.StoredDesign`), the point's
    ``controller`` block (type, observer, omega, levelling), designed on ``vehicle`` and driving
    ``plant`` (None: that car)."""
    from dobtune.analysis.frequency import judge

    result = StoredDesign.from_dict(result)
    return judge(controller["type"], stored_gains(result, controller["type"]), result.coordinates or "physical",
                 observer=controller.get("observer") or "nominal", vehicle=vehicle, omega=controller.get("omega"),
                 plant=plant, levelling=controller.get("levelling"))


class _Judge:
    """The core objects of one stored point (from its :meth:`Point.build` objects): its designs
    judged (no simulation) on the scenario's car, cached by role."""

    def __init__(self, point):
        self.point, self.objects, self.ctrl = point, point.objects, point.controller
        # the car the point drives when its scenario changes the study's (a robust point has none)
        scenario = (point.config or {}).get("scenario") or {}
        self.plant = self.objects.get("plant") if scenario.get("vehicle") else None
        self._cache = {}

    def design(self, result, plant=None, key=None):
        """``result``'s design (stored gains) judged on ``plant`` (default: the scenario's car)."""
        if key is not None and key in self._cache:
            return self._cache[key]
        ev = judge_stored(self.objects["vehicle"], self.ctrl, result, plant if plant is not None else self.plant)
        if key is not None:
            self._cache[key] = ev
        return ev

    def passive(self, plant=None):
        from dobtune.analysis.frequency import judge

        return judge("passive", vehicle=self.objects["vehicle"], plant=plant if plant is not None else self.plant)


def requirement_values(judge, role, result, trajectory, stored, limits):
    """The requirement values a report judges a shown design on: the static load, the decay rate
    (numpy eigenvalues of the loop on the scenario's car), the least contact-force change
    (``tire_load_min``, -max(tire_load)) on the stored trajectory's grid, the tire-load and
    travel RMS (the stored or the stationary one, as ``limits.stationary`` says) and the end
    state (stored, or for a fixed design a re-simulation).

    A tuned design (and the paper's gains beside it) has them when its ``limits`` impose a
    requirement (None otherwise). A fixed design has every value whatever the limits (its file
    is shared by every case): only the end state, which needs a re-simulation, is left out
    unless ``limits`` imposes rest at the end. A robust design's are its stored worst-scenario ones.
    """
    from dobtune.analysis.frequency import stationary_metrics
    from dobtune.model.vehicle import Vehicle, car_vector, least_contact_change
    from dobtune.tune.requirements import decay_rate

    fixed = role == "fixed"
    lim = RequirementLimits.of(limits)
    if not (fixed or lim.requirements()):
        return None
    plant = judge.plant or Vehicle.from_mapping(judge.point.doc["vehicle"])
    values = {"static_load": plant.static_load}
    if stored and "scenarios" in stored:  # robust: the worst over its scenarios
        return dict(stored, **values)
    values["tire_load_rms"] = (stored or {}).get("tire_load_rms")
    if fixed and limits.get("stationary"):  # a fixed design: judged as its case says
        values["tire_load_rms_stationary"] = _tire_load_rms(judge, role, result, limits)
    if fixed or lim.tire_contact:
        values["tire_load_min"] = least_contact_change(trajectory.signals["tire_load"])
    if values["tire_load_rms"] is None and (fixed or lim.tire_load_rms is not None):
        values["tire_load_rms"] = _tire_load_rms(judge, role, result, dict(limits, stationary=False))
    if lim.travel_rms is not None:
        values["susp_travel_rms"] = (stored or {}).get("susp_travel_rms")
        if values["susp_travel_rms"] is None:  # a fixed design: its stationary or re-simulated RMS
            values["susp_travel_rms"] = (
                stationary_metrics(judge.design(result, key=role), judge.objects["road"])["susp_travel_rms"]
                if limits.get("stationary") else _resimulated(judge, result, plant)["susp_travel_rms"])
    if fixed or lim.decay_rate is not None:
        ev = judge.design(result, key=role)
        values["decay_rate"] = decay_rate(ev.loop, ev.loop.design.loop_vector(ev.gains), car_vector(plant))
    if lim.rest_at_end is not None:
        values["end_state"] = (stored or {}).get("end_state")
        if values["end_state"] is None:
            values["end_state"] = _resimulated(judge, result, plant)["end_state"]
    return values


def _tire_load_rms(judge, role, result, limits):
    """The stored tire-load RMS, or with ``stationary`` the stationary value on the point's road."""
    if not limits.get("stationary"):
        return (result.metrics or {}).get("tire_load_rms")
    from dobtune.analysis.frequency import stationary_metrics

    return stationary_metrics(judge.design(result, key=role), judge.objects["road"])["tire_load_rms"]


def _resimulated(judge, result, plant):
    """:func:`dobtune.tune.verify.achieved` of a fixed design re-simulated on its car and road, rest
    at the end against the passive car there (the stored trajectory has no velocities)."""
    from dobtune.sim.evaluation import evaluate
    from dobtune.tune import Scenario
    from dobtune.tune.verify import Judging, design_values

    o, ctrl = judge.objects, judge.ctrl
    kw = dict(vehicle=o["vehicle"], road=o["road"], options=o["options"], plant=judge.plant)
    ev = evaluate(ctrl["type"], stored_gains(result, ctrl["type"]), result.coordinates or "physical",
                  observer=ctrl.get("observer") or "nominal", omega=ctrl.get("omega"), **kw)
    passive = evaluate("passive", **kw)
    return design_values(Judging(False, ctrl.get("observer") or "nominal"), ev,
                         Scenario(judge.point.scenario["name"], plant, o["road"]), passive.assessment.trajectory)


def bound_active(metrics, limits):
    """Names of the bound limits a design meets within :data:`dobtune.analysis.bound.ACTIVE_RTOL`."""
    from dobtune.analysis.bound import ACTIVE_RTOL

    lim = bound_limits(limits)
    out = []
    for name, key, metric in (("travel_limit", "travel", "susp_travel_peak"), ("force_limit", "force", "force_peak"),
                              ("tire_load_rms_limit", "tire_load_rms", "tire_load_rms")):
        v = (metrics or {}).get(metric)
        if lim[key] is not None and isinstance(v, (int, float)) and v >= lim[key] * (1 - ACTIVE_RTOL):
            out.append(name)
    return out


def derive(point, record, roads, fixed_limits, key):
    """The :class:`~dobtune.study.records.Derived` block of a stored point.

    Parameters
    ----------
    point : dobtune.study.Point
        Built (its core objects).
    record : dobtune.study.records.PointResult
        What running it stored.
    roads : list
        :func:`random_roads` of the study.
    fixed_limits : list of dict
        The ``limits`` of every case that shares this point (a fixed point is judged under each).
    key : str
        :func:`context_key`, stored with the block.
    """
    judge = _Judge(point)
    designs = {}
    for role, result, traj, stored, limits in _shown(point, record, fixed_limits):
        d = designs[role] = {"requirements": requirement_values(judge, role, result, traj, stored, limits)}
        if role != "paper" and (point.config or {}).get("scenario") and result.gains is not None:
            d["transmissibility"] = _response(judge.design(result, key=role))
        if role != "paper":
            d["stationary"] = {name: _stationary(judge.design(result, car, None), road) for name, road, car in roads}
        if role == "tuned" and result.metrics is not None:
            d["active"] = bound_active(result.metrics, (point.config or {}).get("limits"))
    reference = {"stationary": {name: _stationary(judge.passive(car), road) for name, road, car in roads}}
    if any("transmissibility" in d for d in designs.values()):
        reference["transmissibility"] = _response(judge.passive())
        reference["transmissibility"]["label"] = "passive"
    return Derived.from_dict(clean({"format": DERIVED_FORMAT, "key": key, "designs": designs,
                                    "reference": reference}))


def _merged(limits_list):
    """One ``limits`` mapping imposing every requirement any of ``limits_list`` imposes."""
    out = {}
    for lim in limits_list:
        out.update({k: v for k, v in lim.items() if v not in (None, False)})
    return out


def _shown(point, record, fixed_limits):
    """(role, result, trajectory, stored requirement values, limits) of each shown design."""
    res = record.result
    if record.mode == "fixed":
        return [("fixed", res, record.trajectory, None, _merged(fixed_limits))] if record.status == "simulated" else []
    out, limits = [], (point.config or {}).get("limits") or {}
    paper = record.paper
    if paper and paper.realizable:
        out.append(("paper", paper, record.paper_trajectory, paper.requirements, limits))
    if res and record.status in SHOWN_TUNED and res.gains is not None:
        traj = record.trajectory if res.metrics is not None else None
        out.append(("tuned", res, traj, res.requirements if traj is not None else None,
                    limits if traj is not None else {}))
    return out


def _response(evaluation):
    from dobtune.analysis.frequency import transmissibility

    tr = transmissibility(evaluation)
    return None if tr is None else tr.to_dict()


def _stationary(evaluation, road):
    from dobtune.analysis.frequency import stationary_metrics

    return stationary_metrics(evaluation, road)
