"""The baseline controller families practitioners use, as CasADi expressions of the same loop.

Every law is a force u(y) on the quarter car of eq. (5) (state y = [Mus*xw + Mb*xs, its rate,
travel xs - xw, its rate]; body xs and wheel xw from y exactly, docs/design.md section 1):

- ``passive``: u = -(Ka' - Ka)*y3 - (Ca' - Ca)*y4, i.e. the given car with spring Ka' and damper
  Ca' (the plant is unchanged; at the defaults Ka' = Ka, Ca' = Ca the force is zero);
- ``skyhook``: u = -c_sky*xs'; ``skyhook-groundhook``: u = -c_sky*xs' - c_gnd*xw' (the force acts
  -u on the wheel, so c_gnd > 0 takes damping off the wheel: classical groundhook is
  u = +c_gnd*xw'; the family keeps its documented definition, which stored designs use);
- ``statefb``: u = -(k_body*xs + k_body_rate*xs' + k_wheel*xw + k_wheel_rate*xw');
- ``lqr``: the state feedback of ``statefb`` whose gains solve the continuous-time algebraic
  Riccati equation (CARE) of the linear quarter car for weights on body acceleration,
  suspension travel and tire deflection (see :func:`lqr_problem`).

May import the base layer and model.vehicle.
"""
from __future__ import annotations


import casadi as ca
import numpy as np

from dobtune.model.family import ControllerFamily
# the families' parameters (names, units, defaults, boxes) are declared without CasADi, so that
# a reader of stored results finds their units: re-exported here, where they always were
from dobtune.model.parameters import (BRYSON_ACC, BRYSON_FORCE, BRYSON_TRAVEL, C_GND, C_SKY,  # noqa: F401
                                      LQR_TRAVEL_SCALE, LQR_WEIGHTS, PASSIVE_PARAMETERS, STATEFB_PARAMETERS,
                                      bryson_weights)

#: Kleinman (Newton) iterations of the Riccati solution from K = 0 before the implicit polish
LQR_ITERATIONS = 40


def body_wheel(vehicle, y):
    """(xs, xs', xw, xw') of state y (exact: xs = (y1 + Mus*y3)/m, xw = (y1 - Mb*y3)/m)."""
    m = vehicle.Mb + vehicle.Mus
    return ((y[0] + vehicle.Mus * y[2]) / m, (y[1] + vehicle.Mus * y[3]) / m,
            (y[0] - vehicle.Mb * y[2]) / m, (y[1] - vehicle.Mb * y[3]) / m)


def _no_aux(u):
    return u, ca.SX.zeros(3), None


def passive(design, y, dhat, p):
    v = design.vehicle
    return _no_aux(-(p[0] - v.Ka) * y[2] - (p[1] - v.Ca) * y[3])


def skyhook(design, y, dhat, p):
    return _no_aux(-p[0] * body_wheel(design.vehicle, y)[1])


def skyhook_groundhook(design, y, dhat, p):
    _, vs, _, vw = body_wheel(design.vehicle, y)
    return _no_aux(-p[0] * vs - p[1] * vw)


def statefb(design, y, dhat, p):
    x = body_wheel(design.vehicle, y)
    return _no_aux(-sum(p[i] * x[i] for i in range(4)))


def lqr_problem(vehicle):
    """(A, B, C_acc, D_acc, scales) of the LQR design model, numpy.

    State x = [xs, xs', xw, xw'] with the road at rest (u = -K x is the ``statefb`` law);
    x' = A x + B u; body acceleration acc = C_acc x + D_acc u. The cost is
    J = integral of q_acc*(acc/g)^2 + q_travel*((xs-xw)/1 cm)^2 + q_tire*(Kt*xw/F0)^2 + (u/F0)^2,
    F0 = (Mb+Mus)*g, so Q = sum_i q_i C_i^T C_i / s_i^2, N = q_acc C_acc^T D_acc / g^2,
    R = q_acc D_acc^2 / g^2 + 1/F0^2 (the cross term is the u inside the acceleration).
    ``scales`` are the rows [C_i] / s_i of travel and tire deflection.
    """
    Mb, Mus, Ka, Kt, Ca = vehicle.Mb, vehicle.Mus, vehicle.Ka, vehicle.Kt, vehicle.Ca
    A = np.array([[0.0, 1.0, 0.0, 0.0],
                  [-Ka / Mb, -Ca / Mb, Ka / Mb, Ca / Mb],
                  [0.0, 0.0, 0.0, 1.0],
                  [Ka / Mus, Ca / Mus, -(Ka + Kt) / Mus, -Ca / Mus]])
    B = np.array([[0.0], [1.0 / Mb], [0.0], [-1.0 / Mus]])
    f0 = vehicle.static_load
    g = vehicle.static_load / (Mb + Mus)
    C_acc, D_acc = A[1:2] / g, B[1:2] / g
    travel = np.array([[1.0, 0.0, -1.0, 0.0]]) / LQR_TRAVEL_SCALE
    tire = np.array([[0.0, 0.0, Kt, 0.0]]) / f0
    return A, B, C_acc, D_acc, travel, tire, 1.0 / f0 ** 2


def lqr_weights(vehicle, q):
    """(A, B, Q, R, N) of the CARE for weights q = [q_acc, q_travel, q_tire] (numpy or CasADi)."""
    A, B, Ca_, Da, Ct, Cw, r0 = lqr_problem(vehicle)
    Q = q[0] * (Ca_.T @ Ca_) + q[1] * (Ct.T @ Ct) + q[2] * (Cw.T @ Cw)
    N = q[0] * (Ca_.T @ Da)
    R = q[0] * (Da.T @ Da) + r0
    return A, B, Q, R, N


def _lqr_to_loop(design):
    """weights [q_acc, q_travel, q_tire] -> statefb gains K (u = -K x) from the CARE, MX.

    P is found by Kleinman's iteration from K = 0 (the passive car is stable, so every iterate
    is stabilizing and the iteration converges to the stabilizing solution), then handed as the
    initial guess to a CasADi Newton rootfinder on the Riccati residual in the 10 entries of the
    symmetric P: its derivatives are those of the implicit function (the rootfinder's output does
    not depend on its guess), so IPOPT gets the exact gradient of the Riccati solution.
    """
    A, B, Ca_, Da, Ct, Cw, r0 = (ca.DM(m) if isinstance(m, np.ndarray) else m
                                 for m in lqr_problem(design.vehicle))
    q = ca.MX.sym("q", 3)
    Q = q[0] * ca.mtimes(Ca_.T, Ca_) + q[1] * ca.mtimes(Ct.T, Ct) + q[2] * ca.mtimes(Cw.T, Cw)
    N = q[0] * ca.mtimes(Ca_.T, Da)
    R = q[0] * ca.mtimes(Da.T, Da) + r0
    n = 4
    eye = ca.DM.eye(n)
    K = ca.MX.zeros(1, n)
    P = ca.MX.zeros(n, n)
    for _ in range(LQR_ITERATIONS):
        Ac = A - ca.mtimes(B, K)
        Qk = Q - ca.mtimes(N, K) - ca.mtimes(K.T, N.T) + ca.mtimes(K.T, ca.mtimes(R, K))
        M = ca.kron(eye, Ac.T) + ca.kron(Ac.T, eye)
        P = ca.reshape(ca.solve(M, -ca.vec(Qk)), n, n)
        P = (P + P.T) / 2
        K = ca.solve(R, ca.mtimes(B.T, P) + N.T)
    # the implicit polish: residual of the CARE in the upper triangle of P
    iu = [(i, j) for j in range(n) for i in range(j + 1)]
    z = ca.MX.sym("p", len(iu))
    Pz = ca.MX.zeros(n, n)
    for k, (i, j) in enumerate(iu):
        Pz[i, j] = z[k]
        Pz[j, i] = z[k]
    qq = ca.MX.sym("qq", 3)
    Qs = ca.substitute(Q, q, qq)
    Ns = ca.substitute(N, q, qq)
    Rs = ca.substitute(R, q, qq)
    G = ca.mtimes(B.T, Pz) + Ns.T
    res = ca.mtimes(A.T, Pz) + ca.mtimes(Pz, A) - ca.mtimes(G.T, ca.solve(Rs, G)) + Qs
    resid = ca.vertcat(*[res[i, j] for i, j in iu])
    rf = ca.rootfinder("care", "newton", ca.Function("care_residual", [z, qq], [resid]),
                       {"abstol": 1e-10, "max_iter": 20, "error_on_fail": False})
    z0 = ca.vertcat(*[P[i, j] for i, j in iu])
    zs = rf(z0, q)
    Ps = ca.MX.zeros(n, n)
    for k, (i, j) in enumerate(iu):
        Ps[i, j] = zs[k]
        Ps[j, i] = zs[k]
    Ks = ca.solve(R, ca.mtimes(B.T, Ps) + N.T)
    return ca.Function("lqr_gains", [q], [Ks.T], ["weights"], ["K"])


def family_registry():
    """(the passive car's parameters, the baseline families): called by the registry of
    :mod:`dobtune.model.design` (which this module's families are instances of)."""
    def family(name, params, law, doc, **kw):
        return ControllerFamily(name, tuple(p.name for p in params), True, "physical", "physical", doc,
                                synthesize=law, parameters=params, **kw)

    return PASSIVE_PARAMETERS, [
        family("skyhook", (C_SKY,), skyhook, "skyhook damping u = -c_sky*xs'"),
        family("skyhook-groundhook", (C_SKY, C_GND), skyhook_groundhook,
               "skyhook + groundhook damping u = -c_sky*xs' - c_gnd*xw'"),
        family("statefb", STATEFB_PARAMETERS, statefb, "full-state feedback u = -K [xs, xs', xw, xw']"),
        family("lqr", LQR_WEIGHTS, statefb, "LQR (H2 for white road velocity) from weights on "
               "acceleration, travel and tire deflection", to_loop=_lqr_to_loop, loop_size=4),
    ]

