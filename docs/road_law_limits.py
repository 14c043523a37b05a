"""Print the figures of docs/road-law.md "Where the floor comes from" (issue 21). Run from the
repository root: ``python docs/road_law_limits.py [--quick]`` (about 1 minute of CPU;
``--quick`` skips the Pade-3 and 3 ms rows).

1. The loop crossover of dobc-reference at small gains on the ideal loop, against the closed form
   2*cos(pi/5)*omega and 2*cos(2*pi/5)*omega, for several time scales omega of the scaled
   coordinates (the recursion's error chain at c_i -> 0: docs/road-law.md).
2. Whether the recursion can give the car back its passive poles (the feedback on the car's
   states then vanishes): the error chain's characteristic polynomial against the passive car's.
3. The causal (H2, full-state) limit on ISO 8608 class C at 20 m/s, Wk-weighted, travel RMS at
   most the passive car's and tire-load RMS at most 1.6x passive's (unlimited band, white road
   velocity, as ``dobtune bound --causal``), with `typical`'s 30 Hz first-order actuator and its
   delay (one 1 ms sample plus the hold's half sample, a Pade approximant) between the command
   and the force. Every state is the controller's (car, actuator force, delay line, Wk filter),
   so it bounds any causal linear law through that actuator and delay, whatever it measures.
"""
import math
import sys

import numpy as np
from scipy.linalg import solve_continuous_are, solve_continuous_lyapunov
from scipy.optimize import brentq
from scipy.signal import tf2ss

from dobtune.analysis.causal import road_intensity
from dobtune.analysis.frequency import LinearModel, stationary_rms
from dobtune.analysis.implementation import Implementation, ImplementedLoop
from dobtune.model.baselines import lqr_problem
from dobtune.model.comfort import wk_filter
from dobtune.model.design import Design, FamilyGains
from dobtune.model.road import ISO8608
from dobtune.model.vehicle import Vehicle

#: weight of the command (per N^2, against (m/s^2)^2 of Wk acceleration) and of the unweighted
#: acceleration: the problem with the force behind an actuator is singular without them
COMMAND_WEIGHT = 1e-12
ACC_WEIGHT = 1e-4


def crossover_table(car):
    print("| omega (rad/s) | c (all four) | gain crossovers (rad/s) | phase margins (deg) | 2cos(pi/5) omega | 2cos(2pi/5) omega |")
    print("| --- | --- | --- | --- | --- | --- |")
    for w in (car.omega, 40.0, 30.0, 20.0):
        for c in (0.5, 0.05):
            g = FamilyGains("dobc-reference", dict(c1=c, c2=c, c3=c, c4=c, lambda1=20.0, lambda2=20.0,
                                                   eps1=math.inf, eps2=math.inf, k_ref=car.Ka, c_ref=car.Ca,
                                                   c_sky_ref=1.0, c_gnd_ref=1.0))
            m = ImplementedLoop(Design(car, "dobc-reference", "scaled", omega=w), g, Implementation()).margins()
            print(f"| {w:.1f} | {c:g} | {', '.join(f'{x:.1f}' for x in m['gain_crossovers'])} | "
                  f"{', '.join(f'{x:.2f}' for x in m['phase_margins'])} | {2 * math.cos(math.pi / 5) * w:.1f} | "
                  f"{2 * math.cos(2 * math.pi / 5) * w:.1f} |", flush=True)


def passive_poles_reachable(car):
    """The error chain x' = (-diag(c) + omega*(S - S')) x, S the shift, c_i >= 0 (c_hat adds to
    them, so finite eps changes nothing here): det(sI - A) = s^4 + a3 s^3 + a2 s^2 + a1 s + a0 with
    a3 = sum c_i, a2 = sum_{i<j} c_i c_j + 3 omega^2, a0 = prod c_i + omega^2 (c1 c2 + c1 c4 + c3 c4)
    + omega^4 (the continuant). Matching the passive car needs omega^4 <= a0 and
    a2 - 3 omega^2 <= (3/8) a3^2 (the largest sum of products at a given sum)."""
    A, _ = lqr_problem(car)[:2]
    a = np.poly(A)
    w_max = a[4] ** 0.25
    need, most = a[2] - 3 * w_max ** 2, 3 / 8 * a[1] ** 2
    print(f"\npassive car: a3 = {a[1]:.2f} 1/s, a2 = {a[2]:.1f} 1/s^2, a0 = {a[4]:.4g} 1/s^4; "
          f"omega <= a0^(1/4) = {w_max:.2f} rad/s; then sum c_i c_j must be >= {need:.0f} but is at most "
          f"(3/8) a3^2 = {most:.0f}: {'reachable' if need <= most else 'no gains reproduce the passive poles'}")


def pade(tau, order):
    """(A, B, C, D) of the (order, order) Pade approximant of exp(-s tau)."""
    if tau == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    c = [math.factorial(2 * order - j) * math.factorial(order)
         / (math.factorial(2 * order) * math.factorial(j) * math.factorial(order - j)) for j in range(order + 1)]
    return tf2ss([c[j] * (-tau) ** j for j in range(order + 1)][::-1], [c[j] * tau ** j for j in range(order + 1)][::-1])


def h2_plant(car, bandwidth_hz, delay, order):
    """x = [xs - r, xs', xw - r, xw', (force), delay line, Wk states]: (A, B, E, rows) with rows
    name -> (C, D) of acc, acc_wk, travel, tire_load, force (u: the command)."""
    A4, B4 = lqr_problem(car)[:2]
    Aw, Bw, Cw, _ = wk_filter()
    Ad, Bd, Cd, Dd = pade(delay, order)
    na, nd, m = (1 if bandwidth_hz else 0), Ad.shape[0], Aw.shape[0]
    n = 4 + na + nd + m
    A, B, E = np.zeros((n, n)), np.zeros((n, 1)), np.zeros((n, 1))
    dl, wk = slice(4 + na, 4 + na + nd), slice(4 + na + nd, n)
    A[:4, :4], E[:4, 0], A[dl, dl], B[dl, 0] = A4, [-1, 0, -1, 0], Ad, Bd[:, 0]
    force, dforce = np.zeros((1, n)), 0.0
    if bandwidth_hz:          # f' = wa (v - f), v the delayed command
        wa = 2 * math.pi * bandwidth_hz
        A[:4, 4], A[4, 4], A[4, dl], B[4, 0] = B4[:, 0], -wa, wa * Cd[0], wa * Dd[0, 0]
        force[0, 4] = 1.0
    else:
        A[:4, dl], B[:4, 0] = np.outer(B4[:, 0], Cd[0]), B4[:, 0] * Dd[0, 0]
        force[0, dl], dforce = Cd[0], Dd[0, 0]
    acc = np.zeros((1, n))
    acc[0, :4] = A4[1]
    acc += B4[1, 0] * force
    dacc = B4[1, 0] * dforce
    A[wk, wk] = Aw
    A[wk] += Bw @ acc
    B[wk, 0] += Bw[:, 0] * dacc
    rows = {"acc": (acc, dacc), "acc_wk": (np.hstack([np.zeros((1, n - m)), Cw]), 0.0),
            "travel": (np.eye(n)[[0]] - np.eye(n)[[2]], 0.0), "tire_load": (car.Kt * np.eye(n)[[2]], 0.0),
            "force": (force, dforce)}
    return A, B, E, rows


def rms(plant, K, W):
    A, B, E, rows = plant
    Acl = A - B @ K
    if np.max(np.linalg.eigvals(Acl).real) >= 0:
        raise np.linalg.LinAlgError("unstable")
    P = solve_continuous_lyapunov(Acl, -W * E @ E.T)
    return {k: math.sqrt(max(((c - d * K) @ P @ (c - d * K).T).item(), 0.0)) for k, (c, d) in rows.items()}


def lqr(plant, rho):
    A, B, _, rows = plant
    n = A.shape[0]
    Q, N, R = np.zeros((n, n)), np.zeros((n, 1)), np.array([[COMMAND_WEIGHT]])
    for name, w in (("acc_wk", 1.0), ("acc", ACC_WEIGHT), ("travel", rho[0]), ("tire_load", rho[1])):
        c, d = rows[name]
        Q, N, R = Q + w * c.T @ c, N + w * c.T * d, R + w * d * d
    S = solve_continuous_are(A, B, Q, R, s=N)
    return np.linalg.solve(R, B.T @ S + N.T)


def causal_limit(car, road, tire_factor=1.6, **actuator):
    """(passive, optimum) RMS over the unlimited band and the optimum's band-limited metrics."""
    plant, W = h2_plant(car, **actuator), road_intensity(road)
    n = plant[0].shape[0]
    passive = rms(plant, np.zeros((1, n)), W)
    travel, tire = passive["travel"], tire_factor * passive["tire_load"]
    s1, s2 = passive["acc_wk"] ** 2 / travel ** 2, passive["acc_wk"] ** 2 / tire ** 2

    def at(l1, l2):
        return rms(plant, lqr(plant, (s1 * math.exp(l1), s2 * math.exp(l2))), W)

    def travel_weight(l2):
        return brentq(lambda l1: math.log(at(l1, l2)["travel"] / travel), -10, 10, xtol=1e-10)

    l2 = brentq(lambda l2: math.log(at(travel_weight(l2), l2)["tire_load"] / tire), -12, 6, xtol=1e-10)
    l1 = travel_weight(l2)
    K = lqr(plant, (s1 * math.exp(l1), s2 * math.exp(l2)))
    return passive, rms(plant, K, W), band(plant, K, road), band(plant, np.zeros((1, n)), road)


def band(plant, K, road):
    """Band-limited metrics (the road's n_min..n_max) from road height: x = z + s r."""
    A, B, _, rows = plant
    s = np.zeros((A.shape[0], 1))
    s[[0, 2], 0] = 1.0
    Acl = A - B @ K
    C = np.vstack([rows[k][0] - rows[k][1] * K for k in ("acc", "acc_wk", "travel", "tire_load", "force")])
    return stationary_rms(LinearModel(Acl, -Acl @ s, C, -C @ s), road)


def limit_table(car, quick):
    road = ISO8608(road_class="C", speed=20.0)
    cases = [("none (the ideal loop)", dict(bandwidth_hz=None, delay=0.0, order=0)),
             ("30 Hz first order", dict(bandwidth_hz=30.0, delay=0.0, order=0)),
             ("30 Hz + 1.5 ms (Pade 2)", dict(bandwidth_hz=30.0, delay=1.5e-3, order=2))]
    if not quick:
        cases += [("30 Hz + 1.5 ms (Pade 3)", dict(bandwidth_hz=30.0, delay=1.5e-3, order=3)),
                  ("30 Hz + 3 ms (Pade 2)", dict(bandwidth_hz=30.0, delay=3e-3, order=2))]
    print("\n| actuator and delay | Wk / passive (unlimited band) | ISO band: Wk / passive | tire load / passive | travel / passive | force RMS (N) |")
    print("| --- | --- | --- | --- | --- | --- |")
    for label, kw in cases:
        p, r, b, pb = causal_limit(car, road, **kw)
        print(f"| {label} | {r['acc_wk'] / p['acc_wk']:.4f} | {b['acc_wk_rms'] / pb['acc_wk_rms']:.4f} | "
              f"{b['tire_load_rms'] / pb['tire_load_rms']:.3f} | {b['susp_travel_rms'] / pb['susp_travel_rms']:.3f} | "
              f"{b['force_rms']:.0f} |", flush=True)


if __name__ == "__main__":
    car = Vehicle()
    crossover_table(car)
    passive_poles_reachable(car)
    limit_table(car, "--quick" in sys.argv)
