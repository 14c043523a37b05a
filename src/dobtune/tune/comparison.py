"""The tuned-versus-paper comparison under the same limits (what `dobtune tune` prints).

Imports the base, model and sim layers and the other tune modules.
"""
from __future__ import annotations

from dataclasses import dataclass, asdict

from dobtune.model.design import Gains
from dobtune.sim.evaluation import evaluate
from dobtune.sim.metrics import tuned_source
from dobtune.tune.problem import TuningProblem
from dobtune.tune.results import STATUS_OPTIMAL
from dobtune.tune.settings import SolverSettings
from dobtune.tune.verify import honoured, design_requirements, requirement_entries


@dataclass
class ComparisonRow:
    """One line of the tuned-versus-paper comparison."""

    label: str
    controller: str
    coordinates: str
    source: str
    status: str
    gains: dict | None
    metrics: dict | None
    within_limits: bool | None
    reason: str | None = None
    #: tuned rows: the free gains on a bound of their search box ({name: 'lower' | 'upper'})
    at_bounds: dict | None = None
    #: the imposed requirements judged on this design ({name: {'value', 'limit'[, 'sense']}},
    #: dobtune.tune.verify.requirement_entries); None when none is imposed
    requirements: dict | None = None

    def as_dict(self):
        d = asdict(self)
        if d["requirements"] is None:  # no requirement: the row as it always was
            del d["requirements"]
        return d


def _within(problem, metrics, requirements=None):
    """Within the travel and force limits and every imposed requirement (None without metrics)."""
    if metrics is None:
        return None
    lim = problem.limits
    return bool(metrics["susp_travel_peak"] <= lim.travel and metrics["force_peak"] <= lim.force
                and honoured(requirements or {}))


def _row_from_evaluation(problem, ev, source, passive_traj):
    reqs = design_requirements(problem, ev, passive_traj)
    return ComparisonRow(ev.label, ev.controller, ev.coordinates, source,
                         ev.status, ev.gains_dict(), ev.metrics,
                         _within(problem, ev.metrics, reqs), ev.assessment.reason, requirements=reqs)


def _tuned_requirements(res):
    """The imposed requirements of a tuning's design, from its achieved values (the worst
    scenario's in a robust tuning)."""
    pb = res.problem
    if not pb.limits.requirements() or not res.requirements or res.metrics is None:
        return None
    static = min(sc.vehicle.static_load for sc in pb.scenario_list())  # the strictest contact limit
    return requirement_entries(pb.limits, dict(res.requirements, static_load=static))


def _row_from_tuning(res):
    pb = res.problem
    ev = res.evaluation
    label = f"{pb.controller} ({pb.coordinates})" if pb.family.recursion else pb.controller
    reqs = _tuned_requirements(res)
    return ComparisonRow(label, pb.controller, pb.coordinates,
                         tuned_source(res.status), res.status, ev.gains_dict() if ev else None, res.metrics,
                         _within(pb, res.metrics, reqs), None if res.status == STATUS_OPTIMAL else res.message,
                         res.at_bounds, reqs)


def comparison(problem, settings=None, *, progress=None, tuned=None):
    """The comparison users need (passive; backstepping paper and tuned; dobc paper and tuned).

    For a family outside the recursion (the baselines): passive, the family at its defaults and
    tuned (see :func:`_baseline_comparison`).

    Both controllers are tuned under the limits of ``problem``: the conventional law on c only
    in physical coordinates, the proposed law as ``problem`` says (or scaled coordinates when
    ``problem`` is a backstepping problem). ``tuned`` maps controller -> TuningResult already
    computed. Returns (rows, {controller: TuningResult}).
    """
    from dobtune import tune as package  # tune() looked up where tests and callers patch it

    settings = settings or SolverSettings()
    tuned = dict(tuned or {})
    if not problem.family.recursion:
        return _baseline_comparison(problem, settings, tuned, progress, package)
    common = dict(vehicle=problem.vehicle, road=problem.road, options=problem.options,
                  limits=problem.limits, weights=problem.weights, gain_cap=problem.gain_cap)
    if "backstepping" not in tuned:
        pb = problem if problem.controller == "backstepping" else TuningProblem(
            controller="backstepping", coordinates="physical", **common)
        tuned["backstepping"] = package.tune(pb, settings, progress=progress)
    if "dobc" not in tuned:
        pb = problem if problem.controller == "dobc" else TuningProblem(
            controller="dobc", coordinates="scaled", observer=problem.observer,
            theorem=problem.theorem, **common)
        tuned["dobc"] = package.tune(pb, settings, progress=progress)
    paper = Gains()
    kw = dict(vehicle=problem.vehicle, road=problem.road, options=problem.options,
              gain_cap=problem.gain_cap)
    passive = evaluate("passive", paper, **kw)
    ptraj = passive.assessment.trajectory
    rows = [
        _row_from_evaluation(problem, passive, "-", ptraj),
        _row_from_evaluation(problem, evaluate("backstepping", paper, "physical", **kw), "paper", ptraj),
        _row_from_tuning(tuned["backstepping"]),
        _row_from_evaluation(problem, evaluate("dobc", paper, "physical", observer=problem.observer, **kw),
                             "paper", ptraj),
        _row_from_tuning(tuned["dobc"]),
    ]
    return rows, tuned


def _baseline_comparison(problem, settings, tuned, progress, package):
    """A baseline family's comparison: the passive car, the family at its default gains
    (source ``default``) and tuned, under the same limits (the paper's laws are tuned by their own
    ``dobtune tune --controller backstepping|dobc``)."""
    name = problem.controller
    if name not in tuned:
        tuned[name] = package.tune(problem, settings, progress=progress)
    kw = dict(vehicle=problem.vehicle, road=problem.road, options=problem.options,
              gain_cap=problem.gain_cap)
    passive = evaluate("passive", None, **kw)
    ptraj = passive.assessment.trajectory
    rows = [_row_from_evaluation(problem, passive, "-", ptraj)]
    if name != "passive":
        rows.append(_row_from_evaluation(problem, evaluate(name, None, **kw), "default", ptraj))
    rows.append(_row_from_tuning(tuned[name]))
    return rows, tuned
