"""Independent references shared by the test modules (not a test module; conftest.py serves them
as fixtures too).

Everything here is derived by hand from docs/design.md sections 1-4 (plant coefficients, the
nominal observer, the bump, the physical outputs) and from linear-system theory (exact LTI
solution by matrix exponential with an exosystem for the bump; Gauss-Legendre quadrature over
that exact solution for the RMS integrals). The only input taken from the code under test is the
feedback row K of a law (checked against the closed form of eq. (33) and against the spectral
reference in tests/model/test_design.py).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm


# --------------------------------------------------------------------------------------------
# Hand-typed plant (docs/design.md section 1)
# --------------------------------------------------------------------------------------------

def plant_coefficients(Mb, Mus, Ka, Kt, Ca):
    """b1..b5, g4, g4r typed from docs/design.md section 1 (not from vehicle.py)."""
    g4 = 1.0 / Mb + 1.0 / Mus
    b1 = -Kt / (Mb + Mus)
    b2 = Kt * Mb / (Mb + Mus)
    b3 = Kt / (Mus * (Mb + Mus))
    b4 = -(Ka * g4 + b3 * Mb)
    b5 = -Ca * g4
    g4r = -Kt / Mus
    return dict(b1=b1, b2=b2, b3=b3, b4=b4, b5=b5, g4=g4, g4r=g4r)


def plant_matrices(v):
    """(A, B, E) of eq. (5), typed by hand: y' = A y + B u + E [d1, d2]."""
    k = plant_coefficients(v.Mb, v.Mus, v.Ka, v.Kt, v.Ca)
    A = np.array([[0.0, 1.0, 0.0, 0.0],
                  [k["b1"], 0.0, k["b2"], 0.0],
                  [0.0, 0.0, 0.0, 1.0],
                  [k["b3"], 0.0, k["b4"], k["b5"]]])
    B = np.array([0.0, 0.0, 0.0, k["g4"]])
    E = np.array([[0.0, 0.0], [v.Kt, 0.0], [0.0, 0.0], [0.0, k["g4r"]]])
    return A, B, E


class HandLoop:
    """The closed loop x' = A x + b r, assembled by hand, with output rows over x.

    x = y (passive, backstepping) or x = [y; p] with the nominal observer of docs/design.md 2.1:
    d_hat_j = p_j + l_j*y_(2j), p_j' = -l_j*(f_(2j) + g_(2j)*u + g_jr*d_hat_j), l_j = lambda_j/g_jr.
    The law is u = K @ [y; d_hat] (K is the 1x6 row of the design; d_hat = 0 without observer).
    """

    def __init__(self, vehicle, K, lam=None, observer=False):
        Ap, Bp, Ep = plant_matrices(vehicle)
        K = np.asarray(K, dtype=float).reshape(6)
        Ky, Kd = K[:4], K[4:]
        n = 6 if observer else 4
        if observer:
            gr = np.array([Ep[1, 0], Ep[3, 1]])
            rows = (1, 3)
            ell = np.array(lam, dtype=float) / gr
            Ld = np.zeros((2, 4))
            Ld[0, 1], Ld[1, 3] = ell
            # u = Fy y + Fp p
            Fy = Ky + Kd @ Ld
            Fp = Kd.copy()
            u_row = np.concatenate([Fy, Fp])
            dhat_rows = np.hstack([Ld, np.eye(2)])
        else:
            u_row = Ky.copy()
            dhat_rows = np.zeros((2, 4))
        A = np.zeros((n, n))
        A[:4, :4] = Ap
        A[:4, :] += np.outer(Bp, u_row)
        if observer:
            for j, r in enumerate(rows):
                known = np.zeros(n)
                known[:4] += Ap[r]
                known += Bp[r] * u_row
                known += gr[j] * dhat_rows[j]
                A[4 + j] = -ell[j] * known
        b = np.zeros(n)
        b[:4] = Ep @ np.array([1.0, 1.0])  # d1 = d2 = r
        m = vehicle.Mb + vehicle.Mus

        def pad(row4):
            out = np.zeros(n)
            out[:4] = row4
            return out

        wheel = pad(np.array([1.0, 0.0, -vehicle.Mb, 0.0]) / m)
        body = pad(np.array([1.0, 0.0, vehicle.Mus, 0.0]) / m)
        travel = pad(np.array([0.0, 0.0, 1.0, 0.0]))
        acc = (pad(np.array([0.0, 0.0, -vehicle.Ka, -vehicle.Ca])) + u_row) / vehicle.Mb
        # name -> (row over x, coefficient of r)
        self.outputs = {
            "acc": (acc, 0.0),
            "force": (u_row, 0.0),
            "body": (body, 0.0),
            "wheel": (wheel, 0.0),
            "travel": (travel, 0.0),
            "tire_load": (vehicle.Kt * wheel, -vehicle.Kt),
            "dhat1": (dhat_rows[0], 0.0),
            "dhat2": (dhat_rows[1], 0.0),
        }
        self.A, self.b, self.n = A, b, n


def exact_bump_response(loop, height, start, duration, grid, nodes=8, max_step=1e-3):
    """Exact response of x' = A x + b r(t), x(0) = 0, to the bump
    r = h/2 - h/2*cos(w (t - s)) on [s, s + D), w = 2 pi/D, r = 0 elsewhere.

    The bump is generated exactly by the exosystem e = [1, cos(w(t-s)), sin(w(t-s))], so the
    augmented z = [x; e] obeys z' = Az z with a constant Az on every smooth piece and is stepped
    exactly by expm between consecutive grid points / breakpoints.

    The integrals of the squares of acc, force, tire_load and travel over [grid[0], grid[-1]] use
    Gauss-Legendre with ``nodes`` nodes on every interval between consecutive grid points and
    breakpoints, subdivided so that none is longer than ``max_step`` (s), the integrand evaluated
    from the exact solution (expm at the nodes). The integrands are smooth inside each interval,
    so the rule converges fast; callers check the achieved accuracy by comparing two node counts.

    (A quadratic-integral formula by the Kronecker sum / Van Loan's block exponential was tried
    and rejected: for the high-gain dobc loops the outputs are small differences of large state
    combinations and those formulas lose ~1% there.)

    Returns (states on the grid (n, N), signals dict on the grid, integrals dict).
    """
    A, b, n = loop.A, loop.b, loop.n
    w = 2.0 * math.pi / duration
    m = n + 3
    A_on = np.zeros((m, m))
    A_on[:n, :n] = A
    A_on[:n, n] = 0.5 * height * b
    A_on[:n, n + 1] = -0.5 * height * b
    A_on[n + 1, n + 2] = -w
    A_on[n + 2, n + 1] = w
    A_off = np.zeros((m, m))
    A_off[:n, :n] = A
    r_row = np.zeros(m)
    r_row[n:] = [0.5 * height, -0.5 * height, 0.0]
    end = start + duration
    grid = np.asarray(grid, dtype=float)
    T0, T1 = grid[0], grid[-1]
    coarse = sorted(set(grid.tolist()) | {t for t in (start, end) if T0 < t < T1})
    # quadrature sub-intervals of at most max_step inside every grid/breakpoint interval
    events = []
    for a, bb in zip(coarse[:-1], coarse[1:]):
        k = max(1, int(math.ceil((bb - a) / max_step - 1e-9)))
        events.extend(a + (bb - a) * i / k for i in range(k))
    events.append(coarse[-1])
    on_grid = {t: k for k, t in enumerate(grid.tolist())}

    rows = {}
    for name, (row, rc) in loop.outputs.items():
        rows[name] = np.concatenate([row, np.zeros(3)]) + rc * r_row
    qnames = ("acc", "force", "tire_load", "travel")
    Q = np.array([rows[k] for k in qnames])
    xg, wg = np.polynomial.legendre.leggauss(nodes)

    cache = {}

    def operators(Az, L):
        key = (id(Az), round(L, 13))
        if key not in cache:
            step = expm(Az * L)
            at_nodes = np.vstack([Q @ expm(Az * (0.5 * L * (x + 1.0))) for x in xg])
            cache[key] = (step, at_nodes)
        return cache[key]

    Z = np.zeros((m, grid.size))
    z = np.zeros(m)
    acc_int = np.zeros(len(qnames))
    for k, t in enumerate(events):
        if t == start:
            z[n:] = [1.0, 1.0, 0.0]
        if t == end:
            z[n:] = 0.0
        if t in on_grid:
            Z[:, on_grid[t]] = z
        if k + 1 < len(events):
            t2 = events[k + 1]
            L = t2 - t
            Az = A_on if start <= 0.5 * (t + t2) < end else A_off
            step, at_nodes = operators(Az, L)
            vals = (at_nodes @ z).reshape(nodes, len(qnames))
            acc_int += 0.5 * L * (wg @ vals**2)
            z = step @ z
    signals = {name: row @ Z for name, row in rows.items()}
    integrals = dict(zip(qnames, (float(v) for v in acc_int)))
    return Z[:n], signals, integrals


def reference_metrics(signals, integrals, t_end):
    """The eight metrics from the exact response (definitions of docs/design.md 6 / the issue)."""
    peak = lambda a: float(np.max(np.abs(a)))  # noqa: E731
    return {
        "acc_rms": math.sqrt(integrals["acc"] / t_end),
        "acc_peak": peak(signals["acc"]),
        "body_travel_peak": peak(signals["body"]),
        "susp_travel_peak": peak(signals["travel"]),
        "wheel_travel_peak": peak(signals["wheel"]),
        "force_peak": peak(signals["force"]),
        "force_rms": math.sqrt(integrals["force"] / t_end),
        "tire_load_rms": math.sqrt(integrals["tire_load"] / t_end),
    }


def reference_car_matrix(v, k, c, sky, gnd):
    """The reference car's state matrix of dobc-reference, [xs, xs', xw, xw'] (no road): Mb*xs'' = F,
    Mus*xw'' = -F - Kt*xw, F = -k*(xs-xw) - c*(xs'-xw') + u_R, u_R = -sky*xs' - gnd*xw' (the
    skyhook-groundhook family's force)."""
    F = np.array([-k, -c, k, c]) + np.array([0, -sky, 0, -gnd])
    return np.array([[0, 1, 0, 0], F / v.Mb, [0, 0, 0, 1], (-F - [0, 0, v.Kt, 0]) / v.Mus])


def A_z(c, ch, omega):
    """z' matrix of the recursion for z = (z1, z2, M, P), design time units (test_design)."""
    cp = [ci / omega for ci in c]
    return np.array([[-cp[0], 1.0, 0.0, 0.0],
                     [-1.0, -(cp[1] + ch[0]), 1.0, 0.0],
                     [0.0, -1.0, -(cp[2] + ch[1]), 1.0],
                     [0.0, 0.0, -1.0, -(cp[3] + ch[2])]])
