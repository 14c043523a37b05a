"""Benchmark: the causal limit (`dobtune bound --causal`) and its Riccati solver vs scipy's.

What it measures
----------------
(a) One Riccati solve of the Wk-weighted H2 problem (12 states, the paper's car on ISO C at
20 m/s, weights of the 1100 N tire-load case) by :func:`dobtune.analysis.causal.riccati`
(ordered Schur form of the Hamiltonian plus one Kleinman step), against the baseline
``scipy.linalg.solve_continuous_are`` (QZ of the extended pencil, with the cross term through
``s``) on the same matrices, in the same run: medians of ``--repeat`` solves, the ratio, and the
largest relative difference of the two gains.

(b) A whole ``causal_limit`` (tire-load limit 1100 N, both objectives), in units of the baseline
solve: the dual search costs a few hundred Riccati and Lyapunov solves, plus the band quadrature.

It prints the load average first (the machine may be shared), asserts nothing and exits 0.

Run from the repository root::

    python bench/bench_causal.py [--repeat N]
"""
from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
from scipy.linalg import solve_continuous_are

from dobtune.analysis.causal import CausalLimits, causal_limit, cost_terms, h2_plant, riccati
from dobtune.model.road import ISO8608
from dobtune.model.vehicle import Vehicle


def _matrices(plant, rho):
    n = plant.A.shape[0]
    Q, N, R = np.zeros((n, n)), np.zeros((n, 1)), np.zeros((1, 1))
    for name, w in cost_terms(plant, rho):
        c, d = plant.row(name)
        Q, N, R = Q + w * c.T @ c, N + w * c.T @ d, R + w * d.T @ d
    return plant.A, plant.B, Q, N, R


def _median(fun, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fun()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=20, help="timed solves of each Riccati method (20)")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    car, road = Vehicle(), ISO8608(road_class="C", speed=20.0)
    res = causal_limit(car, road, CausalLimits(tire_load_rms=1100.0), "acc_wk_rms")  # also warms imports
    plant = h2_plant(car, road, "acc_wk_rms")
    A, B, Q, N, R = _matrices(plant, (res.weights["travel"], res.weights["tire_load"]))
    t_ref, S_ref = _median(lambda: solve_continuous_are(A, B, Q, R, s=N), args.repeat)
    t_own, S_own = _median(lambda: riccati(A, B, Q, N, R), args.repeat)
    K_ref, K_own = (np.linalg.solve(R, B.T @ S + N.T) for S in (S_ref, S_own))
    diff = float(np.max(np.abs(K_own - K_ref)) / np.max(np.abs(K_ref)))
    print(f"(a) Riccati, 12 states: scipy solve_continuous_are {t_ref * 1e3:.2f} ms (baseline), "
          f"Schur + Kleinman {t_own * 1e3:.2f} ms: {t_ref / t_own:.1f}x faster; gains differ by {diff:.1e} "
          "(relative to the largest)")
    for objective in ("acc_rms", "acc_wk_rms"):
        t, _ = _median(lambda: causal_limit(car, road, CausalLimits(tire_load_rms=1100.0), objective), 3)
        print(f"(b) causal_limit({objective}, tire-load RMS <= 1100 N): {t:.2f} s = {t / t_ref:.0f} baseline solves")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
