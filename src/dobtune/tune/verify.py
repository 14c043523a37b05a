"""Verification of a tuning's best start: fresh re-simulations, the constraint table, the status.

Imports the base, model and sim layers and the other tune modules.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dobtune.errors import SimulationError
from dobtune.sim.evaluation import CHECK_ABSTOL, CHECK_RELTOL, check_options, evaluate
from dobtune.sim.metrics import compute_metrics
from dobtune.model.vehicle import car_vector, contact_margin, least_contact_change
from dobtune.tune.judge import problem_notes
from dobtune.tune.problem import _scenario_objective
# the judging of values against requirements is numpy-free (a report reads it): re-exported here
from dobtune.sim.judging import (REQUIREMENT_UNITS, requirement_cells, requirement_entries,  # noqa: F401
                                  requirement_unit)
from dobtune.tune.requirements import decay_rate, end_scales, end_state
from dobtune.tune.results import (STATUS_FAILED, STATUS_INFEASIBLE, STATUS_OPTIMAL, STATUS_UNCONVERGED,
                                  TuningResult)

#: relative agreement required between the NLP's objective and the independent re-simulation
VERIFY_RTOL = 1e-4
#: an unconverged best start yields to a converged one whose objective is this close (relative)
SAME_OPTIMUM_RTOL = 1e-5


def achieved(problem, loop, gains, scenario, traj, norm):
    """The requirements' values of a design on one scenario (whether or not they are imposed):
    decay_rate (1/s, numpy eigenvalues of the loop), tire_load_rms (N; stationary problems: the
    stationary value from the road's PSD), susp_travel_rms (m, likewise), tire_load_min (N, on
    the grid: the least dynamic change of the contact force, -max(tire_load),
    :func:`~dobtune.model.vehicle.least_contact_change`), contact_margin (the fraction of the
    static load left in the contact force at its least; < 0: the tire lifts off) and end_state
    (see :func:`dobtune.tune.requirements.end_state`)."""
    static = scenario.vehicle.static_load
    tl_min = least_contact_change(traj.signals["tire_load"])
    if problem.stationary or getattr(scenario, "stationary", False):
        st = _stationary_values(problem, loop, gains, scenario)
        tl_rms, tr_rms = st["tire_load_rms"], st["susp_travel_rms"]
    else:
        tl_rms = compute_metrics(traj)["tire_load_rms"]
        tr_rms = math.sqrt(traj.integrals["travel"] / traj.options.t_end)
    return {"decay_rate": decay_rate(loop, loop.design.loop_vector(gains), car_vector(scenario.vehicle)),
            "tire_load_rms": tl_rms, "tire_load_min": tl_min, "contact_margin": contact_margin(tl_min, static),
            "end_state": end_state(traj, scenario.vehicle, norm["_end_scales"]), "susp_travel_rms": tr_rms}


#: constraint-table entries that are per scenario in a robust tuning (named name[scenario])
PER_SCENARIO = ("susp_travel_peak", "force_peak", "tire_load_peak", "tire_load_rms", "tire_load_min",
                "decay_rate", "end_state", "susp_travel_rms")


@dataclass(frozen=True)
class Judging:
    """What judging a fixed design's requirements needs besides the design (a TuningProblem has
    both): the stationary tire-load RMS or the simulated one, and the observer of that loop."""

    stationary: bool = False
    observer: object = None


def design_values(judging, evaluation, scenario, passive_traj):
    """:func:`achieved` of a simulated fixed design (the paper's gains, a family's defaults, a
    study's fixed point) on ``scenario``: rest at the end against the passive car's peaks
    ``passive_traj`` on the same scenario. ``judging``: a TuningProblem, or anything with its
    ``stationary`` and ``observer``."""
    norm = {"_end_scales": end_scales(passive_traj, scenario.vehicle)}
    return achieved(judging, evaluation.loop, evaluation.gains, scenario, evaluation.assessment.trajectory, norm)


def design_requirements(problem, evaluation, passive_traj):
    """A design's imposed requirements on ``problem``'s first scenario, judged as a tuning judges
    them (:func:`requirement_entries` of :func:`design_values`): fixed designs beside tuned ones.
    None when no requirement is imposed or the design was refused."""
    if not problem.limits.requirements() or not evaluation.realizable:
        return None
    sc = problem.scenario_list()[0]
    values = design_values(problem, evaluation, sc, passive_traj)
    return requirement_entries(problem.limits, dict(values, static_load=sc.vehicle.static_load))


def _constraint_table(problem, metrics, diagnostics, design, gains, traj, values=None, scenario=None):
    """The constraint table of a design on ``scenario`` (None: the problem's own limits): its
    limits (the peaks where the scenario has time-domain rows), the gain cap, the imposed
    requirements and the theorem's conditions, each {'value', 'limit'[, 'sense']}."""
    lim = problem.limits if scenario is None else problem.scenario_limits(scenario)
    out = {}
    if scenario is None or problem.time_rows(scenario):
        out = {"susp_travel_peak": {"value": metrics["susp_travel_peak"], "limit": lim.travel},
               "force_peak": {"value": metrics["force_peak"], "limit": lim.force}}
    out["max_abs_gain"] = {"value": diagnostics.max_abs_gain, "limit": problem.gain_cap}
    if lim.tire_load:
        out["tire_load_peak"] = {"value": float(np.max(np.abs(traj.signals["tire_load"]))),
                                  "limit": problem.vehicle.static_load}
    if values is not None:  # the requirements, each when it is imposed
        out.update(requirement_entries(lim, values))
    if problem.theorem and design.young_counts:
        om = design.coordinates.omega
        v = design.vector(gains)  # [c1..c4, lambda1, lambda2, eps1, eps2, ...] (dobc, dobc-reference)
        for j, n in enumerate(design.young_counts):
            out[f"theorem{j + 1}"] = {"value": float(v[4 + j]) / om, "limit": n * float(v[6 + j]),
                                      "sense": ">"}
    return out


def honoured(constraints):
    """Every entry of a constraint table ({name: {'value', 'limit'[, 'sense']}}) met."""
    for c in constraints.values():
        if c["value"] is None:
            return False
        if c.get("sense") == ">":
            if not c["value"] > c["limit"]:
                return False
        elif c["value"] > c["limit"]:
            return False
    return True


def _requirement_values(reqs, scen):
    """The achieved requirement values of the design: one scenario's, or per scenario and worst."""
    if not reqs:
        return None
    clean = [{k: v for k, v in r.items() if k != "static_load"} for r in reqs]
    if len(clean) == 1:
        return clean[0]
    worst = {k: (min if k in ("decay_rate", "tire_load_min", "contact_margin") else max)(r[k] for r in clean)
             for k in clean[0]}
    return dict(worst, scenarios={sc.name: r for sc, r in zip(scen, clean)})


def _stationary_values(problem, loop, gains, scenario):
    """numpy's stationary RMS values of the design on the scenario's ISO road (an independent
    check of the NLP's CasADi quadrature)."""
    from dobtune.analysis.frequency import LinearModel, stationary_rms
    from dobtune.sim.simulate import ClosedLoop

    wk = ClosedLoop(loop.design, plant=scenario.vehicle, observer=problem.observer, road=scenario.road,
                    weighting="wk")
    return stationary_rms(LinearModel.of(wk, gains), scenario.road)


def stationary_objective(problem, loop, gains, scenario, norm):
    """The per-scenario stationary objective (force_rms normalised by the force limit)."""
    m = _stationary_values(problem, loop, gains, scenario)
    return sum(w * m[t] / norm[t] for t, w in problem.weights_at(scenario) if w > 0)


def evaluate_scenarios(problem, gains, *, weighting=None):
    """The design on every scenario of ``problem`` (fresh closed loops): a list of Evaluation."""
    pb = problem
    return [evaluate(pb.controller, gains, pb.coordinates, observer=pb.observer, vehicle=pb.vehicle,
                     road=sc.road, options=pb.options, omega=pb.omega, gain_cap=pb.gain_cap,
                     plant=sc.vehicle, weighting=weighting, levelling=pb.levelling)
            for sc in pb.scenario_list()]


def best_start(results):
    """The best start of a multi-start and the feasible ones: (StartResult, list)."""
    feasible = [r for r in results if r.feasible]
    if feasible:
        # ties (to solver tolerance) go to the earliest start, so reruns pick the same one
        fmin = min(r.objective for r in feasible)
        best = next(r for r in feasible if r.objective <= fmin + 1e-9 * max(1.0, abs(fmin)))
        if not best.converged:
            # a start that converged to the same objective (to SAME_OPTIMUM_RTOL) reached it too
            best = next((r for r in feasible if r.converged and r.objective
                         <= fmin + SAME_OPTIMUM_RTOL * max(1.0, abs(fmin))), best)
    else:
        cands = [r for r in results if math.isfinite(r.violation)] or results
        best = min(cands, key=lambda r: r.violation)
    return best, feasible


def _conclude(nlp, results, seconds, *, weighting=None):
    """The best start verified by CVODES (``weighting`` 'wk': with the Wk filter, whether or not
    the objective uses it) as a :class:`TuningResult`."""
    pb, st = nlp.problem, nlp.settings
    best, feasible = best_start(results)
    gains = pb.family.gains_from_vector(best.gains)
    scen = pb.scenario_list()
    multi = len(scen) > 1
    evs = evaluate_scenarios(pb, gains, weighting=nlp.weighting or weighting)
    ev = evs[0]
    thm = ev.theorem_conditions

    def result(status, metrics, cons, message, per=None):
        r = TuningResult(status, gains, metrics, cons, results, best, ev, message, pb, st, seconds, thm)
        r.scenario_results = per or []
        r.requirements = _requirement_values(reqs, scen)
        r.notes = problem_notes(r, nlp.normaliser_list[0].get("tire_load_rms"))
        return r

    reqs = []

    bad = next((e for e in evs if not e.realizable), None)
    if bad is not None and not feasible:
        return result(STATUS_INFEASIBLE, None, {},
                      "no start found a design within the limits; the least-violating one "
                      f"(violation {best.violation:.3g} of the limits) cannot even be computed: "
                      f"{bad.assessment.reason} It is not a tuned design.")
    if bad is not None:
        return result(STATUS_FAILED, None, {}, bad.assessment.reason if bad.status == "unverified" else
                      f"the best design does not pass the realizability check: {bad.assessment.reason}")
    cons, per, reqs = {}, [], []
    for k, (sc, e) in enumerate(zip(scen, evs)):
        reqs.append(dict(achieved(pb, e.loop, gains, sc, e.assessment.trajectory, nlp.normaliser_list[k]),
                         static_load=sc.vehicle.static_load))
        c = _constraint_table(pb, e.metrics, e.assessment.diagnostics, nlp.design, gains,
                              e.assessment.trajectory, reqs[-1], sc)
        cons.update({(f"{k}[{sc.name}]" if multi and k in PER_SCENARIO else k): v for k, v in c.items()})
        per.append({"name": sc.name, "metrics": e.metrics, "vehicle": sc.vehicle.to_mapping(),
                    "road": sc.road.describe()})
    m = ev.metrics
    if not feasible:
        return result(STATUS_INFEASIBLE, m, cons,
                      "no start found a design within the limits; the least-violating one is "
                      f"shown (violation {best.violation:.3g} of the limits); it is not a tuned design.", per)
    # Independent verification: freshly built integrators at the fixed tight tolerances.
    f_checks, cons_ok = [], honoured(cons)
    for k, (sc, e) in enumerate(zip(scen, evs)):
        try:
            tight = e.loop.simulate(gains, check_options(pb.options), fresh=True,
                                  max_step=e.loop.road.shortest_feature / 2)
        except SimulationError as err:
            return result(STATUS_FAILED, m, cons, f"the verification re-simulation failed: {err}", per)
        mt = compute_metrics(tight)
        norm = nlp.normaliser_list[k]
        if pb.is_stationary(sc):  # numpy's own stationary RMS (not the NLP's CasADi function)
            f_checks.append(stationary_objective(pb, e.loop, gains, sc, norm))
        else:
            f_checks.append(_scenario_objective(pb, mt, tight, norm, pb.weights_at(sc)))
        per[k]["objective"] = f_checks[-1]
        tight_values = dict(achieved(pb, e.loop, gains, sc, tight, norm), static_load=sc.vehicle.static_load)
        cons_ok = cons_ok and honoured(_constraint_table(pb, mt, e.assessment.diagnostics,
                                                          nlp.design, gains, tight, tight_values, sc))
    f_check = float(np.mean(f_checks)) if pb.aggregate == "mean" else float(np.max(f_checks))
    rel = abs(f_check - best.objective) / max(abs(best.objective), 1e-12)
    if rel > VERIFY_RTOL:
        return result(STATUS_FAILED, m, cons, f"the re-simulated objective differs from the solver's by "
                      f"{rel:.1e} (relative), more than {VERIFY_RTOL:.0e}.", per)
    if not cons_ok:
        return result(STATUS_FAILED, m, cons, "the re-simulated design breaks a limit the solver "
                      "reported as met.", per)
    n_conv = sum(r.converged for r in results)
    verified = (f"verified by a fresh integrator at reltol {CHECK_RELTOL:g}, abstol {CHECK_ABSTOL:g} "
                f"(objective agrees to {rel:.1e})")
    if not best.converged:
        # within the limits and verified, but no start converged to it: not an optimum
        return result(STATUS_UNCONVERGED, m, cons, f"best of {len(results)} starts ({n_conv} converged), "
                      f"but its start did not converge ({best.status}); {verified}. More iterations "
                      "(max_iter) or time (max_seconds) may improve it.", per)
    return result(STATUS_OPTIMAL, m, cons, f"best of {len(results)} starts ({n_conv} converged); "
                  f"{verified}.", per)
