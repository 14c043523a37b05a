"""The closed loop (plant + observer + law) integrated with CVODES, piece by piece along the road."""
from __future__ import annotations

import math
import numbers
import time
from collections import namedtuple
from dataclasses import dataclass, asdict

import casadi as ca
import numpy as np

from dobtune import _casadi, interrupt
from dobtune.errors import InputError, SimulationError
from dobtune.model.observer import OBSERVERS, Observer
from dobtune.model.road import Bump
from dobtune.model.vehicle import PARAMETER_NAMES, SymbolicCar, car_vector

#: integrands of the quadratures, in this order: body acceleration^2, force^2,
#: dynamic tire load^2, suspension travel^2
QUAD_NAMES = ("acc", "force", "tire_load", "travel")
#: signals evaluated on the output grid
#: Forward sensitivities are integrated as SENSITIVITY_SCALE * dx/dgains, far below abstol, so
#: that they do not enter CVODES's local error test (see DifferentiableSimulation).
SENSITIVITY_SCALE = 1e-6
#: The integrals (quadratures) are integrated as extra states holding QUAD_SCALE * integral:
#: as states they cost about a tenth of CVODES's quadrature interface (bench/bench_simulate.py), and
#: scaled this far below abstol / reltol they stay out of the local error test, like CVODES
#: quadratures without error control (the CasADi default).
QUAD_SCALE = 1e-12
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


#: One smooth road piece's integrator: the CasADi Function, the grid points it outputs, whether
#: its end is a grid point, and (sensitivity='states') the Function giving the extra parameters
#: it expects after [gains; cars] (None: none).
Segment = namedtuple("Segment", "F idx end_on_grid coef")


class _BufferedCall:
    """One road piece's integrator called through CasADi's zero-copy buffer interface.

    Inputs and outputs live in preallocated numpy arrays, so a call costs the integration and
    nothing else (no DM conversions, ~1.5 ms per simulation saved); the returned array (the
    states on the piece's output times) is overwritten by the next call.
    """

    def __init__(self, F, idx):
        self.F, self.idx = F, idx
        assert np.all(np.diff(idx) == 1), "a road piece's grid points must be consecutive"
        # the grid points a road piece outputs are consecutive: a slice copies without gathering
        self.cols = slice(int(idx[0]), int(idx[-1]) + 1) if len(idx) else slice(0, 0)
        self.n = len(idx)
        nz, nt = F.size1_in(0), F.size2_out(0)
        self.x0, self.p = np.zeros(nz), np.zeros(F.size1_in(2))
        xf = np.zeros(nz * nt)
        self.xf = xf.reshape((nz, nt), order="F")
        self.buf, self.run = F.buffer()
        self.buf.set_arg(0, memoryview(self.x0))
        self.buf.set_arg(2, memoryview(self.p))
        self.buf.set_res(0, memoryview(xf))

    def __call__(self, x0, p):
        self.x0[:] = x0
        self.p[:] = p
        self.run()
        interrupt.check()  # a signal during CVODES: the states are not a result
        return self.xf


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
            from dobtune.model.comfort import wk_filter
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
        # For this plant the signals are linear in [x; r]: S = C(gains, car) [x; r], evaluated
        # as one matrix product (here and in the tuning NLP, where it is far cheaper to
        # differentiate than a map over the grid).
        xr = ca.vertcat(x, r)
        self.signal_matrix_family = (ca.Function("C_family", [th, P], [ca.densify(ca.jacobian(sig, xr))],
                                                 ["gains", "car"], ["C"])
                                     if ca.is_linear(sig, xr) else None)
        cv = ca.DM(self.car)
        xdot, quad, sig = (ca.substitute(e, P, cv) for e in (xdot, quad, sig))
        self.rhs = ca.Function("rhs", [x, th, r], [xdot, quad], ["x", "gains", "r"], ["xdot", "quad"])
        self.signals = ca.Function("signals", [x, th, r], [sig], ["x", "gains", "r"], ["signals"])
        self._jac = ca.Function("A_cl", [th], [ca.substitute(ca.jacobian(xdot, x), ca.vertcat(x, r),
                                                             ca.DM.zeros(self.nx + 1))])
        self._signal_matrix = (ca.Function("C", [th], [ca.densify(ca.jacobian(sig, xr))])
                               if ca.is_linear(sig, xr) else None)
        self._segments = {}
        self._calls = {}
        self._road_on_grid = {}

    def closed_loop_matrix(self, gains):
        """A_cl with x' = A_cl x + (road terms): the loop is LTI for this plant."""
        return np.array(self._jac(gains.vector()), dtype=float)

    def segments(self, options, sensitivity=None, fresh=False, batch=1, quads=None, max_step=math.inf):
        """Integrators, one per smooth road piece, built once per (grid, tolerances); cached.

        On each piece CVODES's step is bounded by the road's :meth:`~dobtune.model.road.Road.max_step`
        there and by ``max_step`` (s), so no road feature is stepped over; the step budget
        grows by the number of steps that bound forces.

        Returns a list of :data:`Segment` (integrator, index of grid points it outputs, whether
        its last output time is a grid point, extra-parameter function). ``fresh`` builds new
        ones and does not cache them.

        Each integrator's state is z = [x; QUAD_SCALE * q]: the loop's states, then the
        integrals of the quadratures named in ``quads`` (from :data:`QUAD_NAMES`, default all),
        which start at 0 and run on from piece to piece. (With ``sensitivity`` 'forward' or
        'adjoint' the integrals are CVODES quadratures instead, which CasADi differentiates
        natively.)

        ``sensitivity`` is how CasADi differentiates the integrators ('forward', 'adjoint'), or
        'states': then the forward sensitivity equations to the 8 gains, S' = f_z S + f_gains,
        are written out and integrated by CVODES as part of the state, z becoming
        [z; vec(S)] with S = SENSITIVITY_SCALE * dz/dgains (see :class:`DifferentiableSimulation`).

        CVODES's error test is a root-mean-square over all components; the scaled integrals and
        sensitivities, far below abstol, would dilute it by sqrt(nz / nx), so both tolerances are
        divided by that: each state is integrated as accurately as in the bare loop.

        With ``batch`` = K > 1, each integrator carries K copies of the loop (the same gains,
        K car parameter vectors, states stacked car after car), so CVODES takes one step for
        all K cars at once (z = [x_1..x_K; q_1..q_K]). Its error test is a root-mean-square
        over all components, which would let one car's local error grow by up to sqrt(K): the
        same division by sqrt(nz / nx) covers it, so that every car is integrated at least as
        accurately as alone.
        """
        quads = tuple(self.quad_names if quads is None else quads)
        qsel = [self.quad_names.index(q) for q in quads]
        key = (options, sensitivity, batch, quads, max_step)
        if key in self._segments and not fresh:
            return self._segments[key]
        grid = options.grid()
        x, th, r, P = self._sym
        if batch > 1:
            nP = P.numel()
            x = ca.SX.sym("x", self.nx * batch)
            P = ca.SX.sym("cars", nP * batch)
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
                xdot = ca.vertcat(*(e[0] for e in parts))
                quad = ca.vertcat(*(e[1][qsel] for e in parts))
            else:
                xdot, quad = self.rhs_family(x, th, P, rp)
                quad = quad[qsel]
            if sensitivity in ("forward", "adjoint"):
                # CasADi differentiates these itself: its own quadratures (forward and adjoint
                # sensitivities of quadratures are native to CVODES; as states they made the
                # adjoint NLP's construction several times slower)
                z, zdot = x, xdot
            else:
                q = ca.SX.sym("q", quad.numel())  # holds QUAD_SCALE * the integrals
                z, zdot = ca.vertcat(x, q), ca.vertcat(xdot, QUAD_SCALE * quad)
            if sensitivity == "states":
                S = ca.SX.sym("S", z.numel(), th.numel())  # holds SENSITIVITY_SCALE * dz/dgains
                zdot = ca.vertcat(zdot, ca.vec(ca.mtimes(ca.jacobian(zdot, z), S)
                                               + SENSITIVITY_SCALE * ca.jacobian(zdot, th)))
                z = ca.vertcat(z, ca.vec(S))
            par = ca.vertcat(th, P)
            dae = {"x": z, "p": par, "t": t, "ode": zdot}
            coef = None
            if sensitivity == "states":
                # The sensitivity equations are full of gain- and car-only subexpressions (the
                # entries of df/dx and df/dgains): computed once per integration and passed as
                # parameters instead of at every right-hand-side and Jacobian evaluation (the
                # same operations on the same values, so the same results)
                ode, syms, vals = ca.extract_parametric(zdot, par)
                if syms:
                    dae.update(p=ca.vertcat(par, *syms), ode=ode)
                    coef = ca.Function(f"coef{len(segs)}", [par], [ca.vertcat(*vals)])
            if sensitivity in ("forward", "adjoint"):
                dae["quad"] = quad
            dil = math.sqrt(z.numel() / self.nx)  # see the docstring: error-test dilution
            h = min(self.road.max_step(i), max_step)
            budget = options.max_num_steps + (math.ceil((b - a) / h) if math.isfinite(h) else 0)
            F = _casadi.integrator(f"seg{len(segs)}", dae, a, tout, reltol=options.reltol / dil,
                                   abstol=options.abstol / dil, max_num_steps=budget, max_step=h,
                                   sensitivity=None if sensitivity == "states" else sensitivity)
            segs.append(Segment(F, np.array(idx, dtype=int), end_on_grid, coef))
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
        n, nz = x0.numel(), segs[0].F.size1_in(0)
        cols, zk, q = [x0], ca.vertcat(x0, ca.MX.zeros(nz - n)), 0
        for seg in segs:
            res = seg.F(x0=zk, p=ca.vertcat(th, car))
            zf = res["xf"]
            cols.append(zf[:n, : len(seg.idx)])
            zk = zf[:, -1]
            if seg.F.size1_out(2):  # CVODES quadratures (see segments)
                q = q + res["qf"][:, -1]
        return ca.hcat(cols), (q if nz == n else zk[n:] / QUAD_SCALE)

    def simulate(self, gains, options=None, x0=None, fresh=False, max_step=math.inf):
        """Integrate from x0 (zero by default) over [0, T].

        ``fresh`` uses newly built integrators (for independent checks); ``max_step`` (s)
        bounds CVODES's step on every piece, beyond the road's own bounds (see :meth:`segments`).

        Raises
        ------
        SimulationError
            When CVODES fails or returns non-finite values.
        """
        options = options or SimOptions()
        grid = options.grid()
        th = gains.vector()
        pv = np.concatenate([th, self.car])
        nx = self.nx
        zk = np.zeros(nx + len(self.quad_names))
        if x0 is not None:
            zk[:nx] = np.asarray(x0, dtype=float)
        X = np.empty((nx, grid.size))
        X[:, 0] = zk[:nx]
        stats = {"nsteps": 0, "nfevals": 0, "netfails": 0, "nlinsetups": 0, "pieces": 0}
        t0 = time.perf_counter()
        ckey = options if max_step == math.inf else (options, max_step)
        calls = self._calls.get(ckey) if not fresh else None
        if calls is None:
            calls = [_BufferedCall(seg.F, seg.idx)
                     for seg in self.segments(options, fresh=fresh, max_step=max_step)]
            if not fresh:
                self._calls[ckey] = calls
        for call in calls:
            try:
                zf = call(zk, pv)
            except RuntimeError as err:
                interrupt.check()  # an interrupt is no CVODES failure (no refused design)
                raise SimulationError(f"CVODES failed: {str(err).splitlines()[-1][:200]}") from None
            X[:, call.cols] = zf[:nx, : call.n]
            zk = zf[:, -1].copy()
            st = call.buf.stats()
            for k in ("nsteps", "nfevals", "netfails", "nlinsetups"):
                stats[k] += int(st.get(k, 0))
            stats["pieces"] += 1
        stats["seconds"] = time.perf_counter() - t0
        q = zk[nx:] / QUAD_SCALE
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(q))):
            raise SimulationError("CVODES returned non-finite values")
        gkey = (options.t_end, options.dt)
        if gkey not in self._road_on_grid:
            self._road_on_grid[gkey] = np.asarray(self.road(grid), dtype=float)
        road = self._road_on_grid[gkey].copy()
        if self._signal_matrix is not None:
            S = self._signal_matrix(th).full() @ np.vstack([X, road])
        else:
            S = np.array(self.signals.map(grid.size)(X, th, road.reshape(1, -1)), dtype=float)
        signals = {k: S[i] for i, k in enumerate(self.signal_names)}
        return Trajectory(grid, X, signals, road, dict(zip(self.quad_names, q)), stats, options, gains)


class _GainsCallback(ca.Callback):
    """A CasADi callback of the 8 gains (its first input) returning numpy arrays from
    ``_outputs(gains)``; through ``eval_buffer`` CasADi hands over its own buffers, so the large
    outputs are written in place instead of being converted to DM."""

    def eval(self, arg):
        interrupt.check()  # after a signal every evaluation fails, so IPOPT returns at once
        return list(self._outputs(np.array(arg[0], dtype=float).ravel()))

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        interrupt.check()
        theta = np.frombuffer(arg[0], dtype=np.float64).copy()
        for a, r in zip(self._outputs(theta), res):
            if r is not None:  # None: an output nobody asked for
                np.frombuffer(r, dtype=np.float64)[:] = np.ravel(a, order="F")
        return 0


class DifferentiableSimulation(_GainsCallback):
    """gains -> (X [nx, N*K], Q [nq, K]) for K cars from rest, as a CasADi function whose
    Jacobian is computed by CVODES integrating the forward sensitivity equations.

    The same layout as ``ClosedLoop.symbolic(..., family=True).map(K)``: X holds the states on
    the grid car after car, Q the quadratures at T (those named in ``quads``, default all).
    With ``signals`` (names from :data:`SIGNALS`), the first output holds those signals
    instead of the states, [len(signals), N*K]: for this plant they are C(gains, car) [x; r],
    computed here with their sensitivities C dx/dgains + dC/dgains [x; r], so the NLP's graph
    handles 2 rows per grid point instead of nx. With ``aggregate`` = (rho, scales) as well
    (scales [len(signals), K]), the first output is instead, per signal and car, the
    Kreisselmeier-Steinhauser aggregate KS(v) = logsumexp(rho [v; -v]) / rho of v = signal /
    scale over the grid, [len(signals), K], and its gradient sum_t w_t dv_t/dgains is
    contracted over time in numpy (w: the softmax weights), so the NLP never handles grid-sized
    arrays at all.

    Evaluating it runs the batched integrators of :meth:`ClosedLoop.segments`. Its Jacobian
    runs them with ``sensitivity='states'``: S = d[x; q]/dgains (8 columns; q the integrals)
    is integrated with the states, in one CVODES run that returns exactly the blocks the NLP
    needs. CasADi's own forward differentiation of an integrator solves the same equations
    at about twice the cost (bench/bench_tune.py).

    S is carried as :data:`SENSITIVITY_SCALE` * S, which keeps it out of CVODES's local error
    test (the effect of CVODES's errconS = false), and the tolerances are tightened for the
    error test's dilution (see :meth:`ClosedLoop.segments`): the steps are those the states
    need (the same as a values-only run), and the sensitivities' accuracy follows the state
    tolerances (tests check them against central differences and against CasADi's own
    forward sensitivities).

    The last evaluation is remembered by its exact input: IPOPT evaluates g at a point and
    then asks for the Jacobian there, and CasADi evaluates this function again before calling
    the Jacobian; that second simulation is answered from memory. With ``eager_jacobian``
    set, every evaluation integrates states and sensitivities together and remembers the
    Jacobian too, so value and Jacobian at a point cost one integration instead of two (IPOPT
    asks for the Jacobian at most points where it evaluates g, bench/bench_tune.py (d) prints
    the counts; TuningNLP.solve turns
    it on for the solver's run only). ``eager_jacobian`` may also be a predicate of the gains:
    the NLP speculates only on designs within the gain cap, since far beyond it CVODES can
    grind through its whole step budget on the augmented system (seconds) where the
    values-only run fails in milliseconds.

    Parameters
    ----------
    loop : ClosedLoop
    options : SimOptions
    cars : array (5, K)
        Car parameter vectors (:data:`dobtune.model.vehicle.PARAMETER_NAMES` order).
    quads : sequence of str, optional
    signals : sequence of str, optional
    aggregate : (float, array (len(signals), K)), optional
    """

    def __init__(self, loop, options, cars, quads=None, signals=None, aggregate=None,
                 name="closed_loop_sim"):
        _GainsCallback.__init__(self)
        self.loop, self.options = loop, options
        self.cars = np.asarray(cars, dtype=float).reshape(len(PARAMETER_NAMES), -1, order="F")
        self.K = self.cars.shape[1]
        self.N = options.grid().size
        self.quads = tuple(loop.quad_names if quads is None else quads)
        self.nx, self.nq = loop.nx, len(self.quads)
        self.signals = tuple(signals) if signals else None
        self.ny = self.nx
        if self.signals:
            if loop.signal_matrix_family is None:
                raise ValueError("signals need outputs linear in [x; r]")
            x, th, r, P = loop._sym
            C = loop.signal_matrix_family(th, P)[[loop.signal_names.index(n) for n in self.signals], :]
            self._C = ca.Function("C_rows", [th, P], [C, ca.jacobian(ca.vec(C), th)])
            self._road = np.asarray(loop.road(options.grid()), dtype=float).ravel()
            self.ny = len(self.signals)
        self.aggregate = None
        if aggregate is not None:
            if not self.signals:
                raise ValueError("an aggregate needs signals")
            rho, scales = aggregate
            self.aggregate = (float(rho), np.asarray(scales, dtype=float).reshape(self.ny, self.K))
        self._jac = None
        self._memo = None  # (input bytes, outputs, Jacobian blocks or None) of the last evaluation
        self.eager_jacobian = False
        self.construct(name, {})

    def _run(self, theta, sensitivity):
        """Integrate from rest: (Z, the integrator's state on the grid [nz, N]; its final value)."""
        key = (self.options, sensitivity, self.K, self.quads)
        calls = self.loop._calls.get(key)
        pv = np.concatenate([theta, self.cars.ravel(order="F")])
        if calls is None:
            segs = self.loop.segments(self.options, sensitivity, batch=self.K, quads=self.quads)
            calls = self.loop._calls[key] = [(_BufferedCall(seg.F, seg.idx), seg.coef) for seg in segs]
        nz = calls[0][0].x0.size
        Z = np.empty((nz, self.N))
        Z[:, 0] = 0.0
        zk = np.zeros(nz)
        for call, coef in calls:
            p = pv if coef is None else np.concatenate([pv, np.asarray(coef(pv), dtype=float).ravel()])
            zf = call(zk, p)
            Z[:, call.cols] = zf[:, : call.n]
            zk = zf[:, -1].copy()
        return Z, zk

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 2

    def get_name_in(self, i):
        return "gains"

    def get_name_out(self, i):
        return ("X", "Q")[i]

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(8, 1)

    def get_sparsity_out(self, i):
        if i == 1:
            return ca.Sparsity.dense(self.nq, self.K)
        return ca.Sparsity.dense(self.ny, self.K if self.aggregate else self.N * self.K)

    def _outputs(self, theta):
        key = theta.tobytes()
        if self._memo is None or self._memo[0] != key:
            eager = self.eager_jacobian
            eager = bool(eager(theta) if callable(eager) else eager)
            Z, q = self._run(theta, "states" if eager else None)
            self._memo = (key, *self._blocks(theta, Z, q, eager))
        return self._memo[1]

    def jacobian_blocks(self, theta):
        """(dvec(X)/dgains, dvec(Q)/dgains) at ``theta``, from memory when it was evaluated there
        with ``eager_jacobian``; otherwise one integration of states and sensitivities."""
        key = theta.tobytes()
        if self._memo is not None and self._memo[0] == key and self._memo[2] is not None:
            return self._memo[2]
        self._memo = (key, *self._blocks(theta, *self._run(theta, "states"), True))
        return self._memo[2]

    def _blocks(self, theta, Z, zT, jacobian):
        """(outputs, Jacobian blocks or None) from an integration (see :meth:`ClosedLoop.segments`):
        its state on the grid Z and at T, zT. Rows: states car after car (n), the scaled
        integrals car after car (nq), then (``sensitivity='states'``) vec of the (n + nq, 8)
        matrix SENSITIVITY_SCALE * d[x; QUAD_SCALE q]/dgains."""
        nx, K, N = self.nx, self.K, self.N
        n, nq = nx * K, self.nq * K
        nz = n + nq
        Q = (zT[n:nz] / QUAD_SCALE).reshape(K, self.nq).T
        S = JQ = None
        if jacobian:
            S = Z[nz:].reshape(8, nz, N)[:, :n].reshape(8, K, nx, N)            # [gain, car, state, time]
            JQ = zT[nz:].reshape(8, nz)[:, n:].T * (1.0 / (SENSITIVITY_SCALE * QUAD_SCALE))  # row = quad + nq*car
        if not self.signals:
            out = np.hstack([Z[k * nx:(k + 1) * nx] for k in range(K)])
            if not jacobian:
                return (out, Q), None
            return (out, Q), (self._grid_jacobian(S * (1.0 / SENSITIVITY_SCALE)), JQ)
        XR = np.empty((K, nx + 1, N))
        XR[:, :nx] = Z[:n].reshape(K, nx, N)
        XR[:, nx] = self._road
        C, dC = zip(*(self._C(theta, self.cars[:, k]) for k in range(K)))
        C = np.array([np.array(c, dtype=float) for c in C])                    # [car, signal, nx+1]
        # vec(C) is column-major: dC/dgains as [car, column j of C, signal, gain]
        dC = np.array([np.array(d, dtype=float).reshape(nx + 1, self.ny, 8) for d in dC])
        Y = np.matmul(C, XR)                                                    # [car, signal, time]
        if self.aggregate:
            ks, J = self._aggregate(C, dC, Y, XR, S, jacobian)
            return (ks, Q), (None if J is None else (J, JQ))
        out = np.ascontiguousarray(Y.transpose(1, 0, 2)).reshape(self.ny, K * N)
        if not jacobian:
            return (out, Q), None
        # dY/dgains = C_x dx/dgains + dC/dgains [x; r]
        dY = (np.matmul(C[None, :, :, :nx], S) * (1.0 / SENSITIVITY_SCALE)
              + np.matmul(dC.transpose(3, 0, 2, 1), XR[None]))                 # [gain, car, signal, time]
        return (out, Q), (self._grid_jacobian(dY), JQ)

    @staticmethod
    def _grid_jacobian(D):
        """[gain, car, row, time] -> the Jacobian of the grid output, row = output row + rows *
        (time + N*car); built column-major ([gain, car, time, row] in memory), CasADi's own
        layout, so handing it over is one plain copy."""
        return D.transpose(0, 1, 3, 2).reshape(8, -1).T

    def _aggregate(self, C, dC, Y, XR, S, jacobian):
        """KS aggregates of the scaled signals [signal, car] and (``jacobian``, else None) their
        Jacobian, row = signal + ny*car."""
        nx = self.nx
        rho, scales = self.aggregate
        V = Y / scales.T[:, :, None]                              # [car, signal, time]
        m = np.max(np.abs(V), axis=2, keepdims=True)
        ep, em = np.exp(rho * (V - m)), np.exp(rho * (-V - m))    # both <= 1: no overflow
        tot = np.sum(ep + em, axis=2, keepdims=True)
        ks = (m + np.log(tot) / rho)[:, :, 0]                     # [car, signal]
        if not jacobian:
            return ks.T, None
        # dKS/dgains = sum_t w_t dv_t/dgains, w = (e+ - e-)/total; contract over time first:
        # sum_t w_t (C_x dx_t/dgains + dC/dgains [x_t; r_t]) / scale
        W = (ep - em) / tot / scales.T[:, :, None]                # [car, signal, time]
        SW = np.einsum("gknt,kst->gksn", S, W) * (1.0 / SENSITIVITY_SCALE)  # [gain, car, signal, state]
        XW = np.einsum("knt,kst->ksn", XR, W)                     # [car, signal, nx+1]
        J = (np.einsum("ksn,gksn->gks", C[:, :, :nx], SW)
             + np.einsum("kjsg,ksj->gks", dC, XW))                # [gain, car, signal]
        return ks.T, J.reshape(8, -1).T

    def forget(self):
        """Drop the remembered last evaluation (benchmarks time cold evaluations with it)."""
        self._memo = None

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _SimulationJacobian(self, name, opts)  # CasADi does not own it: keep it
        return self._jac


class _SimulationJacobian(_GainsCallback):
    """(gains, X, Q) -> (dvec(X)/dgains, dvec(Q)/dgains) of a DifferentiableSimulation (X: its
    first output, states or signals)."""

    def __init__(self, sim, name, opts):
        _GainsCallback.__init__(self)
        self.sim = sim
        self.construct(name, opts)

    def get_n_in(self):
        return 3

    def get_n_out(self):
        return 2

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(8, 1) if i == 0 else self.sim.get_sparsity_out(i - 1)

    def get_sparsity_out(self, i):
        s = self.sim
        return ca.Sparsity.dense(s.get_sparsity_out(i).numel(), 8)

    def _outputs(self, theta):
        return self.sim.jacobian_blocks(theta)

