"""The closed loop (plant + observer + law) integrated with CVODES, piece by piece along the road.

May import the base and model layers and sim.trajectory.
"""
from __future__ import annotations

import math
import time
from collections import namedtuple

import casadi as ca
import numpy as np

from dobtune import _casadi, interrupt
from dobtune.errors import InputError, SimulationError
from dobtune.model.observer import OBSERVERS, Observer
from dobtune.model.road import Bump
from dobtune.model.vehicle import PARAMETER_NAMES, SymbolicCar, car_vector
from dobtune.sim.trajectory import SimOptions, Trajectory

#: integrands of the quadratures, in this order: body acceleration^2, force^2,
#: dynamic tire load^2, suspension travel^2
QUAD_NAMES = ("acc", "force", "tire_load", "travel")
#: signals evaluated on the output grid
#: Forward sensitivities are integrated as SENSITIVITY_SCALE * dx/dgains, far below abstol, so
#: that they do not enter CVODES's local error test (see DifferentiableSimulation).
SENSITIVITY_SCALE = 1e-6
#: The integrals (quadratures) are integrated as extra states holding QUAD_SCALE * integral:
#: as states they cost about a tenth of CVODES's quadrature interface (bench/bench_simulate.py).
#: Scaled this far, those in m^2/s^3 and m^2 s (acc, acc_wk, travel) stay below abstol, out of the
#: local error test, like CVODES quadratures without error control (the CasADi default); those in
#: N^2 s (force, tire_load: 1e4-1e6) become 1e-8-1e-6 and take part in it.
QUAD_SCALE = 1e-12
#: CasADi's solver of CVODES's Newton systems (I - gamma J) dz = b when the sensitivities are
#: integrated as states: a sparse LU with partial pivoting. CasADi's default, a Householder QR,
#: leaves an error of about machine epsilon times the largest component of dz in every component
#: (normwise backward stability). The augmented state spans some 16 orders of magnitude (states
#: ~1; QUAD_SCALE * the tire-load integral ~1e-7; SENSITIVITY_SCALE * QUAD_SCALE * d(acc
#: integral)/dgain ~1e-22): with QR the acceleration integral's sensitivity on skyhook came out
#: -0.264 against -0.208 by central differences once the tire-load integral was integrated
#: beside it, an absolute error of ~1e-23 whatever QUAD_SCALE (1e-18 gave 1e5 times the value).
#: LU's error is row by row: an integral's row is an identity column that is never a pivot, so
#: the smallest rows keep the relative accuracy of the largest (tests/sim/test_sensitivity.py, every
#: combination of integrals against central differences). Values-only integrations keep QR:
#: their components span ~1e12, where QR's error stays below 1e-11 relative, and their results
#: are unchanged.
SENSITIVITY_LINEAR_SOLVER = "csparse"
#: the most integrator sets (and buffered calls) one loop keeps (oldest dropped first)
_MAX_CACHED = 16
SIGNALS = ("acc", "force", "body", "wheel", "travel", "tire_load", "dhat1", "dhat2")


#: One smooth road piece's integrator: the CasADi Function, the grid points it outputs, whether
#: its end is a grid point, and the Function giving the extra parameters it expects after
#: [gains; cars] (the right-hand side's gain- and car-only subexpressions; None: none, as with
#: sensitivity 'forward' or 'adjoint').
Segment = namedtuple("Segment", "F idx end_on_grid coef")


def _parametric(z, t, ode, par, n):
    """(the DAE dict of states ``z``, time ``t`` and right-hand side ``ode`` of the parameters
    ``par``; its extra-parameter Function or None), ``n`` numbering the Function.

    The right-hand side is full of gain- and car-only subexpressions (the closed loop's matrix
    entries; with sensitivities also those of df/dx and df/dgains): they are computed once per
    integration and passed as extra parameters instead of at every right-hand-side and
    Jacobian evaluation. The same operations on the same values, so the same results; about a
    fifth fewer instructions per right-hand side of a values-only simulation.
    """
    ode, syms, vals = ca.extract_parametric(ode, par)
    if not syms:
        return {"x": z, "p": par, "t": t, "ode": ode}, None
    coef = ca.Function(f"coef{n}", [par], [ca.vertcat(*vals)])
    return {"x": z, "p": ca.vertcat(par, *syms), "t": t, "ode": ode}, coef


def _remember(cache, key, value):
    """cache[key] = value, dropping the oldest entry when the cache holds _MAX_CACHED; returns value."""
    if len(cache) >= _MAX_CACHED:
        cache.pop(next(iter(cache)))
    cache[key] = value
    return value


class BufferedCall:
    """One road piece's integrator called through CasADi's zero-copy buffer interface.

    Inputs and outputs live in preallocated numpy arrays, so a call costs the integration and
    nothing else (no DM conversions, ~1.5 ms per simulation saved); the returned array (the
    states on the piece's output times) is overwritten by the next call. With ``coef`` (the
    segment's extra-parameter Function, :data:`Segment`) the call takes [gains; cars] and
    evaluates the extra parameters into the integrator's parameter buffer itself.
    """

    def __init__(self, F, idx, coef=None):
        self.F, self.idx = F, idx
        assert np.all(np.diff(idx) == 1), "a road piece's grid points must be consecutive"
        # the grid points a road piece outputs are consecutive: a slice copies without gathering
        self.cols = slice(int(idx[0]), int(idx[-1]) + 1) if len(idx) else slice(0, 0)
        self.n = len(idx)
        nz, nt = F.size1_in(0), F.size2_out(0)
        self.x0, self.p = np.zeros(nz), np.zeros(F.size1_in(2))
        xf = np.zeros(nz * nt)
        self.xf = xf.reshape((nz, nt), order="F")
        self.buf, self.run = _casadi.buffered(F)
        self.buf.set_arg(0, memoryview(self.x0))
        self.buf.set_arg(2, memoryview(self.p))
        self.buf.set_res(0, memoryview(xf))
        self.npar, self._coef = self.p.size, None
        if coef is not None:
            # [gains; cars] -> the extra parameters, written straight behind them
            self.npar = self.p.size - coef.nnz_out(0)
            cbuf, crun = _casadi.buffered(coef)
            cbuf.set_arg(0, memoryview(self.p[: self.npar]))
            cbuf.set_res(0, memoryview(self.p[self.npar:]))
            self._coef = (cbuf, crun)

    def __call__(self, x0, p):
        self.x0[:] = x0
        self.p[: self.npar] = p
        if self._coef is not None:
            self._coef[1]()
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
        # states: y[4], the observer's p[2], the law's own states (levelling: r_lp; a reference car), then Wk's
        self.nx_loop = 4 + (2 if self.observer else 0) + design.nc
        wk = None
        if weighting == "wk":
            from dobtune.model.comfort import wk_filter
            wk = wk_filter()
        self.nx = self.nx_loop + (wk[0].shape[0] if wk is not None else 0)
        xdot, quads, sigs = self._loop_expressions()
        self.quad_names, self.signal_names = list(QUAD_NAMES), list(SIGNALS)
        if wk is not None:
            xdot = self._append_weighting(wk, xdot, quads, sigs)
        self._build_functions(xdot, ca.vertcat(*quads), ca.vertcat(*sigs))
        self._segments = {}
        self._calls = {}
        self._road_on_grid = {}
        self._signal_buffer = None  # (buffer, run, input, output) of C(th), made on first use

    def _loop_expressions(self):
        """Symbols (kept as :attr:`symbols`) and the loop's expressions: (xdot, the quadratures'
        integrands in :data:`QUAD_NAMES` order, the signals in :data:`SIGNALS` order)."""
        x = ca.SX.sym("x", self.nx)
        th = ca.SX.sym("gains", self.design.n_gains)
        r = ca.SX.sym("r")
        y = x[:4]
        if self.observer:
            p = x[4:6]
            dhat = self.observer.estimate(y, p, th[4:6])
        else:
            dhat = ca.SX.zeros(2)
        xc = x[4 + (2 if self.observer else 0):self.nx_loop]
        u = self.design.force(y, dhat, th, xc)
        # The plant's parameters are symbols of the integrator, so one integrator serves every
        # car variant (robust tuning maps it over them); the design and observer stay nominal.
        P = ca.SX.sym("car", len(PARAMETER_NAMES))
        car = SymbolicCar(P)
        ydot = car.dynamics(y, u, ca.vertcat(r, r))
        xdot = ca.vertcat(ydot, self.observer.dynamics(y, p, u, th[4:6])) if self.observer else ydot
        if self.design.nc:
            xdot = ca.vertcat(xdot, self.design.controller_dynamics(dhat, xc, th))
        out = car.outputs(y, u, r)
        #: the symbols the loop's expressions are written in: states, gains, road, car parameters
        self.symbols = (x, th, r, P)
        quads = [out["acc"] ** 2, u ** 2, out["tire_load"] ** 2, out["travel"] ** 2]
        sigs = [out["acc"], u, out["body"], out["wheel"], out["travel"], out["tire_load"], dhat[0], dhat[1]]
        return xdot, quads, sigs

    def _append_weighting(self, wk, xdot, quads, sigs):
        """The ISO 2631-1 Wk filter of body acceleration as extra states; appends acc_wk to the
        quadratures and signals; returns the extended xdot."""
        Aw, Bw, Cw, Dw = wk
        acc = sigs[0]  # body acceleration (SIGNALS order)
        xw = self.symbols[0][self.nx_loop:]
        xdot = ca.vertcat(xdot, ca.mtimes(ca.DM(Aw), xw) + ca.DM(Bw) * acc)
        acc_wk = ca.mtimes(ca.DM(Cw), xw) + float(Dw[0, 0]) * acc
        quads.append(acc_wk ** 2)
        sigs.append(acc_wk)
        self.quad_names.append("acc_wk")
        self.signal_names.append("acc_wk")
        return xdot

    def _build_functions(self, xdot, quad, sig):
        """The CasADi functions of the loop: right-hand side and signals, for any car (family)
        and for the driven car, the signal matrix C and the closed-loop matrix A_cl."""
        x, th, r, P = self.symbols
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

    def cached_calls(self, key, build):
        """The buffered integrator calls cached under ``key``, made by ``build()`` the first time
        (a bounded cache: a loop serves a handful of grids and tolerances)."""
        calls = self._calls.get(key)
        if calls is None:
            calls = _remember(self._calls, key, build())
        return calls

    def _grid_and_road(self, options):
        """(the output grid, the road on it) of ``options``: fresh copies of arrays computed once
        per (T, dt) (the trajectory owns what it is given)."""
        key = (options.t_end, options.dt)
        if key not in self._road_on_grid:
            grid = options.grid()
            _remember(self._road_on_grid, key, (grid, np.asarray(self.road(grid), dtype=float)))
        grid, road = self._road_on_grid[key]
        return grid.copy(), road.copy()

    def _signal_matrix_at(self, th):
        """C(th) (numpy) of the signals' matrix, through CasADi's buffers (a plain call converts
        its input and output: most of its ~80 us)."""
        if self._signal_buffer is None:
            nr, nc = self._signal_matrix.size_out(0)
            arg, res = np.zeros(self._signal_matrix.nnz_in(0)), np.zeros(nr * nc)
            buf, run = _casadi.buffered(self._signal_matrix)
            buf.set_arg(0, memoryview(arg))
            buf.set_res(0, memoryview(res))
            self._signal_buffer = (buf, run, arg, res.reshape((nr, nc), order="F"))
        _, run, arg, res = self._signal_buffer
        arg[:] = th
        run()
        return res.copy()

    def closed_loop_matrix(self, gains):
        """A_cl with x' = A_cl x + (road terms): the loop is LTI for this plant."""
        return np.array(self._jac(self.design.loop_vector(gains)), dtype=float)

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

        With ``sensitivity='states'`` CVODES's Newton systems are solved by a sparse LU
        (:data:`SENSITIVITY_LINEAR_SOLVER`), not CasADi's default QR: see there.
        """
        quads = tuple(self.quad_names if quads is None else quads)
        key = (options, sensitivity, batch, quads, max_step)
        if key in self._segments and not fresh:
            return self._segments[key]
        grid = options.grid()
        t = ca.SX.sym("t")
        segs = []
        for i, a, b in self.road.intervals(0.0, options.t_end):
            inside = np.nonzero((grid > a + 1e-12) & (grid < b - 1e-12))[0]
            end_on_grid = bool(np.any(np.abs(grid - b) <= 1e-12))
            idx = list(inside) + ([int(np.argmin(np.abs(grid - b)))] if end_on_grid else [])
            tout = [grid[k] for k in inside] + [b]
            dae, coef = self._piece_dae(self.road.piece(i, t), t, sensitivity, batch, quads, len(segs))
            dil = math.sqrt(dae["x"].numel() / self.nx)  # see the docstring: error-test dilution
            h = min(self.road.max_step(i), max_step)
            budget = options.max_num_steps + (math.ceil((b - a) / h) if math.isfinite(h) else 0)
            F = _casadi.integrator(f"seg{len(segs)}", dae, a, tout, reltol=options.reltol / dil,
                                   abstol=options.abstol / dil, max_num_steps=budget, max_step=h,
                                   sensitivity=None if sensitivity == "states" else sensitivity,
                                   linear_solver=SENSITIVITY_LINEAR_SOLVER if sensitivity == "states" else None)
            segs.append(Segment(F, np.array(idx, dtype=int), end_on_grid, coef))
        if not fresh:
            _remember(self._segments, key, segs)
        return segs

    def _piece_dae(self, rp, t, sensitivity, batch, quads, n):
        """(the DAE dict of one road piece, road height ``rp`` of time ``t``; its extra-parameter
        Function or None), as :meth:`segments` describes; ``n`` numbers the Function."""
        x, th, r, P = self.symbols
        qsel = [self.quad_names.index(q) for q in quads]
        if batch > 1:
            nP = P.numel()
            x = ca.SX.sym("x", self.nx * batch)
            P = ca.SX.sym("cars", nP * batch)
            parts = [self.rhs_family(x[k * self.nx:(k + 1) * self.nx], th,
                                     P[k * nP:(k + 1) * nP], rp) for k in range(batch)]
            xdot = ca.vertcat(*(e[0] for e in parts))
            quad = ca.vertcat(*(e[1][qsel] for e in parts))
        else:
            xdot, quad = self.rhs_family(x, th, P, rp)
            quad = quad[qsel]
        par = ca.vertcat(th, P)
        if sensitivity in ("forward", "adjoint"):
            # CasADi differentiates these itself: its own quadratures (forward and adjoint
            # sensitivities of quadratures are native to CVODES; as states they made the
            # adjoint NLP's construction several times slower)
            return {"x": x, "p": par, "t": t, "ode": xdot, "quad": quad}, None
        q = ca.SX.sym("q", quad.numel())  # holds QUAD_SCALE * the integrals
        z, zdot = ca.vertcat(x, q), ca.vertcat(xdot, QUAD_SCALE * quad)
        if sensitivity != "states":
            # The right-hand side repeats subexpressions (the outputs that the quadratures
            # square are also terms of xdot): cse evaluates each once, the same operations on
            # the same values, so the same results bit for bit, with about 15% fewer
            # instructions in each of CVODES's right-hand-side calls (~5% of a simulation).
            # Only here: the sensitivity integrations keep their expressions (and their
            # derivatives' rounding) as they are.
            return _parametric(z, t, ca.cse(zdot), par, n)
        S = ca.SX.sym("S", z.numel(), th.numel())  # holds SENSITIVITY_SCALE * dz/dgains
        zdot = ca.vertcat(zdot, ca.vec(ca.mtimes(ca.jacobian(zdot, z), S)
                                       + SENSITIVITY_SCALE * ca.jacobian(zdot, th)))
        return _parametric(ca.vertcat(z, ca.vec(S)), t, zdot, par, n)

    def symbolic(self, options, sensitivity=None, family=False):
        """An MX Function (x0, gains) -> (X on the grid [nx, N], integrals at T) to differentiate.

        With ``family``, the car's parameters [Mb, Mus, Ka, Kt, Ca] are a third input
        (x0, gains, car), so the same function can be mapped over car variants.
        """
        x0 = ca.MX.sym("x0", self.nx)
        th = ca.MX.sym("gains", self.design.n_gains)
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
        th = ca.MX.sym("gains", self.design.n_gains)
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
        par = ca.vertcat(th, car)
        for seg in segs:
            res = seg.F(x0=zk, p=par if seg.coef is None else ca.vertcat(par, seg.coef(par)))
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
        grid, road = self._grid_and_road(options)
        th = self.design.loop_vector(gains)
        pv = np.concatenate([th, self.car])
        nx = self.nx
        zk = np.zeros(nx + len(self.quad_names))
        if x0 is not None:
            zk[:nx] = np.asarray(x0, dtype=float)
        # the states with the road below them, [X; r]: the signals' product takes it as it is
        XR = np.empty((nx + 1, grid.size))
        XR[nx] = road
        X = XR[:nx]
        X[:, 0] = zk[:nx]
        stats = {"nsteps": 0, "nfevals": 0, "netfails": 0, "nlinsetups": 0, "pieces": 0}
        t0 = time.perf_counter()
        ckey = options if max_step == math.inf else (options, max_step)
        def build():
            return [BufferedCall(seg.F, seg.idx, seg.coef)
                    for seg in self.segments(options, fresh=fresh, max_step=max_step)]

        calls = build() if fresh else self.cached_calls(ckey, build)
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
        if self._signal_matrix is not None:
            S = self._signal_matrix_at(th) @ XR
        else:
            S = np.array(self.signals.map(grid.size)(X, th, road.reshape(1, -1)), dtype=float)
        signals = {k: S[i] for i, k in enumerate(self.signal_names)}
        return Trajectory(grid, X, signals, road, dict(zip(self.quad_names, q)), stats, options, gains)
