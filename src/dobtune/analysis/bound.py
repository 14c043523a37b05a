"""The physical limit: the least body-acceleration RMS any force history achieves within limits.

For a deterministic road known in advance (full preview), the force history u(t) that minimises
the body-acceleration RMS over [0, T] subject to the tuner's limits is an open-loop optimal
control problem. The plant is linear and the limits are linear (|travel|, |u|, tire contact), so
it is a convex QP; a tire-load RMS limit is a convex quadratic constraint, handled by a
Lagrange multiplier (see :func:`physical_bound`).

Discretisation (exact for its inputs):

- u and r are piecewise linear between knots t_k = k*dt (first-order hold; the road enters as its
  piecewise-linear interpolant on the knots). The plant of paper eq. (5) is integrated exactly
  between knots with the matrix exponential of the system augmented with u, r and their slopes.
- The integrals of acc^2 and tire_load^2 over [0, T] are exact quadratic forms of each
  interval's start state and input slopes (Van Loan's matrix exponential).
- The limits are imposed at the knots. For |u| this is exact (a piecewise-linear u peaks at a
  knot); travel and tire contact are on the knot grid, which with dt = 1e-3 s is the grid the
  tuner checks its peaks on too.

The stage variables are x_k = [y_k, u_k] (u is a state) and v_k = u_{k+1} - u_k (the control), so
each interval's cost involves one stage only and the QP has the banded optimal-control structure
HPIPM exploits (variables [x0 v0 x1 v1 ...], constraints [gap0 con0 gap1 con1 ...]).
"""
from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field

import numpy as np

# scipy and CasADi are imported where they are used: the CLI's parser reads this module's
# BoundLimits and physical_bound's signature, and must not pay for them
from dobtune.errors import DobtuneError, InputError
from dobtune.model.road import Bump
from dobtune.model.vehicle import Vehicle, least_contact_change

#: names of the limits, as ``active`` lists them
LIMIT_NAMES = ("travel_limit", "force_limit", "tire_load_rms_limit", "tire_contact")
#: a knot limit counts as active when the solution comes within this fraction of it
ACTIVE_RTOL = 1e-3
#: a tire-load RMS limit is met from below to this relative accuracy (bisection on the weight)
TIRE_RTOL = 1e-5
#: the bound at dt and dt/2 agree to this relative tolerance: ``converged``
CONVERGED_RTOL = 1e-2


class BoundInfeasible(DobtuneError, RuntimeError):
    """No force history meets the limits (or the QP solver could not find one)."""


@dataclass(frozen=True)
class BoundLimits:
    """Limits of the bound problem (the tuner's, plus road-holding ones).

    Attributes
    ----------
    travel : float or None
        |suspension travel| bound at the knots, m (None: no limit).
    force : float or None
        |u| bound, N (None: no limit).
    tire_load_rms : float or None
        Dynamic tire-load RMS bound over [0, T], N.
    tire_contact : bool
        Kt*(xw - r) <= (Mb+Mus)*g at the knots: the contact force (Mb+Mus)*g - Kt*(xw - r) stays
        >= 0, the tire never leaves the road (:data:`~dobtune.model.vehicle.LIFT_OFF_SIDE`).
    """

    travel: float | None = 0.08
    force: float | None = 2500.0
    tire_load_rms: float | None = None
    tire_contact: bool = False

    def __post_init__(self):
        for k in ("travel", "force", "tire_load_rms"):
            v = getattr(self, k)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v <= 0:
                raise InputError(key=k, expected="a positive number",
                                 found=repr(v))

    def as_dict(self):
        return {"travel_limit": self.travel, "force_limit": self.force,
                "tire_load_rms_limit": self.tire_load_rms, "tire_contact": self.tire_contact}


@dataclass
class Discretisation:
    """The exact first-order-hold discretisation of the quarter car (inputs linear between knots).

    Per interval, with s = [y (4), u, r, du/dt, dr/dt] at the interval's start:
    y_{k+1} = F @ s, integral of acc^2 = s' Wa s, integral of (tire_load/Mb)^2 = s' Wt s.
    """

    vehicle: Vehicle
    dt: float
    F: np.ndarray
    Wa: np.ndarray
    Wt: np.ndarray
    c_acc: np.ndarray
    c_tire: np.ndarray

    @classmethod
    def build(cls, vehicle, dt):
        v = vehicle
        A, B, E = v.matrices()
        M = np.zeros((8, 8))
        M[:4, :4] = A
        M[:4, 4] = B[:, 0]
        M[:4, 5] = E @ np.ones(2)  # d1 = d2 = r
        M[4, 6] = M[5, 7] = 1.0
        m = v.Mb + v.Mus
        c_acc = np.zeros(8)
        c_acc[[2, 3, 4]] = [-v.Ka / v.Mb, -v.Ca / v.Mb, 1.0 / v.Mb]
        c_tire = np.zeros(8)  # tire_load / Mb, so both integrands are in (m/s^2)^2
        c_tire[[0, 2, 5]] = [v.Kt / m / v.Mb, -v.Kt * v.Mb / m / v.Mb, -v.Kt / v.Mb]
        import scipy.linalg

        F = scipy.linalg.expm(M * dt)[:4]
        return cls(v, float(dt), F, _gramian(M, c_acc, dt), _gramian(M, c_tire, dt), c_acc, c_tire)

    def starts(self, u, r):
        """Interval-start vectors s_k (N, 8) and knot states y (N+1, 4) for knot values u, r."""
        n = u.size - 1
        y = np.zeros((n + 1, 4))
        S = np.zeros((n, 8))
        S[:, 4], S[:, 5] = u[:-1], r[:-1]
        S[:, 6], S[:, 7] = np.diff(u) / self.dt, np.diff(r) / self.dt
        Fy, Fw = self.F[:, :4], self.F[:, 4:]
        drive = S[:, 4:] @ Fw.T
        for k in range(n):
            y[k + 1] = Fy @ y[k] + drive[k]
        S[:, :4] = y[:-1]
        return S, y

    def evaluate(self, u, r):
        """Exact metrics of the piecewise-linear force ``u`` on the piecewise-linear road ``r``
        (knot values), with zero initial state: a dict of SI values and the knot signals."""
        v = self.vehicle
        S, y = self.starts(u, r)
        T = self.dt * (u.size - 1)
        ia = float(np.einsum("ki,ij,kj->", S, self.Wa, S))
        it = float(np.einsum("ki,ij,kj->", S, self.Wt, S))
        m = v.Mb + v.Mus
        knots = np.column_stack([y, u, r, np.zeros((u.size, 2))])
        acc = knots @ self.c_acc
        tire = v.Mb * (knots @ self.c_tire)
        travel = y[:, 2]
        wheel = (y[:, 0] - v.Mb * y[:, 2]) / m
        metrics = {"acc_rms": math.sqrt(max(ia, 0.0) / T),
                   "tire_load_rms": v.Mb * math.sqrt(max(it, 0.0) / T),
                   "acc_peak": float(np.max(np.abs(acc))),
                   "susp_travel_peak": float(np.max(np.abs(travel))),
                   "wheel_travel_peak": float(np.max(np.abs(wheel))),
                   "force_peak": float(np.max(np.abs(u))),
                   "force_rms": _pwl_rms(u, self.dt),
                   "tire_load_min": least_contact_change(tire)}
        return metrics, {"acc": acc, "tire_load": tire, "travel": travel, "wheel": wheel, "force": u,
                         "states": y}


def _gramian(M, c, dt):
    """Integral over [0, dt] of expm(M' t) c c' expm(M t) (Van Loan, 1978)."""
    n = M.shape[0]
    big = np.zeros((2 * n, 2 * n))
    big[:n, :n] = -M.T
    big[:n, n:] = np.outer(c, c)
    big[n:, n:] = M
    import scipy.linalg

    X = scipy.linalg.expm(big * dt)
    W = X[n:, n:].T @ X[:n, n:]
    return 0.5 * (W + W.T)


def _pwl_rms(u, dt):
    """RMS of the piecewise-linear function with knot values ``u`` (exact)."""
    a, b = u[:-1], u[1:]
    return math.sqrt(float(np.sum(a * a + a * b + b * b)) * dt / 3.0 / (dt * (u.size - 1)))


@dataclass
class BoundResult:
    """The bound at one grid, with what made it."""

    acc_rms: float
    dt: float
    status: str
    metrics: dict
    active: list
    tire_weight: float
    qp_solves: int
    seconds: float
    force: np.ndarray = field(repr=False)
    time: np.ndarray = field(repr=False)
    road: np.ndarray = field(repr=False)
    passive: dict = field(default_factory=dict, repr=False)


class BoundProblem:
    """The QP at one grid: build once, solve for any tire-load weight.

    Parameters
    ----------
    vehicle : Vehicle
    road : Road
    limits : BoundLimits
    t_end : float
        Horizon T, s.
    dt : float
        Knot spacing, s (T/dt is rounded to a whole number of intervals).
    solver : str
        A CasADi conic plugin; 'hpipm' (the default) exploits the stage structure.
    stages : int
        The knots are grouped into about this many stages of HPIPM's optimal-control form:
        CasADi's set-up of an HPIPM problem grows quadratically with the number of stages, while
        HPIPM's work per stage grows only as the cube of the (small) stage size.

    Notes
    -----
    Stage k starts at knot k*M: its state is x_k = [y, u] at that knot and its controls are the
    force increments v over its M intervals. Knot states inside a stage are affine in (x_k, v_k),
    so the limits there are the stage's general constraints, and each interval's exact cost
    s' W s is a quadratic form of (x_k, v_k).
    """

    def __init__(self, vehicle, road, limits, t_end=3.0, dt=1e-3, solver="hpipm", stages=100):
        n = max(int(round(t_end / dt)), 1)
        self.vehicle, self.road, self.limits, self.solver_name = vehicle, road, limits, solver
        self.t_end, self.n = float(t_end), n
        self.dt = self.t_end / n
        self.time = np.linspace(0.0, self.t_end, n + 1)
        self.r = np.asarray(road(self.time), dtype=float).ravel()
        self.disc = Discretisation.build(vehicle, self.dt)
        # the cost is scaled by the passive car's integral of acc^2, so the solver's absolute
        # tolerances are relative ones
        passive, _ = self.disc.evaluate(np.zeros_like(self.r), self.r)
        self.passive = passive
        self.cost_scale = 1.0 / max(passive["acc_rms"] ** 2 * self.t_end, 1e-12)
        per = max(1, math.ceil(n / stages))
        self.starts = list(range(0, n, per))  # first knot of each stage
        self.sizes = [min(per, n - k0) for k0 in self.starts]  # intervals per stage
        self._assemble()

    def _stage(self, k0, mk):
        """Affine maps of stage variables z = [x (5), v (mk)] (unscaled) for knots k0..k0+mk.

        Returns S (mk, 8, nz), sc (mk, 8): interval-start vectors s_j = S_j z + sc_j, and the
        knot states Y (mk+1, 4, nz), yc (mk+1, 4) and knot forces U (mk+1, nz).
        """
        d, r = self.disc, self.r
        nz = 5 + mk
        Y = np.zeros((mk + 1, 4, nz))
        yc = np.zeros((mk + 1, 4))
        U = np.zeros((mk + 1, nz))
        Y[0, :, :4] = np.eye(4)
        U[0, 4] = 1.0
        S = np.zeros((mk, 8, nz))
        sc = np.zeros((mk, 8))
        for j in range(mk):
            U[j + 1] = U[j]
            U[j + 1, 5 + j] = 1.0
            S[j, :4], sc[j, :4] = Y[j], yc[j]
            S[j, 4] = U[j]
            sc[j, 5] = r[k0 + j]
            S[j, 6, 5 + j] = 1.0 / self.dt
            sc[j, 7] = (r[k0 + j + 1] - r[k0 + j]) / self.dt
            Y[j + 1] = d.F @ S[j]
            yc[j + 1] = d.F @ sc[j]
        return S, sc, Y, yc, U

    def _assemble(self):
        v, d, lim = self.vehicle, self.disc, self.limits
        ell = 0.01  # m: a reference travel for scaling
        om = v.omega
        m = v.Mb + v.Mus
        self.xscale = np.array([m * ell, m * ell * om, ell, ell * om, v.Mb * ell * om**2])
        self.vscale = self.xscale[4] * self.dt * om
        cw = np.array([v.Kt / m, 0.0, -v.Kt * v.Mb / m, 0.0])  # Kt*xw = cw @ y
        self._blocks_a, self._blocks_t, self._g_a, self._g_t = [], [], [], []
        rows, cols, vals, lba, uba = [], [], [], [], []
        nx_list, nu_list, ng_list = [], [], []
        row, col = 0, 0
        self.u_index = []  # per stage: (column of u in x_k, columns of v_k)
        for k0, mk in zip(self.starts, self.sizes):
            S, sc, Y, yc, U = self._stage(k0, mk)
            D = np.concatenate([self.xscale, np.full(mk, self.vscale)])
            Ss = S * D  # scaled columns
            flat = Ss.reshape(-1, 5 + mk)  # rows (interval, component of s)
            WaS = np.matmul(d.Wa, Ss).reshape(-1, 5 + mk)
            WtS = np.matmul(d.Wt, Ss).reshape(-1, 5 + mk)
            Ha = 2 * self.cost_scale * flat.T @ WaS
            Ht = 2 * self.cost_scale * flat.T @ WtS
            self._blocks_a.append(Ha)
            self._blocks_t.append(Ht)
            self._g_a.append(2 * self.cost_scale * sc.ravel() @ WaS)
            self._g_t.append(2 * self.cost_scale * sc.ravel() @ WtS)
            nz = 5 + mk
            self.u_index.append((col + 4, col + 5 + np.arange(mk)))
            # gap: [Y_mk; U_mk] z + c - x_next = 0, in scaled variables
            G = np.vstack([Y[mk] * D, U[mk] * D]) / self.xscale[:, None]
            c = np.append(yc[mk], 0.0) / self.xscale
            ii, jj = np.nonzero(np.abs(G) > 0)
            rows += list(row + ii)
            cols += list(col + jj)
            vals += list(G[ii, jj])
            rows += list(row + np.arange(5))
            cols += list(col + nz + np.arange(5))
            vals += [-1.0] * 5
            lba += list(-c)
            uba += list(-c)
            row += 5
            C, lo, hi = self._knot_rows(k0, mk, Y, yc, U, cw)
            self._general(C, lo, hi, D, row, col, rows, cols, vals, lba, uba)
            row += len(C)
            nx_list.append(5)
            nu_list.append(mk)
            ng_list.append(len(C))
            col += nz
        # the last knot: state only
        C, lo, hi = [], [], []
        if lim.tire_contact:
            e = np.zeros(5)
            e[:4] = cw / v.static_load
            C.append(e)  # tire_load = Kt*(xw - r) <= static load: the tire keeps contact
            lo.append(-math.inf)
            hi.append(1.0 + v.Kt * self.r[-1] / v.static_load)
        self._general(C, lo, hi, self.xscale, row, col, rows, cols, vals, lba, uba)
        row += len(C)
        nx_list.append(5)
        nu_list.append(0)
        ng_list.append(len(C))
        self.u_last = col + 4
        nz_total = col + 5
        self.hpipm_structure = {"N": len(self.starts), "nx": nx_list, "nu": nu_list, "ng": ng_list}
        import scipy.sparse as sp

        self.A = sp.csc_matrix((vals, (rows, cols)), shape=(row, nz_total))
        self.lba, self.uba = np.array(lba, dtype=float), np.array(uba, dtype=float)
        self.lbx, self.ubx = self._state_bounds(nz_total)
        self.nz = nz_total
        self._solver = self._loose = None

    def _knot_rows(self, k0, mk, Y, yc, U, cw):
        """General constraint rows (C, lo, hi) at the knots inside the stage of ``mk`` knots from
        ``k0`` (its first knot is a state bound), each row divided by its limit's size so that
        every row and bound is of order 1; ``cw @ y`` is Kt*xw."""
        v, lim = self.vehicle, self.limits
        C, lo, hi = [], [], []
        for j in range(1, mk):
            if lim.travel is not None:
                C.append(Y[j, 2] / lim.travel)
                lo.append(-1.0 - yc[j, 2] / lim.travel)
                hi.append(1.0 - yc[j, 2] / lim.travel)
            if lim.force is not None:
                C.append(U[j] / lim.force)
                lo.append(-1.0)
                hi.append(1.0)
        if lim.tire_contact:
            for j in range(mk):
                C.append(cw @ Y[j] / v.static_load)  # tire_load <= static load (lift-off side)
                lo.append(-math.inf)
                hi.append(1.0 + (v.Kt * self.r[k0 + j] - cw @ yc[j]) / v.static_load)
        return C, lo, hi

    def _state_bounds(self, nz_total):
        """(lbx, ubx) of the ``nz_total`` scaled variables: the travel and force limits on every
        knot's state, the first knot at rest with zero force."""
        lim = self.limits
        lbx = np.full(nz_total, -math.inf)
        ubx = np.full(nz_total, math.inf)
        xcols = np.array([i for i, _ in self.u_index] + [self.u_last]) - 4  # first column of each x
        if lim.travel is not None:
            lbx[xcols + 2], ubx[xcols + 2] = -lim.travel / self.xscale[2], lim.travel / self.xscale[2]
        if lim.force is not None:
            lbx[xcols + 4], ubx[xcols + 4] = -lim.force / self.xscale[4], lim.force / self.xscale[4]
        lbx[:5] = ubx[:5] = 0.0  # start at rest, with zero force
        return lbx, ubx

    @staticmethod
    def _general(C, lo, hi, D, row, col, rows, cols, vals, lba, uba):
        """Append general constraint rows C (unscaled coefficients on the stage's variables)."""
        for i, (cr, a, b) in enumerate(zip(C, lo, hi)):
            cr = np.asarray(cr) * D[:len(cr)]
            jj = np.nonzero(np.abs(cr) > 0)[0]
            rows += [row + i] * jj.size
            cols += list(col + jj)
            vals += list(cr[jj])
            lba.append(a)
            uba.append(b)

    def _hessian(self, w):
        import scipy.sparse as sp

        blocks = []
        for Ha, Ht in zip(self._blocks_a, self._blocks_t):
            blk = Ha + w * Ht
            # keeps H positive definite in the direction a weight-free cost leaves flat
            blk = blk + 1e-12 * np.trace(blk) / blk.shape[0] * np.eye(blk.shape[0])
            blocks.append(sp.csc_matrix(blk))
        blocks.append(sp.csc_matrix((5, 5)))
        return sp.block_diag(blocks, format="csc")

    def _gradient(self, w):
        g = [ga + w * gt for ga, gt in zip(self._g_a, self._g_t)]
        return np.concatenate(g + [np.zeros(5)])

    def solve(self, w=0.0):
        """Solve min integral(acc^2) + w*integral((tire_load/Mb)^2); returns the knot force, N."""
        from dobtune import _casadi

        H = self._hessian(w)
        if self._solver is None:
            opts = self.hpipm_structure if self.solver_name == "hpipm" else {}
            self._solver = _casadi.qp_solver("bound", self.solver_name, H, self.A, opts)
        z, ok = _casadi.qp_solve(self._solver, H, self._gradient(w), self.A, self.lbx, self.ubx,
                                 self.lba, self.uba)
        if not ok and self.solver_name == "hpipm":
            # HPIPM can stall just above its 1e-10 residuals (tire contact active on the
            # benchmark's ISO C sample at dt = 5 ms: 1000 iterations); at 1e-9 it ends in about
            # 20 at the qpOASES/OSQP optimum. Only then: every problem that converges keeps 1e-10
            if self._loose is None:
                self._loose = _casadi.qp_solver("bound_loose", "hpipm", H, self.A, self.hpipm_structure,
                                                tolerance=1e-9)
            z, ok = _casadi.qp_solve(self._loose, H, self._gradient(w), self.A, self.lbx, self.ubx,
                                     self.lba, self.uba)
        if not ok:
            raise BoundInfeasible(f"the QP solver ({self.solver_name}) found no force history within the "
                                  f"limits ({_describe(self.limits)})")
        dv = np.concatenate([z[vc] for _, vc in self.u_index]) * self.vscale
        return np.concatenate([[0.0], np.cumsum(dv)])


def _describe(lim):
    parts = []
    if lim.travel is not None:
        parts.append(f"travel {lim.travel:g} m")
    if lim.force is not None:
        parts.append(f"force {lim.force:g} N")
    if lim.tire_load_rms is not None:
        parts.append(f"tire-load RMS {lim.tire_load_rms:g} N")
    if lim.tire_contact:
        parts.append("tire contact")
    return ", ".join(parts) or "none"


def solve_bound(vehicle=None, road=None, limits=None, *, t_end=3.0, dt=1e-3, solver="hpipm"):
    """The bound at one knot spacing (see :func:`physical_bound`)."""
    vehicle = vehicle or Vehicle()
    road = road if road is not None else Bump()
    limits = limits or BoundLimits()
    t0 = time.perf_counter()
    prob = BoundProblem(vehicle, road, limits, t_end, dt, solver)
    solves = 0

    def run(w):
        nonlocal solves
        solves += 1
        u = prob.solve(w)
        return u, prob.disc.evaluate(u, prob.r)[0]

    w = 0.0
    u, met = run(0.0)
    cap = limits.tire_load_rms
    if cap is not None and met["tire_load_rms"] > cap:
        # tire RMS falls as w grows (convexity): bracket, then bisect on log w. The result is the
        # minimiser of acc^2 + w*tire^2 whose tire RMS meets the limit, which is the constrained
        # optimum (Lagrange duality: the problem is convex and the passive force is feasible).
        lo, hi = 0.0, 1e-3
        u_hi, met_hi = run(hi)
        while met_hi["tire_load_rms"] > cap:
            lo, hi = hi, hi * 10
            if hi > 1e9:
                raise BoundInfeasible(f"no force history keeps the tire-load RMS at {cap:g} N within "
                                      f"the other limits (least found {met_hi['tire_load_rms']:.4g} N)")
            u_hi, met_hi = run(hi)
        for _ in range(80):
            if cap - met_hi["tire_load_rms"] <= TIRE_RTOL * cap:
                break
            mid = math.sqrt(lo * hi) if lo > 0 else hi / 10
            if lo == 0 and mid < 1e-9:
                mid = hi / 2
            u_m, met_m = run(mid)
            if met_m["tire_load_rms"] > cap:
                lo = mid
            else:
                hi, u_hi, met_hi = mid, u_m, met_m
        w, u, met = hi, u_hi, met_hi
    active = []
    if limits.travel is not None and met["susp_travel_peak"] >= limits.travel * (1 - ACTIVE_RTOL):
        active.append("travel_limit")
    if limits.force is not None and met["force_peak"] >= limits.force * (1 - ACTIVE_RTOL):
        active.append("force_limit")
    if cap is not None and w > 0:
        active.append("tire_load_rms_limit")
    if limits.tire_contact and met["tire_load_min"] <= -vehicle.static_load * (1 - ACTIVE_RTOL):
        active.append("tire_contact")
    return BoundResult(met["acc_rms"], prob.dt, "optimal", met, active, w, solves,
                       time.perf_counter() - t0, u, prob.time, prob.r, prob.passive)


def _casadi_version():
    from dobtune import _casadi

    return _casadi.CASADI_VERSION


def physical_bound(vehicle=None, road=None, limits=None, *, t_end=3.0, dt=1e-3, solver="hpipm"):
    """The least body-acceleration RMS over [0, T] any force history achieves within ``limits``,
    knowing the whole road in advance; solved at ``dt`` and ``dt/2``.

    A tire-load RMS limit makes the problem a QP with one convex quadratic constraint. It is
    solved through its Lagrangian: min integral(acc^2) + w*integral(tire^2) is a QP for fixed w,
    its tire RMS falls monotonically in w, and the w whose minimiser meets the limit (found by
    bisection on log w, to :data:`TIRE_RTOL`, from the feasible side) gives the constrained
    optimum exactly (strong duality holds for this convex problem).

    Returns
    -------
    dict
        ``acc_rms`` (m/s^2, at dt), ``acc_rms_half_dt``, ``dt``, ``converged`` (the two agree to
        :data:`CONVERGED_RTOL`), ``active`` (limit names), ``force_peak``, ``susp_travel_peak``,
        ``tire_load_rms`` and other metrics of the optimal force at dt, the passive car's
        metrics on the same discretisation, the limits, road, solver and timings.
    """
    vehicle = vehicle or Vehicle()
    road = road if road is not None else Bump()
    limits = limits or BoundLimits()
    full = solve_bound(vehicle, road, limits, t_end=t_end, dt=dt, solver=solver)
    half = solve_bound(vehicle, road, limits, t_end=t_end, dt=full.dt / 2, solver=solver)
    passive = full.passive
    diff = abs(full.acc_rms - half.acc_rms)
    out = {"acc_rms": full.acc_rms, "acc_rms_half_dt": half.acc_rms, "dt": full.dt,
           "converged": bool(diff <= CONVERGED_RTOL * half.acc_rms),
           "relative_change_half_dt": diff / half.acc_rms if half.acc_rms > 0 else None,
           "active": full.active}
    out.update({k: full.metrics[k] for k in ("force_peak", "susp_travel_peak", "tire_load_rms",
                                             "acc_peak", "wheel_travel_peak", "force_rms",
                                             "tire_load_min")})
    out.update({"status": full.status, "tire_weight": full.tire_weight, "t_end": float(t_end),
                "limits": limits.as_dict(), "road": road.describe(), "vehicle": vehicle.name,
                "passive": {k: passive[k] for k in ("acc_rms", "tire_load_rms", "susp_travel_peak",
                                                    "tire_load_min")},
                "solver": solver, "casadi": _casadi_version(),
                "limits_at": "knots", "inputs": "piecewise-linear force and road between knots",
                "qp_solves": full.qp_solves + half.qp_solves,
                "seconds": full.seconds + half.seconds})
    return out, full
