"""The NLP of a tuning problem: log-gain variables, simulation, objective, constraints, IPOPT.

Imports the base, model and sim layers and tune.problem / tune.settings / tune.results.

Decision variables are the natural logarithms of the free gains (a family's signed parameters,
statefb's and the passive car's: value / the largest magnitude of its box). The objective is body
acceleration RMS (or a weighted sum of normalised RMS values) from the CVODES quadratures; the
travel and force limits are enforced at every point of the output grid, the same grid the
reported peaks are taken on, so a tuned design's re-simulated peaks honour them directly.
Gradients come from CasADi differentiating through CVODES (forward sensitivities, measured
faster than adjoint here: see bench/bench_tune.py).
"""
from __future__ import annotations

import contextlib
import math
import time

import casadi as ca
import numpy as np

from dobtune import _casadi, interrupt
from dobtune.errors import InputError, SimulationError
from dobtune.model.design import Design
from dobtune.model.vehicle import car_vector
from dobtune.sim.evaluation import evaluate
from dobtune.sim.simulate import ClosedLoop
from dobtune.tune.constraints import BACKOFF, Constraints
from dobtune.tune.problem import DECAY_MARGIN
from dobtune.tune.requirements import decay_function, end_scales
from dobtune.tune.results import CONVERGED_STATUSES, StartResult
from dobtune.tune.roadsim import RMS_QUADRATURE, peak_limit, road_plan, simulate_road
from dobtune.tune.settings import SolverSettings
from dobtune.tune.starts import project

#: the decay-rate rows measure the poles in units of this fraction of sigma (the Lienard-Chipart
#: conditions do not depend on it; 1e-3 measured worse: rows too large, IPOPT ran out of iterations;
#: relative rows (DECAY_RELATIVE) depend on it only through the floor of their denominator)
DECAY_SCALE = 1e-2
#: the decay-rate formulation (dobtune.tune.requirements.DECAY_FORMS; bench/bench_decay.py compares)
DECAY_FORM = "lienard"
#: the decay rows relative to the unshifted loop's (dobtune.tune.requirements.decay_function;
#: bench/bench_decay.py: without, skyhook at sigma = 3 and dobc at 50 kept their starts)
DECAY_RELATIVE = True
#: IPOPT iterations at most of the projection of a start onto the decay-rate rows (TuningNLP.solve)
DECAY_START_ITER = 100
#: the projection keeps its rows this far inside their bounds (rows of order one). Measured
#: (one start, T = 3 s unless said): 1e-4 (on the boundary) left statefb at sigma = 3 unconverged
#: at 0.83 (IPOPT's first step left the stable designs); 0.05 left backstepping at 145 (T = 1 s)
#: unconverged after 168 iterations; 0.01 converges both (22 and 55 iterations)
PROJECTION_MARGIN = 0.01
#: row groups that need no simulation: what the projection of a start keeps
ALGEBRAIC_ROWS = ("decay_rate", "gain_cap", "theorem")


class CvodesTranscription:
    """The default transcription: every scenario simulated by CVODES with forward sensitivities
    (:meth:`TuningNLP._simulate_scenarios`), solved start by start (:meth:`TuningNLP.solve_start`).

    A transcription is what differs between the tuning methods: ``build(nlp, scenarios, theta)``
    returns the per-scenario objectives and the loops ({scenario index: loop}) and adds the
    scenarios' rows through ``nlp.constraints``
    (the one :class:`~dobtune.tune.constraints.Constraints` builder); ``finish(nlp)`` runs once the
    solver exists; ``solve(nlp, theta0, deadline)`` runs one start (a :class:`StartResult`).
    """

    name = "cvodes"

    def build(self, nlp, scenarios, theta):
        return nlp._simulate_scenarios(scenarios, theta), nlp.loops

    def finish(self, nlp):
        """Nothing beyond the solver."""

    def solve(self, nlp, theta0, deadline=None):
        return nlp.solve_start(theta0, deadline)


def check_normalisers(norm, weights, scenario, t_end):
    """Every objective term is divided by the passive car's value on the same road: one that is
    zero or not finite (a horizon that ends before the road acts) makes the objective undefined,
    so it is refused up front (one line, exit 2) rather than left to IPOPT's invalid numbers."""
    for term, wt in weights:
        v = norm.get(term)
        if wt > 0 and v is not None and not (math.isfinite(v) and v > 0):
            raise InputError(f"the passive car's {term} on scenario '{scenario.name}' over [0, {t_end:g}] s is "
                             f"{v:g}, and the objective is normalised by it", key="t_end",
                             expected="a horizon over which the road moves the car (e.g. the bump inside [0, T])",
                             found=f"T = {t_end:g} s")


class TuningNLP:
    """The NLP of a :class:`TuningProblem`, built once: CasADi functions and an IPOPT solver.

    The constructor runs the steps in order: :meth:`_normalisers` (the passive car per
    scenario), :meth:`_variables` (log-gains -> gains), the transcription's ``build`` (the
    simulations, objective terms and the scenarios' rows: :class:`CvodesTranscription` by default,
    the sampled loop of :class:`dobtune.tune.sampled.SampledTranscription` through an
    implementation), :meth:`_theorem_rows`, :meth:`_gain_cap_rows`, then :meth:`_build_solver`
    (epigraph form and IPOPT). Every row goes through one builder, :attr:`constraints`.
    """

    def __init__(self, problem, settings=None, transcription=None):
        settings = settings or SolverSettings()
        self.problem, self.settings = problem, settings
        self.transcription = transcription or CvodesTranscription()
        pb = problem
        self.design = Design(pb.vehicle, pb.controller, pb.coordinates,
                             pb.omega if pb.coordinates == "scaled" else None, parametrised=True,
                             levelling=pb.levelling)
        self.weighting = "wk" if any(t == "acc_wk_rms" and wt > 0 for sc in pb.scenario_list()
                                     for t, wt in pb.weights_at(sc)) else None
        self.free = pb.free
        names = pb.family.names
        self.index = [names.index(n) for n in self.free]
        # log-parameters are tuned as log(value), the others (signed) as value / scale
        self.log_mask = np.array([pb.family.parameter(n).log for n in self.free], dtype=bool)
        self.scale = np.array([1.0 if lg else max(abs(b) for b in pb.bound(n))
                               for n, lg in zip(self.free, self.log_mask)])
        self.base = pb.base_vector()
        scenarios = pb.scenario_list()
        self.scenario_names = [sc.name for sc in scenarios]
        #: the one builder of every row; ``groups``: its (name, first row, rows) list
        self.constraints = Constraints()
        self.groups = self.constraints.groups
        self._sims = []  # the CVODES callbacks (CasADi does not own Python callbacks: kept alive here)
        self._stationary_fns = []
        self._stability = []
        self.normaliser_list = self._normalisers(scenarios)
        self.normalisers = self.normaliser_list[0]
        w, theta = self._variables()
        #: the decision variables (a CasADi symbol) and the vector the loop takes (the LQR:
        #: Riccati weights -> feedback gains)
        self.w = w
        self.theta_loop = self.design.loop_parameters(theta)
        f_list, self.loops = self.transcription.build(self, scenarios, self.theta_loop)
        self.loop = self.loops[0]
        self.f_scenarios = ca.vertcat(*f_list)
        f = ca.sum1(self.f_scenarios) / len(f_list) if pb.aggregate == "mean" else None
        if f is None:
            # worst case: f is only used for reporting; the NLP sees f_s <= s for every s
            f = ca.mmax(self.f_scenarios)
        self._theorem_rows(theta)
        self._gain_cap_rows(self.theta_loop)
        self._build_solver(w, f, len(f_list))
        self.transcription.finish(self)

    def _add(self, name, expr, lo, hi):
        """Append constraint rows ``name``: lo <= vec(expr) <= hi."""
        self.constraints.add(name, expr, lo, hi)

    def _normalisers(self, scenarios):
        """Per-scenario normalisers of the objective terms: the passive car on the same road and
        variant (force_rms: the force limit)."""
        pb, weighting = self.problem, self.weighting
        T = pb.options.t_end
        out = []
        for sc in scenarios:
            pe = evaluate("passive", vehicle=pb.vehicle, plant=sc.vehicle, road=sc.road,
                          options=pb.options, weighting=weighting)
            if not pe.realizable:
                raise SimulationError(f"the passive car cannot be computed on scenario '{sc.name}': "
                                      f"{pe.assessment.reason}")
            pm, tr = pe.metrics, pe.assessment.trajectory
            norm = {"acc_rms": pm["acc_rms"], "susp_travel_rms": math.sqrt(tr.integrals["travel"] / T),
                    "tire_load_rms": pm["tire_load_rms"], "force_rms": pb.limits.force}
            if weighting:
                norm["acc_wk_rms"] = pm["acc_wk_rms"]
            if pb.is_stationary(sc):
                norm.update(passive_stationary(pb, sc))
            # the passive car's peaks that scale the end state (rest at the end)
            norm["_end_scales"] = end_scales(tr, sc.vehicle)
            check_normalisers(norm, pb.weights_at(sc), sc, T)
            out.append(norm)
        return out

    def _variables(self):
        """The decision variables w (log of the free gains; value / scale for the signed
        parameters of a family) and the full gain vector theta(w)."""
        w = ca.MX.sym("w", len(self.free))
        theta = [ca.MX(float(b)) for b in self.base]
        for k, i in enumerate(self.index):
            theta[i] = ca.exp(w[k]) if self.log_mask[k] else w[k] * float(self.scale[k])
        return w, ca.vertcat(*theta)

    def to_w(self, values):
        """Decision variables of the free gains' values."""
        v = np.asarray(values, dtype=float).ravel()
        return np.where(self.log_mask, np.log(np.where(self.log_mask, v, 1.0)), v / self.scale)

    def from_w(self, w):
        """The free gains' values of decision variables w."""
        w = np.asarray(w, dtype=float).ravel()
        return np.where(self.log_mask, np.exp(np.where(self.log_mask, w, 0.0)), w * self.scale)

    def _simulate_scenarios(self, scenarios, theta):
        """Simulations of every scenario, their peak-limit rows; returns the per-scenario objectives.

        Scenarios on the same road share one batched integrator that steps all their car
        variants at once: CVODES's per-step overhead and the 8 gain sensitivities are shared,
        so 9 cars cost well under 9x one (bench/bench_scenarios.py).
        """
        by_road = {}
        self.loops = {}
        self._sims = []
        f_list = [None] * len(scenarios)
        for k, sc in enumerate(scenarios):
            if self.problem.time_rows(sc):
                by_road.setdefault(sc.road, []).append(k)
            else:  # a stationary scenario of a mixed problem: its PSD alone, no simulation
                f_list[k] = self._stationary_scenario(sc, k, theta, f"[{sc.name}]")
        for road_obj, ks in by_road.items():
            self._simulate_road(road_obj, ks, scenarios, theta, f_list)
        return f_list

    def _simulate_road(self, road_obj, ks, scenarios, theta, f_list):
        """The scenarios ``ks`` on one road: one (batched) simulation (tune.roadsim), objective
        terms into ``f_list``, peak-limit and requirement rows."""
        pb = self.problem
        loop = ClosedLoop(self.design, observer=pb.observer, road=road_obj, weighting=self.weighting)
        for k in ks:
            self.loops[k] = loop
        plan = road_plan(pb, self.settings, loop, [scenarios[k] for k in ks])
        sim = simulate_road(loop, plan, pb, self.settings, [scenarios[k].vehicle for k in ks], theta)
        self._sims.extend(sim.callbacks)  # CasADi does not own Python callbacks: keep them alive
        tagged = len(scenarios) > 1
        for j, k in enumerate(ks):
            f_list[k] = self._scenario_rows(loop, plan, sim, j, scenarios[k], k, theta,
                                            f"[{scenarios[k].name}]" if tagged else "")

    def _scenario_rows(self, loop, plan, sim, j, scenario, k, theta, tag):
        """Car j of a road's simulation, scenario k: its peak-limit and requirement rows;
        returns its objective (the weighted RMS terms over the passive car's)."""
        pb = self.problem
        T = pb.options.t_end
        rms = {t: ca.sqrt(sim.integrals[plan.integrals.index(RMS_QUADRATURE[t]), j] / T)
               for t in plan.rms_terms}
        if pb.is_stationary(scenario):
            rms.update(self._stationary_rms(scenario, theta))
        norm = self.normaliser_list[k]
        sig = sim.signals[j]
        for name, signal, sense in plan.peaks:
            if plan.ks_inside:  # the callback's KS aggregate of signal / limit (see _peak_rows)
                self._add(name + tag, sig[signal], -math.inf, 1 - BACKOFF)
                continue
            v = sig[signal] / peak_limit(pb.limits, scenario.vehicle, signal)
            self._peak_rows(name + tag, v if sense == 0 else sense * v, two_sided=sense == 0)
        self._requirement_rows(loop, tag, scenario, theta, sim.cars[:, j], rms, sim.states_end[j],
                               sim.road_end, norm)
        return sum(wt * rms[t] / norm[t] for t, wt in pb.weights_at(scenario) if wt > 0)

    def _stationary_scenario(self, scenario, k, theta, tag):
        """A stationary scenario of a mixed problem, scenario k: its stationary objective and its
        RMS limit and decay-rate rows (:meth:`_requirement_rows`); returns its objective."""
        pb = self.problem
        loop = ClosedLoop(self.design, observer=pb.observer, road=scenario.road, weighting=self.weighting)
        self.loops[k] = loop
        rms = self._stationary_rms(scenario, theta)
        norm = self.normaliser_list[k]
        self._requirement_rows(loop, tag, scenario, theta, ca.DM(car_vector(scenario.vehicle)), rms, None, None, norm)
        return sum(wt * rms[t] / norm[t] for t, wt in pb.weights_at(scenario) if wt > 0)

    def _stationary_rms(self, scenario, theta):
        """{metric: stationary RMS} of the design on the scenario's ISO road (CasADi, exact gradients)."""
        from dobtune.analysis.frequency import STATIONARY_METRICS, stationary_function

        pb = self.problem
        loop = ClosedLoop(self.design, plant=scenario.vehicle, observer=pb.observer, road=scenario.road,
                          weighting="wk")
        fn = stationary_function(loop, scenario.road)
        self._stationary_fns.append(fn)
        out = fn(theta)
        return {t: out[i] for i, t in enumerate(STATIONARY_METRICS)}

    def _requirement_rows(self, loop, tag, scenario, theta, car, rms, y_end, r_end, norm):
        """Rows of the active requirements of one scenario: tire-load and travel RMS, decay rate, rest at T."""
        lim = self.problem.scenario_limits(scenario)
        self.constraints.rms_limits(tag, rms, lim)
        if lim.decay_rate is not None:
            # the shift is tightened by DECAY_MARGIN so the verified poles are left of -sigma
            f = decay_function(loop, lim.decay_rate * (1 + DECAY_MARGIN), DECAY_SCALE * lim.decay_rate,
                               form=DECAY_FORM, relative=DECAY_RELATIVE)
            self._add("decay_rate" + tag, f(theta, car), 0.0, math.inf)
            # the same rows at sigma = 0: all >= 0 when the loop is stable (a start whose projection
            # fails is still run if its loop is stable, see solve)
            self._stability.append(decay_function(loop, 0.0, DECAY_SCALE * lim.decay_rate, form=DECAY_FORM)(theta, car))
        if lim.rest_at_end is not None:
            self.constraints.rest_at_end(tag, scenario.vehicle, y_end, r_end, norm["_end_scales"], lim.rest_at_end)

    def _peak_rows(self, name, v, two_sided=True):
        """Rows keeping |v| <= 1 - BACKOFF on the grid (v: a signal over its limit); one-sided,
        v <= 1 - BACKOFF."""
        self.constraints.peak(name, v, two_sided=two_sided, pointwise=self.settings.constraints == "pointwise",
                              rho=self.settings.ks_rho)

    def _theorem_rows(self, theta):
        """The theorem's conditions lambda_j/omega > n_j*eps_j, linear in the log-gains."""
        if self.problem.theorem and self.design.young_counts:
            self.constraints.theorem(self.design, theta)

    def _gain_cap_rows(self, theta):
        """|K| <= gain_cap for every feedback gain (so every design stays computable)."""
        self.constraints.gain_cap(self.design, theta, self.problem.gain_cap)

    def _build_solver(self, w, f, n_scenarios):
        """The constraint vector, the bounds of w, the evaluation functions and IPOPT."""
        pb, settings = self.problem, self.settings
        self.g_expr, self.lbg, self.ubg = self.constraints.vector()
        self.lbx = self.to_w([pb.bound(n)[0] for n in self.free])
        self.ubx = self.to_w([pb.bound(n)[1] for n in self.free])
        self.evaluate_fg = ca.Function("fg", [w], [f, ca.densify(self.g_expr)])
        self.evaluate_scenarios = ca.Function("f_scenarios", [w], [self.f_scenarios])
        # Epigraph form: minimise s subject to f(w) <= s. IPOPT then never asks for the gradient
        # of f alone (reverse mode, i.e. adjoint CVODES, which fails on the stiff designs);
        # f's gradient is a row of the constraint Jacobian, built in one forward pass.
        s = ca.MX.sym("s")
        epi = f - s if pb.aggregate == "mean" or n_scenarios == 1 else self.f_scenarios - s
        self._n_epi = epi.numel()
        self._g_all = ca.densify(ca.vertcat(self.g_expr, epi))
        ipopt = {"max_iter": settings.max_iter, "tol": settings.tol, "print_level": 0,
                 "hessian_approximation": settings.hessian, "acceptable_tol": 1e-4,
                 "acceptable_iter": 5, "mu_strategy": "adaptive", "sb": "yes"}
        ipopt.update(dict(settings.ipopt))
        self._nlp = {"x": ca.vertcat(w, s), "f": s, "g": self._g_all}
        #: IPOPT's options of every start (a transcription's own solvers start from them)
        self.ipopt_options = self._ipopt_options = ipopt
        self.solver = self._ipopt()
        self._build_decay_start(w)

    def _build_decay_start(self, w):
        """The projection of a start onto the decay rate: the nearest w (decision units) whose decay
        rows hold, under the gain cap and the theorem's conditions. All three are algebraic in the
        gains, so it needs no simulation. A start whose loop is slower than -sigma (the passive car,
        K = 0 of statefb, LQR weights of a slow design) or unstable makes IPOPT's first steps run
        through simulations that grow like exp(pole*T) (objective 1e8 and more at T = 3 s): statefb
        at sigma = 3 ended infeasible from every start. None without a decay rate."""
        self._decay_start = None
        if not any(name.startswith("decay_rate") for name, _, _ in self.groups):
            return
        rows, lo, hi = self.constraints.select(ALGEBRAIC_ROWS)
        w0 = ca.MX.sym("w0", w.numel())
        g = ca.densify(ca.vertcat(*rows))
        self._decay_start_bounds = (np.concatenate(lo), np.concatenate(hi))
        self._decay_start_rows = ca.Function("algebraic_rows", [w], [g])
        self._stability_rows = ca.Function("stability_rows", [w], [ca.vertcat(*self._stability)])
        ipopt = dict(self._ipopt_options, max_iter=DECAY_START_ITER, hessian_approximation="limited-memory")
        self._decay_start = _casadi.ipopt("decay_start", {"x": w, "p": w0, "f": ca.sumsqr(w - w0), "g": g},
                                          {"ipopt": ipopt, "print_time": False, "error_on_fail": False,
                                           "show_eval_warnings": False})

    def _project_decay(self, w0, box=None):
        """(w, iterations, violation): w0 itself when it meets the algebraic rows (ALGEBRAIC_ROWS),
        else their projection (:meth:`_build_decay_start`); violation is 0 when w meets them, else
        the projection's largest violation of them (it failed)."""
        if self._decay_start is None:
            return w0, 0, 0.0
        lo, hi = self._decay_start_bounds

        def violation(w):
            g = np.asarray(self._decay_start_rows(w), dtype=float).ravel()
            if not np.all(np.isfinite(g)):
                return math.inf
            v = float(max(np.max(lo - g, initial=0.0), np.max(g - hi, initial=0.0)))
            return 0.0 if v <= 1e-9 else v
        if violation(w0) == 0.0:
            return w0, 0, 0.0
        with _casadi.silenced():  # rows inside by PROJECTION_MARGIN: IPOPT's tolerance leaves them at -1e-8
            lbx, ubx = box or (self.lbx, self.ubx)
            sol = self._decay_start(x0=w0, p=w0, lbx=lbx, ubx=ubx, lbg=lo + PROJECTION_MARGIN,
                                    ubg=hi - PROJECTION_MARGIN)
        interrupt.check()  # IPOPT took a signal for an evaluation error: no result
        w = np.array(sol["x"], dtype=float).ravel()
        return w, int(self._decay_start.stats().get("iter_count", 0)), violation(w)

    def _ipopt(self, max_wall_time=None):
        """The IPOPT solver; with ``max_wall_time`` (s) one that stops at that much wall time."""
        ipopt = dict(self._ipopt_options)
        if max_wall_time is not None:
            ipopt["max_wall_time"] = float(max_wall_time)
        return _casadi.ipopt("tune", self._nlp, {"ipopt": ipopt, "print_time": False,
                                                 "error_on_fail": False, "show_eval_warnings": False})

    def theta(self, w):
        th = self.base.copy()
        th[self.index] = self.from_w(w)
        return th

    def within_gain_cap(self, g):
        """Whether the gain-cap rows of g hold (the design can be integrated faithfully)."""
        g = np.asarray(g, dtype=float).ravel()
        _, start, n = next(grp for grp in self.groups if grp[0] == "gain_cap")
        return bool(np.all(np.abs(g[start:start + n]) <= 1.0))

    def violation(self, g):
        """Largest constraint violation, in units of the limits (0 when feasible)."""
        g = np.asarray(g, dtype=float).ravel()
        return float(max(np.max(self.lbg - g, initial=0.0), np.max(g - self.ubg, initial=0.0)))

    def project(self, theta):
        """A start inside the bounds, meeting the theorem's conditions and the gain cap (see
        :func:`dobtune.tune.starts.project`)."""
        return project(self, theta)

    def _computable(self, theta):
        """Whether the loop vector ``theta`` (what the simulations take) is within the gain cap."""
        return float(np.max(np.abs(np.array(self.design.feedback(theta))))) <= self.problem.gain_cap

    @contextlib.contextmanager
    def _eager_jacobians(self):
        """While IPOPT runs, every simulation of a design within the gain cap also integrates
        the sensitivities (one CVODES run gives g and its Jacobian: IPOPT asks for the Jacobian
        at most points it evaluates)."""
        for sim in self._sims:
            sim.eager_jacobian = self._computable
        try:
            yield
        finally:
            for sim in self._sims:
                sim.eager_jacobian = False

    def solve(self, theta0, deadline=None):
        """One start from a full gain vector, as the transcription runs it (:class:`CvodesTranscription`:
        :meth:`solve_start`); returns a :class:`StartResult`."""
        return self.transcription.solve(self, theta0, deadline)

    def solve_start(self, theta0, deadline=None, box=None):
        """One start from a full gain vector; returns a :class:`StartResult`.

        A start that breaks the decay rate is run from its projection onto the decay rows
        (:meth:`_project_decay`); when that run does not converge within the limits, from the
        start itself too, and the better end is the result (iterations summed, the projection's
        included): backstepping, dobc and the linear families converge from the projection, the
        LQR weights (whose slow designs sit in a nearly flat valley) sometimes only from the
        start. A start whose projection fails is run as it is when its loop is stable, and not at
        all when it is unstable (most random statefb gains).
        ``deadline`` (a ``time.monotonic()`` value) stops IPOPT there (``max_wall_time``); ``box``
        (lower, upper) in decision units replaces the search box (a trust region)."""
        w_start = self.to_w(np.asarray(theta0, dtype=float)[self.index])
        t0 = time.perf_counter()
        w0, pre, v_pre = self._project_decay(w_start, box)
        stable = v_pre == 0 or bool(np.all(np.asarray(self._stability_rows(w_start), dtype=float) >= 0))
        if not stable:
            # unstable, and no design near it meets the rate: its simulations (growing like
            # exp(pole*T)) would only mislead IPOPT
            status = f"not projected onto the decay rate (violation {v_pre:.3g} of its rows), unstable"
            run = (status, w_start, math.nan, v_pre, 0)
        elif v_pre > 0:  # a stable start whose projection failed: from the start itself
            run = self._run(w_start, deadline, box)
        else:
            run = self._run(w0, deadline, box)
            if w0 is not w_start and not (run[0] in CONVERGED_STATUSES and run[3] <= 1e-6):
                alt = self._run(w_start, deadline, box)
                better = (alt[3] <= 1e-6 and not run[3] <= 1e-6) or (
                    (alt[3] <= 1e-6) == (run[3] <= 1e-6)
                    and (alt[2] < run[2] if run[3] <= 1e-6 else alt[3] < run[3]))
                run = (alt if better else run)[:4] + (run[4] + alt[4],)
        status, w, fval, viol, iters = run
        return StartResult(status=status, objective=fval, iterations=iters + pre,
                           seconds=time.perf_counter() - t0, violation=viol,
                           gains=self.theta(w).tolist(), start=list(map(float, theta0)),
                           names=self.problem.family.names)

    def _run(self, w0, deadline=None, box=None):
        """One IPOPT run from decision variables w0 (in ``box``, default the search box): (status,
        w, objective, violation, iterations)."""
        lbx, ubx = box or (self.lbx, self.ubx)
        solver = self.solver
        if deadline is not None:
            solver = self._ipopt(max(deadline - time.monotonic(), 1e-3))
        try:
            f0, g0 = self.evaluate_fg(w0)
            f0 = float(f0)
            v0 = self.violation(g0)
            ne = self._n_epi
            with _casadi.silenced(), self._eager_jacobians():
                sol = solver(x0=np.append(w0, f0 * 1.01), lbx=np.append(lbx, 0.0),
                                  ubx=np.append(ubx, np.inf),
                                  lbg=np.concatenate([self.lbg, np.full(ne, -np.inf)]),
                                  ubg=np.concatenate([self.ubg, np.zeros(ne)]))
            interrupt.check()  # IPOPT took a signal for an evaluation error: no result
            stats = solver.stats()
            w = np.array(sol["x"], dtype=float).ravel()[:-1]
            fval, g = self.evaluate_fg(w)
            fval = float(fval)
            viol = self.violation(g)
            status = stats.get("return_status", "unknown")
            iters = int(stats.get("iter_count", 0))
            if v0 <= 1e-6 and math.isfinite(f0) and (not (viol <= 1e-6) or f0 < fval):
                # the solver ended worse than where it started (e.g. out of iterations):
                # keep the better, feasible start design, so a start is never made worse
                w, fval, viol = w0, f0, v0
                status += " (start kept)"
            elif not self.within_gain_cap(g) and self.within_gain_cap(g0):
                # an end point the integrator cannot compute faithfully is no result at all;
                # the (projected, computable) start is the least bad design this run has
                w, fval, viol = w0, f0, v0
                status += " (start kept: the end point is beyond the gain cap)"
        except RuntimeError as err:  # a failure IPOPT could not recover from
            interrupt.check()  # unless it was a signal
            w, fval, viol, iters = w0, math.nan, math.inf, 0
            status = f"error: {str(err).splitlines()[-1][:120]}"
        return status, w, fval, viol, iters


def passive_stationary(problem, scenario):
    """The passive car's stationary RMS values on the scenario's ISO road: the normalisers of a
    stationary objective (force_rms: the force limit, as in the time domain)."""
    from dobtune.analysis.frequency import judge, stationary_metrics

    e = judge("passive", vehicle=problem.vehicle, plant=scenario.vehicle, road=scenario.road)
    out = stationary_metrics(e, scenario.road)
    if out is None:
        raise SimulationError(f"the passive car has no stationary response on scenario '{scenario.name}': "
                              f"{e.assessment.reason}")
    out["force_rms"] = problem.limits.force
    return out

