"""The loop's blocks as matrices: the car with its actuator (numbers), the estimator, observer
and law (CasADi expressions of the gains, continuous and sampled), and the Van Loan integral.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg as sla

#: performance signals, evaluated on the loop's states (SI units)
PERF_SIGNALS = ("acc", "force", "body", "wheel", "travel", "tire_load")


def _jac(expr, syms):
    return np.array(ca.Function("j", [], [ca.densify(ca.jacobian(expr, syms))])()["o0"], dtype=float)


def van_loan(F, Q, tau):
    """int_0^tau expm(F' s) Q expm(F s) ds: Van Loan's (1978) block exponential on a step short
    enough for it to be well conditioned (|F| tau <= 1), then doubled up to tau with
    W(2h) = W(h) + expm(F' h) W(h) expm(F h)."""
    n = F.shape[0]
    k = max(0, int(math.ceil(math.log2(max(np.linalg.norm(F, 1) * tau, 1e-300)))))
    h = tau / 2 ** k
    G = sla.expm(np.block([[-F.T, Q], [np.zeros((n, n)), F]]) * h)
    E = G[n:, n:]
    W = E.T @ G[:n, n:]
    for _ in range(k):
        W = W + E.T @ W @ E
        E = E @ E
    return W


@dataclass
class PlantBlock:
    """xc' = Ac xc + Bc uin + Ec r of the car and actuator, as the Jacobians of its right-hand
    side (P), its measured signals (M) and its performance signals (Y) in [xc; uin; r]."""

    nxc: int
    P: np.ndarray
    M: np.ndarray
    Y: np.ndarray


def plant_block(car, actuator, signals):
    """The :class:`PlantBlock` of ``car`` behind ``actuator``, measuring ``signals``."""
    nxc = 4 + (1 if actuator.bandwidth_hz else 0)
    xc, uin, r = ca.SX.sym("xc", nxc), ca.SX.sym("u"), ca.SX.sym("r")
    y = xc[:4]
    f = xc[4] if actuator.bandwidth_hz else uin
    xdot = car.dynamics(y, f, ca.vertcat(r, r))
    if actuator.bandwidth_hz:
        xdot = ca.vertcat(xdot, 2 * math.pi * actuator.bandwidth_hz * (uin - f))
    out = car.outputs(y, f, r)
    m = (car.Mb + car.Mus)
    xw = (y[0] - car.Mb * y[2]) / m
    wheel_acc = (car.Ka * y[2] + car.Ca * y[3] - f - car.Kt * (xw - r)) / car.Mus
    vw = (y[1] - car.Mb * y[3]) / m
    vs = (y[1] + car.Mus * y[3]) / m
    meas = {"body": out["body"], "wheel": out["wheel"], "body_vel": vs, "wheel_vel": vw,
            "body_acc": out["acc"], "wheel_acc": wheel_acc, "deflection": y[2], "force": f}
    perf = {**out, "force": f}
    v = ca.vertcat(xc, uin, r)
    return PlantBlock(nxc, _jac(ca.vertcat(xdot), v), _jac(ca.vertcat(*(meas[s] for s in signals)), v),
                      _jac(ca.vertcat(*(perf[s] for s in PERF_SIGNALS)), v))


def _estimator(design, sensors, m):
    """(xe, yhat, xe'): the law's inputs y reconstructed from the measurements m with the
    design car's masses (full set: algebraic; practical set: the leaky double integration and
    the kinematic filter of the module docstring)."""
    vd = design.vehicle  # the controller knows the design car only
    if sensors.set == "full":
        xe = ca.SX.sym("xe", 0)
        yhat = ca.vertcat(vd.Mus * m[1] + vd.Mb * m[0], vd.Mus * m[3] + vd.Mb * m[2], m[0] - m[1], m[2] - m[3])
        return xe, yhat, ca.SX(0, 1)
    xe = ca.SX.sym("xe", 4)
    ab, aw, dfl = m[0], m[1], m[2]
    wl, wf = sensors.leak_rad_s, 2 * math.pi * sensors.filter_hz
    k1, k2 = math.sqrt(2.0) * wf, wf ** 2
    e = dfl - xe[2]
    y1dd = vd.Mb * ab + vd.Mus * aw                 # = y1'' = -Kt*(xw - r)
    # the road-relative y1 = (Mb+Mus)*(xw - r) + Mb*y3, algebraic in the measurements
    y1_road = -(vd.Mb + vd.Mus) / vd.Kt * y1dd + vd.Mb * dfl
    anchor = y1_road if sensors.anchor == "road" else 0.0
    xedot = ca.vertcat(xe[1] + wl * (anchor - xe[0]), y1dd - wl * xe[1], xe[3] + k1 * e, ab - aw + k2 * e)
    return xe, xe, xedot  # the practical set's estimate of y is the estimator's state


def _observer(design, yhat, th, uo):
    """(p, d_hat, p', lambda): the measurable-form observer (docs/design.md 2.1) of a design that
    uses one (dobc: lambda_j are entries 4, 5 of its gains), else empty."""
    if not design.uses_observer:
        return ca.SX.sym("p", 0), ca.SX.zeros(2), ca.SX(0, 1), None
    p = ca.SX.sym("p", 2)
    A, B, E = design.vehicle.matrices()
    lam = th[4:6]
    dhat, pdot = [], []
    for j, row in enumerate((1, 3)):
        l_j = lam[j] / E[row, j]
        dhat.append(p[j] + l_j * yhat[row])
        fj = sum(float(A[row, i]) * yhat[i] for i in range(4) if A[row, i] != 0)
        pdot.append(-lam[j] * p[j] - l_j * (fj + float(B[row, 0]) * uo + lam[j] * yhat[row]))
    return p, ca.vertcat(*dhat), ca.vertcat(*pdot), lam


@dataclass
class ControllerBlock:
    """w = [p; xe; x_law]: w' = Aw w + Bm m + bo u_obs, u = Cw w + Dw m (``continuous``: gains ->
    (Aw, Bm, bo, Cw, Dw)) and, sampled, w+ = Ad w + Bmd m + bod u_obs (``sampled``: gains ->
    (Ad, Bmd, bod), None for a continuous controller). ``nw``: size of w, ``np_``: of p."""

    continuous: ca.Function
    sampled: ca.Function | None
    nw: int
    np_: int


def _sampled_update(design, T, parts, m, nm, th):
    """w+ of the sampled controller: p exact for inputs held over the sample, xe exact ZOH
    (gain-independent), the law's states as :meth:`Design.law_states_next` steps them (the
    levelling state exact for d_hat1 held over the sample, a reference car by the trapezoidal
    rule)."""
    p, pdot, lam, xe, xedot, xl, dhat = parts
    ne = xe.numel()
    if ne:
        Ae, Be = _jac(xedot, xe), _jac(xedot, m)
        G = sla.expm(np.block([[Ae, Be], [np.zeros((nm, ne + nm))]]) * T)
        xe_next = ca.mtimes(ca.DM(G[:ne, :ne]), xe) + ca.mtimes(ca.DM(G[:ne, ne:]), m)
    else:
        xe_next = ca.SX(0, 1)
    if lam is not None:
        a = ca.exp(-lam * T)
        v = pdot + lam * p  # the input of p' = -lambda p + v
        p_next = a * p + (1 - a) / lam * v
    else:
        p_next = ca.SX(0, 1)
    if design.nc:
        xl_next = design.law_states_next(dhat, xl, th, T)
    else:
        xl_next = ca.SX(0, 1)
    return ca.vertcat(p_next, xe_next, xl_next)


def controller_block(design, sensors, nm, T=None):
    """The :class:`ControllerBlock` of ``design`` on ``sensors`` (nm measured signals), sampled at
    period ``T`` s when given, all CasADi Functions of the design's loop vector."""
    th = ca.SX.sym("gains", design.n_gains)
    m = ca.SX.sym("m", nm)
    uo = ca.SX.sym("u_obs")
    xe, yhat, xedot = _estimator(design, sensors, m)
    p, dhat, pdot, lam = _observer(design, yhat, th, uo)
    # the law's own states (levelling: r_lp' = (d_hat1 - r_lp)/tau; a reference car), discretised with the rest
    xl = ca.SX.sym("r_lp", design.nc)
    xldot = design.controller_dynamics(dhat, xl, th) if design.nc else ca.SX(0, 1)
    u = ca.mtimes(design.feedback(th), ca.vertcat(yhat, dhat, xl))
    w = ca.vertcat(p, xe, xl)
    wdot = ca.vertcat(pdot, xedot, xldot)
    jac = lambda e, v: ca.densify(ca.jacobian(e, v))  # noqa: E731
    continuous = ca.Function("controller", [th], [jac(wdot, w), jac(wdot, m), jac(wdot, uo), jac(u, w), jac(u, m)],
                             ["gains"], ["Aw", "Bm", "bo", "Cw", "Dw"])
    sampled = None
    if T is not None:
        wn = _sampled_update(design, T, (p, pdot, lam, xe, xedot, xl, dhat), m, nm, th)
        sampled = ca.Function("controller_sampled", [th], [jac(wn, w), jac(wn, m), jac(wn, uo)], ["gains"],
                              ["Ad", "Bmd", "bod"])
    return ControllerBlock(continuous, sampled, w.numel(), p.numel())
