"""The tuning NLP's differentiable simulation: a CasADi callback whose Jacobian CVODES computes
by integrating the forward sensitivity equations. May import the base and model layers and sim.loop.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from dobtune import _casadi
from dobtune.model.vehicle import PARAMETER_NAMES
from dobtune.sim.loop import QUAD_SCALE, SENSITIVITY_SCALE, BufferedCall


class DifferentiableSimulation(_casadi.JacobianByCallback, _casadi.GainsCallback):
    """gains -> (X [nx, N*K], Q [nq, K]) for K cars from rest, as a CasADi function whose
    Jacobian is computed by CVODES integrating the forward sensitivity equations.

    Build one of its three kinds, each with one meaning per output: :class:`StateSimulation`
    (states), :class:`SignalSimulation` (named signals) and :class:`AggregateSimulation` (their KS
    aggregates); the options below are what those pass on.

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
    runs them with ``sensitivity='states'``: S = d[x; q]/dgains (one column per gain; q the integrals)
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
        _casadi.GainsCallback.__init__(self)
        self.loop, self.options = loop, options
        self.ng = loop.design.n_gains  # the loop vector's length (8 for the recursion)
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
            x, th, r, P = loop.symbols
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
        pv = np.concatenate([theta, self.cars.ravel(order="F")])
        calls = self.loop.cached_calls(key, lambda: [
            BufferedCall(seg.F, seg.idx, seg.coef)
            for seg in self.loop.segments(self.options, sensitivity, batch=self.K, quads=self.quads)])
        nz = calls[0].x0.size
        Z = np.empty((nz, self.N))
        Z[:, 0] = 0.0
        zk = np.zeros(nz)
        for call in calls:
            zf = call(zk, pv)
            Z[:, call.cols] = zf[:, : call.n]
            zk = zf[:, -1].copy()
        return Z, zk

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 2

    def get_name_in(self, i):
        return "gains"

    @property
    def output(self):
        """What the first output holds: 'states' (X [nx, N*K]), 'signals' (Y [len(signals), N*K])
        or 'aggregates' (KS [len(signals), K]); the second is always Q [nq, K]."""
        return "aggregates" if self.aggregate else "signals" if self.signals else "states"

    def get_name_out(self, i):
        return ({"states": "X", "signals": "Y", "aggregates": "KS"}[self.output], "Q")[i]

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.ng, 1)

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
            S = Z[nz:].reshape(self.ng, nz, N)[:, :n].reshape(self.ng, K, nx, N)            # [gain, car, state, time]
            JQ = zT[nz:].reshape(self.ng, nz)[:, n:].T * (1.0 / (SENSITIVITY_SCALE * QUAD_SCALE))  # row = quad + nq*car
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
        dC = np.array([np.array(d, dtype=float).reshape(nx + 1, self.ny, self.ng) for d in dC])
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
        return D.transpose(0, 1, 3, 2).reshape(D.shape[0], -1).T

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
        return ks.T, J.reshape(self.ng, -1).T

    def forget(self):
        """Drop the remembered last evaluation (benchmarks time cold evaluations with it)."""
        self._memo = None


class _SimulationJacobian(_casadi.GainsCallback):
    """(gains, X, Q) -> (dvec(X)/dgains, dvec(Q)/dgains) of a DifferentiableSimulation (X: its
    first output, states or signals)."""

    def __init__(self, sim, name, opts):
        _casadi.GainsCallback.__init__(self)
        self.sim = sim
        self.construct(name, opts)

    def get_n_in(self):
        return 3

    def get_n_out(self):
        return 2

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.sim.ng, 1) if i == 0 else self.sim.get_sparsity_out(i - 1)

    def get_sparsity_out(self, i):
        s = self.sim
        return ca.Sparsity.dense(s.get_sparsity_out(i).numel(), s.ng)

    def _outputs(self, theta):
        return self.sim.jacobian_blocks(theta)


DifferentiableSimulation.JACOBIAN = _SimulationJacobian


class StateSimulation(DifferentiableSimulation):
    """gains -> (X [nx, N*K]: the closed loop's states on the grid, car after car; Q [nq, K]).

    One meaning per output: what :class:`DifferentiableSimulation` returns without ``signals``.
    """

    def __init__(self, loop, options, cars, *, quads=None, name="closed_loop_sim"):
        super().__init__(loop, options, cars, quads=quads, name=name)


class SignalSimulation(DifferentiableSimulation):
    """gains -> (Y [len(signals), N*K]: the named signals on the grid, car after car; Q [nq, K]).

    The signals must be linear in [x; r] (the closed loop's ``signal_matrix_family``).
    """

    def __init__(self, loop, options, cars, signals, *, quads=None, name="closed_loop_sim"):
        if not signals:
            raise ValueError("a SignalSimulation needs at least one signal")
        super().__init__(loop, options, cars, quads=quads, signals=signals, name=name)


class AggregateSimulation(DifferentiableSimulation):
    """gains -> (KS [len(signals), K]: the Kreisselmeier-Steinhauser aggregate over the grid of
    each signal / scale, per car; Q [nq, K]). ``scales`` is [len(signals), K]; ``rho`` the KS
    sharpness (the aggregate bounds the grid maximum from above within log(2N)/rho)."""

    def __init__(self, loop, options, cars, signals, rho, scales, *, quads=None, name="closed_loop_sim"):
        if not signals:
            raise ValueError("an AggregateSimulation needs at least one signal")
        super().__init__(loop, options, cars, quads=quads, signals=signals, aggregate=(rho, scales),
                         name=name)
