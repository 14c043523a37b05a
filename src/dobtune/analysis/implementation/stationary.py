"""Exact stationary metrics of the sampled loop on a stationary random road (its PSD), with the
sensor noise, as CasADi expressions of the gains (so a tuning differentiates them exactly).

The road is the one of :mod:`dobtune.analysis.frequency`: one-sided temporal PSD Gd(f/v)/v over
the road's band [n_min v, n_max v] (a brick wall), integrated by the same composite
Gauss-Legendre nodes f_i and weights w_i (:func:`~dobtune.analysis.frequency.quadrature`). The
band is not a rational spectrum, so no finite shaping filter reproduces it; instead each node is
solved exactly as a harmonic road. A sampled LTI loop driven by r = e^{j w t} settles to
y(t) = e^{j w t} p(t) with p periodic in T (the loop is periodically time varying), and a
stationary road is a sum of uncorrelated harmonics, so the time-averaged mean square of a signal
is

    E y^2 = sum_i w_i (1/T) int_0^T |p_{w_i}(tau)|^2 dtau,

which tends to the ideal loop's sum_i w_i |H(j w_i)|^2 as T -> 0 (the same nodes, so the two
agree in the fast-rate limit). Per node, the flowing part z of the loop (car, actuator, held
command and, for ``acc_wk``, the Wk filter's 8 states driven by the body acceleration) is
augmented with the road's phasor c' = j w c, and its exact flow over a sample is the complex
matrix exponential G = expm(Fa T) = [[Phi, g], [0, e^{j w T}]]. With X the loop state (road
states removed) just before a sample, the jump X+ = J X + j_r r (j_r = Gn Mr: the road enters
the controller through its measurements, as the noise does) and the flow give the periodic
solution X_k = Xb e^{j w k T}:

    (e^{j w T} I - Phi J) Xb = Phi j_r + g,

and, with v = [J Xb + j_r restricted to z; 1] at the sample, the signal's integral over the sample
is v^H W v, W = int_0^T expm(Fa' s)^H c' c expm(Fa s) ds (Van Loan, exact between samples).

The sensor noise is independent of the road: its stationary mean square (the discrete Lyapunov
equation of the loop with the noise filters, :mod:`.noise`, here with the Wk states when
``acc_wk`` is asked) adds. Every metric is an RMS: sqrt(road variance + noise mean square).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import scipy.linalg as sla

from dobtune.analysis.implementation.blocks import PERF_SIGNALS, van_loan
from dobtune.model.comfort import wk_filter

#: stationary metrics of the sampled loop (the core's names) and the signal each is the RMS of
STATIONARY_SIGNALS = {"acc_rms": "acc", "acc_wk_rms": "acc_wk", "susp_travel_rms": "travel",
                      "tire_load_rms": "tire_load", "force_rms": "force"}
#: the least mean square :func:`rms` takes the root of (m^2 or N^2: far below any variance here)
MS_FLOOR = 1e-300
#: terms of the stationary noise covariance's series, 2**NOISE_DOUBLINGS (as tune.sampled_loop's)
NOISE_DOUBLINGS = 20


def _flowing(loop, wk):
    """(F0, E0, C0, Cr, nzf): the flowing part z = [xc; h; q] (q: the Wk states when ``wk``) with
    z' = F0 z + E0 r, and the signal rows y = C0 z + Cr r of :data:`PERF_SIGNALS` (+ acc_wk)."""
    nxc = loop.nxc
    P, Y = loop.plant_matrices.P, loop.plant_matrices.Y
    nzf = nxc + 1
    Ff = np.zeros((nzf, nzf))
    Ff[:nxc, :nxc], Ff[:nxc, nxc] = P[:, :nxc], P[:, nxc]
    Ef = np.zeros(nzf)
    Ef[:nxc] = P[:, nxc + 1]
    Cf, Crf = Y[:, :nxc + 1], Y[:, nxc + 1]
    if not wk:
        return Ff, Ef, Cf, Crf, nzf
    Aq, Bq, Cq, Dq = wk_filter()
    nq = Aq.shape[0]
    ia = PERF_SIGNALS.index("acc")
    F0 = np.block([[Ff, np.zeros((nzf, nq))], [Bq @ Cf[ia:ia + 1], Aq]])
    E0 = np.concatenate([Ef, Bq[:, 0] * Crf[ia]])
    C0 = np.vstack([np.hstack([Cf, np.zeros((len(PERF_SIGNALS), nq))]),
                    np.hstack([Dq[0, 0] * Cf[ia:ia + 1], Cq])])
    Cr = np.append(Crf, Dq[0, 0] * Crf[ia])
    return F0, E0, C0, Cr, nzf + nq


def _exp_integral(mu, tau):
    """int_0^tau e^(mu s) ds, elementwise for complex mu (tau where mu is 0)."""
    x = mu * tau
    small = np.abs(x) < 1e-8
    safe = np.where(small, 1.0, x)
    return tau * np.where(small, 1.0 + x / 2, np.expm1(safe) / safe)


def harmonic_weights(F0, E0, rows, omega, tau):
    """Modal closed forms of the flow z' = F0 z + E0 e^(j w t) over tau s, per frequency w:
    (g [nodes, nz], {row index: W [nodes, nz+1, nz+1]}), g the forced response at tau from z = 0
    and W the Van Loan weight of the signal c z + cr e^(j w t) (``rows``: {index: (c, cr)}) in
    [z; 1]. F0 is diagonalised once (V diag(lambda) V^-1) so the nodes are closed forms: the
    signal is sum_k alpha_k e^(lambda_k s) + beta e^(j w s), and int |.|^2 is the Gram matrix
    of those exponentials, int e^((conj(mu_k) + mu_l) s) ds."""
    lam, V = np.linalg.eig(F0)
    Vi = np.linalg.inv(V)
    n, nodes = lam.size, omega.size
    jw = 1j * omega[:, None]
    d = (Vi @ E0)[None, :] / (jw - lam[None, :])              # [nodes, n]
    eT = np.exp(lam * tau)
    g = ((np.exp(jw * tau) - eT[None, :]) * d) @ V.T          # [nodes, nz]
    mu = np.concatenate([np.broadcast_to(lam, (nodes, n)), jw], axis=1)   # [nodes, n+1]
    Gram = _exp_integral(np.conj(mu)[:, :, None] + mu[:, None, :], tau)
    Ws = {}
    for i, (c, cr) in rows.items():
        cv = c @ V
        K = np.zeros((nodes, n + 1, n + 1), dtype=complex)
        K[:, :n, :n] = (cv[:, None] * Vi)[None]
        K[:, :n, n] = -cv[None, :] * d
        K[:, n, n] = cr + np.sum(cv[None, :] * d, axis=1)
        Ws[i] = np.conj(np.transpose(K, (0, 2, 1))) @ Gram @ K
    return g, Ws


def road_data(loop, road, signals):
    """The gain-independent numbers of the harmonic nodes: {'omega', 'weight' (m^2), 'Phi'
    [nz, nz] (the flow of z over a sample, real), 'g' [nodes, nz] complex, 'W' {signal: [nodes,
    nz+1, nz+1] complex}, 'nz', 'wk'}, for ``signals`` (names of :data:`STATIONARY_SIGNALS`
    values)."""
    from dobtune.analysis.frequency import quadrature

    wk = "acc_wk" in signals
    F0, E0, C0, Cr, nz = _flowing(loop, wk)
    f, w = quadrature(road)
    om = 2 * np.pi * f
    names = list(PERF_SIGNALS) + (["acc_wk"] if wk else [])
    rows = {names.index(k): (C0[names.index(k)], Cr[names.index(k)]) for k in signals}
    g, W = harmonic_weights(F0, E0, rows, om, loop.T)
    Ws = {k: W[names.index(k)] for k in signals}
    return {"omega": om, "weight": w, "Phi": sla.expm(F0 * loop.T), "g": g, "W": Ws, "nz": nz,
            "wk": wk, "F0": F0, "C0": C0, "names": names}


def _extended(loop, J, Gn, data):
    """(Je, jr, Gne, sel): the jump on the loop state extended with the Wk states (identity),
    the road's column, the noise's, and the positions of z in the extended state."""
    idx = loop.loop_index
    nl, nzf = len(idx), loop.nxc + 1
    nq = data["nz"] - nzf
    Mr = loop.plant_matrices.M[:, loop.nxc + 1]
    Jl, Gl = J[idx, idx], Gn[idx, :]
    jr = ca.mtimes(Gl, ca.DM(Mr))
    if nq:
        Jl = ca.blockcat([[Jl, ca.DM.zeros(nl, nq)], [ca.DM.zeros(nq, nl), ca.DM.eye(nq)]])
        jr = ca.vertcat(jr, ca.DM.zeros(nq))
        Gl = ca.vertcat(Gl, ca.DM.zeros(nq, Gn.shape[1]))
    sel = list(range(nzf)) + list(range(nl, nl + nq))
    return Jl, jr, Gl, sel


def _flow_full(data, ne, sel):
    """The flow of the extended loop state over a sample (w, buf hold), numpy [ne, ne]."""
    Phi = np.eye(ne)
    Phi[np.ix_(sel, sel)] = data["Phi"]
    return Phi


def road_variances(loop, J, Gn, data):
    """{signal: the road-driven variance} (CasADi expressions of whatever J, Gn are: the jump
    and noise-input matrices of the sampled loop, numbers or expressions of the gains).

    The Wk states q are downstream of the loop (driven by the body acceleration, read by
    nothing), so the periodic solve is block triangular: the loop's own nl states solve the
    gain-dependent system (e^{jwT} I - Phi_l J_l) x_l = Phi_l j_r + g_l, and q just before a
    sample solves (e^{jwT} I - Phi_qq) x_q = Phi_qf v_f + g_q with the constant flow Phi_qq of the
    Wk filter (v_f: the flowing part just after the sample), one fixed inverse per node. The
    gain-dependent LU is then of the loop's size, not the loop's plus the filter's 8 states:
    about 3x less time per evaluation with its gradient (bench/bench_implementation.py)."""
    Jl, jr, _, _ = _extended(loop, J, Gn, dict(data, nz=loop.nxc + 1))  # the loop alone (no q)
    nl, nzf, nz = Jl.shape[0], loop.nxc + 1, data["nz"]
    nq = nz - nzf
    Phi = np.eye(nl)
    Phi[:nzf, :nzf] = data["Phi"][:nzf, :nzf]
    M, b0 = ca.mtimes(ca.DM(Phi), Jl), ca.mtimes(ca.DM(Phi), jr)
    T, om = loop.T, data["omega"]
    nodes = om.size
    gl = np.zeros((nodes, nl), dtype=complex)
    gl[:, :nzf] = data["g"][:, :nzf]
    # one node as a Function, mapped: the real form of the complex solve
    Ms, bs, Js, js = (ca.MX.sym(k, *v.shape) for k, v in (("M", M), ("b", b0), ("J", Jl), ("j", jr)))
    a, s = ca.MX.sym("a"), ca.MX.sym("s")
    gr, gi = ca.MX.sym("gr", nl), ca.MX.sym("gi", nl)
    names = list(data["W"])
    Wr = [ca.MX.sym("Wr" + k, nz + 1, nz + 1) for k in names]
    Wi = [ca.MX.sym("Wi" + k, nz + 1, nz + 1) for k in names]
    I = ca.MX.eye(nl)
    R = ca.blockcat([[a * I - Ms, -s * I], [s * I, a * I - Ms]])
    x = ca.solve(R, ca.vertcat(bs + gr, gi), "lapacklu", {})
    vr = ca.mtimes(Js, x[:nl])[:nzf] + js[:nzf]
    vi = ca.mtimes(Js, x[nl:])[:nzf]
    ins = [Ms, bs, Js, js, a, s, gr, gi]
    args = [M, b0, Jl, jr, ca.DM(np.cos(om * T)).T, ca.DM(np.sin(om * T)).T, ca.DM(gl.real.T), ca.DM(gl.imag.T)]
    if nq:
        Pqf = ca.DM(data["Phi"][nzf:, :nzf])
        Rs = [ca.MX.sym(k, nq, nq) for k in ("Rr", "Ri")]
        gq = [ca.MX.sym(k, nq) for k in ("gqr", "gqi")]
        yr, yi = ca.mtimes(Pqf, vr) + gq[0], ca.mtimes(Pqf, vi) + gq[1]
        vr = ca.vertcat(vr, ca.mtimes(Rs[0], yr) - ca.mtimes(Rs[1], yi))
        vi = ca.vertcat(vi, ca.mtimes(Rs[0], yi) + ca.mtimes(Rs[1], yr))
        Rq = np.linalg.inv(np.exp(1j * om * T)[:, None, None] * np.eye(nq)[None] - data["Phi"][None, nzf:, nzf:])
        ins += Rs + gq
        args += [ca.DM(np.hstack(list(Rq.real))), ca.DM(np.hstack(list(Rq.imag))),
                 ca.DM(data["g"][:, nzf:].real.T), ca.DM(data["g"][:, nzf:].imag.T)]
    ur, ui = ca.vertcat(vr, 1), ca.vertcat(vi, 0)
    ms = [ca.bilin(p, ur, ur) + ca.bilin(p, ui, ui) + 2 * ca.bilin(q, ui, ur) for p, q in zip(Wr, Wi)]
    node = ca.Function("node", ins + Wr + Wi, [ca.vertcat(*ms)])
    args += [ca.DM(np.hstack(list(data["W"][k].real))) for k in names]
    args += [ca.DM(np.hstack(list(data["W"][k].imag))) for k in names]
    out = node.map(nodes)(*args)                              # [signals, nodes]
    var = ca.mtimes(out, ca.DM(data["weight"])) / T
    return {k: var[i] for i, k in enumerate(names)}


def noise_series(loop, M, G, doublings=NOISE_DOUBLINGS):
    """The stationary covariance of [X; n] with X+ = M X + G n and the noise filters of
    :meth:`LoopNoise.noise_filters` (n+ = a n + b e): the series sum_k A^k Q A'^k by doubling
    (P <- P + A P A', A <- A^2), 2**doublings terms, CasADi (M, G: numbers or expressions)."""
    n, nm = M.shape[0], G.shape[1]
    a, b = loop.noise_filters()
    A = ca.blockcat([[M, G], [ca.DM.zeros(nm, n), ca.DM(np.diag(a))]])
    Q = np.zeros((n + nm, n + nm))
    Q[n:, n:] = np.diag(b ** 2)
    P = ca.DM(Q)
    for _ in range(doublings):
        P = P + ca.mtimes(ca.mtimes(A, P), A.T)
        A = ca.mtimes(A, A)
    return P


def noise_lyapunov(loop, M, G):
    """The same covariance as :func:`noise_series`, as the one linear system
    (I - A kron A) vec P = vec Q (exact, as :meth:`LoopNoise.noise_covariance`). Unlike the
    series it stays finite for an unstable loop (no product of two poles equal to 1), so a
    tuning's trial point outside the stable set gets a finite value and gradient (the series
    overflows there, and its NaN gradient stops IPOPT) and the certificate row takes it back."""
    n, nm = M.shape[0], G.shape[1]
    a, b = loop.noise_filters()
    A = ca.blockcat([[M, G], [ca.DM.zeros(nm, n), ca.DM(np.diag(a))]])
    N = n + nm
    Q = np.zeros((N, N))
    Q[n:, n:] = np.diag(b ** 2)
    vec = ca.solve(ca.DM.eye(N * N) - ca.kron(A, A), ca.DM(Q.reshape(-1)), "lapacklu", {})
    return ca.reshape(vec, N, N).T  # row-major vec of a symmetric matrix


def noise_mean_squares(loop, J, Gn, data):
    """{signal: the stationary mean square driven by the sensor noise} (averaged between samples,
    the Wk states in the flow when asked), CasADi; {} without noise.

    The covariance P of xi = [X; n] (the loop and the noise filters) is the discrete Lyapunov
    equation's solution (:func:`noise_lyapunov`). The Wk states q are downstream, q+ = Phi_qq q
    + H xi (H = Phi_qf [J Gn]_f), so their covariances follow without enlarging that system: the
    cross covariance from the Sylvester equation X = Phi_qq X A' + H P A' (gain-dependent, nq x
    size(xi) unknowns) and E q q' from the constant Lyapunov operator of Phi_qq (one fixed
    inverse)."""
    if not loop.impl.sensors.noise:
        return {}
    nzf, nz = loop.nxc + 1, data["nz"]
    nq = nz - nzf
    Jl, _, Gl, _ = _extended(loop, J, Gn, dict(data, nz=nzf))
    nl = Jl.shape[0]
    Phi = np.eye(nl)
    Phi[:nzf, :nzf] = data["Phi"][:nzf, :nzf]
    Ml, Gm = ca.mtimes(ca.DM(Phi), Jl), ca.mtimes(ca.DM(Phi), Gl)
    P = noise_lyapunov(loop, Ml, Gm)
    N1 = P.shape[0]
    Cf = ca.horzcat(Jl, Gl)[:nzf, :]                          # the flowing part just after the sample
    cov, C = P, Cf
    if nq:
        a, _ = loop.noise_filters()
        A = ca.blockcat([[Ml, Gm], [ca.DM.zeros(a.size, nl), ca.DM(np.diag(a))]])
        Pqq, Pqf = data["Phi"][nzf:, nzf:], ca.DM(data["Phi"][nzf:, :nzf])
        H = ca.mtimes(Pqf, Cf)
        # row-major vec: vec(Pqq X A') = (Pqq kron A) vec(X)
        rhs = ca.mtimes(ca.mtimes(H, P), A.T)
        X = ca.reshape(ca.solve(ca.DM.eye(nq * N1) - ca.kron(ca.DM(Pqq), A), ca.vec(rhs.T), "lapacklu", {}),
                       N1, nq).T                                # E q xi', [nq, N1]
        Y = ca.mtimes(ca.mtimes(ca.DM(Pqq), X), H.T)
        Y = Y + Y.T + ca.mtimes(ca.mtimes(H, P), H.T)
        Linv = np.linalg.inv(np.eye(nq * nq) - np.kron(Pqq, Pqq))
        Qq = ca.reshape(ca.mtimes(ca.DM(Linv), ca.vec(Y)), nq, nq)   # symmetric: either vec order
        cov = ca.blockcat([[P, X.T], [X, Qq]])
        C = ca.blockcat([[Cf, ca.DM.zeros(nzf, nq)], [ca.DM.zeros(nq, N1), ca.DM.eye(nq)]])
    out = {}
    for k in data["W"]:
        c = data["C0"][data["names"].index(k)]
        W = van_loan(data["F0"], np.outer(c, c), loop.T)
        if not np.any(c[nzf:]):  # a signal of the loop alone: its own covariance block
            out[k] = ca.sum1(ca.sum2(ca.mtimes(ca.mtimes(Cf.T, ca.DM(W[:nzf, :nzf])), Cf) * P)) / loop.T
        else:
            out[k] = ca.sum1(ca.sum2(ca.mtimes(ca.mtimes(C.T, ca.DM(W)), C) * cov)) / loop.T
    return out


def stationary_expressions(loop, road, metrics, J, Gn):
    """{metric: RMS} of :data:`STATIONARY_SIGNALS` metrics on the stationary ``road``, road and
    noise together, as CasADi expressions of the jump J and noise-input Gn matrices."""
    signals = list(dict.fromkeys(STATIONARY_SIGNALS[m] for m in metrics))
    data = road_data(loop, road, signals)
    var = road_variances(loop, J, Gn, data)
    noise = noise_mean_squares(loop, J, Gn, data)
    return {m: rms(var[STATIONARY_SIGNALS[m]] + noise.get(STATIONARY_SIGNALS[m], 0.0)) for m in metrics}


def rms(ms):
    """sqrt(ms), kept finite with a finite gradient where ms <= 0: at an unstable trial point of
    a tuning the periodic and Lyapunov solutions are no variances and can be negative, and
    sqrt(fmax(ms, 0)) there had the gradient inf * 0 = NaN, which stopped IPOPT
    (Invalid_Number_Detected, the mixed tuning of docs/implementation.md); the floor's branch has
    gradient 0 and the certificate rows bring the design back. Unchanged where ms > MS_FLOOR."""
    return ca.sqrt(ca.fmax(ms, MS_FLOOR))


def stationary_metrics(loop, road, metrics=tuple(STATIONARY_SIGNALS)):
    """{metric: RMS} of the numpy loop (its gains) on the stationary ``road``, floats; None when
    the sampled loop is unstable (no stationary response)."""
    if not loop.stable():
        return None
    Gn = loop.Sm + np.outer(loop.Su, loop.Um)
    ex = stationary_expressions(loop, road, metrics, ca.DM(loop.J), ca.DM(Gn))
    return {m: float(ca.evalf(v)) for m, v in ex.items()}
