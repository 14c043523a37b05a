"""One road's simulation inside the tuning NLP: what it must integrate and its CasADi expressions.

:func:`road_plan` decides what the NLP needs from one road's (batched) simulation: the
integrals of its RMS terms, the peak-limited signals on the grid (or their KS aggregates) and the
states at T. :func:`simulate_road` builds the simulation for the scenarios' cars and returns those
expressions per car; tune.nlp turns them into the objective and the constraint rows.

Imports the base, model and sim layers.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from dobtune.model.vehicle import LIFT_OFF_SIDE, car_vector
from dobtune.tune.constraints import rms_limit_terms
from dobtune.sim.sensitivity import AggregateSimulation, SignalSimulation, StateSimulation

#: objective terms and the quadrature each one is the RMS of
RMS_QUADRATURE = {"acc_rms": "acc", "force_rms": "force", "tire_load_rms": "tire_load",
                  "susp_travel_rms": "travel", "acc_wk_rms": "acc_wk"}


@dataclass(frozen=True)
class RoadPlan:
    """What one road's simulation must give the NLP.

    Attributes
    ----------
    rms_terms : tuple of str
        RMS values taken from the simulation's integrals (:data:`RMS_QUADRATURE` keys): the
        objective's terms and the tire-load RMS limit, unless they are stationary.
    integrals : tuple of str
        The quadratures those need, in the loop's order (the rows of the simulation's Q).
    peaks : tuple of (str, str, int)
        Peak limits: (row name, signal, sense); sense 0 is two-sided (|v| <= limit), +-1 one
        side alone, sense*v <= limit (tire contact: LIFT_OFF_SIDE = +1, tire_load <= static load).
    signals : tuple of str
        The peak-limited signals, each once.
    need_states : bool
        The states at T are needed (rest at the end).
    ks_inside : bool
        The simulation callback returns the signals' KS aggregates (forward sensitivities,
        aggregate constraints, signals linear in [x; r], two-sided limits only, no states).
    """

    rms_terms: tuple
    integrals: tuple
    peaks: tuple
    signals: tuple
    need_states: bool
    ks_inside: bool


def road_plan(problem, settings, loop, scenarios=None):
    """The :class:`RoadPlan` of ``problem`` (a TuningProblem) under ``settings`` on ``loop``, for
    the ``scenarios`` simulated on it (default: the problem's)."""
    lim = problem.limits
    scenarios = scenarios or problem.scenario_list()
    rms_terms = []
    for sc in scenarios:
        if not problem.is_stationary(sc):  # its objective and RMS requirements from the integrals
            rms_terms += [t for t, wt in problem.weights_at(sc) if wt > 0]
            rms_terms += rms_limit_terms(problem.scenario_limits(sc))
    rms_terms = list(dict.fromkeys(rms_terms))
    integrals = tuple(q for q in loop.quad_names if any(RMS_QUADRATURE[t] == q for t in rms_terms))
    # tire contact is the lift-off side of tire_load alone, tire_load <= static load (implied
    # by the two-sided tire_load limit when that is on)
    peaks = [("travel", "travel", 0), ("force", "force", 0)]
    peaks += [("tire_load", "tire_load", 0)] if lim.tire_load else []
    peaks += [("tire_contact", "tire_load", LIFT_OFF_SIDE)] if lim.tire_contact and not lim.tire_load else []
    need_states = lim.rest_at_end is not None
    ks_inside = (settings.sensitivity == "forward" and loop.signal_matrix_family is not None
                 and settings.constraints != "pointwise" and not need_states
                 and all(sense == 0 for _, _, sense in peaks))
    return RoadPlan(tuple(rms_terms), integrals, tuple(peaks),
                    tuple(dict.fromkeys(sig for _, sig, _ in peaks)), need_states, ks_inside)


def peak_limit(limits, vehicle, signal):
    """The limit a peak-limited ``signal`` is divided by: the travel and force limits, the
    car's static load for the tire load."""
    return {"travel": limits.travel, "force": limits.force, "tire_load": vehicle.static_load}[signal]


@dataclass
class RoadSimulation:
    """CasADi expressions of one road's simulation, per car j (the scenarios' order).

    Attributes
    ----------
    signals : list of dict
        {signal: its row over the grid, or (``ks_inside``) its KS aggregate of signal / limit}.
    integrals : MX [len(plan.integrals), cars]
    states_end : list of MX or None
        y (4) at T per car, when the plan needs the states.
    road_end : float
        The road height at T, m.
    cars : DM [5, cars]
    callbacks : list
        Python callbacks CasADi does not own: the NLP must keep them alive.
    """

    signals: list
    integrals: object
    states_end: list
    road_end: float
    cars: object
    callbacks: list


def simulate_road(loop, plan, problem, settings, vehicles, theta):
    """The :class:`RoadSimulation` of the loop vector ``theta`` (MX) for ``vehicles`` (one per
    scenario on this road), from rest over the problem's horizon, one batched integration.

    With forward sensitivities CVODES integrates the sensitivity equations as states (a
    DifferentiableSimulation); otherwise CasADi differentiates the integrators itself.
    """
    # A design so stiff that CVODES needs more than max_steps steps per road piece fails
    # fast; IPOPT treats that as an evaluation error and shortens its step.
    options = replace(problem.options, max_num_steps=settings.max_steps)
    cars = ca.DM(np.column_stack([car_vector(v) for v in vehicles]))
    grid = options.grid()
    r_grid = np.asarray(loop.road(grid), dtype=float).reshape(1, -1)
    callbacks = []
    if settings.sensitivity == "forward":
        limits = [[peak_limit(problem.limits, v, s) for v in vehicles] for s in plan.signals]
        F = _sensitivity_simulation(loop, plan, options, np.array(cars), limits, settings.ks_rho)
        callbacks.append(F)
        X, Q = F(theta)
    else:
        m = len(vehicles)
        F = (loop.symbolic_batch(options, m, settings.sensitivity) if m > 1
             else loop.symbolic(options, settings.sensitivity, family=True))
        X, Q = F(ca.DM.zeros(loop.nx, m), ca.repmat(theta, 1, m), cars)
        Q = Q[[loop.quad_names.index(q) for q in plan.integrals], :]
    N = grid.size
    states_end = ([X[:4, j * N + N - 1] for j in range(len(vehicles))] if plan.need_states
                  else [None] * len(vehicles))
    signals = _car_signals(loop, plan, settings, X, theta, cars, r_grid)
    return RoadSimulation(signals, Q, states_end, float(r_grid[0, -1]), cars, callbacks)


def _sensitivity_simulation(loop, plan, options, cars, limits, rho):
    """The DifferentiableSimulation kind the plan needs: the KS aggregates of the limited signals
    over their limits ``limits`` [signal][car], the signals on the grid (not all states: fewer
    rows to differentiate), or the states."""
    if plan.ks_inside:
        return AggregateSimulation(loop, options, cars, plan.signals, rho, limits, quads=plan.integrals)
    if loop.signal_matrix_family is not None and plan.signals and not plan.need_states:
        return SignalSimulation(loop, options, cars, plan.signals, quads=plan.integrals)
    return StateSimulation(loop, options, cars, quads=plan.integrals)


def _car_signals(loop, plan, settings, X, theta, cars, r_grid):
    """Per car, {signal: row over the grid or KS aggregate} from the simulation's first output X
    (aggregates, signals or states, see :func:`_sensitivity_simulation`)."""
    m, N = cars.size2(), r_grid.shape[1]
    rows = [loop.signal_names.index(s) for s in plan.signals]
    Cf = loop.signal_matrix_family  # signals = C(gains, car) [x; r], or None
    if Cf is None:
        X = loop.signals_family.map(N * m)(X, ca.repmat(theta, 1, N * m), _repeat_columns(cars, N),
                                           ca.DM(np.tile(r_grid, (1, m))))[rows, :]
    ready = Cf is None or (settings.sensitivity == "forward" and not plan.need_states)
    out = []
    for j in range(m):
        S = X[:, j] if plan.ks_inside else X[:, j * N:(j + 1) * N]
        if not ready:
            S = ca.mtimes(Cf(theta, cars[:, j])[rows, :], ca.vertcat(S, ca.DM(r_grid)))
        out.append({s: S[i, :] for i, s in enumerate(plan.signals)})
    return out


def _repeat_columns(M, n):
    """Each column of M repeated n times, side by side (k columns -> k*n)."""
    M = ca.DM(M)
    return ca.horzcat(*[ca.repmat(M[:, j], 1, n) for j in range(M.size2())])
