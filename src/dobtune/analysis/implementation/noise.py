"""The implemented loop driven by its sensor noise alone (road flat): the noise filters, the
loop augmented with them, its covariance (stationary or from rest) and the mean squares of the
signals it drives, averaged between samples too."""
from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla

from dobtune.analysis.implementation.blocks import PERF_SIGNALS

#: largest noise-loop order whose stationary covariance is solved in Kronecker form (nn^2 unknowns)
KRONECKER_MAX = 60


class LoopNoise:
    """Noise analysis of an :class:`~dobtune.analysis.implementation.ImplementedLoop` (a mixin)."""

    def noise_filters(self):
        """(a, b) per measured signal: the noise used at a sample is n+ = a n + b e, e white of unit
        variance (a = 0, b = RMS for white noise), so its stationary RMS is the signal's."""
        nm = len(self.msig)
        a, b = np.zeros(nm), np.zeros(nm)
        for name, r, band in self.impl.sensors.noise:
            i = self.msig.index(name)
            if band is not None and band < 0.5 / self.T:
                a[i] = math.exp(-2 * math.pi * band * self.T)
                b[i] = r * math.sqrt(1 - a[i] ** 2)
            else:
                b[i] = r
        return a, b

    def noise_system(self):
        """The linear loop driven by the sensor noise alone (road flat), as matrices: the state
        xi = [X (road states removed); n] (n: the noise used at the next sample) with
        xi+ = A xi + B e, e white of unit variance, and the jumped state J X + Jn n = Cxi xi:
        (A, B, Cxi); None without noise or with a continuous controller."""
        if not (self.sampled and self.impl.sensors.noise):
            return None
        nm, idx = len(self.msig), self.loop_index
        Jn = self.Sm + np.outer(self.Su, self.Um)
        a, b = self.noise_filters()
        n = len(idx)
        A = np.block([[self.M_cl[np.ix_(idx, idx)], (self.Phi @ Jn)[idx]], [np.zeros((nm, n)), np.diag(a)]])
        B = np.vstack([np.zeros((n, nm)), np.diag(b)])
        return A, B, np.hstack([self.J[:, idx], Jn])

    def noise_covariance(self, samples=None):
        """Covariance of xi (:meth:`noise_system`): stationary (``samples`` None: the discrete
        Lyapunov equation P = A P A' + B B', solved as one dense linear system in Kronecker form,
        exact where scipy's solver is ill-conditioned for stiff designs), or the list of the
        first ``samples`` covariances of the run from rest (P_0: loop state zero, noise at its
        stationary variance, as :meth:`simulate` draws it). None without noise or when the loop
        is unstable (stationary)."""
        sys = self.noise_system()
        if sys is None:
            return None
        A, B, _ = sys
        Q = B @ B.T
        nn, nl = A.shape[0], len(self.loop_index)
        if samples is not None:
            a, b = self.noise_filters()
            P = np.zeros((nn, nn))
            P[nl:, nl:] = np.diag(b ** 2 / (1 - a ** 2))
            out = []
            for _ in range(samples):
                out.append(P)
                P = A @ P @ A.T + Q
            return out
        if not self.stable():
            return None
        if nn > KRONECKER_MAX:  # the dense system has nn^2 unknowns: scipy's solver beyond this
            return sla.solve_discrete_lyapunov(A, Q)
        return np.linalg.solve(np.eye(nn * nn) - np.kron(A, A), Q.reshape(-1)).reshape(nn, nn)

    def noise_mean_square(self, signal, samples=None):
        """Mean square of a :data:`PERF_SIGNALS` signal driven by the sensor noise alone, averaged
        over continuous time (between samples too: the Van Loan weight of the flow, as the bump's
        integrals): stationary (``samples`` None), or the expectation over the first ``samples``
        samples of a run from rest (:meth:`noise_covariance`). For a linear loop the expected
        integral of the squared signal over a noisy run is the noise-free run's plus this times
        the horizon (the cross term has zero mean). None as :meth:`noise_covariance`."""
        P = self.noise_covariance(samples)
        if P is None:
            return None
        _, _, C = self.noise_system()
        Cz = C[:self.nz]
        W = Cz.T @ self.weight(signal, self.T) @ Cz
        if samples is None:
            return float(np.sum(W * P)) / self.T
        return float(sum(np.sum(W * Pk) for Pk in P)) / (samples * self.T)

    def noise_force_rms(self):
        """Steady-state RMS of the applied force driven by the sensor noise alone (road flat),
        just after each sample, from the stationary covariance (:meth:`noise_covariance`); None
        without noise or when the loop is unstable."""
        P = self.noise_covariance()
        if P is None:
            return None
        _, _, C = self.noise_system()
        # force just after the sample: perf row 'force' of the jumped state; the stationary n
        # has variance b^2/(1-a^2) = r^2, as the simulated one
        c = self.perf[PERF_SIGNALS.index("force")] @ C
        return float(math.sqrt(max(c @ P @ c, 0.0)))
