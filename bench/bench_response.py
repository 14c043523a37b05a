"""Benchmark: stationary ISO 8608 metrics from the transmissibility vs a 60 s time simulation.

What it measures
----------------
For the passive car and the default tuned dobc design (scaled coordinates, c = 0.5s,
lambda = 33.88, 2829, eps = 0.2181, 54.64) on the ISO 8608 class C road at 20 m/s (the
time-domain road of ``dobtune.model.road.ISO8608``, seed 0, 200 sinusoids over 0.011-2.83 cycles/m,
faded in over 0.5 s):

- the time of ``frequency.stationary_rms`` (the A, B, C, D Jacobians evaluated and the band
  integral of |H|^2 times the road PSD, 768 nodes), warm, best of several repeats; and of the
  CasADi ``stationary_function`` value and its Jacobian in the 8 gains;
- the time of one 60 s CVODES simulation of the same road (``ClosedLoop.simulate`` with the Wk
  filter, 1 ms grid, reltol 1e-8, abstol 1e-10, integrators built beforehand), the baseline;
- the ratio time-domain RMS / stationary RMS per metric (a finite-record estimate against its
  expectation: within a few per cent, more for outputs dominated by the lowest road components).

It always exits 0: it reports, it does not assert. Run from the repository root::

    python bench/bench_response.py [--t-end 60] [--repeat 5]
"""
from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np
from benchkit import best_of


def main():
    ap = argparse.ArgumentParser(description="stationary ISO 8608 metrics vs a time simulation (ratios)")
    ap.add_argument("--t-end", type=float, default=60.0, help="time-domain horizon, s (60)")
    ap.add_argument("--repeat", type=int, default=5, help="repeats of the stationary timing (5)")
    args = ap.parse_args()

    import casadi as ca

    from dobtune.analysis import frequency as fr
    from dobtune.model.design import Gains
    from dobtune.sim.evaluation import build_loop
    from dobtune.model.road import ISO8608
    from dobtune.sim.simulate import SimOptions
    from dobtune.model.vehicle import Vehicle

    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; T = {args.t_end:g} s")
    road = ISO8608("C", 20.0)
    quads = {"acc_rms": "acc", "acc_wk_rms": "acc_wk", "susp_travel_rms": "travel",
             "tire_load_rms": "tire_load", "force_rms": "force"}
    tuned = Gains((0.5,) * 4, (33.88, 2829.0), (0.2181, 54.64))
    for name, gains, coords in (("passive", Gains(), "physical"), ("dobc", tuned, "scaled")):
        loop = build_loop(name, coords, "nominal", Vehicle(), road=road, weighting="wk")
        st = fr.stationary_rms(fr.LinearModel.of(loop, gains), road)
        t_st = best_of(lambda: fr.stationary_rms(fr.LinearModel.of(loop, gains), road), args.repeat)[0]
        F = fr.stationary_function(loop, road)
        x = ca.MX.sym("x", loop.design.n_gains)
        J = ca.Function("J", [x], [ca.jacobian(F(x), x)])
        th = loop.design.loop_vector(gains)
        t_f = best_of(lambda: F(th), args.repeat)[0]
        t_j = best_of(lambda: J(th), args.repeat)[0]
        opts = SimOptions(t_end=args.t_end, dt=1e-3)
        loop.segments(opts)  # build the integrators outside the timing
        t0 = time.perf_counter()
        tr = loop.simulate(gains, opts)
        t_td = time.perf_counter() - t0
        print(f"\n{name}: stationary {1e3 * t_st:.2f} ms, CasADi value {1e3 * t_f:.2f} ms, "
              f"value + Jacobian {1e3 * t_j:.2f} ms; {args.t_end:g} s simulation {t_td:.2f} s "
              f"= {t_td / t_st:.0f}x the stationary metrics")
        print(f"  {'metric':16s} {'stationary':>11s} {'time domain':>12s} {'ratio':>7s}")
        for k, q in quads.items():
            td = math.sqrt(tr.integrals[q] / args.t_end)
            ratio = td / st[k] if st[k] else float("nan")
            print(f"  {k:16s} {st[k]:11.5g} {td:12.5g} {ratio:7.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
