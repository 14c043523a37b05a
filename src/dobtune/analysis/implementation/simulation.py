"""The implemented loop on its road from rest, exact between samples, and the one recurrence
both simulations of it share (the bump; any other road enters as an input, :mod:`.roadinput`).

:func:`sample_recurrence` is the sampled loop's bump simulation in one place: the samples a
breakpoint of the bump falls in are split at it (the exosystem restarted or stopped there), the
others advanced by the caller's block step. The numpy simulation (:meth:`LoopSimulation.simulate`,
with saturation, rate limit, quantisation and noise) and the CasADi one of the tuning
(:class:`dobtune.tune.sampled.SampledSimulation`, the gains symbolic) both run it, with their own
matrix product; the RMS integrals of both are the Van Loan weights of :meth:`LoopSimulation.weight`
on the states the recurrence records.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dobtune.errors import InputError, SimulationError
from dobtune.sim.metrics import METRIC_NAMES, rms
from dobtune.sim.simulate import SimOptions
from dobtune.analysis.implementation.blocks import PERF_SIGNALS, van_loan
from dobtune.analysis.implementation.wk import wk_integral

#: steps advanced at once by stacked matrix powers (linear loops without noise)
BLOCK = 64


def bump_events(road, T, N):
    """{sample k: [(time of the breakpoint after the sample instant, breakpoint index)]} of the
    road's breakpoints falling in samples 0..N-1 of period T."""
    events = {}
    for i, b in enumerate(road.breakpoints):
        k = int(math.floor(b / T + 1e-9))
        if 0 <= k < N:
            events.setdefault(k, []).append((max(b - k * T, 0.0), i))
    return events


def split_sample(Xj, events, T, flow, restart, mtimes):
    """A sample holding breakpoints: from the jumped state Xj, flow to each breakpoint, restart
    the exosystem there (``restart(X, i)``), flow to the sample's end. Returns (the state the
    sample's output is read at: the first piece's start, the pieces [(start state, length)],
    the state at the next sample instant)."""
    pieces, t0 = [], 0.0
    for tb, i in sorted(events):
        if tb > t0 + 1e-15:
            pieces.append((Xj, tb - t0))
            Xj = mtimes(flow(tb - t0), Xj)
        Xj = restart(Xj, i)
        t0 = tb
    post = pieces[0][0] if pieces else Xj
    if T - t0 > 1e-15:
        pieces.append((Xj, T - t0))
        Xj = mtimes(flow(T - t0), Xj)
    return post, pieces, Xj


def sample_recurrence(N, events, X0, regular, jump, split):
    """The samples 0..N-1 of the loop from X0: ``regular(X, k, stop)`` advances the samples
    k..stop-1 (none holding a breakpoint) and returns the state at sample ``stop``;
    ``jump(X, k)`` is the update at sample k; ``split(Xj, k)`` is :func:`split_sample` of
    sample k. Returns ([(k, output state, pieces)] of the split samples, the state at N T)."""
    X, k, split_samples = X0, 0, []
    for stop in sorted(events) + [N]:
        X = regular(X, k, stop)
        if stop == N:
            break
        post, pieces, X = split(jump(X, stop), stop)
        split_samples.append((stop, post, pieces))
        k = stop + 1
    return split_samples, X


def same_length(tau, T):
    """tau, or T when tau is T to rounding (so the regular samples' Van Loan weight is reused)."""
    return T if abs(tau - T) < 1e-12 * T else tau


class LoopSimulation:
    """The simulation of an :class:`~dobtune.analysis.implementation.ImplementedLoop` (a mixin)."""

    def weight(self, signal, tau):
        """Van Loan weight W of a :data:`PERF_SIGNALS` signal over tau s: the integral of its
        square from a flowing state z is z' W z (memoised per signal and length)."""
        key = (signal, round(tau, 15))
        if key not in self._weights:
            c = self.perf_flow[PERF_SIGNALS.index(signal)]
            self._weights[key] = van_loan(self.F, np.outer(c, c), tau)
        return self._weights[key]

    def restart(self, X, i, mtimes=np.matmul):
        """X with the bump's exosystem started (breakpoint 0) or stopped (the others)."""
        R = np.eye(self.n)
        R[self.ie, self.ie] = 0.0
        e = np.zeros(self.n)
        e[self.ie] = self.e_start if i == 0 else 0.0
        return mtimes(R, X) + (e if mtimes is np.matmul else e[:, None])  # CasADi: a column

    def simulate(self, options=None):
        """The loop on the bump from rest: an :class:`ImplementedRun`.

        The state is advanced one sample at a time (sampled controller) or one output step at a
        time (continuous controller, exact by the matrix exponential of the closed loop). A linear
        loop without noise is advanced in blocks of :data:`BLOCK` steps by stacked powers of its
        transition matrix; the bump's breakpoints split the interval they fall in
        (:func:`sample_recurrence`).
        """
        options = options or SimOptions()
        T = self.T if self.sampled else options.dt
        N = int(round(options.t_end / T))
        if N < 1:
            raise InputError(key="rate_hz", expected=f"a sample period below t_end = {options.t_end}",
                             found=repr(self.impl.rate_hz))
        n = self.n
        noise = self._noise(N) if self.sampled else None
        if self.road_is_input:
            return self._simulate_input_road(T, N, noise, options)
        pre, post = np.empty((N, n)), np.empty((N, n))
        regular, jump = self._steppers(T, noise, pre, post)

        def split(Xj, k):
            return split_sample(Xj, events[k], T, self.flow, self.restart, np.matmul)
        events = bump_events(self.road, T, N)
        specials, final = sample_recurrence(N, events, np.zeros(n), regular, jump, split)
        for k, out, _ in specials:
            post[k] = out
        ints = self._integrals(T, N, post, specials)
        stride = max(1, int(round(options.dt / T)))
        grid = np.arange(0, N, stride)
        S = post[grid] @ self.perf.T                   # signals just after each output sample
        sig = {name: S[:, i] for i, name in enumerate(PERF_SIGNALS)}
        return ImplementedRun(grid * T, sig, ints, N * T, self.impl, self.gains, post[grid], final)

    def _simulate_input_road(self, T, N, noise, options):
        """:meth:`simulate` on a road that enters as an input (:mod:`.roadinput`): each sample's
        update sees the road at its instant through the measurements (added to m as the noise
        is), the flow adds Gamma rho_k, the integrals are the exact quadratic forms of [z; rho]."""
        ri = self.road_input(T)
        R = ri.knots(self.road, N)
        n, nz = self.n, (self.nz if self.sampled else self.n)
        G = np.zeros((n, ri.m + 1))
        G[:nz] = ri.Gamma
        forcing = R @ G.T
        pre, post = np.empty((N, n)), np.empty((N, n))
        X = np.zeros(n)
        if self.sampled:
            meas = np.outer(R[:, 0], self.road_columns[2])
            noise = meas if noise is None else noise + meas
        if self.sampled and not self.impl.linear:
            final = self._nonlinear_steps(X, 0, N, noise, {"u_prev": 0.0}, pre, post, forcing)
        elif self.sampled:
            Jn = self.Sm + np.outer(self.Su, self.Um)
            final = self._noisy_steps(X, 0, N, noise, (self.M_cl, self.Phi @ Jn, self.J, Jn), pre, post, forcing)
        else:
            M = self.flow(T)
            final = self._noisy_steps(X, 0, N, None, (M, None, np.eye(n), None), pre, post, forcing)
        ints = dict(zip(PERF_SIGNALS, ri.integrals(post[:, :nz], R)))
        ints["acc_wk"] = wk_integral(self, T, post[:, :nz], R)
        grid = np.arange(0, N, max(1, int(round(options.dt / T))))
        S = post[grid] @ self.perf.T + np.outer(R[grid, 0], ri.d)
        sig = {name: S[:, i] for i, name in enumerate(PERF_SIGNALS)}
        return ImplementedRun(grid * T, sig, ints, N * T, self.impl, self.gains, post[grid], final)

    def _steppers(self, T, noise, pre, post):
        """(regular, jump) of :func:`sample_recurrence` for this loop: nonlinear, noisy or
        linear (blocks of stacked powers); they record the pre- and post-jump states."""
        n = self.n
        if self.sampled:
            J, Phi, M = self.J, self.Phi, self.M_cl
            Jn = self.Sm + np.outer(self.Su, self.Um)
        else:
            J, Jn = np.eye(n), None
            Phi = M = self.flow(T)
        nonlinear = self.sampled and not self.impl.linear
        state = {"u_prev": 0.0}
        powers = []

        def regular(X, k, stop):
            if nonlinear:
                return self._nonlinear_steps(X, k, stop, noise, state, pre, post)
            if noise is not None:
                return self._noisy_steps(X, k, stop, noise, (M, Phi @ Jn, J, Jn), pre, post)
            if not powers:
                P = np.empty((BLOCK, n, n))
                P[0] = np.eye(n)
                for j in range(1, BLOCK):
                    P[j] = M @ P[j - 1]
                powers.extend([P, M @ P[-1]])
            P, MB = powers
            for j in range(k, stop, BLOCK):
                c = min(BLOCK, stop - j)
                pre[j:j + c] = P[:c] @ X
                X = MB @ X if c == BLOCK else M @ pre[j + c - 1]
                self._check(X, j * T)
            post[k:stop] = pre[k:stop] @ J.T
            return X

        def jump(X, k):
            pre[k] = X
            if nonlinear:
                return self._jump(X, None if noise is None else noise[k], state)
            return J @ X + (Jn @ noise[k] if noise is not None else 0.0)
        return regular, jump

    def _noisy_steps(self, X, k, stop, noise, mats, pre, post, forcing=None):
        """Samples k .. stop-1 of a linear loop with noise (or None) and the flow's road forcing
        (or None); returns the state at ``stop``."""
        M, Gn, J, Jn = mats
        for j in range(k, stop):
            pre[j] = X
            X = M @ X
            if noise is not None:
                X = X + Gn @ noise[j]
            if forcing is not None:
                X = X + forcing[j]
            if j % 256 == 0:
                self._check(X, j * (self.T or 0.0))
        post[k:stop] = pre[k:stop] @ J.T + (noise[k:stop] @ Jn.T if noise is not None else 0.0)
        return X

    def _integrals(self, T, N, post, specials):
        """Exact integrals of the squared signals: sum over intervals of c e^{Fs} z z' e^{F's} c' =
        c VL(F', sum z z') c', one Van Loan exponential per distinct interval length."""
        nz = self.nz if self.sampled else self.n
        regular = np.ones(N, dtype=bool)
        regular[[k for k, _, _ in specials]] = False
        Zr = post[regular, :nz]
        groups = {T: Zr.T @ Zr}
        for _, _, pieces in specials:
            for Z, tau in pieces:
                key = same_length(tau, T)
                groups[key] = groups.get(key, 0.0) + np.outer(Z[:nz], Z[:nz])
        G = sum(van_loan(self.F.T, Q, tau) for tau, Q in groups.items())
        return {name: float(c @ G @ c) for name, c in zip(PERF_SIGNALS, self.perf_flow)}

    def _jump(self, X, noise, state):
        """The sample update with the nonlinear parts: measure (noise, quantisation), compute
        the law, limit its rate and clip it, update the controller and the held command."""
        m = self.MX @ X
        if noise is not None:
            m = m + noise
        u = self._command(m, X, state)
        return self.SX @ X + self.Sm @ m + self.Su * u

    def _command(self, m, X, state):
        """Quantise m in place; the law's command after the rate limit and the saturation."""
        act = self.impl.actuator
        for i, q in self._quant:
            m[i] = q * np.round(m[i] / q)
        u = float(self.UX @ X + self.Um @ m)
        if act.rate_limit:
            du = act.rate_limit * self.T
            u = min(max(u, state["u_prev"] - du), state["u_prev"] + du)
        if act.saturation:
            u = min(max(u, -act.saturation), act.saturation)
        state["u_prev"] = u
        return u

    def _nonlinear_steps(self, X, k, stop, noise, state, pre, post, forcing=None):
        """Samples k .. stop-1 of a loop with saturation, rate limit or quantisation: pre- and
        post-jump states written into ``pre`` and ``post``; returns the state at ``stop``
        (``forcing``: the flow's road input per sample, or None)."""
        if stop <= k:
            return X
        Phi = self.Phi
        A1, B1, c1 = Phi @ self.SX, Phi @ self.Sm, Phi @ self.Su
        MX = self.MX
        mm = np.empty((stop - k, MX.shape[0]))
        uu = np.empty(stop - k)
        for j in range(k, stop):
            pre[j] = X
            m = MX @ X
            if noise is not None:
                m += noise[j]
            u = self._command(m, X, state)
            mm[j - k], uu[j - k] = m, u
            X = A1 @ X + B1 @ m + c1 * u
            if forcing is not None:
                X = X + forcing[j]
            if j % 256 == 0:
                self._check(X, j * self.T)
        post[k:stop] = pre[k:stop] @ self.SX.T + mm @ self.Sm.T + np.outer(uu, self.Su)
        return X

    @staticmethod
    def _check(X, t):
        if not np.all(np.isfinite(X)) or np.max(np.abs(X)) > 1e12:
            raise SimulationError(f"the implemented loop diverged (at t = {t:.4g} s)")

    def _noise(self, N):
        """Measurement noise [N, nm] (None: none): first-order low-passed white noise, unit
        variance in steady state, scaled to each signal's RMS; reproducible from the seed."""
        s = self.impl.sensors
        if not s.noise:
            return None
        rng = np.random.default_rng(s.seed)
        out = np.zeros((N, len(self.msig)))
        for name, r, band in s.noise:
            e = rng.standard_normal(N)
            if band is not None and band < 0.5 / self.T:
                a = math.exp(-2 * math.pi * band * self.T)
                from scipy.signal import lfilter
                x, _ = lfilter([math.sqrt(1 - a * a)], [1, -a], e[1:], zi=[a * e[0]])
                e = np.concatenate([[e[0]], x])
            out[:, self.msig.index(name)] = r * e
        return out


@dataclass
class ImplementedRun:
    """One simulation of an :class:`~dobtune.analysis.implementation.ImplementedLoop`.

    Attributes
    ----------
    time : ndarray
        Output times (sample instants on the output grid), s.
    signals : dict of ndarray
        :data:`PERF_SIGNALS` just after each output sample, SI units.
    integrals : dict of float
        Exact time integrals of the squared signals over the horizon (``acc_wk`` too on a road
        that enters as an input).
    t_end : float
    implementation : Implementation
    gains : Gains
    states : ndarray (N, n)
        The loop's state just after each output sample (y1..y4 first).
    final : ndarray (n,) or None
        The loop's state at ``t_end`` (before that sample's update).
    """

    time: np.ndarray
    signals: dict
    integrals: dict
    t_end: float
    implementation: object
    gains: object
    states: np.ndarray
    final: np.ndarray | None = None

    def metrics(self):
        """:data:`dobtune.sim.metrics.METRIC_NAMES`: RMS from the exact integrals, peaks on the output grid."""
        s, q, T = self.signals, self.integrals, self.t_end
        peak = lambda a: float(np.max(np.abs(a)))  # noqa: E731
        out = {"acc_rms": rms(q["acc"], T), "acc_peak": peak(s["acc"]), "body_travel_peak": peak(s["body"]),
               "susp_travel_peak": peak(s["travel"]), "wheel_travel_peak": peak(s["wheel"]),
               "force_peak": peak(s["force"]), "force_rms": rms(q["force"], T),
               "tire_load_rms": rms(q["tire_load"], T)}
        keep = {k: out[k] for k in METRIC_NAMES}
        if "acc_wk" in q:  # a road that enters as an input: the Wk filter beside the loop
            keep["acc_wk_rms"] = rms(q["acc_wk"], T)
        return keep

