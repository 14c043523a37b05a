"""The closed loop (plant + observer + law) integrated with CVODES, piece by piece along the road."""
from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, asdict

import casadi as ca
import numpy as np

from . import _casadi
from .errors import InputError, SimulationError
from .observer import OBSERVERS, Observer
from .road import Bump
from .vehicle import PARAMETER_NAMES, SymbolicCar, car_vector

#: integrands of the quadratures, in this order: body acceleration^2, force^2,
#: dynamic tire load^2, suspension travel^2
QUAD_NAMES = ("acc", "force", "tire_load", "travel")
#: signals evaluated on the output grid
SIGNALS = ("acc", "force", "body", "wheel", "travel", "tire_load", "dhat1", "dhat2")


@dataclass(frozen=True)
class SimOptions:
    """Horizon, output grid and CVODES settings; recorded with every result.

    Attributes
    ----------
    t_end : float
        Horizon T, s (metrics are over [0, T]).
    dt : float
        Output grid spacing, s (peaks are taken on this grid).
    reltol, abstol : float
        CVODES relative and absolute tolerances.
    max_num_steps : int
        CVODES step limit per road piece.
    """

    t_end: float = 3.0
    dt: float = 1e-3
    reltol: float = 1e-8
    abstol: float = 1e-10
    max_num_steps: int = 100000

    def __post_init__(self):
        for k in ("t_end", "dt", "reltol", "abstol"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v <= 0:
                raise InputError(key=k.replace("_", "-"), expected="a positive number", found=repr(v))
        if self.dt > self.t_end:
            raise InputError(key="dt", expected=f"at most t_end = {self.t_end}", found=repr(self.dt))

    def grid(self):
        n = int(round(self.t_end / self.dt))
        return np.linspace(0.0, self.t_end, n + 1) if abs(n * self.dt - self.t_end) < 1e-9 * self.t_end \
            else np.append(np.arange(0.0, self.t_end, self.dt), self.t_end)

    def tighter(self, factor=100.0):
        """The same settings with both tolerances divided by ``factor``."""
        return SimOptions(self.t_end, self.dt, self.reltol / factor, self.abstol / factor,
                          self.max_num_steps * 4)

    def as_dict(self):
        return asdict(self)


@dataclass
class Trajectory:
    """What one simulation computed.

    Attributes
    ----------
    time : ndarray (N,)
        Output grid, s.
    states : ndarray (nx, N)
        y1..y4 then the observer state p (if any).
    signals : dict of ndarray (N,)
        :data:`SIGNALS` on the grid, SI units.
    road : ndarray (N,)
        r on the grid, m.
    integrals : dict of float
        Time integrals over [0, T] of the squares in :data:`QUAD_NAMES` (from quadratures).
    stats : dict
        CVODES statistics summed over the road pieces, and wall time.
    options : SimOptions
    gains : Gains
    """

    time: np.ndarray
    states: np.ndarray
    signals: dict
    road: np.ndarray
    integrals: dict
    stats: dict
    options: SimOptions
    gains: object


class ClosedLoop:
    """Plant + observer + law for one design, one car and one road.

    Parameters
    ----------
    design : Design
        The controller (derived for its own ``design.vehicle``).
    plant : Vehicle, optional
        The car that is driven; defaults to the design car.
    observer : {'nominal', 'printed'}
        Observer form (used by dobc only).
    road : Road
        Defaults to the paper's bump.
    """

    def __init__(self, design, plant=None, observer="nominal", road=None, weighting=None):
        if weighting not in (None, "wk"):
            raise InputError(key="weighting", expected="wk or none", found=repr(weighting))
        self.weighting = weighting
        self.design = design
        self.plant = plant if plant is not None else design.vehicle
        self.road = road if road is not None else Bump()
        if observer not in OBSERVERS:
            raise InputError(key="observer", expected=" | ".join(OBSERVERS), found=repr(observer))
        self.observer = Observer(design.vehicle, observer) if design.uses_observer else None
        self.nx_loop = 4 + (2 if self.observer else 0)
        Aw = Bw = Cw = Dw = None
        if weighting == "wk":
            from .comfort import wk_filter
            Aw, Bw, Cw, Dw = wk_filter()
        self.nx = self.nx_loop + (Aw.shape[0] if Aw is not None else 0)
        x = ca.SX.sym("x", self.nx)
        th = ca.SX.sym("gains", 8)
        r = ca.SX.sym("r")
        y = x[:4]
        if self.observer:
            p = x[4:6]
            dhat = self.observer.estimate(y, p, th[4:6])
        else:
            dhat = ca.SX.zeros(2)
        u = design.law(y, dhat, th)
        # The plant's parameters are symbols of the integrator, so one integrator serves every
        # car variant (robust tuning maps it over them); the design and observer stay nominal.
        P = ca.SX.sym("car", len(PARAMETER_NAMES))
        car = SymbolicCar(P)
        ydot = car.dynamics(y, u, ca.vertcat(r, r))
        xdot = ca.vertcat(ydot, self.observer.dynamics(y, p, u, th[4:6])) if self.observer else ydot
        out = car.outputs(y, u, r)
        quads = [out["acc"] ** 2, u ** 2, out["tire_load"] ** 2, out["travel"] ** 2]
        sigs = [out["acc"], u, out["body"], out["wheel"], out["travel"], out["tire_load"], dhat[0], dhat[1]]
        self.quad_names, self.signal_names = list(QUAD_NAMES), list(SIGNALS)
        if Aw is not None:
            xw = x[self.nx_loop:]
            xdot = ca.vertcat(xdot, ca.mtimes(ca.DM(Aw), xw) + ca.DM(Bw) * out["acc"])
            acc_wk = ca.mtimes(ca.DM(Cw), xw) + float(Dw[0, 0]) * out["acc"]
            quads.append(acc_wk ** 2)
            sigs.append(acc_wk)
            self.quad_names.append("acc_wk")
            self.signal_names.append("acc_wk")
        quad, sig = ca.vertcat(*quads), ca.vertcat(*sigs)
        self._sym = (x, th, r, P)
        self.car = car_vector(self.plant)
        self.rhs_family = ca.Function("rhs_family", [x, th, P, r], [xdot, quad],
                                      ["x", "gains", "car", "r"], ["xdot", "quad"])
        self.signals_family = ca.Function("signals_family", [x, th, P, r], [sig],
                                          ["x", "gains", "car", "r"], ["signals"])
        cv = ca.DM(self.car)
        xdot, quad, sig = (ca.substitute(e, P, cv) for e in (xdot, quad, sig))
        self.rhs = ca.Function("rhs", [x, th, r], [xdot, quad], ["x", "gains", "r"], ["xdot", "quad"])
        self.signals = ca.Function("signals", [x, th, r], [sig], ["x", "gains", "r"], ["signals"])
        self._jac = ca.Function("A_cl", [th], [ca.substitute(ca.jacobian(xdot, x), ca.vertcat(x, r),
                                                             ca.DM.zeros(self.nx + 1))])
        # For this plant the signals are linear in [x; r]: evaluate them as one matrix product.
        xr = ca.vertcat(x, r)
        self._signal_matrix = (ca.Function("C", [th], [ca.densify(ca.jacobian(sig, xr))])
                               if ca.is_linear(sig, xr) else None)
        self._segments = {}

    def closed_loop_matrix(self, gains):
        """A_cl with x' = A_cl x + (road terms): the loop is LTI for this plant."""
        return np.array(self._jac(gains.vector()), dtype=float)

    def segments(self, options, sensitivity=None, fresh=False, batch=1):
        """Integrators, one per smooth road piece, built once per (grid, tolerances); cached.

        Returns a list of (integrator, index of grid points it outputs, whether its last output
        time is a grid point). ``fresh`` builds new ones and does not cache them.

        With ``batch`` = K > 1, each integrator carries K copies of the loop (the same gains,
        K car parameter vectors, states stacked car after car), so CVODES takes one step for
        all K cars at once. Its error test is a root-mean-square over all K*nx components,
        which would let one car's local error grow by up to sqrt(K); both tolerances are
        therefore divided by sqrt(K), so that every car is integrated at least as accurately
        as alone.
        """
        key = (options, sensitivity, batch)
        if key in self._segments and not fresh:
            return self._segments[key]
        grid = options.grid()
        x, th, r, P = self._sym
        if batch > 1:
            nP = P.numel()
            x = ca.SX.sym("x", self.nx * batch)
            P = ca.SX.sym("cars", nP * batch)
        tol = math.sqrt(batch)
        t = ca.SX.sym("t")
        segs = []
        for i, a, b in self.road.intervals(0.0, options.t_end):
            inside = np.nonzero((grid > a + 1e-12) & (grid < b - 1e-12))[0]
            end_on_grid = bool(np.any(np.abs(grid - b) <= 1e-12))
            idx = list(inside) + ([int(np.argmin(np.abs(grid - b)))] if end_on_grid else [])
            tout = [grid[k] for k in inside] + [b]
            rp = self.road.piece(i, t)
            if batch > 1:
                parts = [self.rhs_family(x[k * self.nx:(k + 1) * self.nx], th,
                                         P[k * nP:(k + 1) * nP], rp) for k in range(batch)]
                xdot, quad = ca.vertcat(*(e[0] for e in parts)), ca.vertcat(*(e[1] for e in parts))
            else:
                xdot, quad = self.rhs_family(x, th, P, rp)
            dae = {"x": x, "p": ca.vertcat(th, P), "t": t, "ode": xdot, "quad": quad}
            F = _casadi.integrator(f"seg{len(segs)}", dae, a, tout, reltol=options.reltol / tol,
                                   abstol=options.abstol / tol, max_num_steps=options.max_num_steps,
                                   sensitivity=sensitivity)
            segs.append((F, np.array(idx, dtype=int), end_on_grid))
        if not fresh:
            self._segments[key] = segs
        return segs

    def symbolic(self, options, sensitivity=None, family=False):
        """An MX Function (x0, gains) -> (X on the grid [nx, N], integrals at T) to differentiate.

        With ``family``, the car's parameters [Mb, Mus, Ka, Kt, Ca] are a third input
        (x0, gains, car), so the same function can be mapped over car variants.
        """
        x0 = ca.MX.sym("x0", self.nx)
        th = ca.MX.sym("gains", 8)
        car = ca.MX.sym("car", len(PARAMETER_NAMES)) if family else ca.MX(ca.DM(self.car))
        X, q = self._chain(self.segments(options, sensitivity), x0, th, car)
        if family:
            return ca.Function("closed_loop_family", [x0, th, car], [X, q],
                               ["x0", "gains", "car"], ["X", "Q"])
        return ca.Function("closed_loop", [x0, th], [X, q], ["x0", "gains"], ["X", "Q"])

    def symbolic_batch(self, options, ncars, sensitivity=None):
        """An MX Function (x0 [nx, K], gains, cars [5, K]) -> (X [nx, N*K], Q [nq, K]).

        The same layout as ``symbolic(..., family=True).map(K)``, computed by one batched
        integrator per road piece (see :meth:`segments`) instead of K separate integrations.
        """
        nx, K = self.nx, int(ncars)
        x0 = ca.MX.sym("x0", nx, K)
        th = ca.MX.sym("gains", 8)
        cars = ca.MX.sym("cars", len(PARAMETER_NAMES), K)
        X, q = self._chain(self.segments(options, sensitivity, batch=K), ca.vec(x0), th, ca.vec(cars))
        X = ca.horzcat(*(X[k * nx:(k + 1) * nx, :] for k in range(K)))
        return ca.Function("closed_loop_batch", [x0, th, cars], [X, ca.reshape(q, -1, K)],
                           ["x0", "gains", "cars"], ["X", "Q"])

    @staticmethod
    def _chain(segs, x0, th, car):
        """The road pieces' integrators one after the other: (X on the grid, integrals at T)."""
        cols, q, xk = [x0], 0, x0
        for F, idx, end_on_grid in segs:
            res = F(x0=xk, p=ca.vertcat(th, car))
            cols.append(res["xf"][:, : len(idx)])
            xk = res["xf"][:, -1]
            q = q + res["qf"][:, -1]
        return ca.hcat(cols), q

    def simulate(self, gains, options=None, x0=None, fresh=False):
        """Integrate from x0 (zero by default) over [0, T].

        ``fresh`` uses newly built integrators (for independent checks).

        Raises
        ------
        SimulationError
            When CVODES fails or returns non-finite values.
        """
        options = options or SimOptions()
        grid = options.grid()
        th = gains.vector()
        pv = np.concatenate([th, self.car])
        xk = np.zeros(self.nx) if x0 is None else np.asarray(x0, dtype=float)
        X = np.empty((self.nx, grid.size))
        X[:, 0] = xk
        q = np.zeros(len(self.quad_names))
        stats = {"nsteps": 0, "nfevals": 0, "netfails": 0, "nlinsetups": 0, "pieces": 0}
        t0 = time.perf_counter()
        for F, idx, end_on_grid in self.segments(options, fresh=fresh):
            try:
                res = F(x0=xk, p=pv)
            except RuntimeError as err:
                raise SimulationError(f"CVODES failed: {str(err).splitlines()[-1][:200]}") from None
            xf = np.array(res["xf"], dtype=float)
            X[:, idx] = xf[:, : len(idx)]
            xk = xf[:, -1]
            q += np.array(res["qf"], dtype=float)[:, -1]
            st = F.stats()
            for k in ("nsteps", "nfevals", "netfails", "nlinsetups"):
                stats[k] += int(st.get(k, 0))
            stats["pieces"] += 1
        stats["seconds"] = time.perf_counter() - t0
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(q))):
            raise SimulationError("CVODES returned non-finite values")
        road = np.asarray(self.road(grid), dtype=float)
        if self._signal_matrix is not None:
            S = np.array(self._signal_matrix(th), dtype=float) @ np.vstack([X, road])
        else:
            S = np.array(self.signals.map(grid.size)(X, th, road.reshape(1, -1)), dtype=float)
        signals = {k: S[i] for i, k in enumerate(self.signal_names)}
        return Trajectory(grid, X, signals, road, dict(zip(self.quad_names, q)), stats, options, gains)
