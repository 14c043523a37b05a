"""The sampled-data loop of an implementation as CasADi expressions of the gains: the transcription
of the tuning through an implementation (:mod:`dobtune.tune.sampled`), with exact derivatives.

Imports the base, model, sim and analysis layers.

The loop (:class:`dobtune.analysis.implementation.ImplementedLoop`, sampled) is linear between
its nonlinear parts: X_{k+1} = Phi J(gains) X_k, where Phi (the car the law runs on, the actuator
and the bump's exosystem over one sample) is a constant of that car and J (the sample update:
measurement, estimator, observer, law, delay line) is a CasADi expression of the 8 gains, built
by the same :meth:`ImplementedLoop.jump_parts` that assembles the numpy loop. The bump is
simulated exactly as the numpy loop does it (its breakpoints split the sample they fall in), the
samples advanced in blocks of 64 by stacked powers of the transition matrix (one ``mapaccum``
step per block), the RMS integrals exact quadratic forms of the post-sample states with the Van
Loan matrices of each signal. Any other road enters as an input held linearly between knots
(:mod:`dobtune.analysis.implementation.roadinput`): X_k+ = J X_k + (Gn Mr) r_k, X_(k+1) =
Phi X_k+ + Gamma rho_k, advanced in blocks of 64 samples by ``mapaccum``. So IPOPT
differentiates the same numbers the numpy simulation computes (tests: 1e-9 relative, gradients
against central differences).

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
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from dobtune.analysis.implementation.stationary import noise_series, rms
from dobtune.analysis.implementation.wk import wk_input, wk_noise_system
from dobtune.analysis.implementation import (PERF_SIGNALS, bump_events, idle_modes, same_length, sample_recurrence,
                                            split_sample)
from dobtune.errors import InputError

#: samples advanced at once by stacked powers of the transition matrix
BLOCK = 64
#: the stability certificate's horizon: K = 2**DOUBLINGS samples
DOUBLINGS = 16
#: terms 2**NOISE_DOUBLINGS of the stationary noise covariance's series (SampledSimulation.noise_covariance)
NOISE_DOUBLINGS = 20


class SampledSimulation:
    """The sampled loop of one :class:`ImplementedLoop` as CasADi expressions of the gains."""

    def __init__(self, loop):
        if not loop.sampled:
            raise InputError(key="implementation.rate_hz", expected="a sampled controller for tuning "
                             "through the implementation", found="null")
        self.loop = loop
        self._noise_memo = {}
        self._moving = None
        th = ca.SX.sym("gains", loop.design.n_gains)
        Ad, Bmd, bod = loop.controller_sampled(th)
        _, _, _, Cw, Dw = loop.controller(th)
        parts = loop.jump_parts(Ad, Bmd, bod, Cw, Dw, ca.mtimes)
        J = loop.jump_matrix(parts, ca.mtimes)
        SX, Sm, Su, UX, Um = parts
        MX = loop.skeleton["MX"]
        U = UX + ca.mtimes(Um, MX)
        #: gains -> (J, U, SX + Sm MX, Su, Sm + Su Um): the update, the command row, the open loop
        self.parts = ca.Function("sampled_parts", [th], [J, U, SX + ca.mtimes(Sm, MX), Su,
                                                          Sm + ca.mtimes(Su, Um)])
        if loop.road_is_input:  # the road at the sample, through the measurements
            Mr = ca.DM(loop.road_columns[2])
            #: gains -> (the jumped state's road column Gn Mr, the command's Um Mr)
            self.road_parts = ca.Function("road_parts", [th], [ca.mtimes(Sm + ca.mtimes(Su, Um), Mr),
                                                                ca.mtimes(Um, Mr)])

    def matrices(self, theta):
        J, U, A0, B0, Gn = self.parts(theta)
        return J, U, A0, B0, Gn

    def simulate(self, theta, t_end, dt):
        """The bump from rest: {'integrals': {signal: MX}, 'signals': {signal: MX row on the output
        grid}, 'command': MX row (the command at every sample), 'end': the state at N T,
        't_end': N T}, by the numpy loop's own
        recurrence (:func:`dobtune.analysis.implementation.sample_recurrence`).

        On the bump, only the flowing part z (the first ``nz`` rows) of the post-jump states is
        formed: the signals and integrals read nothing else. The regular samples' integrals are
        sum_k z_k' W z_k = sum(W .* G), G = sum_k z_k z_k' (one Gram matrix for every signal, as
        the numpy loop's :meth:`LoopSimulation._integrals`)."""
        L = self.loop
        T, n, nz = L.T, L.n, L.nz
        N = int(round(t_end / T))
        if L.road_is_input:
            return self._simulate_input_road(theta, N, dt)
        J, U, *_ = self.matrices(theta)
        M = ca.mtimes(ca.DM(L.Phi), J)
        Jz = J[:nz, :]
        pre, post = [], []           # column blocks over the samples, in order (post: z only)
        gram = []                    # Gram matrices of the regular samples' z

        def advance(X, k, stop):     # X None: exactly zero (at rest on a flat road)
            if stop <= k:
                return X
            if X is None:
                pre.append(ca.DM.zeros(n, stop - k))
                post.append(ca.DM.zeros(nz, stop - k))
                return None
            P = _powers(M, X, stop - k)
            pre.append(P)
            post.append(ca.mtimes(Jz, P))
            gram.append(ca.mtimes(post[-1], post[-1].T))
            return ca.mtimes(M, P[:, -1])

        def jump(X, k):
            Xk = ca.DM.zeros(n) if X is None else X
            pre.append(Xk)
            return ca.mtimes(J, Xk)

        def split(Xj, k):
            out = split_sample(Xj, events[k], T, lambda tau: ca.DM(L.flow(tau)),
                               lambda X, i: L.restart(X, i, ca.mtimes), ca.mtimes)
            post.append(out[0][:nz])
            return out
        events = bump_events(L.road, T, N)
        specials, X_end = sample_recurrence(N, events, None, advance, jump, split)
        pieces = [p for _, _, ps in specials for p in ps]
        Pre, Post = ca.horzcat(*pre), ca.horzcat(*post)
        G = sum(gram[1:], gram[0]) if gram else None
        ints = {}
        for name in PERF_SIGNALS:
            total = 0.0
            if G is not None:
                total += ca.sum1(ca.sum2(ca.DM(L.weight(name, T)) * G))
            for Z, tau in pieces:
                total += ca.bilin(ca.DM(L.weight(name, same_length(tau, T))), Z[:nz], Z[:nz])
            ints[name] = total
        stride = max(1, int(round(dt / T)))
        S = ca.mtimes(ca.DM(L.perf[:, :nz]), Post[:, ::stride])  # perf reads z only
        return {"integrals": ints, "signals": {name: S[i, :] for i, name in enumerate(PERF_SIGNALS)},
                "command": ca.mtimes(U, Pre), "t_end": N * T, "end": ca.DM.zeros(n) if X_end is None else X_end}

    def _simulate_input_road(self, theta, N, dt):
        """:meth:`simulate` on a road that enters as an input, as the numpy loop's
        ``_simulate_input_road``: X_k+ = J X_k + (Gn Mr) r_k, X_(k+1) = Phi X_k+ + Gamma rho_k,
        the integrals the exact quadratic forms of [z_k+; rho_k]."""
        L = self.loop
        T, n, nz = L.T, L.n, L.nz
        ri = L.road_input(T)
        R = ri.knots(L.road, N)
        J, U, *_ = self.matrices(theta)
        g_r, u_r = self.road_parts(theta)
        G = np.zeros((n, ri.m + 1))
        G[:nz] = ri.Gamma
        r0 = ca.DM(R[:, 0]).T
        forcing = ca.mtimes(ca.mtimes(ca.DM(L.Phi), g_r), r0) + ca.DM(R @ G.T).T
        Pre, X_end = _forced_states(ca.mtimes(ca.DM(L.Phi), J), forcing, N)
        Post = ca.mtimes(J, Pre) + ca.mtimes(g_r, r0)
        V = ca.vertcat(Post[:nz, :], ca.DM(R.T))
        ints = {name: ca.sum1(ca.sum2(V * ca.mtimes(ca.DM(W), V))) for name, W in zip(PERF_SIGNALS, ri.weights)}
        wk = wk_input(L, T)   # the Wk filter beside the loop, driven by the post-sample states
        Q, _ = _forced_states(ca.DM(wk.Aqq), ca.mtimes(ca.DM(wk.Aqz), Post[:nz, :]) + ca.DM(R @ wk.Gq.T).T, N)
        Vw = ca.vertcat(Post[:nz, :], Q, ca.DM(R.T))
        ints["acc_wk"] = ca.sum1(ca.sum2(Vw * ca.mtimes(ca.DM(wk.W), Vw)))
        stride = max(1, int(round(dt / T)))
        S = ca.mtimes(ca.DM(L.perf), Post[:, ::stride]) + ca.DM(np.outer(ri.d, R[::stride, 0]))
        return {"integrals": ints, "signals": {name: S[i, :] for i, name in enumerate(PERF_SIGNALS)},
                "command": ca.mtimes(U, Pre) + ca.mtimes(u_r, r0), "t_end": N * T, "end": X_end}

    def moving(self):
        """Positions in :attr:`ImplementedLoop.loop_index` of the modes the certificate covers:
        all but the idle ones (:func:`~dobtune.analysis.implementation.idle_modes` on the
        structural sparsity of the loop matrix, candidates: a gain-independent diagonal inside the
        unit circle, nonzero). Those fixed poles (the y1 leak of a law that does not use y1)
        cannot be moved and move nothing; the rest's eigenvalues are the loop's others."""
        if self._moving is None:
            L = self.loop
            th = ca.SX.sym("gains", L.design.n_gains)
            idx = L.loop_index
            M = ca.sparsify(ca.mtimes(ca.sparsify(ca.DM(L.Phi)), self.parts(th)[0]))[idx, idx]
            sp, n = M.sparsity(), len(idx)
            nonzero = [[sp.has_nz(i, j) for j in range(n)] for i in range(n)]
            diag = np.abs(np.diag(L.loop_matrix()))
            fixed = [not ca.depends_on(M[j, j], th) and 0 < diag[j] < 1 for j in range(n)]
            idle = set(idle_modes(nonzero, fixed))
            self._moving = [k for k in range(n) if k not in idle]
        return self._moving

    def decay_bound(self, theta):
        """log||M^K||_F / (K T) for K = 2**DOUBLINGS, an upper bound of the largest log|z|/T of
        the loop's poles (road states removed) but its idle ones (:meth:`moving`)."""
        L = self.loop
        J = self.matrices(theta)[0]
        idx = [L.loop_index[k] for k in self.moving()]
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
        P = noise_series(L, ca.mtimes(Phi, J)[idx, idx], ca.mtimes(Phi, Gn)[idx, :], NOISE_DOUBLINGS)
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
        return rms(ca.bilin(P, c.T, c.T))  # finite, with a finite gradient, at an unstable trial point

    def noise_mean_square(self, theta, signal):
        """Stationary mean square of a signal driven by the sensor noise, averaged between samples
        too (Van Loan weight), as :meth:`ImplementedLoop.noise_mean_square`; None without noise."""
        cov = self.noise_covariance(theta)
        if cov is None:
            return None
        if signal == "acc_wk":
            return self._noise_wk_mean_square(theta)
        P, C = cov
        L = self.loop
        c = L.perf_flow[PERF_SIGNALS.index(signal)]
        Cz = C[:L.nz, :]
        W = ca.mtimes(ca.mtimes(Cz.T, ca.DM(L.weight(signal, L.T))), Cz)
        return ca.sum1(ca.sum2(W * P)) / L.T


    def _noise_wk_mean_square(self, theta):
        """The noise-driven stationary mean square of acc_wk (the road an input), as
        :func:`~dobtune.analysis.implementation.wk.wk_noise_mean_square`: the noise loop
        augmented with the Wk states, its covariance by doubling (as :meth:`noise_covariance`)."""
        L = self.loop
        J, _, _, _, Gn = self.matrices(theta)
        Phi, idx = ca.DM(L.Phi), L.loop_index
        nl, nm = len(idx), len(L.msig)
        a, b = L.noise_filters()
        A = ca.blockcat([[ca.mtimes(Phi, J)[idx, idx], ca.mtimes(Phi, Gn)[idx, :]],
                         [ca.DM.zeros(nm, nl), ca.DM(np.diag(a))]])
        B = np.vstack([np.zeros((nl, nm)), np.diag(b)])
        A, B, W = wk_noise_system(L, A, B, ca.horzcat(J[:, idx], Gn), ca.mtimes)
        P = ca.mtimes(B, B.T)
        for _ in range(NOISE_DOUBLINGS):
            P = P + ca.mtimes(ca.mtimes(A, P), A.T)
            A = ca.mtimes(A, A)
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


def _forced_states(M, forcing, count):
    """([X_0, ..., X_(count-1)], X_count) of X_(k+1) = M X_k + forcing[:, k] from X_0 = 0, by
    blocks of BLOCK samples (one mapaccum step per block)."""
    n = M.size1()
    b = min(BLOCK, count)
    nblocks = -(-count // b)
    if nblocks * b > count:
        forcing = ca.horzcat(forcing, ca.DM.zeros(n, nblocks * b - count))
    Xs, Ms, Fs = ca.MX.sym("X", n), ca.MX.sym("M", n, n), ca.MX.sym("F", n, b)
    cols, X = [], Xs
    for j in range(b):
        cols.append(X)
        X = ca.mtimes(Ms, X) + Fs[:, j]
    step = ca.Function("forced_block", [Xs, Ms, Fs], [X, ca.horzcat(*cols)])
    X_last, P = step.mapaccum("forced_blocks", nblocks, [0], [0], {})(ca.DM.zeros(n), M, forcing)
    P = P[:, :count]
    X_end = X_last[:, -1] if nblocks * b == count else ca.mtimes(M, P[:, -1]) + forcing[:, count - 1]
    return P, X_end


def _log_norm_power(M, doublings):
    """log ||M^(2^doublings)||_F by repeated squaring, renormalised at each step."""
    s = ca.norm_fro(M)
    logn, A = ca.log(s), M / s
    for _ in range(doublings):
        A = ca.mtimes(A, A)
        s = ca.norm_fro(A)
        logn, A = 2 * logn + ca.log(s), A / s
    return logn


