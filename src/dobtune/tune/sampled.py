"""Tuning through the implementation: the sampled-data loop of an :class:`Implementation` inside
the NLP, with exact derivatives.

Imports the base, model, sim and analysis layers and the other tune modules.

The loop (:class:`dobtune.analysis.implementation.ImplementedLoop`, sampled) is linear between
its nonlinear parts: X_{k+1} = Phi J(gains) X_k, where Phi (the car the law runs on, the actuator
and the bump's exosystem over one sample) is a constant of that car and J (the sample update:
measurement, estimator, observer, law, delay line) is a CasADi expression of the 8 gains, built
by the same :meth:`ImplementedLoop.jump_parts` that assembles the numpy loop. The bump is
simulated exactly as the numpy loop does it (its breakpoints split the sample they fall in), the
samples advanced in blocks of 64 by stacked powers of the transition matrix (one ``mapaccum``
step per block), the RMS integrals exact quadratic forms of the post-sample states with the Van
Loan matrices of each signal. So IPOPT differentiates the same numbers the numpy simulation
computes (tests: 1e-9 relative, gradients against central differences).

Nonlinear parts. Saturation: the force limit of the tuning is imposed on the *command* at every
sample (a Kreisselmeier-Steinhauser aggregate, as the ideal tuning's), so with the limit at or
below the saturation the command never saturates on the bump and the loop stays linear; a first-
order actuator's force is a positive average of past commands, so it stays below the limit too.
The verification re-simulates the design with the saturation (and the noise) in place.
Noise does not enter the bump simulation of the NLP; it enters the objective as the stationary
noise-driven acc mean square (the loop linear, the expected integral of acc^2 over a noisy run is
the noise-free bump's plus the noise's, the cross term having zero mean), from the discrete
Lyapunov equation of the loop with the noise filters and the Van Loan weight of acc between
samples (:meth:`SampledSimulation.noise_mean_square`), and its effect on the force is the optional
steady-state constraint below; the verification's metrics are of a run with the noise drawn.

Stability of every scenario's sampled loop is a constraint of the NLP. The spectral radius is
not smooth; its surrogate here is Gelfand's bound: for any K, rho(M) <= ||M^K||_F^(1/K)
(rho(M)^K = rho(M^K) <= ||M^K||), so imposing log||M^K||_F / (K T) <= -``decay_min`` certifies
every pole of the sampled loop inside |z| <= exp(-decay_min T) (a decay rate of at least
decay_min 1/s). It is smooth (a Frobenius norm of a polynomial in the loop matrix), and tight as
K grows; K = 2^16 samples by repeated squaring, renormalised at each squaring. The verification
computes the eigenvalues with numpy.

Solving. A start not certified stable on every car first runs a phase one (minimise the worst
certificate under the gain cap and, when imposed, the theorem's conditions); a start it cannot
certify ends there (its violation is the certificate's, so the least-violating start is the
least unstable). The theorem's conditions are off by default here (:data:`THEOREM_NOTE`).
From a certified start the NLP runs in a trust region in the log-gains
(:meth:`SampledNLP._trust_region`): unconfined, IPOPT's quasi-Newton steps leave the thin set of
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

import math
import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from dobtune import _casadi
from dobtune.analysis.implementation import PERF_SIGNALS, ImplementedLoop, _van_loan, assess, ladder
from dobtune.errors import InputError
from dobtune.tune.nlp import BACKOFF, TuningNLP
from dobtune.tune.problem import Scenario
from dobtune.tune.results import StartResult, STATUS_FAILED, STATUS_INFEASIBLE, STATUS_OPTIMAL, STATUS_UNCONVERGED

#: samples advanced at once by stacked powers of the transition matrix
BLOCK = 64
#: the stability certificate's horizon: K = 2**DOUBLINGS samples
DOUBLINGS = 16
#: terms 2**NOISE_DOUBLINGS of the stationary noise covariance's series (SampledSimulation.noise_covariance)
NOISE_DOUBLINGS = 20
#: why the theorem's conditions are off by default when tuning through an implementation
THEOREM_NOTE = ("the conditions lambda_j/omega > n_j*eps_j prove stability of the ideal continuous loop "
                "only; here the sampled loop's stability on every car is a constraint (certificate rows) "
                "verified by its eigenvalues, so they are off unless --theorem imposes them")
#: frequencies of the crossover and delay-margin grids
N_FREQ = 80
#: relative agreement required between the NLP's objective and the numpy re-simulation
VERIFY_RTOL = 1e-6
#: trust region of the main solve (SampledNLP._trust_region): initial and smallest half-width
#: of the box in the log-gains, and the most IPOPT rounds
TRUST_RADIUS = 0.5
TRUST_RADIUS_MIN = 1.0 / 32
TRUST_ROUNDS = 12
#: ... and at most this many times the settings' max_iter IPOPT iterations over all rounds
TRUST_ITER_BUDGET = 4
#: IPOPT iterations of one phase-one round (SampledNLP._stabilise)
STABILISER_ITER = 50


def _casadi_ipopt(name, nlp, ipopt):
    return _casadi.ipopt(name, nlp, {"ipopt": ipopt, "print_time": False, "error_on_fail": False,
                                     "show_eval_warnings": False})


def _silenced():
    return _casadi.silenced()


class SampledSimulation:
    """The sampled loop of one :class:`ImplementedLoop` as CasADi expressions of the gains."""

    def __init__(self, loop):
        if not loop.sampled:
            raise InputError(key="implementation.rate_hz", expected="a sampled controller for tuning "
                             "through the implementation", found="null")
        self.loop = loop
        self._noise_memo = {}
        th = ca.SX.sym("gains", loop.design.n_gains)
        Ad, Bmd, bod = loop.controller_sampled(th)
        _, _, _, Cw, Dw = loop.controller(th)
        parts = loop.jump_parts(Ad, Bmd, bod, Cw, Dw, ca.mtimes)
        J = loop.jump_matrix(parts, ca.mtimes)
        SX, Sm, Su, UX, Um = parts
        MX = loop._skeleton["MX"]
        U = UX + ca.mtimes(Um, MX)
        #: gains -> (J, U, SX + Sm MX, Su, Sm + Su Um): the update, the command row, the open loop
        self.parts = ca.Function("sampled_parts", [th], [J, U, SX + ca.mtimes(Sm, MX), Su,
                                                          Sm + ca.mtimes(Su, Um)])

    def matrices(self, theta):
        J, U, A0, B0, Gn = self.parts(theta)
        return J, U, A0, B0, Gn

    def simulate(self, theta, t_end, dt):
        """The bump from rest: {'integrals': {signal: MX}, 'signals': {signal: MX row on the output
        grid}, 'command': MX row (the command at every sample)}."""
        L = self.loop
        T, n, nz = L.T, L.n, L.nz
        N = int(round(t_end / T))
        J, U, *_ = self.matrices(theta)
        Phi = ca.DM(L.Phi)
        M = ca.mtimes(Phi, J)
        events = {}
        for i, b in enumerate(L.road.breakpoints):
            k = int(math.floor(b / T + 1e-9))
            if 0 <= k < N:
                events.setdefault(k, []).append((max(b - k * T, 0.0), i))
        reset = np.eye(n)
        reset[L.ie, L.ie] = 0.0
        reset = ca.DM(reset)
        e_start = np.zeros(n)
        e_start[L.ie] = L.e_start
        pre, post = [], []           # column blocks over the samples, in order
        pieces = []                  # (state at a piece's start, piece length) of split samples
        regular = []                 # post states of regular samples
        X, zero, k = None, True, 0   # X None: exactly zero (at rest on a flat road)
        for stop in sorted(events) + [N]:
            if stop > k:
                if zero:
                    pre.append(ca.DM.zeros(n, stop - k))
                    post.append(ca.DM.zeros(n, stop - k))
                else:
                    P = _powers(M, X, stop - k)
                    pre.append(P)
                    post.append(ca.mtimes(J, P))
                    regular.append(post[-1])
                    X = ca.mtimes(M, P[:, -1])
            if stop == N:
                break
            Xk = ca.DM.zeros(n) if zero else X
            pre.append(Xk)
            Xj = ca.mtimes(J, Xk)
            t0, first = 0.0, None
            for tb, i in sorted(events[stop]):
                if tb > t0 + 1e-15:
                    pieces.append((Xj, tb - t0))
                    first = Xj if first is None else first
                    Xj = ca.mtimes(ca.DM(L._flow(tb - t0)), Xj)
                Xj = ca.mtimes(reset, Xj) + (ca.DM(e_start) if i == 0 else 0.0)
                t0 = tb
            post.append(Xj if first is None else first)
            if T - t0 > 1e-15:
                pieces.append((Xj, T - t0))
                Xj = ca.mtimes(ca.DM(L._flow(T - t0)), Xj)
            X, zero, k = Xj, False, stop + 1
        Pre, Post = ca.horzcat(*pre), ca.horzcat(*post)
        Zr = ca.horzcat(*regular)[:nz, :] if regular else None
        ints = {}
        for name, c in zip(PERF_SIGNALS, L.perf_flow):
            total = 0.0
            W = _van_loan(L.F, np.outer(c, c), T)
            if Zr is not None:
                total += ca.sum1(ca.sum2(Zr * ca.mtimes(ca.DM(W), Zr)))
            for Z, tau in pieces:
                Wt = W if abs(tau - T) < 1e-12 * T else _van_loan(L.F, np.outer(c, c), tau)
                total += ca.bilin(ca.DM(Wt), Z[:nz], Z[:nz])
            ints[name] = total
        stride = max(1, int(round(dt / T)))
        S = ca.mtimes(ca.DM(L.perf), Post[:, ::stride])
        return {"integrals": ints, "signals": {name: S[i, :] for i, name in enumerate(PERF_SIGNALS)},
                "command": ca.mtimes(U, Pre), "t_end": N * T}

    def decay_bound(self, theta):
        """log||M^K||_F / (K T) for K = 2**DOUBLINGS, an upper bound of the largest log|z|/T of
        the loop's poles (road states removed)."""
        L = self.loop
        J = self.matrices(theta)[0]
        idx = L.loop_index
        M = ca.mtimes(ca.DM(L.Phi), J)[idx, idx]
        return _log_norm_power(M, DOUBLINGS) / (2 ** DOUBLINGS * L.T)

    def open_loop(self, theta):
        """(A0, B0, C0) of the loop broken at the force command (road states removed)."""
        L = self.loop
        _, U, A0, B0, _ = self.matrices(theta)
        Phi = ca.DM(L.Phi)
        idx = L.loop_index
        return ca.mtimes(Phi, A0)[idx, idx], ca.mtimes(Phi, B0)[idx, :], U[:, idx]

    def loop_gain(self, theta, omega):
        """(Re L, Im L) at the frequencies ``omega`` (rad/s), L = -C0 (zI - A0)^-1 B0."""
        A, B, C = self.open_loop(theta)
        n = A.size1()
        I = ca.DM.eye(n)
        re, im = [], []
        for w in omega:
            a, b = math.cos(w * self.loop.T), math.sin(w * self.loop.T)
            R = ca.blockcat([[a * I - A, -b * I], [b * I, a * I - A]])
            x = ca.solve(R, ca.vertcat(B, ca.DM.zeros(n, 1)))
            re.append(-ca.mtimes(C, x[:n]))
            im.append(-ca.mtimes(C, x[n:]))
        return ca.vertcat(*re), ca.vertcat(*im)

    def noise_covariance(self, theta):
        """(P, C): the stationary covariance P of xi = [X (road states removed); n] of the loop
        driven by the sensor noise alone and the jumped state J X + Jn n = C xi, as
        :meth:`ImplementedLoop.noise_system` and :meth:`ImplementedLoop.noise_covariance`;
        None without noise. P = sum_k A^k Q A'^k by doubling (P <- P + A P A', A <- A^2),
        2**NOISE_DOUBLINGS terms: the truncation is below rho^(2 K), e^-200 at the certified
        decay rate 0.1 1/s and 1 kHz. Memoised per ``theta`` expression."""
        L = self.loop
        if not L.impl.sensors.noise:
            return None
        key = id(theta)
        if key in self._noise_memo and self._noise_memo[key][0] is theta:
            return self._noise_memo[key][1]
        J, _, _, _, Gn = self.matrices(theta)
        Phi = ca.DM(L.Phi)
        idx = L.loop_index
        nm = len(L.msig)
        a, b = L.noise_filters()
        M = ca.mtimes(Phi, J)[idx, idx]
        G = ca.mtimes(Phi, Gn)[idx, :]
        n = len(idx)
        A = ca.blockcat([[M, G], [ca.DM.zeros(nm, n), ca.DM(np.diag(a))]])
        Bq = np.zeros((n + nm, n + nm))
        Bq[n:, n:] = np.diag(b ** 2)
        P = ca.DM(Bq)
        for _ in range(NOISE_DOUBLINGS):
            P = P + ca.mtimes(ca.mtimes(A, P), A.T)
            A = ca.mtimes(A, A)
        out = (P, ca.horzcat(J[:, idx], Gn))
        self._noise_memo[key] = (theta, out)
        return out

    def noise_force_rms(self, theta):
        """Steady-state RMS of the applied force driven by the sensor noise (the loop stable),
        as :meth:`ImplementedLoop.noise_force_rms`; None without noise."""
        cov = self.noise_covariance(theta)
        if cov is None:
            return None
        P, C = cov
        c = ca.mtimes(ca.DM(self.loop.perf[PERF_SIGNALS.index("force")][None, :]), C)
        return ca.sqrt(ca.fmax(ca.bilin(P, c.T, c.T), 0.0))

    def noise_mean_square(self, theta, signal):
        """Stationary mean square of a signal driven by the sensor noise, averaged between samples
        too (Van Loan weight), as :meth:`ImplementedLoop.noise_mean_square`; None without noise."""
        cov = self.noise_covariance(theta)
        if cov is None:
            return None
        P, C = cov
        L = self.loop
        c = L.perf_flow[PERF_SIGNALS.index(signal)]
        Cz = C[:L.nz, :]
        W = ca.mtimes(ca.mtimes(Cz.T, ca.DM(_van_loan(L.F, np.outer(c, c), L.T))), Cz)
        return ca.sum1(ca.sum2(W * P)) / L.T


def _powers(M, X, count):
    """[X, M X, ..., M^(count-1) X] by blocks of BLOCK columns (one mapaccum step per block)."""
    b = min(BLOCK, count)
    cols = [X]
    for _ in range(b - 1):
        cols.append(ca.mtimes(M, cols[-1]))
    P0 = ca.horzcat(*cols)
    nblocks = -(-count // b)
    if nblocks == 1:
        return P0
    MB = M  # b = BLOCK, a power of two: M^b by squaring
    for _ in range(int(math.log2(b))):
        MB = ca.mtimes(MB, MB)
    Xs, Ms = ca.MX.sym("X", P0.size1(), b), ca.MX.sym("M", M.size1(), M.size2())
    step = ca.Function("block", [Xs, Ms], [ca.mtimes(Ms, Xs), Xs])
    _, P = step.mapaccum("blocks", nblocks, [0], [0], {})(P0, MB)
    return P[:, :count]


def _log_norm_power(M, doublings):
    """log ||M^(2^doublings)||_F by repeated squaring, renormalised at each step."""
    s = ca.norm_fro(M)
    logn, A = ca.log(s), M / s
    for _ in range(doublings):
        A = ca.mtimes(A, A)
        s = ca.norm_fro(A)
        logn, A = 2 * logn + ca.log(s), A / s
    return logn


@dataclass(frozen=True)
class ImplementedTuning:
    """How `tune --implementation` tunes: the implementation in the loop, the cars it must run
    on, and the optional loop constraints. Called with (problem, settings) it builds the NLP
    (:class:`SampledNLP`), so :func:`dobtune.tune.tune` takes it as its ``nlp_factory``.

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
        """``problem`` with one scenario per body-mass factor (the road of ``problem``)."""
        scen = tuple(Scenario(f"body mass {100 * (f - 1):+.0f}%", problem.vehicle.scaled(Mb=f), problem.road)
                     for f in self.factors())
        return replace(problem, scenarios=scen if len(scen) > 1 else (), warm_start=None)

    def __call__(self, problem, settings):
        return SampledNLP(problem, settings, self)

    def as_dict(self):
        return {"implementation": self.implementation.as_dict(), "mass_range": self.mass_range,
                "decay_min": self.decay_min, "crossover_max": self.crossover_max,
                "delay_margin_min": self.delay_margin_min, "noise_force_rms_max": self.noise_force_rms_max,
                "noise_in_objective": self.noise_in_objective}


class SampledNLP(TuningNLP):
    """:class:`TuningNLP` with each scenario simulated through the implementation (sampled, exact
    derivatives) and the loop constraints of :class:`ImplementedTuning`."""

    def __init__(self, problem, settings, spec):
        self.spec = spec
        self._decay = []
        super().__init__(problem, settings)
        self._build_stabiliser()

    def _build_stabiliser(self):
        """Phase one of a start whose loop is unstable on a car (its bump simulation overflows):
        minimise the worst certified decay bound, in units of -decay_min, down to -2 (twice the
        required rate), under the theorem's conditions and the gain cap. The certificate is
        finite for every design, so IPOPT can start anywhere."""
        w = self._w
        s = ca.MX.sym("s")
        keep = [g for (name, _, _), g in zip(self.groups, self._g) if name.startswith(("theorem", "gain_cap"))]
        lb = [lo for (name, _, _), lo in zip(self.groups, self._lbg) if name.startswith(("theorem", "gain_cap"))]
        ub = [hi for (name, _, _), hi in zip(self.groups, self._ubg) if name.startswith(("theorem", "gain_cap"))]
        g = ca.vertcat(ca.vertcat(*self._decay) / self.spec.decay_min - s, *keep)
        n = len(self._decay)
        self._stab_bounds = (np.concatenate([np.full(n, -np.inf)] + lb), np.concatenate([np.zeros(n)] + ub))
        opts = dict(self._ipopt_options, max_iter=STABILISER_ITER)
        self._stabiliser = _casadi_ipopt("stabilise", {"x": ca.vertcat(w, s), "f": s, "g": g}, opts)
        self._decay_fn = ca.Function("decay", [w], [ca.vertcat(*self._decay) / self.spec.decay_min])

    def _variables(self):
        w, theta = super()._variables()
        self._w = w
        return w, theta

    def solve(self, theta0, deadline=None):
        """One start: phase one (:meth:`_build_stabiliser`) when the start is not certified
        stable on every car, then the NLP from its end point."""
        w0 = np.log(np.asarray(theta0, dtype=float)[self.index])
        d0 = np.asarray(self._decay_fn(w0), dtype=float).ravel()
        start = np.asarray(theta0, dtype=float)
        t0 = time.perf_counter()
        iters = 0
        if not np.all(d0 <= -1.0):
            w1, d1, iters = self._stabilise(w0, d0)
            theta0 = self.theta(w1)
            if not np.all(d1 <= -1.0):
                # not certified stable on every car: the bump simulation of the NLP overflows
                # there, so IPOPT cannot start; the violation is the certificate's (units of
                # decay_min), so the least-violating start is the least unstable one
                worst = float(np.max(d1)) if np.all(np.isfinite(d1)) else math.inf
                return StartResult(status=f"not stabilised by phase one (worst certificate "
                                          f"{worst * self.spec.decay_min:.3g} 1/s)",
                                   objective=math.nan, iterations=iters, seconds=time.perf_counter() - t0,
                                   violation=worst + 1.0, gains=list(map(float, theta0)),
                                   start=list(map(float, start)))
        f1, g1 = self.evaluate_fg(np.log(np.asarray(theta0, dtype=float)[self.index]))
        if self.violation(g1) <= 1e-6 and math.isfinite(float(f1)):
            res = self._trust_region(theta0, deadline)
        else:
            res = super().solve(theta0, deadline)
        res.iterations += iters
        res.start = list(map(float, start))
        return res

    def _stabilise(self, w0, d0):
        """Phase one in the same trust region as the main solve: rounds of at most
        :data:`STABILISER_ITER` iterations in a box of half-width r around the least unstable
        design so far (r halved when a round does not lower the worst certificate), until every
        car is certified or :data:`TRUST_ROUNDS` rounds. Returns (w, certificates, iterations)."""
        lbg, ubg = self._stab_bounds
        w, d, iters, r = w0, d0, 0, TRUST_RADIUS

        def worst(v):
            return float(np.max(v)) if np.all(np.isfinite(v)) else math.inf
        for _ in range(TRUST_ROUNDS):
            lo, hi = np.maximum(self.lbx, w - r), np.minimum(self.ubx, w + r)
            s0 = max(worst(d), -2.0) + 1e-3 if math.isfinite(worst(d)) else 1e6
            with _silenced():
                sol = self._stabiliser(x0=np.append(w, s0), lbx=np.append(lo, -2.0), ubx=np.append(hi, np.inf),
                                       lbg=lbg, ubg=ubg)
            iters += int(self._stabiliser.stats().get("iter_count", 0))
            w1 = np.array(sol["x"], dtype=float).ravel()[:-1]
            d1 = np.asarray(self._decay_fn(w1), dtype=float).ravel()
            if worst(d1) < worst(d):
                w, d = w1, d1
            else:
                r /= 2
                if r < TRUST_RADIUS_MIN:
                    break
            if worst(d) <= -1.0:
                break
        return w, d, iters

    def _trust_region(self, theta0, deadline):
        """IPOPT from a feasible (certified stable) design, confined to a box of half-width r in
        the log-gains around it, repeated from each improved design (r halved when a round
        does not improve). Unconfined, IPOPT's quasi-Newton steps leave the thin region of
        stable designs in one step (a factor e^4 in a gain) and do not come back: measured
        from a stable soft design, the constraint violation went from 0 to 6e3 in 2
        iterations and the run ended at its start. Each round keeps feasibility (a round that
        ends worse keeps its start, :meth:`TuningNLP.solve`), so the result is never worse
        than the start; it has converged when a round converges strictly inside its box (a
        local optimum of the whole problem). Each round runs at most ``max_iter`` iterations;
        the rounds stop after :data:`TRUST_ROUNDS` rounds or :data:`TRUST_ITER_BUDGET` x
        ``max_iter`` iterations in all, or at the deadline."""
        lbx, ubx = self.lbx, self.ubx
        theta, r, best, iters, t0 = np.asarray(theta0, dtype=float), TRUST_RADIUS, None, 0, time.perf_counter()
        converged = False
        try:
            for _ in range(TRUST_ROUNDS):
                w = np.log(theta[self.index])
                self.lbx, self.ubx = np.maximum(lbx, w - r), np.minimum(ubx, w + r)
                res = super().solve(theta, deadline)
                iters += res.iterations
                w1 = np.log(np.asarray(res.gains)[self.index])
                on_face = np.any((w1 <= self.lbx + 1e-6) & (self.lbx > lbx)) or \
                    np.any((w1 >= self.ubx - 1e-6) & (self.ubx < ubx))
                if best is None or (res.feasible and res.objective < best.objective):
                    best, theta = res, np.asarray(res.gains, dtype=float)
                if res.converged and not on_face:
                    converged = best is res
                    break
                if not res.feasible or "start kept" in res.status:
                    r /= 2
                    if r < TRUST_RADIUS_MIN:
                        break
                if (deadline is not None and time.monotonic() >= deadline) or \
                        iters >= TRUST_ITER_BUDGET * self.settings.max_iter:
                    break
        finally:
            self.lbx, self.ubx = lbx, ubx
        best.iterations, best.seconds = iters, time.perf_counter() - t0
        if not converged and best.converged:
            best.status = f"{best.status} (on the trust-region box: rounds spent)"
        return best

    def _simulate_scenarios(self, scenarios, theta):
        pb, spec, settings = self.problem, self.spec, self.settings
        lim = pb.limits
        rho = settings.ks_rho
        gains0 = pb.family.gains_from_vector(self.base)
        self.loops, self.sampled, self._sims = {}, [], []
        f_list = []
        multi = len(scenarios) > 1
        for k, sc in enumerate(scenarios):
            loop = ImplementedLoop(self.design, gains0, spec.implementation, sc.road, plant=sc.vehicle)
            sim = SampledSimulation(loop)
            self.loops[k] = loop
            self.sampled.append(sim)
            out = sim.simulate(theta, pb.options.t_end, pb.options.dt)
            T = out["t_end"]
            ms = out["integrals"]["acc"] / T
            if spec.noise_in_objective:
                noise = sim.noise_mean_square(theta, "acc")
                ms = ms if noise is None else ms + noise
            f_list.append(ca.sqrt(ms) / self.normaliser_list[k]["acc_rms"])
            tag = f"[{sc.name}]" if multi else ""
            for name, v in (("travel", out["signals"]["travel"] / lim.travel),
                            ("command", out["command"] / lim.force)):
                self._add(name + tag, ca.logsumexp(rho * ca.vertcat(v.T, -v.T)) / rho, -math.inf, 1 - BACKOFF)
            self._decay.append(sim.decay_bound(theta))
            self._add("decay" + tag, self._decay[-1] / spec.decay_min, -math.inf, -1.0)
            hi = math.pi / loop.T
            if spec.crossover_max is not None:
                w = np.geomspace(spec.crossover_max, hi * (1 - 1e-6), N_FREQ)
                re, im = sim.loop_gain(theta, w)
                self._add("crossover" + tag, ca.logsumexp(rho * (re ** 2 + im ** 2)) / rho, -math.inf, 1.0)
            if spec.delay_margin_min is not None:
                tau = spec.delay_margin_min
                w = np.geomspace(1e-1, hi * (1 - 1e-6), N_FREQ)
                re, im = sim.loop_gain(theta, w)
                den = (1 + re) ** 2 + im ** 2
                amp = (2 * np.sin(np.minimum(w * tau, math.pi) / 2)) ** 2
                self._add("delay_margin" + tag, ca.logsumexp(rho * (re ** 2 + im ** 2) * amp / den) / rho,
                          -math.inf, 1.0)
            if spec.noise_force_rms_max is not None:
                self._add("noise_force_rms" + tag, sim.noise_force_rms(theta) / spec.noise_force_rms_max,
                          -math.inf, 1.0)
        return f_list

    def verify(self, gains):
        """Fresh numpy loops of the design on every scenario: a list of dicts (stable by the
        eigenvalues, spectral radius, the linear run's objective, the implemented run's metrics
        with saturation and noise, the margins and the noise-driven force RMS)."""
        pb, spec = self.problem, self.spec
        out = []
        lin = replace(spec.implementation, actuator=replace(spec.implementation.actuator, saturation=None,
                                                            rate_limit=None),
                      sensors=replace(spec.implementation.sensors, noise=(), quantization=()))
        for k, sc in enumerate(pb.scenario_list()):
            loop = ImplementedLoop(self.design, gains, spec.implementation, sc.road, plant=sc.vehicle)
            stable = loop.stable()
            row = {"name": sc.name, "body_mass": sc.vehicle.Mb, "stable": stable,
                   "spectral_radius": loop.spectral_radius(), "max_real_pole": loop.max_real_pole(),
                   "objective": None, "metrics": None, "metrics_linear": None, "command_peak": None,
                   "margins": None, "noise_force_rms": None, "noise_acc_rms": None}
            if stable:
                lrun = ImplementedLoop(self.design, gains, lin, sc.road, plant=sc.vehicle).simulate(pb.options)
                lm = lrun.metrics()
                row["metrics_linear"] = lm
                ms = loop.noise_mean_square("acc")
                row["noise_acc_rms"] = None if ms is None else math.sqrt(ms)
                ms = lm["acc_rms"] ** 2 + (ms if spec.noise_in_objective and ms is not None else 0.0)
                row["objective"] = math.sqrt(ms) / self.normaliser_list[k]["acc_rms"]
                row["metrics"] = loop.simulate(pb.options).metrics()
                mg = loop.margins()
                row["margins"] = {"crossover": mg["crossover"], "gain": mg["gain_margin"],
                                  "phase_deg": mg["phase_margin"], "delay_s": mg["delay_margin"]}
                row["noise_force_rms"] = loop.noise_force_rms()
            out.append(row)
        return out


def conclude(nlp, results, seconds):
    """The best start, verified on fresh numpy loops of every scenario: a dict (what
    `tune --implementation --json` prints)."""
    from dobtune.sim.evaluation import evaluate
    from dobtune.tune.verify import best_start

    pb, spec = nlp.problem, nlp.spec
    best, feasible = best_start(results)
    gains = pb.family.gains_from_vector(best.gains)
    rows = nlp.verify(gains)
    agg = np.mean if pb.aggregate == "mean" else np.max
    all_stable = all(r["stable"] for r in rows)
    f_check = float(agg([r["objective"] for r in rows])) if all_stable else math.nan
    rel = abs(f_check - best.objective) / max(abs(best.objective), 1e-12) if all_stable else math.inf
    lim = pb.limits
    honoured = all_stable and all(r["metrics_linear"]["susp_travel_peak"] <= lim.travel
                                  and r["metrics_linear"]["force_peak"] <= lim.force for r in rows)
    if not feasible:
        viol = (f"violation {best.violation:.3g}" if math.isfinite(best.violation)
                else "its simulation overflows: violation not computable")
        status, msg = STATUS_INFEASIBLE, (f"no start found a design within the limits and stable on "
                                          f"every car; the least-violating one is shown ({viol}); it is "
                                          f"not a tuned design. Its sampled loop by the eigenvalues: "
                                          f"{stability_summary(rows)}.")
    elif not all_stable:
        status, msg = STATUS_FAILED, (f"the best design is unstable on a car by the eigenvalues, though its "
                                      f"certificate said stable: {stability_summary(rows)}.")
    elif rel > VERIFY_RTOL:
        status, msg = STATUS_FAILED, (f"the numpy re-simulation's objective differs from the solver's by "
                                      f"{rel:.1e} (relative), more than {VERIFY_RTOL:.0e}.")
    elif not honoured:
        status, msg = STATUS_FAILED, "the re-simulated design breaks a limit the solver reported as met."
    elif not best.converged:
        status, msg = STATUS_UNCONVERGED, (f"verified (objective agrees to {rel:.1e}, every car stable), "
                                           f"but its start did not converge ({best.status}).")
    else:
        status, msg = STATUS_OPTIMAL, (f"best of {len(results)} starts ({sum(r.converged for r in results)} "
                                       f"converged); verified on fresh numpy loops (objective agrees to "
                                       f"{rel:.1e}; every car stable by the eigenvalues).")
    ideal = evaluate(pb.controller, gains, pb.coordinates, observer=pb.observer, vehicle=pb.vehicle,
                     road=pb.road, options=pb.options, omega=pb.omega, gain_cap=pb.gain_cap, levelling=pb.levelling)
    passive = nlp.normaliser_list[len(rows) // 2]["acc_rms"]
    nominal = rows[len(rows) // 2]
    steps = _typical_rungs(nlp.design, gains, spec, pb) if all_stable else []
    return {"controller": pb.controller, "coordinates": pb.coordinates,
            **({"levelling": pb.levelling} if pb.levelling is not None else {}), "status": status, "message": msg,
            "gains": ideal.gains_dict(), "gain_vector": [float(v) for v in best.gains],
            "objective": best.objective, "objective_check": f_check,
            "aggregate": pb.aggregate, "theorem": pb.theorem, "theorem_note": THEOREM_NOTE,
            "implementation": spec.implementation.name,
            "tuning": spec.as_dict(),
            "acc_rms": nominal["metrics"]["acc_rms"] if nominal["metrics"] else None,
            "acc_rms_passive": passive,
            "acc_rms_ideal": ideal.metrics["acc_rms"] if ideal.metrics else None,
            "ideal_metrics": ideal.metrics, "metrics": ideal.metrics, "scenarios": rows, "ladder": [r.as_dict() for r in steps],
            "constraints": {name: float(v) for name, v in zip(
                [g[0] for g in nlp.groups], _group_values(nlp, best))},
            "starts": [s.as_dict() for s in results], "seconds": round(seconds, 3)}


def stability_summary(rows):
    """'body mass -20%: spectral radius 1.2 (unstable); ...' for the verified rows of :func:`conclude`."""
    return "; ".join(f"{r['name']}: spectral radius {r['spectral_radius']:.6g} "
                     f"({'stable' if r['stable'] else 'unstable'})" for r in rows)


def _group_values(nlp, best):
    _, g = nlp.evaluate_fg(np.log(np.asarray(best.gains)[nlp.index]))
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
    rungs = [r for r in ladder(design.vehicle, pb.road) if r.name in names or r.name == impl.name]
    if all(r.name != impl.name for r in rungs):
        rungs.append(impl)
    return [assess(design, gains, r, pb.options, road=pb.road) for r in rungs]


def tune_implemented(problem, settings, spec, *, progress=None):
    """Tune ``problem`` through ``spec.implementation`` (robust over ``spec``'s cars): the dict of
    :func:`conclude`."""
    from dobtune.tune.solve import tune

    if problem.levelling is not None and 1 / problem.levelling <= spec.decay_min:
        # r_lp's pole exp(-T/tau) is a pole of the sampled loop whatever the gains
        raise InputError("the levelling filter's pole is a pole of the sampled loop whatever the gains, so its "
                         f"decay rate 1/tau cannot reach the certified {spec.decay_min:g} 1/s", key="levelling",
                         expected=f"a time constant below 1/decay_min = {1 / spec.decay_min:g} s",
                         found=repr(problem.levelling))
    return tune(spec.robust_problem(problem), settings, progress=progress, nlp_factory=spec,
                conclude=conclude)
