"""Road-holding and settling requirements, computed from the closed loop's outputs and its
linearisation (never from a family's gains), so that they hold unchanged for every controller.

Imports the base, model and sim layers.

- decay rate sigma: every pole of the closed loop (plant and observer; not the Wk filter, which
  the loop drives but which never feeds back) has real part <= -sigma. In the NLP: the Routh
  array's first column of det(sI - (A + sigma I)), A the Jacobian of the loop's right-hand side,
  all positive (Routh-Hurwitz: A + sigma I is Hurwitz). The characteristic polynomial comes from
  the Faddeev-LeVerrier recursion, both in CasADi, so the rows are exact smooth functions of the
  gains and the car. The entries are ratios of Hurwitz determinants Delta_k/Delta_{k-1}, whose
  range is wide for stiff designs: the rows are asinh(entry), which keeps the sign and compresses
  the range (asinh(x) ~ sign(x) log(2|x|)). Near the stability boundary only the last two
  entries change sign (a real pole: the constant coefficient; a complex pair: Delta_{n-1}), and
  both are smooth there. Checked afterwards with numpy eigenvalues (:func:`decay_rate`).
- rest at the end: :func:`end_components` at T against the passive car's peaks.
- tire-load RMS and tire contact are signals of the loop (tire_load) and their limits rows of
  the NLP (dobtune.tune.nlp).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

#: the components of the end state (rest on the road at T), in :func:`end_components` order
END_COMPONENTS = ("body_minus_road", "wheel_minus_road", "body_velocity", "wheel_velocity")


def characteristic_polynomial(M):
    """Coefficients [1, c1, ..., cn] of det(sI - M) = s^n + c1 s^(n-1) + ... + cn (Faddeev-LeVerrier),
    for a CasADi (SX/MX) or numpy square matrix."""
    n = M.shape[0]
    eye = ca.DM.eye(n)
    c = [1.0]
    Mk = ca.DM.zeros(n, n)
    for k in range(1, n + 1):
        Mk = ca.mtimes(M, Mk) + c[-1] * eye
        c.append(-ca.trace(ca.mtimes(M, Mk)) / k)
    return c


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
    """CasADi Function (gains[8], car[5]) -> A of the plant and observer states (the loop's poles),
    the Jacobian of ``loop.rhs_family`` at zero (the loop is linear for this plant)."""
    cached = getattr(loop, "_loop_matrix", None)
    if cached is not None:
        return cached
    x, th, r, P = loop.symbols
    n = loop.nx_loop
    xdot = loop.rhs_family(x, th, P, r)[0]
    A = ca.substitute(ca.jacobian(xdot[:n], x[:n]), ca.vertcat(x, r), ca.DM.zeros(loop.nx + 1))
    loop._loop_matrix = ca.Function("A_loop", [th, P], [ca.densify(A)], ["gains", "car"], ["A"])
    return loop._loop_matrix


def decay_function(loop, sigma, scale=None):
    """CasADi Function (gains[8], car[5]) -> rows, all >= 0 when every pole of the loop has real
    part <= -sigma: asinh of the Routh column (without its leading 1) of det(zI - (A + sigma I)/scale).

    ``scale`` (1/s, default sigma) divides the matrix; Routh's conditions are unchanged by it.
    With scale = sigma the roots are the poles' distances past -sigma in units of sigma: the last
    entry (the constant coefficient, the product of the roots) then grows with the other poles'
    distances instead of shrinking with them, so a pole near -sigma is seen at full size.
    """
    scale = sigma if scale is None else scale
    n = loop.nx_loop
    A = ca.SX.sym("A", n, n)
    col = routh_column(characteristic_polynomial((A + sigma * ca.SX.eye(n)) / scale))
    rows = ca.Function("routh", [A], [ca.asinh(ca.vertcat(*col[1:]))])
    th, car = ca.MX.sym("gains", 8), ca.MX.sym("car", 5)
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
