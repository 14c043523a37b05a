"""Any road through the implemented loop: its first-order hold on knots, exact between them.

The bump is the output of an exosystem (:mod:`.loop`); every other road (ISO 8608 samples, CSV
tables, steps, sweeps) enters the loop as an input. It is sampled on knots ``m`` per sample
period (t_k + j T/m, j = 0..m) and held linearly between them (a first-order hold of r: the road
is piecewise linear through its own values at the knots). For that piecewise-linear road the
loop is solved exactly: on each knot interval of length h the flowing state z and the road's
height and slope [z; r; s] obey the linear ODE

    z' = F z + E r,  r' = s,  s' = 0,

whose matrix exponential chains the m intervals of a sample into

    z(t_k + T) = Phi z_k+ + Gamma rho_k,       rho_k = (r(t_k), r(t_k + h), ..., r(t_k + T)),

and the integral of each signal's square over the sample (signal = C z + d r) into one exact
quadratic form v' W v of v = [z_k+; rho_k] (Van Loan weights of each interval, chained). F,
E, C, d, Gamma and W depend on the car and the implementation, never on the gains, so they are
computed once per loop; the gains only enter the sample update, as for the bump.

The knots are at most :data:`KNOT_FRACTION` of the road's shortest feature apart
(``Road.shortest_feature``: a quarter period of the fastest sinusoid of an ISO road, the knot
spacing of a table, a quarter of a step's rise), and at most :data:`KNOTS_MAX` per sample.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla

from dobtune.analysis.implementation.blocks import van_loan

#: knots are at most this fraction of the road's shortest feature apart (1/32 of the fastest
#: period of an ISO road: the hold's error on that component is about (2 pi/32)^2/8 = 0.5% of it)
KNOT_FRACTION = 1.0 / 8.0
#: at most this many knot intervals per sample
KNOTS_MAX = 32


def knots_per_sample(road, T):
    """The number m of knot intervals per sample period T for ``road`` (at least 1)."""
    feature = road.shortest_feature
    if not math.isfinite(feature):
        return 1
    return int(min(KNOTS_MAX, max(1, math.ceil(T / (KNOT_FRACTION * feature) - 1e-9))))


class RoadInput:
    """The exact first-order-hold road input of a loop over one sample (or output step) T.

    Parameters
    ----------
    F : ndarray (nz, nz)
        The flow between samples (gain-free).
    E : ndarray (nz,)
        The road's column of the flow.
    C : ndarray (p, nz), d : ndarray (p,)
        The performance signals C z + d r.
    T : float
        The sample period, s.
    m : int
        Knot intervals per sample.

    Attributes
    ----------
    Phi : ndarray (nz, nz)
        The flow over T.
    Gamma : ndarray (nz, m + 1)
        The state at T driven by the knot heights rho from z = 0.
    weights : list of ndarray (nz + m + 1, nz + m + 1)
        Per signal, W with int_0^T (C z + d r)^2 dt = v' W v, v = [z(0); rho].
    """

    def __init__(self, F, E, C, d, T, m):
        nz = F.shape[0]
        self.nz, self.m, self.T, self.d = nz, m, T, np.asarray(d, dtype=float)
        h = T / m
        Fa = np.zeros((nz + 2, nz + 2))
        Fa[:nz, :nz], Fa[:nz, nz] = F, E
        Fa[nz, nz + 1] = 1.0
        Ea = sla.expm(Fa * h)[:nz]
        Ca = np.hstack([C, np.asarray(d, dtype=float)[:, None], np.zeros((C.shape[0], 1))])
        Wa = [van_loan(Fa, np.outer(c, c), h) for c in Ca]
        nv = nz + m + 1
        Z = np.eye(nz, nv)                    # z at the current knot, as rows over v
        self.weights = [np.zeros((nv, nv)) for _ in Ca]
        for j in range(m):
            L = np.zeros((nz + 2, nv))        # [z; r; s] at knot j over v
            L[:nz] = Z
            L[nz, nz + j] = 1.0
            L[nz + 1, nz + j], L[nz + 1, nz + j + 1] = -1.0 / h, 1.0 / h
            for W, Wj in zip(self.weights, Wa):
                W += L.T @ Wj @ L
            Z = Ea @ L
        self.Phi, self.Gamma = Z[:, :nz], Z[:, nz:]

    def knots(self, road, N):
        """The knot heights [N, m + 1] of ``road`` on samples 0..N-1 (row k: t_k + j T/m)."""
        t = (np.arange(N)[:, None] + np.arange(self.m + 1)[None, :] / self.m) * self.T
        return np.asarray(road(t.ravel()), dtype=float).reshape(N, self.m + 1)

    def integrals(self, Z, R):
        """Exact integrals over the samples of each signal's square: Z [N, nz] the flowing states
        just after each sample, R [N, m + 1] the knots. A list in the order of the signals."""
        V = np.hstack([Z, R])
        G = V.T @ V
        return [float(np.sum(W * G)) for W in self.weights]
