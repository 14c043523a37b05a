"""Tuning through the implementation: the sampled-data loop of an :class:`Implementation` as the
transcription of the tuning NLP (:class:`SampledTranscription`), with exact derivatives.

Imports the base, model, sim and analysis layers and the other tune modules.

The problem is the one :class:`~dobtune.tune.nlp.TuningNLP` states for every method: the same
objective terms, limits and requirements, built by the same
:class:`~dobtune.tune.constraints.Constraints`. What differs is how the signals are computed:
here by the sampled loop (:class:`~dobtune.tune.sampled_loop.SampledSimulation`: exact between
samples, the bump's breakpoints splitting the sample they fall in), with each scenario's
stability certificate (Gelfand's bound, :meth:`SampledSimulation.decay_bound`) as a row, and
how a start is solved (phase one, then a trust region, below). The result is a
:class:`~dobtune.tune.results.TuningResult` like every tuning's
(:func:`dobtune.tune.implemented_result.conclude`).

Requirements and objectives through an implementation (the bump; each at every scenario):

* objective terms acc_rms, susp_travel_rms, tire_load_rms and force_rms: the RMS of the sampled
  loop's exact integrals over the horizon, with the noise's stationary mean square added (the
  expected RMS of a noisy run) when the implementation has noise and ``noise_in_objective``;
  acc_wk_rms (the Wk filter is not simulated on the bump) is refused but in stationary problems;
* tire-load and travel RMS limits: the same RMS of the dynamic tire load and of the suspension
  travel, each at most its limit;
* tire contact and the two-sided tire-load limit: the dynamic tire load just after each sample of
  the output grid (the grid the verified peaks are taken on) against the static load;
* decay rate sigma: the stability certificate at rate max(decay_min, sigma), so every pole of the
  sampled loop satisfies log|z|/T <= -sigma (verified by the eigenvalues);
* rest at the end: the plant's state at T against the passive car's peaks, as the ideal tuning's.

Stationary problems (``--stationary``, iso8608 roads): every objective term (acc_wk_rms included)
and the tire-load RMS limit are the exact stationary metrics of the sampled loop on the road's
PSD with the sensor noise (:mod:`dobtune.analysis.implementation.stationary`); the time-domain
rows (peaks, tire contact, rest at the end) are taken on the paper's bump
(:func:`~dobtune.tune.implemented_result.time_road`).

Every road in the time domain: the bump as the loop's exosystem, any other (ISO samples, CSV
tables, steps) as an input held linearly between knots and integrated exactly for that hold
(:mod:`dobtune.analysis.implementation.roadinput`); the rows above are taken over its record.
acc_wk_rms on such a road: the Wk filter carried beside the loop
(:mod:`dobtune.analysis.implementation.wk`). Refused (one line, exit 2 in the CLI): acc_wk_rms
on a bump in the time domain.

Solving. A start not certified stable on every car first runs a phase one (minimise the worst
certificate under the gain cap and, when imposed, the theorem's conditions); a start it cannot
certify ends there (its violation is the certificate's, so the least-violating start is the
least unstable). The theorem's conditions are off by default here (:data:`THEOREM_NOTE`).
From a certified start the NLP runs in a trust region in the log-gains
(:meth:`SampledTranscription.trust_region`): unconfined, IPOPT's quasi-Newton steps leave the thin set of
stable designs and do not come back.

Optional constraints (each at every scenario):

* loop crossover at most ``crossover_max`` rad/s: |L(e^{j w T})| <= 1 on a log grid of w from
  the cap to the Nyquist frequency (L: the loop broken at the force command, as
  :meth:`ImplementedLoop.loop_transfer`);
* delay margin at least ``delay_margin_min`` s, by the small-gain condition
  |L/(1+L)| * 2 sin(min(w tau, pi)/2) <= 1 on a log grid (1 + L e^{-j w theta} = (1 + L)(1 +
  L/(1+L) (e^{-j w theta} - 1)) cannot vanish for theta <= tau): sufficient, conservative;
* noise-driven force RMS at most ``noise_force_rms_max`` N: the discrete Lyapunov equation of the
  loop with the noise filters (as :meth:`ImplementedLoop.noise_force_rms`), solved as one linear
  by doubling over the certificate's horizon, differentiable.
"""
from __future__ import annotations

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from dobtune import _casadi
from dobtune.analysis.implementation import ImplementedLoop, stationary_expressions
from dobtune.analysis.implementation.stationary_adjoint import stationary_call
from dobtune.errors import InputError
from dobtune.model.vehicle import LIFT_OFF_SIDE
from dobtune.tune.constraints import BACKOFF, rms_limit_terms
from dobtune.tune.implemented_result import THEOREM_NOTE, VERIFY_RTOL, conclude, time_road, verify_scenarios
from dobtune.tune.nlp import TuningNLP
from dobtune.tune.results import StartResult
from dobtune.tune.sampled_loop import BLOCK, DOUBLINGS, NOISE_DOUBLINGS, SampledSimulation

#: frequencies of the crossover and delay-margin grids
N_FREQ = 80
#: trust region of the main solve (SampledTranscription.trust_region): initial and smallest
#: half-width of the box in the decision variables, and the most IPOPT rounds. Initial 1.0 (a
#: factor e in each gain): measured on the default dobc problem's 9 starts against 0.5, 2109 ->
#: 1508 iterations, 3 starts instead of 1 at the best verified objective (0.42573; 2.0 did as
#: well in 1069 iterations but leaves the expansion nothing to do; docs/implementation.md)
TRUST_RADIUS = 1.0
TRUST_RADIUS_MIN = 1.0 / 32
#: the largest half-width: a round that improves and ends on its box doubles the next box up to it
TRUST_RADIUS_MAX = 2.0
TRUST_ROUNDS = 12
#: ... and at most this many times the settings' max_iter IPOPT iterations over all rounds
TRUST_ITER_BUDGET = 4
#: IPOPT iterations of one phase-one round (SampledTranscription.stabilise)
STABILISER_ITER = 50
#: objective terms the sampled loop computes, and the signal each one is the RMS of
RMS_SIGNALS = {"acc_rms": "acc", "susp_travel_rms": "travel", "tire_load_rms": "tire_load", "force_rms": "force"}
#: ... and on a road that enters as an input (not the bump's exosystem): the Wk filter beside the loop
INPUT_ROAD_SIGNALS = dict(RMS_SIGNALS, acc_wk_rms="acc_wk")

__all__ = ["BLOCK", "DOUBLINGS", "INPUT_ROAD_SIGNALS", "NOISE_DOUBLINGS", "N_FREQ", "RMS_SIGNALS", "THEOREM_NOTE", "VERIFY_RTOL",
           "ImplementedTuning", "SampledSimulation", "SampledTranscription", "tune_implemented"]


@dataclass(frozen=True)
class ImplementedTuning:
    """How `tune --implementation` tunes: the implementation in the loop, the cars it must run
    on, and the optional loop constraints. Called with (problem, settings) it builds the NLP
    (a :class:`~dobtune.tune.nlp.TuningNLP` with the :class:`SampledTranscription`), so
    :func:`dobtune.tune.tune` takes it as its ``nlp_factory``.

    Attributes
    ----------
    implementation : Implementation
        A sampled one (``rate_hz`` set).
    mass_range : float
        Body mass of the actual car: (1 - r, 1, 1 + r) times the design car's (0: the design car
        alone), each a scenario of one NLP (default 0.2).
    decay_min : float
        Certified decay rate of every scenario's loop, 1/s (default 0.1).
    crossover_max : float or None
        Largest loop crossover at the force input, rad/s.
    delay_margin_min : float or None
        Smallest delay margin at the force input, s.
    noise_force_rms_max : float or None
        Largest noise-driven force RMS, N (the implementation's noise).
    noise_in_objective : bool
        The objective is the acc RMS of the noisy run, sqrt(bump integral / t_end + the
        stationary noise-driven acc mean square) (default True; no effect without noise), or
        the noise-free bump's (False). The stationary term slightly overstates a run that
        starts from rest (the loop's transient from zero state): measured 1.6% on the noise
        term of a loop with spectral radius 0.9995 over 3 s, within the seed spread of 20 runs.
    """

    implementation: object
    mass_range: float = 0.2
    decay_min: float = 0.1
    crossover_max: float | None = None
    delay_margin_min: float | None = None
    noise_force_rms_max: float | None = None
    noise_in_objective: bool = True

    def __post_init__(self):
        if self.implementation.rate_hz is None:
            raise InputError(key="implementation.rate_hz", expected="a sampled controller for tuning "
                             "through the implementation", found="null")
        if not (isinstance(self.mass_range, (int, float)) and 0 <= self.mass_range < 1):
            raise InputError(key="mass_range", expected="a number in [0, 1)", found=repr(self.mass_range))
        for k in ("decay_min", "crossover_max", "delay_margin_min", "noise_force_rms_max"):
            v = getattr(self, k)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(key=k, expected="a positive number", found=repr(v))
        if self.noise_force_rms_max is not None and not self.implementation.sensors.noise:
            raise InputError(key="noise_force_rms_max", expected="an implementation with sensor noise",
                             found=f"'{self.implementation.name}' without noise")

    def factors(self):
        r = self.mass_range
        return (1.0,) if r == 0 else (1.0 - r, 1.0, 1.0 + r)

    def robust_problem(self, problem):
        """``problem`` with one scenario per body-mass factor: of the problem's car and road, or,
        for a multi-scenario problem, of each of its scenarios (named '<scenario>, body mass
        +20%'), aggregated as the problem says (mean or max)."""
        base = problem.scenario_list()
        many = len(problem.scenarios) > 1

        def name(sc, f):
            mass = f"body mass {100 * (f - 1):+.0f}%"
            return f"{sc.name}, {mass}" if many else mass
        scen = tuple(replace(sc, name=name(sc, f), vehicle=sc.vehicle.scaled(Mb=f)) for sc in base for f in self.factors())
        return replace(problem, scenarios=scen if len(scen) > 1 else (), warm_start=None)

    def certified_rate(self, problem):
        """The decay rate the certificate rows impose, 1/s: ``decay_min``, or the problem's
        decay-rate requirement when it is faster."""
        sigma = problem.limits.decay_rate
        return self.decay_min if sigma is None else max(self.decay_min, sigma)

    def __call__(self, problem, settings):
        return TuningNLP(problem, settings, SampledTranscription(self))

    def as_dict(self):
        return {"implementation": self.implementation.as_dict(), "mass_range": self.mass_range,
                "decay_min": self.decay_min, "crossover_max": self.crossover_max,
                "delay_margin_min": self.delay_margin_min, "noise_force_rms_max": self.noise_force_rms_max,
                "noise_in_objective": self.noise_in_objective}


class SampledTranscription:
    """Each scenario's signals from the sampled loop of ``spec.implementation`` (exact
    derivatives), its rows through the NLP's one constraint builder, and how a start is solved
    (phase one, then a trust region). One per NLP: it keeps its simulations and solvers."""

    name = "sampled"
    #: stationary metrics through the numpy callback with its adjoint (False: the CasADi graph of
    #: the same metrics, as with an exact Hessian; tests compare the two)
    stationary_adjoint = True

    def __init__(self, spec):
        self.spec = spec
        self.sims, self.decay, self.rate = [], [], spec.decay_min
        #: the stationary scenarios' numpy callbacks (CasADi does not own them: kept alive here)
        self.callbacks, self.hessian = [], None

    def build(self, nlp, scenarios, theta):
        """Simulations, objective terms and rows of every scenario: (objectives, loops)."""
        pb = nlp.problem
        self.rate = self.spec.certified_rate(pb)
        self.hessian = nlp.settings.hessian
        gains0 = pb.family.gains_from_vector(nlp.base)
        loops, f_list, certified = {}, [], set()
        for k, sc in enumerate(scenarios):
            loop = ImplementedLoop(nlp.design, gains0, self.spec.implementation, time_road(pb, sc), plant=sc.vehicle)
            sim = SampledSimulation(loop)
            loops[k] = loop
            self.sims.append(sim)
            # the scenario's rows are built on a gains symbol of their own and become the outputs
            # of one call at theta (Constraints.call), differentiated in reverse mode: its few
            # rows cost one adjoint sweep of the bump simulation each, where the NLP's forward
            # Jacobian would take one sweep per gain (measured 2x faster, same values)
            th, first = ca.MX.sym("gains", theta.numel()), len(nlp.constraints.exprs)
            # a stationary scenario of a mixed problem has no time-domain rows: no bump simulation
            out = sim.simulate(th, pb.options.t_end, pb.options.dt) if pb.time_rows(sc) else None
            rms = self._rms(pb, sim, th, out, sc)
            norm = nlp.normaliser_list[k]
            f = sum(wt * rms[t] / norm[t] for t, wt in pb.weights_at(sc) if wt > 0)
            tag = f"[{sc.name}]" if len(scenarios) > 1 else ""
            # one certificate per car: a car's loop is the same on every road (a duplicate row
            # would make the active rows' Jacobian rank deficient)
            car = tuple(sorted(sc.vehicle.to_mapping().items()))
            self._rows(nlp, sim, (th, theta), out, rms, tag, sc, norm, certify=car not in certified)
            certified.add(car)
            f_list.extend(nlp.constraints.call(f"scenario_{k}", first, th, theta, [f]))
        return f_list, loops

    def _rms(self, pb, sim, theta, out, sc):
        """{term: RMS expression} of the scenario's objective terms and RMS limits: the exact
        integrals over the horizon, plus the noise's stationary mean square (noise_in_objective);
        for a stationary scenario the exact stationary metrics of the sampled loop on the road's
        PSD, noise included (:func:`~dobtune.analysis.implementation.stationary_expressions`)."""
        terms = [t for t, wt in pb.weights_at(sc) if wt > 0] + rms_limit_terms(pb.scenario_limits(sc))
        if pb.is_stationary(sc):
            J, _, _, _, Gn = sim.matrices(theta)
            metrics = list(dict.fromkeys(terms))
            if self.hessian == "exact" or not self.stationary_adjoint:
                # the callback has no second derivatives: the CasADi graph
                return stationary_expressions(sim.loop, sc.road, metrics, J, Gn)
            # the same metrics from one numpy evaluation with its exact adjoint: 15-40x less
            # time per evaluation with the Jacobian than the graph (docs/implementation.md)
            return stationary_call(sim.loop, sc.road, metrics, J, Gn, self.callbacks)
        rms = {}
        for term in dict.fromkeys(terms):
            known = INPUT_ROAD_SIGNALS if sim.loop.road_is_input else RMS_SIGNALS
            if term not in known:
                raise InputError(f"{term} is not computed by the implementation model on this road", key="objective",
                                 expected=" | ".join(known), found=repr(term))
            signal = known[term]
            ms = out["integrals"][signal] / out["t_end"]
            if self.spec.noise_in_objective:
                noise = sim.noise_mean_square(theta, signal)
                ms = ms if noise is None else ms + noise
            rms[term] = ca.sqrt(ms)
        return rms

    def _rows(self, nlp, sim, thetas, out, rms, tag, scenario, norm, certify=True):
        """The rows of one scenario: the peak limits (the force on the command at every sample),
        the stability certificate and the optional loop constraints (``certify``: the first
        scenario of its car), then the requirements; ``out`` None (a stationary scenario of a
        mixed problem): the certificate and the RMS limits alone. ``thetas``: (the scenario's
        gains symbol, the NLP's gains); the certificate is built on the NLP's, so phase one
        (:meth:`finish`) evaluates it without the bump simulation."""
        pb, con = nlp.problem, nlp.constraints
        theta, theta_nlp = thetas
        lim, rho = pb.scenario_limits(scenario), nlp.settings.ks_rho
        pointwise = nlp.settings.constraints == "pointwise"
        if out is not None:
            for name, v in (("travel", out["signals"]["travel"] / lim.travel), ("command", out["command"] / lim.force)):
                con.peak(name + tag, v, pointwise=pointwise, rho=rho)
        if certify:
            self.decay.append(sim.decay_bound(theta_nlp))
            con.add("decay" + tag, self.decay[-1] / self.rate, -math.inf, -1.0)
            self._loop_rows(con, sim, theta, tag, rho)
        if out is None:
            con.rms_limits(tag, rms, lim)
            return
        load = out["signals"]["tire_load"] / scenario.vehicle.static_load
        if lim.tire_load:
            con.peak("tire_load" + tag, load, pointwise=pointwise, rho=rho)
        elif lim.tire_contact:
            con.peak("tire_contact" + tag, LIFT_OFF_SIDE * load, two_sided=False, pointwise=pointwise, rho=rho)
        con.rms_limits(tag, rms, lim)
        if lim.rest_at_end is not None:
            r_end = float(np.asarray(sim.loop.road(np.array([out["t_end"]])), dtype=float).ravel()[0])
            con.rest_at_end(tag, scenario.vehicle, out["end"][:4], r_end, norm["_end_scales"], lim.rest_at_end)

    def _loop_rows(self, con, sim, theta, tag, rho):
        """Crossover, delay margin and noise-driven force RMS rows (each when the spec asks)."""
        spec = self.spec
        hi = math.pi / sim.loop.T
        if spec.crossover_max is not None:
            w = np.geomspace(spec.crossover_max, hi * (1 - 1e-6), N_FREQ)
            re, im = sim.loop_gain(theta, w)
            con.add("crossover" + tag, ca.logsumexp(rho * (re ** 2 + im ** 2)) / rho, -math.inf, 1.0)
        if spec.delay_margin_min is not None:
            tau = spec.delay_margin_min
            w = np.geomspace(1e-1, hi * (1 - 1e-6), N_FREQ)
            re, im = sim.loop_gain(theta, w)
            den = (1 + re) ** 2 + im ** 2
            amp = (2 * np.sin(np.minimum(w * tau, math.pi) / 2)) ** 2
            con.add("delay_margin" + tag, ca.logsumexp(rho * (re ** 2 + im ** 2) * amp / den) / rho, -math.inf, 1.0)
        if spec.noise_force_rms_max is not None:
            con.add("noise_force_rms" + tag, sim.noise_force_rms(theta) / spec.noise_force_rms_max, -math.inf, 1.0)

    def finish(self, nlp):
        """Phase one of a start whose loop is unstable on a car (its bump simulation overflows):
        minimise the worst certified decay bound, in units of -rate, down to -2 (twice the
        required rate), under the theorem's conditions and the gain cap. The certificate is
        finite for every design, so IPOPT can start anywhere."""
        w, s = nlp.w, ca.MX.sym("s")
        keep, lb, ub = nlp.constraints.select(("theorem", "gain_cap"))
        decay = ca.vertcat(*self.decay) / self.rate
        n = len(self.decay)
        self._stab_bounds = (np.concatenate([np.full(n, -np.inf)] + lb), np.concatenate([np.zeros(n)] + ub))
        opts = {"ipopt": dict(nlp.ipopt_options, max_iter=STABILISER_ITER), "print_time": False,
                "error_on_fail": False, "show_eval_warnings": False}
        self._stabiliser = _casadi.ipopt("stabilise", {"x": ca.vertcat(w, s), "f": s,
                                                       "g": ca.densify(ca.vertcat(decay - s, *keep))}, opts)
        self._decay_fn = ca.Function("decay", [w], [decay])

    def certificates(self, w):
        """The certified decay bounds of every scenario at w, in units of -rate (<= -1: certified)."""
        return np.asarray(self._decay_fn(w), dtype=float).ravel()

    def solve(self, nlp, theta0, deadline=None):
        """One start: phase one (:meth:`stabilise`) when the start is not certified stable on
        every car, then the NLP from its end point, in the trust region when it is feasible."""
        start = np.asarray(theta0, dtype=float)
        w0 = nlp.to_w(start[nlp.index])
        d0 = self.certificates(w0)
        t0, iters = time.perf_counter(), 0
        if not np.all(d0 <= -1.0):
            w1, d1, iters = self.stabilise(nlp, w0, d0)
            theta0 = nlp.theta(w1)
            if not np.all(d1 <= -1.0):
                # not certified stable on every car: the bump simulation of the NLP overflows
                # there, so IPOPT cannot start; the violation is the certificate's (units of
                # the rate), so the least-violating start is the least unstable one
                worst = float(np.max(d1)) if np.all(np.isfinite(d1)) else math.inf
                return StartResult(status=f"not stabilised by phase one (worst certificate "
                                          f"{worst * self.rate:.3g} 1/s)",
                                   objective=math.nan, iterations=iters, seconds=time.perf_counter() - t0,
                                   violation=worst + 1.0, gains=list(map(float, theta0)),
                                   start=list(map(float, start)), names=nlp.problem.family.names)
        f1, g1 = nlp.evaluate_fg(nlp.to_w(np.asarray(theta0, dtype=float)[nlp.index]))
        v1, f1 = nlp.violation(g1), float(f1)
        if v1 <= 1e-6 and math.isfinite(f1):
            res = self.trust_region(nlp, theta0, deadline)
        elif nlp.problem.any_stationary:
            # certified but outside the limits (e.g. the RMS limits after phase one): the trust
            # region too, its rounds ranked by violation until one is feasible. Unconfined, the
            # mixed tuning's paper's start left the stable designs and ended Invalid_Number_Detected
            # or out of iterations at 2e8 (docs/implementation.md); the time-domain problems keep
            # their unconfined run (their stored results unchanged)
            kept = StartResult(status="start kept (infeasible)", objective=f1, iterations=0, seconds=0.0,
                               violation=v1, gains=list(map(float, theta0)), start=list(map(float, theta0)),
                               names=nlp.problem.family.names)
            res = self.trust_region(nlp, theta0, deadline, start=kept)
        else:
            res = nlp.solve_start(theta0, deadline)
        res.iterations += iters
        res.start = list(map(float, start))
        return res

    def stabilise(self, nlp, w0, d0):
        """Phase one in the same trust region as the main solve: rounds of at most
        :data:`STABILISER_ITER` iterations in a box of half-width r around the least unstable
        design so far (r halved when a round does not lower the worst certificate, doubled up to
        :data:`TRUST_RADIUS_MAX` when it lowers it on the box), until every
        car is certified or :data:`TRUST_ROUNDS` rounds. Returns (w, certificates, iterations)."""
        lbg, ubg = self._stab_bounds
        w, d, iters, r = w0, d0, 0, TRUST_RADIUS

        def worst(v):
            return float(np.max(v)) if np.all(np.isfinite(v)) else math.inf
        for _ in range(TRUST_ROUNDS):
            lo, hi = np.maximum(nlp.lbx, w - r), np.minimum(nlp.ubx, w + r)
            s0 = max(worst(d), -2.0) + 1e-3 if math.isfinite(worst(d)) else 1e6
            with _casadi.silenced():
                sol = self._stabiliser(x0=np.append(w, s0), lbx=np.append(lo, -2.0), ubx=np.append(hi, np.inf),
                                       lbg=lbg, ubg=ubg)
            iters += int(self._stabiliser.stats().get("iter_count", 0))
            w1 = np.array(sol["x"], dtype=float).ravel()[:-1]
            d1 = self.certificates(w1)
            if worst(d1) < worst(d):
                w, d = w1, d1
                if on_box(w1, lo, hi, nlp):
                    r = min(2 * r, TRUST_RADIUS_MAX)  # as the main solve's rounds (trust_region)
            else:
                r /= 2
                if r < TRUST_RADIUS_MIN:
                    break
            if worst(d) <= -1.0:
                break
        return w, d, iters

    def trust_region(self, nlp, theta0, deadline, start=None):
        """IPOPT from a feasible (certified stable) design, confined to a box of half-width r in
        the decision variables around it, repeated from each improved design (r halved when a
        round does not improve, doubled up to :data:`TRUST_RADIUS_MAX` when it improves and ends
        on the box). Unconfined, IPOPT's quasi-Newton steps leave the thin region
        of stable designs in one step (a factor e^4 in a gain) and do not come back: measured
        from a stable soft design, the constraint violation went from 0 to 6e3 in 2
        iterations and the run ended at its start. Each round keeps feasibility (a round that
        ends worse keeps its start, :meth:`TuningNLP.solve_start`), so the result is never
        worse than the start; it has converged when a round converges strictly inside its box
        (a local optimum of the whole problem). Each round runs at most ``max_iter``
        iterations; the rounds stop after :data:`TRUST_ROUNDS` rounds or
        :data:`TRUST_ITER_BUDGET` x ``max_iter`` iterations in all, or at the deadline.

        ``start``: the result of the start itself when it is infeasible (certified stable but
        outside the limits); a round then improves when it is feasible or lowers the violation
        (:func:`improves`), and the start is kept when none does."""
        lbx, ubx = nlp.lbx, nlp.ubx
        theta, r, best, iters, t0 = np.asarray(theta0, dtype=float), TRUST_RADIUS, start, 0, time.perf_counter()
        converged = False
        for _ in range(TRUST_ROUNDS):
            w = nlp.to_w(theta[nlp.index])
            box = (np.maximum(lbx, w - r), np.minimum(ubx, w + r))
            res = nlp.solve_start(theta, deadline, box=box)
            iters += res.iterations
            on_face = on_box(nlp.to_w(np.asarray(res.gains)[nlp.index]), box[0], box[1], nlp)
            improved = improves(res, best)
            if improved:
                best, theta = res, np.asarray(res.gains, dtype=float)
            if res.converged and not on_face:
                converged = best is res
                break
            if (not res.feasible and not improved) or "start kept" in res.status:
                r /= 2
                if r < TRUST_RADIUS_MIN:
                    break
            elif improved and on_face:
                # the box, not the problem, stopped the round: the model held that far, so the
                # next round may go twice as far (a trust region's expansion on success)
                r = min(2 * r, TRUST_RADIUS_MAX)
            if (deadline is not None and time.monotonic() >= deadline) or \
                    iters >= TRUST_ITER_BUDGET * nlp.settings.max_iter:
                break
        best.iterations, best.seconds = iters, time.perf_counter() - t0
        if not converged and best.converged:
            best.status = f"{best.status} (on the trust-region box: rounds spent)"
        return best

    def verify(self, nlp, gains):
        """Fresh numpy loops of the design on every scenario (:func:`verify_scenarios`)."""
        return verify_scenarios(nlp, self.spec, gains)


def improves(res, best):
    """Whether a trust-region round's result ``res`` improves on ``best`` (None: the first
    round): a lower objective when ``best`` is feasible; otherwise any feasible result, or a
    violation lower by at least 0.1%."""
    if best is None:
        return True
    if best.feasible:
        return res.feasible and res.objective < best.objective
    return res.feasible or (math.isfinite(res.violation) and res.violation < (1 - 1e-3) * best.violation)


def on_box(w, lo, hi, nlp):
    """Whether w lies on a face of the trust-region box [lo, hi] that is not a face of the NLP's
    own search box (within 1e-6 in decision units)."""
    return bool(np.any((w <= lo + 1e-6) & (lo > nlp.lbx)) or np.any((w >= hi - 1e-6) & (hi < nlp.ubx)))


def tune_implemented(problem, settings, spec, *, progress=None, extra_starts=None):
    """Tune ``problem`` through ``spec.implementation`` (robust over ``spec``'s cars): a
    :class:`~dobtune.tune.results.TuningResult` (its ``as_dict()`` is what
    `tune --implementation --json` prints). ``extra_starts``: more starts, as
    :func:`~dobtune.tune.solve.tune`'s (a study's ``tune.initial``)."""
    from dobtune.tune.solve import tune

    rate = spec.certified_rate(problem)
    if problem.levelling is not None and 1 / problem.levelling <= rate:
        # r_lp's pole exp(-T/tau) is a pole of the sampled loop whatever the gains
        raise InputError("the levelling filter's pole is a pole of the sampled loop whatever the gains, so its "
                         f"decay rate 1/tau cannot reach the certified {rate:g} 1/s", key="levelling",
                         expected=f"a time constant below 1/decay_min = {1 / rate:g} s",
                         found=repr(problem.levelling))
    return tune(spec.robust_problem(problem), settings, progress=progress, nlp_factory=spec, conclude=conclude,
                extra_starts=extra_starts)
