"""The ISO 2631-1 Wk-weighted body acceleration of the implemented loop on a road that enters as
an input (:mod:`.roadinput`), in the time domain: its exact integral, and its noise-driven
stationary mean square.

The Wk filter q' = Aq q + Bq acc reads the body acceleration acc = c z + d r and feeds nothing
back, so it is carried beside the loop, not in it: over a sample, [z; q] flows with
[[F, 0], [Bq c, Aq]] and the road column [E; Bq d], and the same chained exponentials and Van
Loan weights as every signal (:class:`.roadinput.RoadInput`) give

    q_(k+1) = Aqz z_k+ + Aqq q_k + Gq rho_k,   int_sample acc_wk^2 = w' W w,  w = [z_k+; q_k; rho_k],

a linear filter of the loop's post-sample states. The noise-driven mean square is the discrete
Lyapunov equation of the noise loop (:meth:`.noise.LoopNoise.noise_system`) augmented with q.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from dobtune.analysis.implementation.blocks import PERF_SIGNALS
from dobtune.analysis.implementation.noise import KRONECKER_MAX
from dobtune.analysis.implementation.roadinput import RoadInput
from dobtune.model.comfort import wk_filter


class WkInput:
    """The Wk filter beside a loop over one sample T (``m`` knot intervals), from the loop's flow
    F, road column E and body-acceleration row (c, d).

    Attributes
    ----------
    Aqz, Aqq, Gq : ndarray
        q_(k+1) = Aqz z_k+ + Aqq q_k + Gq rho_k.
    W : ndarray (nz + nq + m + 1, ...)
        int over the sample of acc_wk^2 = w' W w, w = [z_k+; q_k; rho_k].
    nq : int
    """

    def __init__(self, F, E, c, d, T, m):
        Aq, Bq, Cq, Dq = (np.asarray(a, dtype=float) for a in wk_filter())
        nz, nq = F.shape[0], Aq.shape[0]
        Fw = np.block([[F, np.zeros((nz, nq))], [np.outer(Bq[:, 0], c), Aq]])
        Ew = np.concatenate([E, Bq[:, 0] * d])
        cw = np.concatenate([Dq[0, 0] * c, Cq[0]])
        ri = RoadInput(Fw, Ew, cw[None, :], [Dq[0, 0] * d], T, m)
        self.nz, self.nq = nz, nq
        self.Aqz, self.Aqq, self.Gq = ri.Phi[nz:, :nz], ri.Phi[nz:, nz:], ri.Gamma[nz:]
        self.W = ri.weights[0]


def wk_input(loop, T):
    """The :class:`WkInput` of ``loop`` over steps of T s, memoised on the loop. On a bump (its
    road in the flow's exosystem) only the noise analysis uses it: the knots there carry no road."""
    memo = loop.__dict__.setdefault("_wk_inputs", {})
    key = round(T, 15)
    if key not in memo:
        ri = loop.road_input(T)
        E, d, _ = loop.road_columns
        ia = PERF_SIGNALS.index("acc")
        memo[key] = WkInput(loop.F, E, loop.perf_flow[ia], d[ia], T, 1 if ri is None else ri.m)
    return memo[key]


def wk_integral(loop, T, Z, R):
    """The exact integral of acc_wk^2 over the samples: Z [N, nz] the flowing states just after
    each sample, R [N, m + 1] the knots."""
    wk = wk_input(loop, T)
    Q = np.zeros((Z.shape[0], wk.nq))
    U = Z @ wk.Aqz.T + R @ wk.Gq.T
    q = np.zeros(wk.nq)
    for k in range(Z.shape[0]):
        Q[k] = q
        q = wk.Aqq @ q + U[k]
    V = np.hstack([Z, Q, R])
    return float(np.sum(wk.W * (V.T @ V)))


def wk_noise_system(loop, A, B, C, mtimes=np.matmul):
    """The noise loop (xi+ = A xi + B e, jumped state C xi, :meth:`LoopNoise.noise_system`)
    augmented with the Wk states: (A_aug, B_aug, the weight of acc_wk^2 over a sample on
    [xi; q]). Numbers or CasADi expressions (``mtimes``) for A and C."""
    wk = wk_input(loop, loop.T)
    nz, nq = wk.nz, wk.nq
    Cz = C[:nz, :]
    nx = B.shape[0]
    if mtimes is np.matmul:
        A_aug = np.block([[A, np.zeros((nx, nq))], [wk.Aqz @ Cz, wk.Aqq]])
        B_aug = np.vstack([B, np.zeros((nq, B.shape[1]))])
        S = np.block([[Cz, np.zeros((nz, nq))], [np.zeros((nq, nx)), np.eye(nq)]])
        return A_aug, B_aug, S.T @ wk.W[:nz + nq, :nz + nq] @ S
    import casadi as ca
    A_aug = ca.blockcat([[A, ca.DM.zeros(nx, nq)], [mtimes(ca.DM(wk.Aqz), Cz), ca.DM(wk.Aqq)]])
    B_aug = ca.vertcat(ca.DM(B), ca.DM.zeros(nq, B.shape[1]))
    S = ca.blockcat([[Cz, ca.DM.zeros(nz, nq)], [ca.DM.zeros(nq, nx), ca.DM.eye(nq)]])
    return A_aug, B_aug, mtimes(mtimes(S.T, ca.DM(wk.W[:nz + nq, :nz + nq])), S)


def wk_noise_mean_square(loop):
    """The stationary mean square of acc_wk driven by the sensor noise alone (averaged between
    samples too), numpy; None without noise or when the loop is unstable."""
    sys = loop.noise_system()
    if sys is None or not loop.stable():
        return None
    A, B, W = wk_noise_system(loop, *sys)
    nn = A.shape[0]
    if nn > KRONECKER_MAX:
        P = sla.solve_discrete_lyapunov(A, B @ B.T)
    else:  # exact where scipy's solver is ill-conditioned for stiff designs (as noise_covariance)
        P = np.linalg.solve(np.eye(nn * nn) - np.kron(A, A), (B @ B.T).reshape(-1)).reshape(nn, nn)
    return float(np.sum(W * P)) / loop.T
