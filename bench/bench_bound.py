"""Benchmark: the physical limit (`dobtune bound`) at the default knot spacing vs one simulation.

What it measures
----------------
The wall time of ``solve_bound`` (build the QP, set up HPIPM through ``casadi.conic``, solve) on
the paper's bump, T = 3 s, dt = 1e-3 s (3000 intervals), default limits (travel 0.08 m, force
2500 N), and again with a tire-load RMS limit of 400 N (a bisection on the Lagrange weight:
several QP solves on one solver). ``physical_bound`` (what the CLI runs) solves at dt and at
dt/2, so it costs about three times ``solve_bound``.

The baseline is one passive simulation of the same scenario through the project's CVODES
closed loop (``ClosedLoop.simulate`` with warm integrators, reltol 1e-8, 1 ms grid), timed as
the best of several repeats in the same run. The bound times are single runs (each builds its
own QP). The script prints the ratios; it asserts nothing and always exits 0.

Run from the repository root::

    python bench/bench_bound.py

``--smoke`` runs every code path in seconds (coarse knots, one repeat) and measures nothing.
"""
from __future__ import annotations

import argparse
import os
import time

from dobtune.analysis.bound import BoundLimits, solve_bound
from dobtune.model.design import Design, Gains
from dobtune.sim.simulate import ClosedLoop, SimOptions
from dobtune.model.vehicle import Vehicle


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dt", type=float, default=1e-3, help="knot spacing of the bound, s (1e-3)")
    ap.add_argument("--repeat", type=int, default=5, help="timed simulations for the baseline (5)")
    ap.add_argument("--smoke", action="store_true",
                    help="a seconds-long run of every code path (dt = 0.03 s, 1 repeat): no measurement")
    args = ap.parse_args(argv)
    if args.smoke:
        args.dt, args.repeat = 0.03, 1
    car = Vehicle()
    loop = ClosedLoop(Design(car, "passive", "physical"))
    opts = SimOptions()
    loop.simulate(Gains(), opts)  # build and warm the integrators
    best = min(_timed(lambda: loop.simulate(Gains(), opts)) for _ in range(args.repeat))
    print(f"load average {os.getloadavg()[0]:.2f}; one passive simulation (best of {args.repeat}): {best * 1e3:.1f} ms")
    for label, lim in [("default limits", BoundLimits()),
                       ("tire-load RMS <= 400 N", BoundLimits(tire_load_rms=400.0))]:
        t0 = time.perf_counter()
        res = solve_bound(car, limits=lim, dt=args.dt)
        sec = time.perf_counter() - t0
        print(f"bound, {label}: {sec:.2f} s ({res.qp_solves} QP solves), acc_rms {res.acc_rms:.4g} m/s^2; "
              f"{sec / best:.0f}x one simulation")


def _timed(f):
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()
