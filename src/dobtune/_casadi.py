"""Every CasADi call whose signature has changed between releases lives here.

CasADi 3.6 moved the integrator's time grid from options into arguments; 3.8 changed
``casadi.tools``. When the API moves again, this is the one file to touch.
"""
from __future__ import annotations

import contextlib
import math
import os
import sys

import casadi as ca
import numpy as np

from dobtune import interrupt as _interrupt

CASADI_VERSION = ca.__version__


def integrator(name, dae, t0, tout, *, reltol, abstol, max_num_steps=100000, sensitivity=None,
               max_step=math.inf, linear_solver=None):
    """A CVODES integrator on an output grid (CasADi >= 3.6 signature).

    Parameters
    ----------
    name : str
    dae : dict
        Keys 'x', 'p', 't', 'ode', 'quad' (SX).
    t0 : float
        Start time, s.
    tout : sequence of float
        Output times (> t0 or including t0), s.
    reltol, abstol : float
        CVODES tolerances.
    max_step : float
        The longest step CVODES may take, s (``max_step_size``; inf: unbounded).
    sensitivity : {'forward', 'adjoint'}, optional
        How the integrator is differentiated: 'forward' (default) lets CasADi propagate
        forward sensitivities; 'adjoint' asks it to prefer reverse mode (backward integration).
    linear_solver : {None, 'qr', 'csparse'}
        CasADi's solver of CVODES's Newton systems (I - gamma J) dz = b: None keeps CasADi's
        default, a sparse Householder QR ('qr'); 'csparse' is a sparse LU with partial
        pivoting. QR's rounding error is normwise (about machine epsilon times the largest
        component of the correction, in every component); LU's is row by row. A state whose
        components span more than ~1e12 (sensitivities integrated as states, see
        :meth:`dobtune.sim.loop.ClosedLoop.segments`) needs LU.
    """
    opts = {"reltol": reltol, "abstol": abstol, "max_num_steps": max_num_steps,
            "show_eval_warnings": False, "error_on_fail": True,
            # CVODES warns (t + h = t) when a design the optimiser visits is extremely stiff;
            # failures still raise, and results are checked independently.
            "disable_internal_warnings": True}
    if math.isfinite(max_step):
        opts["max_step_size"] = float(max_step)
    if linear_solver is not None:
        opts["linear_solver"] = linear_solver
    if sensitivity == "adjoint":
        opts.update({"ad_weight": 1.0, "ad_weight_sp": 1.0})
    elif sensitivity == "forward":
        opts.update({"ad_weight": 0.0, "ad_weight_sp": 0.0, "fsens_err_con": False})
    return ca.integrator(name, "cvodes", dae, float(t0), [float(t) for t in tout], opts)


def differentiated_by_jacobian(name, inputs, outputs):
    """A Function whose directional derivatives are always taken from its own Jacobian.

    CasADi differentiates a call node inside a larger graph with as many directions as the
    graph needs (forward mode with one direction per decision variable for an NLP's Jacobian),
    unless its heuristic (``jac_penalty``, default 2) prefers the call's full Jacobian. With
    ``jac_penalty`` 0 it always takes the Jacobian, and that Jacobian picks forward or reverse
    mode by its own shape: a call with few outputs of many inputs (a simulation's few rows of
    the gains) is differentiated in reverse mode, one adjoint sweep per output. The values are
    the same; only the cost differs (bench/bench_implementation.py).

    When the outputs have no more entries than the inputs, reverse mode is imposed
    (``ad_weight`` 1): CasADi's own estimate chose forward mode, one sweep per gain, for the
    sampled loop's bump rows (4 rows of 8 gains), measured 1.8x slower per Jacobian (12-14 ms
    against 22-25 ms a car on the mixed tuning through typical); the derivatives are the same
    to rounding.
    """
    opts = {"jac_penalty": 0}
    if sum(ca.MX(o).numel() for o in outputs) <= sum(ca.MX(i).numel() for i in inputs):
        opts["ad_weight"] = 1.0
    return ca.Function(name, inputs, outputs, opts)


def buffered(F):
    """CasADi's zero-copy buffer interface of Function ``F``: (buffer, run); the buffer's
    ``set_arg``/``set_res`` take memoryviews of preallocated arrays and ``stats()``."""
    return F.buffer()


def ipopt(name, nlp, options):
    """IPOPT through ``casadi.nlpsol``; ``options`` are nlpsol options (with an 'ipopt' sub-dict)."""
    return ca.nlpsol(name, "ipopt", nlp, options)


@contextlib.contextmanager
def silenced():
    """Discard what CasADi's C++ layer prints while the block runs.

    When an integrator fails inside the solver, CasADi writes the failing function's inputs to
    standard output; IPOPT treats the failure as an evaluation error and backs off, so the dump
    is noise (on stdout it would also corrupt ``--json`` output). Both standard output and
    standard error are silenced at the file-descriptor level; exceptions still propagate.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved + [devnull]:
            os.close(fd)


def qp_solver(name, plugin, h, a, options=None, tolerance=1e-10):
    """A QP solver through ``casadi.conic`` for the sparsity of Hessian ``h`` and constraint
    matrix ``a`` (scipy sparse or numpy); ``options`` are conic options of the plugin;
    ``tolerance`` HPIPM's residuals (res_g, res_b, res_d, res_m)."""
    opts = {"error_on_fail": False}
    if plugin == "hpipm":
        # CasADi hands HPIPM every bound, an infinite one as +-opts['inf']: with the variables and
        # rows scaled to order 1 a finite stand-in of 1e3 is never reached, and unlike 1e8 it
        # lets the complementarity residual converge
        opts["inf"] = 1e3
        opts["hpipm"] = {"iter_max": 200, "res_g_max": tolerance, "res_b_max": tolerance,
                         "res_d_max": tolerance, "res_m_max": tolerance, "mode": "robust"}
    elif plugin == "osqp":
        opts["osqp"] = {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 200000, "verbose": False}
    elif plugin == "highs":
        opts["highs"] = {"output_flag": False}
    opts.update(options or {})
    return ca.conic(name, plugin, {"h": _dm(h).sparsity(), "a": _dm(a).sparsity()}, opts)


def qp_solve(solver, h, g, a, lbx, ubx, lba, uba):
    """Solve the QP; returns (x as numpy, success flag)."""
    with silenced():
        sol = solver(h=_dm(h), g=g, a=_dm(a), lbx=lbx, ubx=ubx, lba=lba, uba=uba)
    ok = bool(solver.stats().get("success", False))
    return np.asarray(sol["x"]).ravel(), ok


def _dm(m):
    """A CasADi DM from a scipy sparse matrix (kept sparse) or a numpy array."""
    if hasattr(m, "tocsc"):
        c = m.tocsc()
        c.sort_indices()
        nr, nc = c.shape
        return ca.DM(ca.Sparsity(nr, nc, c.indptr.tolist(), c.indices.tolist()), c.data.tolist())
    return ca.DM(m)


class JacobianByCallback:
    """For a :class:`casadi.Callback` whose Jacobian is another callback, the class
    ``JACOBIAN(parent, name, opts)``: CasADi asks for it through ``get_jacobian`` and does not own
    Python callbacks, so the parent keeps it alive."""

    JACOBIAN = None

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = self.JACOBIAN(self, name, opts)
        return self._jac


class NumpyFunction(JacobianByCallback, ca.Callback):
    """A CasADi function of dense matrix inputs (``shapes``: their (rows, columns)) with one dense
    column output of ``n_out`` entries, computed in numpy by ``value(*inputs)``, its Jacobian by
    ``jacobian(*inputs)``: one [n_out, rows, columns] array per input (the derivative of each
    output entry in each input entry). No second derivatives (IPOPT with a limited-memory
    Hessian). CasADi does not own Python callbacks: the caller keeps this object alive."""

    def __init__(self, name, shapes, n_out, value, jacobian):
        ca.Callback.__init__(self)
        self.shapes, self.n_out, self.value, self.jacobian = [tuple(s) for s in shapes], int(n_out), value, jacobian
        self.construct(name, {})

    def get_n_in(self):
        return len(self.shapes)

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(*self.shapes[i])

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.n_out, 1)

    def eval(self, arg):
        _interrupt.check()  # after a signal every evaluation fails, so IPOPT returns at once
        return [np.asarray(self.value(*(np.array(a) for a in arg)), dtype=float)]



class _NumpyJacobian(ca.Callback):
    """(inputs..., output) -> the Jacobian blocks of a :class:`NumpyFunction`, one
    [n_out, rows * columns] per input (CasADi's column-major vec of the input)."""

    def __init__(self, parent, name, opts):
        ca.Callback.__init__(self)
        self.parent = parent
        self.construct(name, opts)

    def get_n_in(self):
        return len(self.parent.shapes) + 1

    def get_n_out(self):
        return len(self.parent.shapes)

    def get_sparsity_in(self, i):
        p = self.parent
        return p.get_sparsity_out(0) if i == len(p.shapes) else p.get_sparsity_in(i)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.parent.n_out, self.parent.get_sparsity_in(i).numel())

    def eval(self, arg):
        _interrupt.check()
        p = self.parent
        blocks = p.jacobian(*(np.array(a) for a in arg[:len(p.shapes)]))
        return [np.asarray(b, dtype=float).reshape(p.n_out, -1, order="F") for b in blocks]


NumpyFunction.JACOBIAN = _NumpyJacobian


class GainsCallback(ca.Callback):
    """A CasADi callback of the 8 gains (its first input) returning numpy arrays from
    ``_outputs(gains)``; through ``eval_buffer`` CasADi hands over its own buffers, so the large
    outputs are written in place instead of being converted to DM."""

    def eval(self, arg):
        _interrupt.check()  # after a signal every evaluation fails, so IPOPT returns at once
        return list(self._outputs(np.array(arg[0], dtype=float).ravel()))

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        _interrupt.check()
        theta = np.frombuffer(arg[0], dtype=np.float64).copy()
        for a, r in zip(self._outputs(theta), res):
            if r is not None:  # None: an output nobody asked for
                np.frombuffer(r, dtype=np.float64)[:] = np.ravel(a, order="F")
        return 0
