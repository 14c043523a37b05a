"""Road-holding and settling requirements, computed from the closed loop's outputs and its
linearisation (never from a family's gains), so that they hold unchanged for every controller.

Imports the base, model and sim layers.

- decay rate sigma: every pole of the closed loop (plant and observer; not the Wk filter, which
  the loop drives but which never feeds back) has real part <= -sigma. In the NLP: the
  Lienard-Chipart conditions on det(sI - (A + sigma I)), A the Jacobian of the loop's right-hand
  side: every coefficient and the Hurwitz determinants Delta_{n-1}, Delta_{n-3}, ... positive
  (A + sigma I is Hurwitz). The characteristic polynomial comes from sums of principal minors,
  both in CasADi, so the rows are exact polynomials in the entries of A. In the NLP each row is
  divided by the same row of the unshifted A (a ratio of about (distance of the slowest pole
  from -sigma) / sigma near the boundary, see :func:`decay_function`), then compressed by asinh,
  which keeps the sign. Checked afterwards with numpy eigenvalues (:func:`decay_rate`).
- rest at the end: :func:`end_components` at T against the passive car's peaks.
- tire-load RMS and tire contact are signals of the loop (tire_load) and their limits rows of
  the NLP (dobtune.tune.nlp).
"""
from __future__ import annotations

from itertools import combinations

import casadi as ca
import numpy as np

#: the components of the end state (rest on the road at T), in :func:`end_components` order
END_COMPONENTS = ("body_minus_road", "wheel_minus_road", "body_velocity", "wheel_velocity")


def characteristic_polynomial(M):
    """Coefficients [1, c1, ..., cn] of det(sI - M) = s^n + c1 s^(n-1) + ... + cn, for a CasADi
    (SX/MX/DM) or numpy square matrix: c_k = (-1)^k times the sum of the k x k principal minors.

    Not the Faddeev-LeVerrier recursion (traces of powers, Newton's identities): for the loop's
    widely spread poles (-34 to -2800 1/s, dobc) it loses the small coefficients (the constant one
    1.6% off at the paper's dobc gains), while the minors stay within 1e-13 of numpy's LU.
    """
    M = ca.DM(M) if isinstance(M, np.ndarray) else M
    n = M.shape[0]
    return [1.0] + [(-1) ** k * sum(ca.det(M[list(S), list(S)]) for S in combinations(range(n), k))
                    for k in range(1, n + 1)]


def routh_column(a):
    """The first column of the Routh array of the polynomial a[0] s^n + ... + a[n] (n + 1 entries);
    all positive exactly when every root has a negative real part (a[0] > 0)."""
    n = len(a) - 1
    m = n // 2 + 2
    prev = list(a[0::2]) + [0.0] * (m - len(a[0::2]))
    cur = list(a[1::2]) + [0.0] * (m - len(a[1::2]))
    col = [prev[0], cur[0]]
    for _ in range(2, n + 1):
        nxt = [(cur[0] * prev[j + 1] - prev[0] * cur[j + 1]) / cur[0] for j in range(m - 1)] + [0.0]
        col.append(nxt[0])
        prev, cur = cur, nxt
    return col


def loop_matrix_function(loop):
    """CasADi Function (gains[n_gains], car[5]) -> A of the plant, observer and law states (the
    loop's poles), the Jacobian of ``loop.rhs_family`` at zero (the loop is linear for this plant)."""
    cached = getattr(loop, "_loop_matrix", None)
    if cached is not None:
        return cached
    x, th, r, P = loop.symbols
    n = loop.nx_loop
    xdot = loop.rhs_family(x, th, P, r)[0]
    A = ca.substitute(ca.jacobian(xdot[:n], x[:n]), ca.vertcat(x, r), ca.DM.zeros(loop.nx + 1))
    loop._loop_matrix = ca.Function("A_loop", [th, P], [ca.densify(A)], ["gains", "car"], ["A"])
    return loop._loop_matrix


def hurwitz_rows(a):
    """Lienard-Chipart rows of a[0] s^n + ... + a[n] (a[0] > 0): the coefficients a[1..n] and the
    Hurwitz determinants Delta_{n-1}, Delta_{n-3}, ... (down to Delta_2 or Delta_3; Delta_1 = a[1]);
    all positive exactly when every root has a negative real part. Polynomials in the
    coefficients: no division, so no 0/0 where several roots meet."""
    n = len(a) - 1
    H = ca.SX(n - 1, n - 1)
    for i in range(n - 1):
        for j in range(n - 1):
            k = 2 * (j + 1) - (i + 1)  # the Hurwitz matrix: H[i, j] = a[2j - i] (1-based)
            if 0 <= k <= n:
                H[i, j] = a[k]
    return list(a[1:]) + [ca.det(H[:k, :k]) for k in range(n - 1, 1, -2)]


#: the decay-rate formulations: Lienard-Chipart (the NLP's) and the Routh column (bench/bench_decay.py)
DECAY_FORMS = ("lienard", "routh")


def _decay_rows(A, shift, scale, form):
    """The Lienard-Chipart rows (or the Routh column without its leading 1) of det(zI - (A + shift I)/scale)."""
    a = characteristic_polynomial((A + shift * ca.SX.eye(A.shape[0])) / scale)
    return ca.vertcat(*(hurwitz_rows(a) if form == "lienard" else routh_column(a)[1:]))


def decay_function(loop, sigma, scale=None, form="lienard", relative=False):
    """CasADi Function (gains[n_gains], car[5]) -> rows, all >= 0 when every pole of the loop has real
    part <= -sigma: asinh of the Lienard-Chipart rows (:func:`hurwitz_rows`; ``form='routh'``: the
    Routh column without its leading 1, :func:`routh_column`) of det(zI - (A + sigma I)/scale).

    ``relative``: each row R(A + sigma I) divided by sqrt(R(A)^2 + 1), the same row of the unshifted
    loop (the NLP's rows; the sign, so the conditions, unchanged). A row is a product over the
    poles (c_n = prod(-p_i - sigma)), so for poles spread over decades (a baseline at sigma = 3
    1/s: poles at 3 to 60 1/s) it is of order 1e10 in units of 1e-2 sigma, and asinh of it is a
    logarithm up to a hair's breadth of the boundary: the skyhook row fell from +24 to -20
    between c_sky = 5000 and 5500 N s/m, IPOPT's linear model of it was useless where the optimum
    lies and the start was kept. Divided by the unshifted row, each fast pole contributes about
    1 and a slow pole p about (-p - sigma)/(-p): near the boundary the row is about the slowest
    pole's distance from -sigma over sigma, linear and of order one whatever the spread (the
    "+ 1", in units of ``scale``, keeps the ratio finite where the unshifted loop is marginal).
    bench/bench_decay.py measures both.

    ``scale`` (1/s, default sigma) divides the matrix; the conditions are unchanged by it. The
    optimum typically puts several poles at -sigma (backstepping: all four, whose sum is fixed
    by the gains' sum): the shifted polynomial's roots then meet on the imaginary axis, where the
    Routh entries Delta_k/Delta_{k-1} are 0/0 and IPOPT stalls, while the Lienard-Chipart rows stay
    polynomials (bench/bench_decay.py: optimal at sigma = 150, 200, 250 where Routh ran out of
    iterations or ended infeasible).
    """
    if form not in DECAY_FORMS:
        raise ValueError(f"form: expected one of {DECAY_FORMS}, found {form!r}")
    scale = sigma if scale is None else scale
    n = loop.nx_loop
    A = ca.SX.sym("A", n, n)
    col = _decay_rows(A, sigma, scale, form)
    if relative:
        col = col / ca.sqrt(_decay_rows(A, 0.0, scale, form) ** 2 + 1)
    rows = ca.Function("decay_rows", [A], [ca.asinh(col)])
    th, car = ca.MX.sym("gains", loop.design.n_gains), ca.MX.sym("car", 5)
    return ca.Function("decay_rows", [th, car], [rows(loop_matrix_function(loop)(th, car))],
                       ["gains", "car"], ["rows"])


def decay_rate(loop, gains, car):
    """The achieved decay rate -max Re(pole) of the loop's plant and observer, 1/s (numpy eigenvalues)."""
    A = np.array(loop_matrix_function(loop)(np.asarray(gains, dtype=float), np.asarray(car, dtype=float)),
                 dtype=float)
    return float(-np.max(np.linalg.eigvals(A).real))


def end_map(Mb, Mus):
    """The matrix E with E y = (xs, xw, xs', xw') for the plant state y (eq. (5): y1 = Mb xs + Mus xw,
    y3 = xs - xw and their derivatives), as nested lists (numbers or CasADi expressions)."""
    m = Mb + Mus
    return [[1 / m, 0, Mus / m, 0], [1 / m, 0, -Mb / m, 0], [0, 1 / m, 0, Mus / m], [0, 1 / m, 0, -Mb / m]]


def end_components(traj, vehicle):
    """(xs - r, xw - r, xs', xw') over the grid, [4, N], of a trajectory on ``vehicle`` (the car
    driven): zero when the car rests on the road (with positions relative to the road's height)."""
    E = np.array(end_map(vehicle.Mb, vehicle.Mus), dtype=float)
    out = E @ np.asarray(traj.states[:4], dtype=float)
    out[:2] -= np.asarray(traj.road, dtype=float).ravel()
    return out


def end_scales(passive_traj, vehicle):
    """The passive car's peak |component| of each :data:`END_COMPONENTS` over the horizon."""
    return np.max(np.abs(end_components(passive_traj, vehicle)), axis=1)


def end_state(traj, vehicle, scales):
    """The end-state norm: max over :data:`END_COMPONENTS` of |component at T| / the passive peak
    (``scales``); 0 at rest on the road."""
    return float(np.max(np.abs(end_components(traj, vehicle)[:, -1]) / np.asarray(scales, dtype=float)))
