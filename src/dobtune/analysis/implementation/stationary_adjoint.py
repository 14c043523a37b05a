"""The stationary metrics of :mod:`.stationary` as one vectorised numpy evaluation with its exact
adjoint: what a tuning through an implementation calls (a CasADi callback of the loop's jump and
noise-input matrices), where the CasADi graph of :func:`~.stationary.stationary_expressions` cost
35x an ideal NLP evaluation (docs/implementation.md, "Cost").

The problem is the same to rounding: the same harmonic nodes and weights (all 768 of
:func:`~dobtune.analysis.frequency.quadrature`), the same closed-form weights and forced responses
(:func:`~.stationary.road_data`), the same noise loop. Only how it is evaluated differs.

* **Road.** Per node i, with M = Phi J (the loop's jump J, its flow Phi over a sample), the
  periodic state before a sample x_i = (e^{j w_i T} I - M)^-1 (Phi j_r + g_i), the flowing state
  after it v_i = (J x_i + j_r)_z, for ``acc_wk`` the Wk states q_i = (e^{j w_i T} I -
  Phi_qq)^-1 (Phi_qf v_i + g_q,i), and u_i = [v_i; q_i; 1]; the variance is
  sum_i Re(u_i^H W_i u_i) w_i / T. All nodes at once (batched inverses of the loop's size).
* **Its adjoint.** d(u^H W u) = 2 Re((W u)^H du). Pulling (W u) back through q and v gives a_i
  on the loop's state, and through the solve (dx = A^-1 Phi (dJ x + dj_r)) the multiplier
  lambda_i = a_i + Phi' A_i^-H J' a_i, so that d var = 2 Re sum_i lambda_i^H (dJ x_i + dj_r): the
  gradient in J is 2 Re sum_i conj(lambda_i) x_i', in j_r 2 Re sum_i conj(lambda_i) (j_r = Gn Mr).
* **Noise.** The covariance of [X; n; q] (loop, noise filters, Wk states: one block-triangular
  system) solves the discrete Lyapunov equation P = A P A' + Q (:func:`dlyap`, on the complex
  Schur form); a signal's mean square is tr(K P), K = C' W C / T.
  Its adjoint: L = A' L A + K, and d tr(K P) = tr(2 L A P dA') + tr(2 W C P dC' / T).

Exact for the problem solved: tests hold the values against the CasADi expressions (1e-10) and
the gradients against central differences.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from dobtune import _casadi
from dobtune import _blas
from dobtune.analysis.implementation.blocks import van_loan
from dobtune.analysis.implementation.stationary import STATIONARY_SIGNALS, rms, road_data


class StationaryKernel:
    """The gain-independent numbers of one loop's stationary metrics on one road, and their
    evaluation with the adjoint (:meth:`evaluate`) from the loop's jump ``Jl`` [nl, nl] and
    noise-input ``Gl`` [nl, nm] matrices (road states removed, :attr:`ImplementedLoop.loop_index`).

    Parameters
    ----------
    loop : ImplementedLoop
        A sampled loop (its gains do not matter: only its car, implementation and sizes).
    road : ISO8608
        The stationary road.
    signals : sequence of str
        Values of :data:`~.stationary.STATIONARY_SIGNALS` ('acc', 'acc_wk', 'travel', ...).
    """

    def __init__(self, loop, road, signals):
        self.signals = list(signals)
        data = road_data(loop, road, self.signals)
        T = loop.T
        nl, nzf, nz = len(loop.loop_index), loop.nxc + 1, data["nz"]
        self.nl, self.nzf, self.nq = nl, nzf, nz - nzf
        self.Phi = np.eye(nl)
        self.Phi[:nzf, :nzf] = data["Phi"][:nzf, :nzf]
        self.Mr = np.asarray(loop.plant_matrices.M[:, loop.nxc + 1], dtype=float)
        om = data["omega"]
        self.e = np.exp(1j * om * T)
        self.gl = np.zeros((om.size, nl), dtype=complex)
        self.gl[:, :nzf] = data["g"][:, :nzf]
        # each node's weight and 1/T folded into its Van Loan weight
        self.W = np.stack([data["W"][k] for k in self.signals]) * (data["weight"] / T)[None, :, None, None]
        if self.nq:
            Pqq = data["Phi"][nzf:, nzf:]
            self.Pqf = data["Phi"][nzf:, :nzf]
            self.Rq = np.linalg.inv(self.e[:, None, None] * np.eye(self.nq)[None] - Pqq[None])
            self.gq = data["g"][:, nzf:]
        self.noise = None
        if loop.impl.sensors.noise:
            a, b = loop.noise_filters()
            nm = a.size
            N = nl + nm + self.nq
            Q = np.zeros((N, N))
            Q[nl:nl + nm, nl:nl + nm] = np.diag(b ** 2)
            # van_loan over the flow of [z; q]: the mean square between samples of each signal
            Wn = np.stack([van_loan(data["F0"], np.outer(c, c), T) / T
                           for c in (data["C0"][data["names"].index(k)] for k in self.signals)])
            self.noise = {"a": a, "Q": Q, "W": Wn, "Pqq": data["Phi"][nzf:, nzf:] if self.nq else None}
        self._memo = None

    def evaluate(self, Jl, Gl, gradient=False):
        """The mean squares [signals] (road variance + noise), and with ``gradient`` their
        derivatives in Jl [signals, nl, nl] and Gl [signals, nl, nm]: (ms, dJ, dG)."""
        Jl, Gl = np.asarray(Jl, dtype=float), np.asarray(Gl, dtype=float)
        key = Jl.tobytes() + Gl.tobytes()
        if self._memo is None or self._memo[0] != key:
            self._memo = (key, self._road(Jl, Gl), self._noise(Jl, Gl))
        road, noise = self._memo[1], self._memo[2]
        ms = road["ms"] + (noise["ms"] if noise else 0.0)
        if not gradient:
            return ms
        dJ, dG = self._road_adjoint(Jl, road)
        if noise:
            nJ, nG = self._noise_adjoint(Jl, Gl, noise)
            dJ, dG = dJ + nJ, dG + nG
        return ms, dJ, dG

    def _road(self, Jl, Gl):
        """The nodes' periodic states and the road variances."""
        nzf = self.nzf
        M = self.Phi @ Jl
        jr = Gl @ self.Mr
        # one complex Schur form serves every node: M = D B D^-1 (D diagonal, :func:`balancing`:
        # the states span units, ||M|| ~ 1e6, and the rounding is relative to the norm), B = Z S
        # Z^H (Z unitary, S upper triangular), so (e I - M)^-1 = D Z (e I - S)^-1 Z^H D^-1: a
        # triangular solve vectorised over the nodes (backward stable, defective eigenvalues
        # included). Balancing measured: a variance's rounding noise 2e-9 -> 2e-12 of its value
        d = balancing(M)
        S, Z = sla.schur((M * (1 / d)[:, None] * d[None, :]).astype(complex), output="complex")
        b = (self.Phi @ jr)[None, :] + self.gl

        def solve(r):
            return (_upper_solve(self.e, S, (r / d) @ np.conj(Z)) @ Z.T) * d
        x = solve(b)
        # one step of iterative refinement: the travel's variance (absolute states that follow
        # the road, their small difference read) had a rounding noise of 3e-10 of its value,
        # 1e-14 after it; central differences of the tuning need the values smooth
        x = x + solve(b - (self.e[:, None] * x - x @ M.T))
        v = (x @ Jl.T + jr)[:, :nzf]
        parts = [v]
        if self.nq:
            parts.append(_matvec(self.Rq, v @ self.Pqf.T + self.gq))
        u = np.concatenate(parts + [np.ones((v.shape[0], 1))], axis=1)
        Wu = _matvec(self.W, u[None])
        ms = np.real(np.sum(np.conj(u)[None] * Wu, axis=(1, 2)))
        return {"ms": ms, "S": S, "Z": Z, "d": d, "M": M, "x": x, "Wu": Wu}

    def _road_adjoint(self, Jl, road):
        nzf, nl = self.nzf, self.nl
        Wu = road["Wu"]                                       # [signals, nodes, nz + 1]
        a = Wu[:, :, :nzf]
        if self.nq:
            # Rq^H y for each node: conj(Rq) transposed
            aq = _matvec(np.conj(np.swapaxes(self.Rq, 1, 2)), Wu[:, :, nzf:nzf + self.nq])
            a = a + aq @ self.Pqf
        abar = np.zeros(a.shape[:2] + (nl,), dtype=complex)
        abar[:, :, :nzf] = a
        S, Z, M = road["S"], road["Z"], road["M"]
        # A^-H y = D^-1 Z (e I - S)^-H Z^H D y (row vectors: (y d) @ conj(Z), then @ Z.T / d)
        d = road["d"]

        def solve(r):
            return (_upper_solve_adjoint(self.e, S, (r * d) @ np.conj(Z)) @ Z.T) / d
        c = abar @ Jl
        y = solve(c)
        y = y + solve(c - (np.conj(self.e)[:, None] * y - y @ M))   # refined, as the values
        lam = abar + y @ self.Phi
        dJ = 2 * np.real(np.swapaxes(np.conj(lam), 1, 2) @ road["x"])
        djr = 2 * np.real(np.sum(np.conj(lam), axis=1))        # [signals, nl]
        return dJ, djr[:, :, None] * self.Mr[None, None, :]

    def _blocks(self, Jl, Gl):
        """(A, C) of the noise loop [X; n; q]: its update and the map to [z after the jump; q]."""
        nl, nzf, nq = self.nl, self.nzf, self.nq
        a = self.noise["a"]
        nm = a.size
        N = nl + nm + nq
        A = np.zeros((N, N))
        A[:nl, :nl], A[:nl, nl:nl + nm] = self.Phi @ Jl, self.Phi @ Gl
        A[nl:nl + nm, nl:nl + nm] = np.diag(a)
        C = np.zeros((nzf + nq, N))
        C[:nzf, :nl], C[:nzf, nl:nl + nm] = Jl[:nzf], Gl[:nzf]
        if nq:
            A[nl + nm:, :nl + nm] = self.Pqf @ C[:nzf, :nl + nm]
            A[nl + nm:, nl + nm:] = self.noise["Pqq"]
            C[nzf:, nl + nm:] = np.eye(nq)
        return A, C

    def _noise(self, Jl, Gl):
        if self.noise is None:
            return None
        A, C = self._blocks(Jl, Gl)
        P = dlyap(A, self.noise["Q"][None])[0]
        # tr(K P) with K = C' W C as tr(W C P C'): the small [z; q] covariance, without forming
        # K (the adjoint forms it)
        return {"ms": np.einsum("sij,ij->s", self.noise["W"], C @ P @ C.T), "A": A, "C": C, "P": P}

    def _noise_adjoint(self, Jl, Gl, noise):
        nl, nzf, nq = self.nl, self.nzf, self.nq
        nm = self.noise["a"].size
        A, C, P = noise["A"], noise["C"], noise["P"]
        # K = C' W C and W C P as products (three-operand einsums loop over every index: 0.77 of
        # the adjoint's 1.9 ms a car, against 0.01 ms)
        W = self.noise["W"]
        gA = 2 * dlyap(A.T, C.T @ W @ C) @ A @ P
        gC = 2 * (W @ (C @ P))
        dJ = np.einsum("ji,sjk->sik", self.Phi, gA[:, :nl, :nl])
        dG = np.einsum("ji,sjk->sik", self.Phi, gA[:, :nl, nl:nl + nm])
        top = gC[:, :nzf, :nl + nm]
        if nq:
            top = top + np.einsum("ji,sjk->sik", self.Pqf, gA[:, nl + nm:, :nl + nm])
        dJ[:, :nzf, :] += top[:, :, :nl]
        dG[:, :nzf, :] += top[:, :, nl:]
        return dJ, dG


def dlyap(A, Q):
    """P[s] with P[s] = A P[s] A' + Q[s] for each Q[s] (A real [n, n], Q [s, n, n]).

    Scaled first by the diagonal D of :func:`balancing` (A = D B D^-1): the
    loop's states span units (||A|| ~ 1e6) and the Schur form's rounding is relative to
    ||A||. P = D P_B D with P_B = B P_B B' + D^-1 Q D^-1. On the complex Schur form B = U T U^H,
    X = U^H P_B U solves X = T X T^H + U^H Q_B U, column by column from the last:
    (I - conj(T_jj) T) X[:, j] = (U^H Q_B U)[:, j] + T sum_(l>j) X[:, l] conj(T_jl), a
    triangular solve each (Barraud's method, backward stable as Bartels-Stewart), then one
    step of iterative refinement. scipy's
    default for n >= 10 (the bilinear map to a continuous equation) loses about 1e-5 on the
    loop's poles near 1 (spectral radius 0.9995, tests/analysis/test_implementation_stationary.py);
    its Kronecker form costs an LU of n^2 unknowns.
    """
    d = balancing(A)
    B = A * (1 / d)[:, None] * d[None, :]
    Q = Q * (1 / d)[:, None] * (1 / d)[None, :]
    T, U = sla.schur(B.astype(complex), output="complex")
    n = T.shape[0]
    trtrs, = sla.get_lapack_funcs(("trtrs",), (T,))
    # LAPACK's triangular solve called directly, as scipy's solve_triangular calls it for these
    # C-ordered matrices (the transpose, lower, trans=1): the same numbers without its checks,
    # which cost 2/3 of the time here; the n matrices I - conj(T_jj) T are formed once for both
    # solves (the refinement's too)
    mats = [np.asfortranarray(m.T) for m in np.eye(n)[None] - np.conj(np.diag(T))[:, None, None] * T[None]]
    cT, TT, Uh = np.conj(T), T.T, np.conj(U.T)

    def solve(R):
        X = np.zeros(R.shape, dtype=complex)
        Rt = Uh @ R @ U
        for j in range(n - 1, -1, -1):
            rhs = Rt[:, :, j] + (X[:, :, j + 1:] @ cT[j, j + 1:]) @ TT
            x, info = trtrs(mats[j], rhs.T, lower=1, trans=1)
            if info:
                raise np.linalg.LinAlgError(f"singular Stein equation at column {j}")
            X[:, :, j] = x.T
        return np.real(U @ X @ Uh)
    P = solve(Q)
    # one step of iterative refinement on the residual: the relative rounding noise of a
    # signal's mean square (a small combination of large covariances) 6e-10 -> 4e-12, measured
    # on the noise of acc_wk through `typical`; central differences of the tuning need it smooth
    P = P + solve(B @ P @ B.T + Q - P)
    return P * d[:, None] * d[None, :]


def balancing(A):
    """The diagonal d (powers of 2) with D^-1 A D balanced (LAPACK's gebal, no permutation)."""
    _, (d, _) = sla.matrix_balance(A, permute=False, separate=True)
    return d


def _matvec(A, x):
    """A[..., i, j] x[..., j] over the leading (broadcast) axes."""
    return (A @ x[..., None])[..., 0]


def _upper_solve(e, S, B):
    """X with (e_n I - S) X[..., n, :] = B[..., n, :] for every node n: S upper triangular
    [k, k], e [nodes], B [..., nodes, k] (back substitution, each row over all nodes at once)."""
    X = np.zeros(np.broadcast_shapes(B.shape, (e.size, S.shape[0])), dtype=complex)
    for i in range(S.shape[0] - 1, -1, -1):
        X[..., i] = (B[..., i] + X[..., i + 1:] @ S[i, i + 1:]) / (e - S[i, i])
    return X


def _upper_solve_adjoint(e, S, B):
    """X with (e_n I - S)^H X[..., n, :] = B[..., n, :] (forward substitution)."""
    X = np.zeros(np.broadcast_shapes(B.shape, (e.size, S.shape[0])), dtype=complex)
    Sc, ec = np.conj(S), np.conj(e)
    for i in range(S.shape[0]):
        X[..., i] = (B[..., i] + X[..., :i] @ Sc[:i, i]) / (ec - Sc[i, i])
    return X


def stationary_call(loop, road, metrics, J, Gn, keep):
    """{metric: RMS} of :data:`~.stationary.STATIONARY_SIGNALS` metrics on the stationary ``road``,
    as :func:`~.stationary.stationary_expressions` gives them, through one CasADi callback
    (:class:`dobtune._casadi.NumpyFunction`) of a :class:`StationaryKernel` taking the loop's jump
    J and noise-input Gn (CasADi expressions of the gains, full size: the road states are removed
    here), its Jacobian the kernel's adjoint. The kernel runs on one BLAS thread
    (:func:`dobtune._blas.single_threaded`). The callback is appended to ``keep`` (a list the
    caller holds: CasADi does not own it)."""
    signals = list(dict.fromkeys(STATIONARY_SIGNALS[m] for m in metrics))
    idx = loop.loop_index
    kernel = StationaryKernel(loop, road, signals)

    def value(Jl, Gl):
        with _blas.single_threaded():
            return kernel.evaluate(Jl, Gl)

    def jacobian(Jl, Gl):
        with _blas.single_threaded():
            return kernel.evaluate(Jl, Gl, gradient=True)[1:]
    nl, nm = len(idx), Gn.shape[1]
    cb = _casadi.NumpyFunction("stationary", [(nl, nl), (nl, nm)], len(signals), value, jacobian)
    keep.append(cb)
    ms = cb(J[idx, idx], Gn[idx, :])
    return {m: rms(ms[signals.index(STATIONARY_SIGNALS[m])]) for m in metrics}
