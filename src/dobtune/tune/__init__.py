"""Gain tuning: the problem (variables, objective, constraints) apart from how IPOPT solves it.

Decision variables are the natural logarithms of the free gains. The objective is body
acceleration RMS (or a weighted sum of normalised RMS values) from the CVODES quadratures; the
travel and force limits are enforced at every point of the output grid, the same grid the
reported peaks are taken on, so a tuned design's re-simulated peaks honour them directly.
Gradients come from CasADi differentiating through CVODES (forward sensitivities, measured
faster than adjoint here: see bench/bench_tune.py).
"""
from __future__ import annotations

import contextlib
import math
import numbers
import time
from dataclasses import dataclass, field, replace, asdict

import casadi as ca
import numpy as np

from dobtune import GAIN_NAMES, PAPER_GAINS, __version__, _casadi, interrupt
from dobtune.model.design import CONTROLLERS, TUNABLE, Design, Gains
from dobtune.errors import InputError
from dobtune.sim.evaluation import evaluate
from dobtune.errors import SimulationError
from dobtune.sim.metrics import GAIN_CAP, compute_metrics, tuned_source
from dobtune.model.road import Bump
from dobtune.sim.simulate import ClosedLoop, DifferentiableSimulation, SimOptions
from dobtune.model.vehicle import Vehicle, car_vector

#: default bounds of each gain (c_i and lambda_j in 1/s, eps_j dimensionless)
DEFAULT_BOUNDS = {"c1": (0.5, 500.0), "c2": (0.5, 500.0), "c3": (0.5, 500.0), "c4": (0.5, 500.0),
                  "lambda1": (1.0, 1e4), "lambda2": (1.0, 1e4),
                  "eps1": (1e-2, 1e3), "eps2": (1e-2, 1e3)}
#: terms of a weighted objective and what each is normalised by
OBJECTIVE_TERMS = ("acc_rms", "susp_travel_rms", "tire_load_rms", "force_rms", "acc_wk_rms")
#: constraints are tightened by this fraction of the limit so that the solver's own
#: feasibility tolerance cannot put the re-simulated peak above the limit
BACKOFF = 1e-3
#: objective terms and the quadrature each one is the RMS of
RMS_QUADRATURE = {"acc_rms": "acc", "force_rms": "force", "tire_load_rms": "tire_load",
                  "susp_travel_rms": "travel", "acc_wk_rms": "acc_wk"}
#: the theorem's strict inequality lambda_j/omega > n_j*eps_j is imposed with this margin (in log)
THEOREM_MARGIN = 1e-3
#: starts are projected until their largest feedback gain is below this fraction of the cap
PROJECTION_CAP = 1e-2
#: relative agreement required between the NLP's objective and the independent re-simulation
VERIFY_RTOL = 1e-4

STATUS_OPTIMAL, STATUS_INFEASIBLE, STATUS_FAILED = "optimal", "infeasible", "failed"
#: a verified feasible design that no start converged to (IPOPT ran out of iterations or time)
STATUS_UNCONVERGED = "unconverged"
#: IPOPT return statuses that count as a converged start
CONVERGED_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: an unconverged best start yields to a converged one whose objective is this close (relative)
SAME_OPTIMUM_RTOL = 1e-5
#: a gain within this fraction (relative) of a bound of its search box is reported as at it
AT_BOUND_RTOL = 1e-3


def at_bounds(problem, gains):
    """The free gains of ``problem`` on a bound of their search box: {name: 'lower' | 'upper'}.

    ``gains`` is a full gain vector (GAIN_NAMES order) or a {name: value} mapping. A gain is at a
    bound when it is within :data:`AT_BOUND_RTOL` (relative) of it: the optimum would go further
    if the box let it.
    """
    values = gains if isinstance(gains, dict) else dict(zip(GAIN_NAMES, gains))
    out = {}
    for name in problem.free:
        v = values.get(name)
        if v is None or not math.isfinite(v):
            continue
        lo, hi = problem.bound(name)
        if abs(v - lo) <= AT_BOUND_RTOL * lo:
            out[name] = "lower"
        elif abs(v - hi) <= AT_BOUND_RTOL * hi:
            out[name] = "upper"
    return out



def gains_used(controller):
    """Names of the gains a controller depends on."""
    return CONTROLLERS[controller].gains


@dataclass(frozen=True)
class Limits:
    """Limits over the whole horizon.

    Attributes
    ----------
    travel : float
        |suspension travel| bound, m (default 0.08).
    force : float
        |u| bound, N (default 2500).
    tire_load : bool
        Also bound |dynamic tire load| by the static load (Mb+Mus)*g.
    """

    travel: float = 0.08
    force: float = 2500.0
    tire_load: bool = False

    def __post_init__(self):
        for k in ("travel", "force"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v <= 0:
                raise InputError(key=f"{k}-limit", expected="a positive number", found=repr(v))


@dataclass(frozen=True)
class Scenario:
    """One case of a robust tuning: the car that is driven (the design stays nominal) and a road."""

    name: str
    vehicle: Vehicle
    road: object

    def describe(self):
        return {"name": self.name, "vehicle": self.vehicle.to_mapping(), "road": self.road.describe()}


@dataclass(frozen=True)
class TuningProblem:
    """What is tuned, against what, under which limits. Solver settings live elsewhere.

    Attributes
    ----------
    controller : {'dobc', 'backstepping'}
    coordinates : {'scaled', 'physical'}
    vehicle : Vehicle
    road : Road
    options : SimOptions
    observer : {'nominal', 'printed'}
    omega : float or None
    fixed : tuple of (name, value)
        Gains held at a value (not tuned).
    bounds : tuple of (name, (low, high))
        Overrides of :data:`DEFAULT_BOUNDS`.
    limits : Limits
    weights : tuple of (term, weight)
        Objective: sum of weight * (term / normaliser), normalisers the passive car's value
        (force_rms: the force limit). Default: acc_rms alone.
    theorem : bool
        Impose lambda_j > n_j*eps_j (scaled: lambda_j/omega).
    gain_cap : float
        Every design must keep max |K| below this (so it stays computable).
    """

    controller: str = "dobc"
    coordinates: str = "scaled"
    vehicle: Vehicle = field(default_factory=Vehicle)
    road: object = field(default_factory=Bump)
    options: SimOptions = field(default_factory=SimOptions)
    observer: str = "nominal"
    omega: float | None = None
    fixed: tuple = ()
    bounds: tuple = ()
    limits: Limits = field(default_factory=Limits)
    weights: tuple = (("acc_rms", 1.0),)
    theorem: bool = True
    gain_cap: float = GAIN_CAP
    scenarios: tuple = ()
    aggregate: str = "mean"
    warm_start: str | None = None

    def __post_init__(self):
        if self.aggregate not in ("mean", "max"):
            raise InputError(key="aggregate", expected="mean | max", found=repr(self.aggregate))
        names = [sc.name for sc in self.scenarios]
        if len(set(names)) != len(names):
            raise InputError(key="scenarios", expected="unique scenario names", found=repr(names))
        if self.warm_start is not None and self.warm_start not in names:
            raise InputError(key="warm_start", expected="one of the scenarios: " + ", ".join(names),
                             found=repr(self.warm_start))
        if self.controller not in TUNABLE:
            raise InputError(key="controller", expected=" | ".join(TUNABLE), found=repr(self.controller))
        used = gains_used(self.controller)
        for name, value in self.fixed:
            if name not in GAIN_NAMES:
                raise InputError(key="fix", expected="one of " + ", ".join(GAIN_NAMES), found=repr(name))
            if name not in used:
                raise InputError(f"{self.controller} does not use {name}", key="fix")
            if not (isinstance(value, numbers.Real) and value > 0) or math.isnan(value) \
                    or (math.isinf(value) and not name.startswith("eps")):
                raise InputError(key=f"fix {name}", expected="a positive number"
                                 + (" or inf" if name.startswith("eps") else ""), found=repr(value))
            if math.isinf(value) and self.theorem:
                raise InputError(f"{name}=inf cannot meet the theorem's conditions "
                                 "lambda_j > n_j*eps_j; add --no-theorem", key=f"fix {name}")
        for name, (lo, hi) in self.bounds:
            if name not in GAIN_NAMES:
                raise InputError(key="bounds", expected="one of " + ", ".join(GAIN_NAMES), found=repr(name))
            if not (0 < lo < hi < math.inf):
                raise InputError(key=f"bounds {name}", expected="0 < low < high < inf",
                                 found=f"[{lo}, {hi}]")
        for term, w in self.weights:
            if term not in OBJECTIVE_TERMS:
                raise InputError(key="objective", expected=" | ".join(OBJECTIVE_TERMS), found=repr(term))
            if not (isinstance(w, numbers.Real) and w >= 0 and math.isfinite(w)):
                raise InputError(key=f"objective {term}", expected="a weight >= 0", found=repr(w))
        if not any(w > 0 for _, w in self.weights):
            raise InputError(key="objective", expected="at least one positive weight", found="none")
        if not self.free:
            raise InputError(key="fix", expected="at least one gain left free", found="all fixed")

    def scenario_list(self):
        """The scenarios tuned over; without any, the single (vehicle, road) of the problem."""
        return list(self.scenarios) or [Scenario("nominal", self.vehicle, self.road)]

    @property
    def free(self):
        fixed = dict(self.fixed)
        return tuple(n for n in gains_used(self.controller) if n not in fixed)

    def bound(self, name):
        return dict(self.bounds).get(name, DEFAULT_BOUNDS[name])

    def base_vector(self):
        """The full gain vector with fixed values (free ones at the paper's value)."""
        v = dict(zip(GAIN_NAMES, PAPER_GAINS))
        if self.controller == "backstepping":
            v.update({"lambda1": 1.0, "lambda2": 1.0, "eps1": math.inf, "eps2": math.inf})
        v.update(dict(self.fixed))
        return np.array([v[n] for n in GAIN_NAMES], dtype=float)

    def describe(self):
        return {"controller": self.controller, "coordinates": self.coordinates,
                "observer": self.observer, "omega": self.omega,
                "vehicle": self.vehicle.to_mapping(), "road": self.road.describe(),
                "simulation": self.options.as_dict(), "fixed": dict(self.fixed),
                "bounds": {n: list(self.bound(n)) for n in self.free},
                "limits": asdict(self.limits), "objective": dict(self.weights),
                "theorem": self.theorem, "gain_cap": self.gain_cap,
                "scenarios": [sc.describe() for sc in self.scenarios], "aggregate": self.aggregate}


@dataclass(frozen=True)
class SolverSettings:
    """How the problem is solved.

    Attributes
    ----------
    starts : int
        Space-filling starts (Latin hypercube in log-gain space); the paper's gains projected
        into the feasible set are always added as one more start.
    seed : int
    jobs : int
        Parallel processes for the starts.
    max_iter : int
    tol : float
        IPOPT tolerance.
    hessian : {'limited-memory', 'exact'}
    sensitivity : {'forward', 'adjoint'}
    constraints : {'aggregate', 'pointwise'}
        How peak limits are imposed: 'aggregate' (default), one Kreisselmeier-Steinhauser row
        per limit that provably bounds the grid maximum (conservative by at most
        log(2N)/ks_rho of the limit); 'pointwise', two-sided bounds at every grid point.
    ks_rho : float
        Sharpness of the aggregate, in units of 1/limit.
    max_steps : int
        CVODES step limit per road piece inside the solver (a normal design needs ~300-800);
        designs needing more are treated as evaluation errors, so IPOPT backs off.
    ipopt : tuple of (key, value)
        Extra IPOPT options.
    max_seconds : float or None
        Time budget of the whole tuning (all starts), s: no start begins after it is spent, and
        a running start's IPOPT stops at it (``max_wall_time``); such a start is not converged.
    """

    starts: int = 8
    seed: int = 0
    jobs: int = 1
    max_iter: int = 50
    tol: float = 1e-6
    hessian: str = "limited-memory"
    sensitivity: str = "forward"
    constraints: str = "aggregate"
    ks_rho: float = 2000.0
    max_steps: int = 5000
    ipopt: tuple = ()
    max_seconds: float | None = None

    def __post_init__(self):
        v = self.max_seconds
        if v is not None and (isinstance(v, bool) or not isinstance(v, numbers.Real)
                              or not math.isfinite(v) or v <= 0):
            raise InputError(key="max_seconds", expected="a positive number of seconds", found=repr(v))
        for k, lo in (("starts", 0), ("jobs", 1), ("max_iter", 1), ("max_steps", 100)):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise InputError(key=k, expected=f"an integer >= {lo}", found=repr(v))
        if self.hessian not in ("limited-memory", "exact"):
            raise InputError(key="hessian", expected="limited-memory | exact", found=repr(self.hessian))
        if self.constraints not in ("aggregate", "pointwise"):
            raise InputError(key="constraints", expected="aggregate | pointwise", found=repr(self.constraints))
        if self.sensitivity not in ("forward", "adjoint"):
            raise InputError(key="sensitivity", expected="forward | adjoint", found=repr(self.sensitivity))


class TuningNLP:
    """The NLP of a :class:`TuningProblem`, built once: CasADi functions and an IPOPT solver."""

    def __init__(self, problem, settings=None):
        settings = settings or SolverSettings()
        self.problem, self.settings = problem, settings
        pb = problem
        self.design = Design(pb.vehicle, pb.controller, pb.coordinates,
                             pb.omega if pb.coordinates == "scaled" else None)
        weighting = "wk" if any(t == "acc_wk_rms" and wt > 0 for t, wt in pb.weights) else None
        self.weighting = weighting
        self.free = pb.free
        self.index = [GAIN_NAMES.index(n) for n in self.free]
        base = pb.base_vector()
        T = pb.options.t_end
        grid = pb.options.grid()
        N = grid.size
        scenarios = pb.scenario_list()
        self.scenario_names = [sc.name for sc in scenarios]
        # per-scenario normalisers: the passive car on the same road and variant
        self.normaliser_list = []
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
            self.normaliser_list.append(norm)
        self.normalisers = self.normaliser_list[0]

        w = ca.MX.sym("w", len(self.free))
        theta = [ca.MX(float(b)) for b in base]
        for k, i in enumerate(self.index):
            theta[i] = ca.exp(w[k])
        theta = ca.vertcat(*theta)

        g, lbg, ubg, self.groups = [], [], [], []

        def add(name, expr, lo, hi):
            n = expr.numel()
            self.groups.append((name, sum(e.numel() for e in g), n))
            g.append(ca.vec(expr))
            lbg.append(np.full(n, lo))
            ubg.append(np.full(n, hi))

        # Scenarios on the same road share one batched integrator that steps all their car
        # variants at once: CVODES's per-step overhead and the 8 gain sensitivities are shared,
        # so 9 cars cost well under 9x one (bench/bench_scenarios.py).
        by_road = {}
        for k, sc in enumerate(scenarios):
            by_road.setdefault(sc.road, []).append(k)
        self.loops = {}
        self._sims = []
        used_terms = [t for t, wt in pb.weights if wt > 0]
        f_list = [None] * len(scenarios)
        lim = pb.limits
        multi = len(scenarios) > 1
        for road_obj, ks in by_road.items():
            loop = ClosedLoop(self.design, observer=pb.observer, road=road_obj, weighting=weighting)
            for k in ks:
                self.loops[k] = loop
            # A design so stiff that CVODES needs more than max_steps steps per road piece fails
            # fast; IPOPT treats that as an evaluation error and shortens its step.
            sim_opts = replace(pb.options, max_num_steps=settings.max_steps)
            m = len(ks)
            cars = ca.DM(np.column_stack([car_vector(scenarios[k].vehicle) for k in ks]))
            # only the quadratures the objective uses, and the peak-limited signals
            qnames = [q for q in loop.quad_names if any(RMS_QUADRATURE[t] == q for t in used_terms)]
            snames = ["travel", "force"] + (["tire_load"] if lim.tire_load else [])
            Cf = loop.signal_matrix_family  # signals = C(gains, car) [x; r], or None
            rows = [loop.signal_names.index(nm) for nm in snames]
            r_grid = np.asarray(road_obj(grid), dtype=float).reshape(1, -1)
            def limit(nm, k):
                return {"travel": lim.travel, "force": lim.force,
                        "tire_load": scenarios[k].vehicle.static_load}[nm]

            # KS aggregates inside the simulation callback (forward, aggregate, linear signals)
            ks_inside = (settings.sensitivity == "forward" and Cf is not None
                         and settings.constraints != "pointwise")
            if settings.sensitivity == "forward":
                # CVODES integrates the sensitivity equations as states; the callback returns
                # the limited signals on the grid (not all states: fewer rows to differentiate),
                # or directly their KS aggregates
                agg = ((settings.ks_rho, [[limit(nm, k) for k in ks] for nm in snames])
                       if ks_inside else None)
                Fm = DifferentiableSimulation(loop, sim_opts, np.array(cars), quads=qnames,
                                              signals=snames if Cf is not None else None,
                                              aggregate=agg)
                self._sims.append(Fm)  # CasADi does not own Python callbacks: keep them alive
                X_all, Q_all = Fm(theta)
            else:
                Fm = (loop.symbolic_batch(sim_opts, m, settings.sensitivity) if m > 1
                      else loop.symbolic(sim_opts, settings.sensitivity, family=True))
                X_all, Q_all = Fm(ca.DM.zeros(loop.nx, m), ca.repmat(theta, 1, m), cars)
                Q_all = Q_all[[loop.quad_names.index(q) for q in qnames], :]
            if Cf is None:
                X_all = loop.signals_family.map(N * m)(X_all, ca.repmat(theta, 1, N * m),
                                                      _repeat_columns(cars, N),
                                                      ca.DM(np.tile(r_grid, (1, m))))[rows, :]
            signals_ready = Cf is None or settings.sensitivity == "forward"
            for j, k in enumerate(ks):
                S = X_all[:, j] if ks_inside else X_all[:, j * N:(j + 1) * N]
                if not signals_ready:
                    S = ca.mtimes(Cf(theta, cars[:, j])[rows, :], ca.vertcat(S, ca.DM(r_grid)))
                sig = {nm: S[i, :] for i, nm in enumerate(snames)}
                rms = {t: ca.sqrt(Q_all[qnames.index(RMS_QUADRATURE[t]), j] / T) for t in used_terms}
                norm = self.normaliser_list[k]
                f_list[k] = sum(wt * rms[t] / norm[t] for t, wt in pb.weights if wt > 0)
                tag = f"[{scenarios[k].name}]" if multi else ""
                for name in snames:
                    if ks_inside:  # the callback's KS aggregate of v (see below)
                        add(name + tag, sig[name], -math.inf, 1 - BACKOFF)
                        continue
                    v = sig[name] / limit(name, k)
                    if settings.constraints == "pointwise":
                        add(name + tag, v.T, -(1 - BACKOFF), 1 - BACKOFF)
                    else:
                        # KS(v) = logsumexp(rho*[v; -v])/rho >= max_k |v_k| (and exceeds it by
                        # at most log(2N)/rho), so KS <= 1 bounds the peak on the grid: an
                        # aggregate that provably bounds the maximum, with 1 row instead of N.
                        rho = settings.ks_rho
                        add(name + tag, ca.logsumexp(rho * ca.vertcat(v.T, -v.T)) / rho,
                            -math.inf, 1 - BACKOFF)
        self.loop = self.loops[0]
        self.f_scenarios = ca.vertcat(*f_list)
        f = ca.sum1(self.f_scenarios) / len(f_list) if pb.aggregate == "mean" else None
        if f is None:
            # worst case: f is only used for reporting; the NLP sees f_s <= s for every s
            f = ca.mmax(self.f_scenarios)
        if pb.theorem and self.design.young_counts:
            om = self.design.coordinates.omega
            logs = ca.log(theta)
            for j, n in enumerate(self.design.young_counts):
                # log(lambda_j/omega) - log(n_j*eps_j) > 0, linear in the log-gains
                add(f"theorem{j + 1}", logs[4 + j] - math.log(om) - math.log(n) - logs[6 + j],
                    THEOREM_MARGIN, math.inf)
        K = self.design.feedback(theta)
        add("gain_cap", ca.vec(K) / pb.gain_cap, -1.0, 1.0)
        self.g_expr = ca.vertcat(*g)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.lbx = np.log([pb.bound(n)[0] for n in self.free])
        self.ubx = np.log([pb.bound(n)[1] for n in self.free])
        self.base = base
        self.evaluate_fg = ca.Function("fg", [w], [f, ca.densify(self.g_expr)])
        self.evaluate_scenarios = ca.Function("f_scenarios", [w], [self.f_scenarios])
        # Epigraph form: minimise s subject to f(w) <= s. IPOPT then never asks for the gradient
        # of f alone (reverse mode, i.e. adjoint CVODES, which fails on the stiff designs);
        # f's gradient is a row of the constraint Jacobian, built in one forward pass.
        s = ca.MX.sym("s")
        epi = f - s if pb.aggregate == "mean" or len(f_list) == 1 else self.f_scenarios - s
        self._n_epi = epi.numel()
        self._g_all = ca.densify(ca.vertcat(self.g_expr, epi))
        ipopt = {"max_iter": settings.max_iter, "tol": settings.tol, "print_level": 0,
                 "hessian_approximation": settings.hessian, "acceptable_tol": 1e-4,
                 "acceptable_iter": 5, "mu_strategy": "adaptive", "sb": "yes"}
        ipopt.update(dict(settings.ipopt))
        self._nlp = {"x": ca.vertcat(w, s), "f": s, "g": self._g_all}
        self._ipopt_options = ipopt
        self.solver = self._ipopt()

    def _ipopt(self, max_wall_time=None):
        """The IPOPT solver; with ``max_wall_time`` (s) one that stops at that much wall time."""
        ipopt = dict(self._ipopt_options)
        if max_wall_time is not None:
            ipopt["max_wall_time"] = float(max_wall_time)
        return _casadi.ipopt("tune", self._nlp, {"ipopt": ipopt, "print_time": False,
                                                 "error_on_fail": False, "show_eval_warnings": False})

    def theta(self, w):
        th = self.base.copy()
        th[self.index] = np.exp(np.asarray(w, dtype=float).ravel())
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
        """A start inside the bounds, meeting the theorem's conditions and the gain cap.

        Clips to the bounds; where lambda_j/omega <= n_j*eps_j, lowers eps_j to half the
        largest value the theorem allows (raising lambda_j only if eps_j is fixed or at its
        bound); then, while the largest feedback gain exceeds PROJECTION_CAP (1e-2) of the cap, scans a
        scale of eps_j (lambda_j raised to twice the theorem's need) for the smallest largest
        gain, halving c when that is not enough. This is how the paper's gains become a usable
        start.
        """
        th = np.asarray(theta, dtype=float).copy()
        pb, design = self.problem, self.design
        free = set(self.free)

        def clip(i, v):
            lo, hi = pb.bound(GAIN_NAMES[i])
            return min(max(v, lo), hi)

        for n in self.free:
            i = GAIN_NAMES.index(n)
            th[i] = clip(i, th[i])
        counts = design.young_counts or ()
        om = design.coordinates.omega
        for j, n in enumerate(counts if pb.theorem else ()):
            li, ei = 4 + j, 6 + j
            if th[li] / om > n * th[ei] * math.exp(2 * THEOREM_MARGIN):
                continue
            if GAIN_NAMES[ei] in free:
                th[ei] = clip(ei, th[li] / (om * n) / 2)
            if th[li] / om <= n * th[ei] * math.exp(2 * THEOREM_MARGIN) and GAIN_NAMES[li] in free:
                th[li] = clip(li, 2 * n * th[ei] * om)

        def kmax(v):
            return float(np.max(np.abs(design.gain_matrix(Gains.from_vector(v)))))

        # The auxiliary gains behave like (g + lambda/omega)^2/eps: too small an eps and too
        # large a lambda both inflate them, and the theorem ties lambda to eps. So scan a scale
        # of eps (lambda raised to twice the theorem's need where required), keep the smallest
        # largest gain, and halve c when even that is above PROJECTION_CAP of the cap.
        for _ in range(12):
            if kmax(th) < pb.gain_cap * PROJECTION_CAP:
                break
            best, best_k = th, kmax(th)
            for f in np.geomspace(1e-3, 1e3, 31):
                cand = th.copy()
                for j, n in enumerate(counts or (1, 1)):
                    li, ei = 4 + j, 6 + j
                    if GAIN_NAMES[ei] in free:
                        cand[ei] = clip(ei, th[ei] * f)
                    if GAIN_NAMES[li] in free and pb.theorem and counts:
                        cand[li] = clip(li, max(2 * n * cand[ei] * om, pb.bound(GAIN_NAMES[li])[0]))
                ok = not (pb.theorem and counts) or all(
                    cand[4 + j] / om > n * cand[6 + j] * math.exp(2 * THEOREM_MARGIN)
                    for j, n in enumerate(counts))
                k = kmax(cand)
                if ok and k < best_k:
                    best, best_k = cand, k
            th = best
            if best_k >= pb.gain_cap * PROJECTION_CAP:
                for i in range(4):
                    if GAIN_NAMES[i] in free:
                        th[i] = clip(i, th[i] / 2)
        return th

    def _computable(self, theta):
        """Whether the full gain vector ``theta`` is within the gain cap."""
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
        """One IPOPT run from a full gain vector; returns a :class:`StartResult`.

        ``deadline`` (a ``time.monotonic()`` value) stops IPOPT there (``max_wall_time``)."""
        w0 = np.log(np.asarray(theta0, dtype=float)[self.index])
        t0 = time.perf_counter()
        solver = self.solver
        if deadline is not None:
            solver = self._ipopt(max(deadline - time.monotonic(), 1e-3))
        try:
            f0, g0 = self.evaluate_fg(w0)
            f0 = float(f0)
            v0 = self.violation(g0)
            ne = self._n_epi
            with _casadi.silenced(), self._eager_jacobians():
                sol = solver(x0=np.append(w0, f0 * 1.01), lbx=np.append(self.lbx, 0.0),
                                  ubx=np.append(self.ubx, np.inf),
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
        return StartResult(status=status, objective=fval, iterations=iters,
                           seconds=time.perf_counter() - t0, violation=viol,
                           gains=self.theta(w).tolist(), start=list(map(float, theta0)))


@dataclass
class StartResult:
    """One multi-start run."""

    status: str
    objective: float
    iterations: int
    seconds: float
    violation: float
    gains: list
    start: list
    index: int = -1

    @property
    def converged(self):
        """IPOPT reported success or an acceptable level, and its end point is the result (not
        a start kept because the end point was worse)."""
        return self.status in CONVERGED_STATUSES

    @property
    def feasible(self):
        return math.isfinite(self.violation) and self.violation <= 1e-6 and math.isfinite(self.objective)

    def as_dict(self):
        f = self.objective if math.isfinite(self.objective) else None
        return {"index": self.index, "status": self.status, "objective": f, "iterations": self.iterations,
                "seconds": round(self.seconds, 3),
                "violation": self.violation if math.isfinite(self.violation) else None,
                "gains": dict(zip(GAIN_NAMES, self.gains))}


def _repeat_columns(M, n):
    """Each column of M repeated n times, side by side (k columns -> k*n)."""
    M = ca.DM(M)
    return ca.horzcat(*[ca.repmat(M[:, j], 1, n) for j in range(M.size2())])


def latin_hypercube(n, lows, highs, seed):
    """n points of a seeded Latin hypercube in log space between the bounds."""
    rng = np.random.default_rng(seed)
    d = len(lows)
    u = (np.argsort(rng.random((d, n)), axis=1).T + rng.random((n, d))) / max(n, 1)
    lo, hi = np.log(lows), np.log(highs)
    return np.exp(lo + u * (hi - lo))


def start_points(nlp, extra=None):
    """Projected Latin-hypercube starts, any ``extra`` starts ({gain: value}), then the paper's
    gains projected (always last)."""
    pb, st = nlp.problem, nlp.settings
    lows = np.array([pb.bound(n)[0] for n in nlp.free])
    highs = np.array([pb.bound(n)[1] for n in nlp.free])
    pts = []
    for row in latin_hypercube(st.starts, lows, highs, st.seed):
        th = nlp.base.copy()
        th[nlp.index] = row
        pts.append(nlp.project(th))
    for ex in extra or ():
        th = nlp.base.copy()
        th[nlp.index] = np.array(PAPER_GAINS, dtype=float)[nlp.index]
        for name, value in ex.items():
            th[GAIN_NAMES.index(name)] = float(value)
        pts.append(nlp.project(th))
    paper = np.array(PAPER_GAINS, dtype=float)
    th = nlp.base.copy()
    th[nlp.index] = paper[nlp.index]
    pts.append(nlp.project(th))
    return pts


_WORKER_NLP = {}


def _solve_in_worker(problem, settings, theta0, index, deadline=None):
    """One start in a worker process; None when the time budget ran out before it began
    (``deadline`` is a ``time.monotonic()`` value: the clock is system-wide on Linux)."""
    if deadline is not None and time.monotonic() >= deadline:
        return None
    key = (problem, settings)
    if key not in _WORKER_NLP:
        _WORKER_NLP.clear()
        _WORKER_NLP[key] = TuningNLP(problem, settings)
    res = _WORKER_NLP[key].solve(theta0, deadline)
    res.index = index
    return res


@dataclass
class TuningResult:
    """A tuned design, verified, with the settings that produced it.

    Attributes
    ----------
    status : {'optimal', 'unconverged', 'infeasible', 'failed'}
        optimal: the best start converged (IPOPT success or acceptable level) and passed the
        verification; unconverged: verified and within the limits, but no start converged to it.
    gains : Gains
    metrics : dict or None
        From the independent re-simulation.
    constraints : dict
        name -> {'value', 'limit'} from the re-simulation.
    starts : list of StartResult
    best : StartResult or None
    evaluation : Evaluation
        The independent re-simulation (fresh integrator; its own tighter check inside).
    message : str
    problem : TuningProblem
    settings : SolverSettings
    seconds : float
    """

    status: str
    gains: Gains
    metrics: dict | None
    constraints: dict
    starts: list
    best: object
    evaluation: object
    message: str
    problem: TuningProblem
    settings: SolverSettings
    seconds: float
    theorem_conditions: bool | None = None
    scenario_results: list = field(default_factory=list)
    starts_skipped: int = 0

    @property
    def at_bounds(self):
        """Free gains of the result on a bound of their search box: {name: 'lower' | 'upper'}."""
        return at_bounds(self.problem, self.gains.vector()) if self.evaluation else {}

    def time_budget(self):
        """The time budget and what it did, or None without one."""
        if self.settings.max_seconds is None:
            return None
        return {"max_seconds": self.settings.max_seconds, "starts_run": len(self.starts),
                "starts_skipped": self.starts_skipped,
                "exceeded": self.starts_skipped > 0 or any("WallTime" in s.status for s in self.starts)}

    def as_dict(self):
        pb = self.problem
        return {"controller": pb.controller, "coordinates": pb.coordinates, "status": self.status,
                "message": self.message,
                "gains": self.evaluation.gains_dict() if self.evaluation else None,
                "at_bounds": self.at_bounds,
                "metrics": self.metrics, "constraints": self.constraints,
                "theorem_conditions": self.theorem_conditions,
                "diagnostics": self.evaluation.assessment.diagnostics.as_dict() if self.evaluation else None,
                "starts": [s.as_dict() for s in self.starts],
                "scenarios": self.scenario_results,
                "aggregate": pb.aggregate,
                "time_budget": self.time_budget(),
                "seconds": round(self.seconds, 3),
                # the number of processes never changes the result, so a stored result does not
                # depend on how it was run (an interrupted and rerun study equals an uninterrupted one)
                "settings": {"problem": pb.describe(),
                             "solver": {k: v for k, v in asdict(self.settings).items() if k != "jobs"},
                             "dobtune": __version__, "casadi": _casadi.CASADI_VERSION}}


def _constraint_table(problem, metrics, diagnostics, design, gains, traj):
    lim = problem.limits
    out = {"susp_travel_peak": {"value": metrics["susp_travel_peak"], "limit": lim.travel},
           "force_peak": {"value": metrics["force_peak"], "limit": lim.force},
           "max_abs_gain": {"value": diagnostics.max_abs_gain, "limit": problem.gain_cap}}
    if lim.tire_load:
        out["tire_load_peak"] = {"value": float(np.max(np.abs(traj.signals["tire_load"]))),
                                  "limit": problem.vehicle.static_load}
    if problem.theorem and design.young_counts:
        om = design.coordinates.omega
        for j, n in enumerate(design.young_counts):
            out[f"theorem{j + 1}"] = {"value": gains.lam[j] / om, "limit": n * gains.eps[j],
                                      "sense": ">"}
    return out


def _honoured(constraints):
    for c in constraints.values():
        if c["value"] is None:
            return False
        if c.get("sense") == ">":
            if not c["value"] > c["limit"]:
                return False
        elif c["value"] > c["limit"]:
            return False
    return True


def tune(problem=None, settings=None, progress=None, extra_starts=None):
    """Tune the gains of ``problem`` by multi-start IPOPT and verify the answer.

    Parameters
    ----------
    problem : TuningProblem, optional
        Default: dobc in scaled coordinates on the paper's car and bump, 0.08 m and 2500 N.
    settings : SolverSettings, optional
    progress : callable, optional
        Called as ``progress(k, n, StartResult)`` when each start finishes (k-th finished of n).
    extra_starts : list of dict, optional
        More start points, {gain name: value} (others at the paper's values), projected.

    Returns
    -------
    TuningResult
    """
    problem = problem or TuningProblem()
    settings = settings or SolverSettings()
    t0 = time.perf_counter()
    deadline = None if settings.max_seconds is None else time.monotonic() + settings.max_seconds
    nlp = TuningNLP(problem, settings)
    extra = list(extra_starts or [])
    if problem.warm_start:
        # tune on the one scenario first (cheap); its design becomes a start of the full problem
        one = next(sc for sc in problem.scenarios if sc.name == problem.warm_start)
        pre_settings = settings if deadline is None else replace(
            settings, max_seconds=max(deadline - time.monotonic(), 1e-3))
        pre = tune(replace(problem, scenarios=(one,), warm_start=None), pre_settings)
        if pre.status == STATUS_OPTIMAL:
            extra.append({n: v for n, v in zip(GAIN_NAMES, pre.gains.vector()) if n in nlp.free})
    starts = start_points(nlp, extra)
    results = [None] * len(starts)
    n = len(starts)
    if settings.jobs > 1 and n > 1:
        from concurrent.futures import as_completed
        with interrupt.process_pool(min(settings.jobs, n)) as ex:
            futs = {ex.submit(_solve_in_worker, problem, settings, th, k, deadline): k
                    for k, th in enumerate(starts)}
            done = 0
            for fut in as_completed(futs):
                r = None if fut.cancelled() else fut.result()
                if deadline is not None and time.monotonic() >= deadline:
                    for f in futs:  # the budget is spent: starts not begun are not begun
                        f.cancel()
                if r is None:
                    continue
                results[futs[fut]] = r
                done += 1
                if progress:
                    progress(done, n, r)
    else:
        for k, th in enumerate(starts):
            if k > 0 and deadline is not None and time.monotonic() >= deadline:
                break  # the budget is spent (the first start always runs, so there is a result)
            results[k] = nlp.solve(th, deadline)
            results[k].index = k
            if progress:
                progress(k + 1, n, results[k])
    ran = [r for r in results if r is not None]
    if not ran:  # every worker found the budget spent: run the first start (stopped at once)
        ran = [nlp.solve(starts[0], deadline)]
        ran[0].index = 0
    res = _conclude(nlp, ran, time.perf_counter() - t0)
    res.starts_skipped = n - len(ran)
    if res.starts_skipped:
        res.message += (f" The time budget of {settings.max_seconds:g} s was spent: "
                        f"{res.starts_skipped} of {n} starts were not run.")
    return res


def _scenario_objective(problem, metrics, traj, norm):
    T = problem.options.t_end
    rms = dict(metrics)
    rms["susp_travel_rms"] = math.sqrt(traj.integrals["travel"] / T)
    return sum(w * rms[t] / norm[t] for t, w in problem.weights if w > 0)


def scenario_objective(problem, traj, passive_traj):
    """The per-scenario objective of ``problem`` for a trajectory, normalised by the passive car's
    trajectory on the same scenario (as the NLP does); force_rms is normalised by the limit."""
    from dobtune.sim.metrics import compute_metrics

    T = problem.options.t_end
    m, pm = compute_metrics(traj), compute_metrics(passive_traj)
    m["susp_travel_rms"] = math.sqrt(traj.integrals["travel"] / T)
    pm["susp_travel_rms"] = math.sqrt(passive_traj.integrals["travel"] / T)
    pm["force_rms"] = problem.limits.force
    return sum(w * m[t] / pm[t] for t, w in problem.weights if w > 0)


def evaluate_scenarios(problem, gains, weighting=None):
    """The design on every scenario of ``problem`` (fresh closed loops): a list of Evaluation."""
    pb = problem
    return [evaluate(pb.controller, gains, pb.coordinates, pb.observer, pb.vehicle, sc.road, pb.options,
                     pb.omega, pb.gain_cap, plant=sc.vehicle, weighting=weighting)
            for sc in pb.scenario_list()]


def _conclude(nlp, results, seconds):
    pb, st = nlp.problem, nlp.settings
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
    gains = Gains.from_vector(best.gains)
    scen = pb.scenario_list()
    multi = len(scen) > 1
    evs = evaluate_scenarios(pb, gains, nlp.weighting)
    ev = evs[0]
    thm = ev.theorem_conditions

    def result(status, metrics, cons, message, per=None):
        r = TuningResult(status, gains, metrics, cons, results, best, ev, message, pb, st, seconds, thm)
        r.scenario_results = per or []
        return r

    bad = next((e for e in evs if not e.realizable), None)
    if bad is not None and not feasible:
        return result(STATUS_INFEASIBLE, None, {},
                      "no start found a design within the limits; the least-violating one "
                      f"(violation {best.violation:.3g} of the limits) cannot even be computed: "
                      f"{bad.assessment.reason} It is not a tuned design.")
    if bad is not None:
        return result(STATUS_FAILED, None, {}, "the best design does not pass the realizability check: "
                      f"{bad.assessment.reason}")
    cons, per = {}, []
    for sc, e in zip(scen, evs):
        c = _constraint_table(pb, e.metrics, e.assessment.diagnostics, nlp.design, gains,
                              e.assessment.trajectory)
        cons.update({(f"{k}[{sc.name}]" if multi and k in ("susp_travel_peak", "force_peak",
                                                            "tire_load_peak") else k): v
                     for k, v in c.items()})
        per.append({"name": sc.name, "metrics": e.metrics, "vehicle": sc.vehicle.to_mapping(),
                    "road": sc.road.describe()})
    m = ev.metrics
    if not feasible:
        return result(STATUS_INFEASIBLE, m, cons,
                      "no start found a design within the limits; the least-violating one is "
                      f"shown (violation {best.violation:.3g} of the limits); it is not a tuned design.", per)
    # Independent verification: freshly built integrators at 100x tighter tolerances.
    f_checks, cons_ok = [], _honoured(cons)
    for k, (sc, e) in enumerate(zip(scen, evs)):
        try:
            tight = e.loop.simulate(gains, pb.options.tighter(), fresh=True,
                                  max_step=e.loop.road.shortest_feature / 2)
        except SimulationError as err:
            return result(STATUS_FAILED, m, cons, f"the verification re-simulation failed: {err}", per)
        mt = compute_metrics(tight)
        f_checks.append(_scenario_objective(pb, mt, tight, nlp.normaliser_list[k]))
        per[k]["objective"] = f_checks[-1]
        cons_ok = cons_ok and _honoured(_constraint_table(pb, mt, e.assessment.diagnostics,
                                                          nlp.design, gains, tight))
    f_check = float(np.mean(f_checks)) if pb.aggregate == "mean" else float(np.max(f_checks))
    rel = abs(f_check - best.objective) / max(abs(best.objective), 1e-12)
    if rel > VERIFY_RTOL:
        return result(STATUS_FAILED, m, cons, f"the re-simulated objective differs from the solver's by "
                      f"{rel:.1e} (relative), more than {VERIFY_RTOL:.0e}.", per)
    if not cons_ok:
        return result(STATUS_FAILED, m, cons, "the re-simulated design breaks a limit the solver "
                      "reported as met.", per)
    n_conv = sum(r.converged for r in results)
    verified = (f"verified by a fresh integrator at 100x tighter tolerances (objective agrees to "
                f"{rel:.1e})")
    if not best.converged:
        # within the limits and verified, but no start converged to it: not an optimum
        return result(STATUS_UNCONVERGED, m, cons, f"best of {len(results)} starts ({n_conv} converged), "
                      f"but its start did not converge ({best.status}); {verified}. More iterations "
                      "(max_iter) or time (max_seconds) may improve it.", per)
    return result(STATUS_OPTIMAL, m, cons, f"best of {len(results)} starts ({n_conv} converged); "
                  f"{verified}.", per)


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

    def as_dict(self):
        return asdict(self)


def _within(problem, metrics):
    if metrics is None:
        return None
    lim = problem.limits
    return bool(metrics["susp_travel_peak"] <= lim.travel and metrics["force_peak"] <= lim.force)


def _row_from_evaluation(problem, ev, source):
    return ComparisonRow(ev.label, ev.controller, ev.coordinates, source,
                         "simulated" if ev.realizable else "refused", ev.gains_dict(), ev.metrics,
                         _within(problem, ev.metrics), ev.assessment.reason)


def _row_from_tuning(res):
    pb = res.problem
    ev = res.evaluation
    return ComparisonRow(f"{pb.controller} ({pb.coordinates})", pb.controller, pb.coordinates,
                         tuned_source(res.status), res.status, ev.gains_dict() if ev else None, res.metrics,
                         _within(pb, res.metrics), None if res.status == STATUS_OPTIMAL else res.message,
                         res.at_bounds)


def comparison(problem, settings=None, progress=None, tuned=None):
    """The comparison users need (passive; backstepping paper and tuned; dobc paper and tuned).

    Both controllers are tuned under the limits of ``problem``: the conventional law on c only
    in physical coordinates, the proposed law as ``problem`` says (or scaled coordinates when
    ``problem`` is a backstepping problem). ``tuned`` maps controller -> TuningResult already
    computed. Returns (rows, {controller: TuningResult}).
    """
    settings = settings or SolverSettings()
    tuned = dict(tuned or {})
    common = dict(vehicle=problem.vehicle, road=problem.road, options=problem.options,
                  limits=problem.limits, weights=problem.weights, gain_cap=problem.gain_cap)
    if "backstepping" not in tuned:
        pb = problem if problem.controller == "backstepping" else TuningProblem(
            controller="backstepping", coordinates="physical", **common)
        tuned["backstepping"] = tune(pb, settings, progress)
    if "dobc" not in tuned:
        pb = problem if problem.controller == "dobc" else TuningProblem(
            controller="dobc", coordinates="scaled", observer=problem.observer,
            theorem=problem.theorem, **common)
        tuned["dobc"] = tune(pb, settings, progress)
    paper = Gains()
    kw = dict(vehicle=problem.vehicle, road=problem.road, options=problem.options,
              gain_cap=problem.gain_cap)
    rows = [
        _row_from_evaluation(problem, evaluate("passive", paper, **kw), "-"),
        _row_from_evaluation(problem, evaluate("backstepping", paper, "physical", **kw), "paper"),
        _row_from_tuning(tuned["backstepping"]),
        _row_from_evaluation(problem, evaluate("dobc", paper, "physical", problem.observer, **kw), "paper"),
        _row_from_tuning(tuned["dobc"]),
    ]
    return rows, tuned
