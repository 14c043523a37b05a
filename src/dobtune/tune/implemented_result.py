"""What a tuning through an implementation returns: the best start verified on fresh numpy
loops of every scenario, as a :class:`~dobtune.tune.results.TuningResult` (with its
:class:`~dobtune.tune.results.ImplementedSummary`), the type every tuning returns.

Imports the base, model, sim and analysis layers and tune.problem / tune.results / tune.requirements.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from dobtune.analysis.implementation import ImplementedLoop, assess, ladder, stationary_metrics
from dobtune.model.road import Bump
from dobtune.model.vehicle import least_contact_change
from dobtune.tune.requirements import end_state
from dobtune.tune.results import (STATUS_FAILED, STATUS_INFEASIBLE, STATUS_OPTIMAL, STATUS_UNCONVERGED,
                                  ImplementedSummary, TuningResult)

#: why the theorem's conditions are off by default when tuning through an implementation
THEOREM_NOTE = ("the conditions lambda_j/omega > n_j*eps_j prove stability of the ideal continuous loop "
                "only; here the sampled loop's stability on every car is a constraint (certificate rows) "
                "verified by its eigenvalues, so they are off unless --theorem imposes them")
#: relative agreement required between the NLP's objective and the numpy re-simulation
VERIFY_RTOL = 1e-6
#: objective terms of the implemented loop, and the signal each one is the RMS of
TERM_SIGNALS = {"acc_rms": "acc", "susp_travel_rms": "travel", "tire_load_rms": "tire_load", "force_rms": "force",
                "acc_wk_rms": "acc_wk"}  # acc_wk: on a road that enters as an input


def _linear(impl):
    """``impl`` without its nonlinear parts and noise (what the NLP's bump simulation is)."""
    return replace(impl, actuator=replace(impl.actuator, saturation=None, rate_limit=None),
                   sensors=replace(impl.sensors, noise=(), quantization=()))


def time_road(problem, scenario):
    """The road of a scenario's (or the problem's: anything with a ``road``) time-domain rows and
    runs (peaks, tire contact, rest at the end, the ladder): its own,
    or for a stationary scenario (RMS terms on the random road's PSD) the paper's bump, the road
    the implementation model simulates exactly (``scenario`` may be the problem itself)."""
    return Bump() if problem.is_stationary(scenario) else scenario.road


def _expected_rms(spec, loop, lrun, term, stationary=None):
    """The RMS of a term on the linear bump run, with the noise's stationary mean square added
    (as the NLP: noise_in_objective); for a stationary problem the term of ``stationary`` (the
    exact stationary metrics on the road's PSD, noise included)."""
    if stationary is not None:
        return stationary[term]
    signal = TERM_SIGNALS[term]
    ms = lrun.integrals[signal] / lrun.t_end
    noise = loop.noise_mean_square(signal) if spec.noise_in_objective else None
    return math.sqrt(max(ms + (noise or 0.0), 0.0))  # 0 to rounding (the untuned passive car's force)


def _requirement_values(pb, spec, loop, lrun, sc, norm, stationary=None):
    """The achieved value of each requirement active on the scenario, on the verified loop."""
    lim, out = pb.scenario_limits(sc), {}
    if lim.tire_load_rms is not None:
        out["tire_load_rms"] = _expected_rms(spec, loop, lrun, "tire_load_rms", stationary)
    if lim.travel_rms is not None:
        out["susp_travel_rms"] = _expected_rms(spec, loop, lrun, "susp_travel_rms", stationary)
    if lim.tire_contact or lim.tire_load:
        out["tire_load_min"] = least_contact_change(lrun.signals["tire_load"])  # lift-off side
        out["tire_load_peak"] = float(np.max(np.abs(lrun.signals["tire_load"])))
        out["static_load"] = sc.vehicle.static_load
    if lim.decay_rate is not None:
        out["decay_rate"] = loop.moving_decay_rate()
    if lim.rest_at_end is not None:
        traj = _EndTrajectory(lrun.final[:4, None], loop.road(np.array([lrun.t_end])))
        out["rest_at_end"] = end_state(traj, sc.vehicle, norm["_end_scales"])
    return out


class _EndTrajectory:
    """The plant state and road at the end of a run, as :func:`end_state` reads a trajectory."""

    def __init__(self, states, road):
        self.states, self.road = states, np.atleast_1d(np.asarray(road, dtype=float))


def verify_scenarios(nlp, spec, gains):
    """Fresh numpy loops of the design on every scenario: a list of dicts (stable by the
    eigenvalues, spectral radius, the linear run's objective, the implemented run's metrics
    with saturation and noise, the margins, the noise-driven force RMS and the requirements)."""
    pb, out = nlp.problem, []
    lin = _linear(spec.implementation)
    for k, sc in enumerate(pb.scenario_list()):
        road = time_road(pb, sc)
        loop = ImplementedLoop(nlp.design, gains, spec.implementation, road, plant=sc.vehicle)
        stable = loop.stable()
        row = {"name": sc.name, "body_mass": sc.vehicle.Mb, "stable": stable,
               "spectral_radius": loop.spectral_radius(), "max_real_pole": loop.max_real_pole(),
               "objective": None, "metrics": None, "metrics_linear": None, "command_peak": None,
               "margins": None, "noise_force_rms": None, "noise_acc_rms": None}
        if stable:
            lrun = ImplementedLoop(nlp.design, gains, lin, road, plant=sc.vehicle).simulate(pb.options)
            st = stationary_metrics(loop, sc.road) if pb.is_stationary(sc) else None
            if st is not None:
                row["stationary"] = st
            row["metrics_linear"] = lrun.metrics()
            ms = loop.noise_mean_square("acc")
            row["noise_acc_rms"] = None if ms is None else math.sqrt(max(ms, 0.0))
            norm = nlp.normaliser_list[k]
            row["objective"] = sum(wt * _expected_rms(spec, loop, lrun, t, st) / norm[t]
                                   for t, wt in pb.weights_at(sc) if wt > 0)
            row["metrics"] = loop.simulate(pb.options).metrics()
            mg = loop.margins()
            row["margins"] = {"crossover": mg["crossover"], "gain": mg["gain_margin"],
                              "phase_deg": mg["phase_margin"], "delay_s": mg["delay_margin"]}
            row["noise_force_rms"] = loop.noise_force_rms()
            reqs = _requirement_values(pb, spec, loop, lrun, sc, norm, st)
            if reqs:
                row["requirements"] = reqs
        out.append(row)
    return out


def _honoured(pb, rows):
    """Every verified row within the limits and requirements the solver reported as met (the
    peaks on the scenarios with time-domain rows)."""
    for sc, r in zip(pb.scenario_list(), rows):
        lim = pb.scenario_limits(sc)
        m, q = r["metrics_linear"], r.get("requirements", {})
        ok = not pb.time_rows(sc) or (m["susp_travel_peak"] <= lim.travel and m["force_peak"] <= lim.force)
        ok = ok and (lim.tire_load_rms is None or q["tire_load_rms"] <= lim.tire_load_rms * (1 + 1e-6))
        ok = ok and (lim.travel_rms is None or q["susp_travel_rms"] <= lim.travel_rms * (1 + 1e-6))
        ok = ok and (not lim.tire_contact or q["tire_load_min"] >= -q["static_load"] * (1 + 1e-6))
        ok = ok and (not lim.tire_load or q["tire_load_peak"] <= q["static_load"] * (1 + 1e-6))
        ok = ok and (lim.decay_rate is None or q["decay_rate"] >= lim.decay_rate * (1 - 1e-6))
        ok = ok and (lim.rest_at_end is None or q["rest_at_end"] <= lim.rest_at_end * (1 + 1e-6))
        if not ok:
            return False
    return True


def _status(nlp, results, best, feasible, rows, rel):
    """(status, message) of the verified best start."""
    all_stable = all(r["stable"] for r in rows)
    if not feasible:
        viol = (f"violation {best.violation:.3g}" if math.isfinite(best.violation)
                else "its simulation overflows: violation not computable")
        return STATUS_INFEASIBLE, (f"no start found a design within the limits and stable on every car; the "
                                   f"least-violating one is shown ({viol}); it is not a tuned design. Its "
                                   f"sampled loop by the eigenvalues: {stability_summary(rows)}."
                                   + shortfalls(nlp.problem, rows))
    if not all_stable:
        return STATUS_FAILED, (f"the best design is unstable on a car by the eigenvalues, though its "
                               f"certificate said stable: {stability_summary(rows)}.")
    if rel > VERIFY_RTOL:
        return STATUS_FAILED, (f"the numpy re-simulation's objective differs from the solver's by {rel:.1e} "
                               f"(relative), more than {VERIFY_RTOL:.0e}.")
    if not _honoured(nlp.problem, rows):
        return STATUS_FAILED, "the re-simulated design breaks a limit the solver reported as met."
    if not best.converged:
        return STATUS_UNCONVERGED, (f"verified (objective agrees to {rel:.1e}, every car stable), but its "
                                    f"start did not converge ({best.status}).")
    return STATUS_OPTIMAL, (f"best of {len(results)} starts ({sum(r.converged for r in results)} converged); "
                            f"verified on fresh numpy loops (objective agrees to {rel:.1e}; every car stable "
                            f"by the eigenvalues).")


def conclude(nlp, results, seconds):
    """The best start, verified on fresh numpy loops of every scenario: a :class:`TuningResult`
    whose ``as_dict()`` is what `tune --implementation --json` prints."""
    from dobtune.sim.evaluation import evaluate
    from dobtune.tune.verify import best_start

    pb, spec = nlp.problem, nlp.transcription.spec
    best, feasible = best_start(results)
    gains = pb.family.gains_from_vector(best.gains)
    rows = nlp.transcription.verify(nlp, gains)
    agg = np.mean if pb.aggregate == "mean" else np.max
    all_stable = all(r["stable"] for r in rows)
    f_check = float(agg([r["objective"] for r in rows])) if all_stable else math.nan
    rel = abs(f_check - best.objective) / max(abs(best.objective), 1e-12) if all_stable else math.inf
    status, msg = _status(nlp, results, best, feasible, rows, rel)
    ideal = evaluate(pb.controller, gains, pb.coordinates, observer=pb.observer, vehicle=pb.vehicle,
                     road=pb.road, options=pb.options, omega=pb.omega, gain_cap=pb.gain_cap, levelling=pb.levelling)
    k_nom = nominal_index(pb)
    nominal = rows[k_nom]
    steps = _typical_rungs(nlp.design, gains, spec, pb) if all_stable else []
    summary = ImplementedSummary(
        implementation=spec.implementation.name, tuning=spec.as_dict(), objective_check=f_check,
        acc_rms=nominal["metrics"]["acc_rms"] if nominal["metrics"] else None,
        acc_rms_passive=nlp.normaliser_list[k_nom]["acc_rms"],
        acc_rms_ideal=ideal.metrics["acc_rms"] if ideal.metrics else None,
        ladder=[r.as_dict() for r in steps], theorem_note=THEOREM_NOTE)
    constraints = {name: float(v) for name, v in zip([g[0] for g in nlp.groups], _group_values(nlp, best))}
    reqs = [dict(r["requirements"], scenario=r["name"]) for r in rows if r.get("requirements")]
    return TuningResult(status, gains, ideal.metrics, constraints, results, best, ideal, msg, pb, nlp.settings,
                        seconds, scenario_results=rows, requirements=reqs or None, implemented=summary)


def nominal_index(pb):
    """The scenario of the design car (the middle body mass) on the first road of the problem:
    its bump run is the result's ``acc_rms``."""
    scen = pb.scenario_list()
    same = [k for k, sc in enumerate(scen) if sc.vehicle.Mb == pb.vehicle.Mb]
    timed = [k for k in same if pb.time_rows(scen[k]) and not pb.is_stationary(scen[k])]
    return (timed or same or [len(scen) // 2])[0]


def shortfalls(pb, rows):
    """' It misses: decay rate 1.84 1/s (required 3) on body mass -20%; ...' for the requirements
    the verified rows miss (empty when none)."""
    out = []
    for sc, r in zip(pb.scenario_list(), rows):
        lim, q = pb.scenario_limits(sc), r.get("requirements") or {}
        if lim.decay_rate is not None and q.get("decay_rate", math.inf) < lim.decay_rate:
            out.append(f"decay rate {q['decay_rate']:.3g} 1/s (required {lim.decay_rate:g}) on {r['name']}")
        if lim.tire_load_rms is not None and q.get("tire_load_rms", 0.0) > lim.tire_load_rms:
            out.append(f"tire-load RMS {q['tire_load_rms']:.4g} N (limit {lim.tire_load_rms:g}) on {r['name']}")
        if lim.travel_rms is not None and q.get("susp_travel_rms", 0.0) > lim.travel_rms:
            out.append(f"travel RMS {q['susp_travel_rms']:.4g} m (limit {lim.travel_rms:g}) on {r['name']}")
    return f" It misses: {'; '.join(out)}." if out else ""


def stability_summary(rows):
    """'body mass -20%: spectral radius 1.2 (unstable); ...' for the verified rows of :func:`conclude`."""
    return "; ".join(f"{r['name']}: spectral radius {r['spectral_radius']:.6g} "
                     f"({'stable' if r['stable'] else 'unstable'})" for r in rows)


def _group_values(nlp, best):
    _, g = nlp.evaluate_fg(nlp.to_w(np.asarray(best.gains)[nlp.index]))
    g = np.asarray(g, dtype=float).ravel()
    return [float(np.max(g[s:s + n])) for _, s, n in nlp.groups]


def _typical_rungs(design, gains, spec, pb):
    """The ladder's rungs that the implementation contains: its rate with and without its delay,
    its actuator, the body-mass rungs, and the implementation itself."""
    impl = spec.implementation
    names = {f"{impl.rate_hz / 1000:g} kHz", f"{impl.rate_hz / 1000:g} kHz, 1 sample delay",
             "body mass -20%", "body mass +20%"}
    if impl.actuator.bandwidth_hz:
        names.add(f"actuator {impl.actuator.bandwidth_hz:g} Hz ({impl.actuator.observer_force} force)")
    road = time_road(pb, pb)  # the problem's own road, or the bump of a stationary problem
    rungs = [r for r in ladder(design.vehicle, road) if r.name in names or r.name == impl.name]
    if all(r.name != impl.name for r in rungs):
        rungs.append(impl)
    return [assess(design, gains, r, pb.options, road=road) for r in rungs]
