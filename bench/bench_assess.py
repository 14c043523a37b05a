"""Benchmark: one simulation through the `typical` implementation against one ideal simulation.

What it measures
----------------
(a) The wall time of ``ImplementedLoop(design, gains, PRESETS['typical']).simulate()`` (1 kHz,
one sample of delay, 30 Hz actuator, 2.5 kN saturation, practical sensors with noise: the
nonlinear sample-by-sample path), construction included, against one ideal simulation of the
same design with the project's CVODES loop, ``ClosedLoop(design).simulate(gains)`` (T = 3 s,
dt = 1e-3, reltol 1e-8, abstol 1e-10), construction included. Target: typical within 5x ideal.
The design is the moderate one (dobc, scaled, c = 10, lambda = 200, eps = 10).

(b) The exact sampled-data method (matrix exponential between samples) against CVODES between
samples on the same loop (1 kHz, one sample of delay, full sensors, no actuator): the same
controller matrices, the car integrated by a CasADi CVODES integrator over each sample with the
held force, reltol 1e-10, abstol 1e-12. The two must agree (acc RMS, relative difference
printed); the ratio says how much faster the exact method is.

Each figure is the best of ``--repeat`` runs (default 3). The script always exits 0.

    python bench/bench_assess.py [--repeat N]
"""
from __future__ import annotations

import argparse
import math
import os

import casadi as ca
import numpy as np

from dobtune import _casadi
from dobtune.model.design import Design, Gains
from dobtune.analysis.implementation import PRESETS, Implementation, ImplementedLoop
from dobtune.sim.metrics import compute_metrics
from dobtune.sim.simulate import ClosedLoop, SimOptions
from dobtune.model.vehicle import Vehicle
from benchkit import best_of

GAINS = Gains((10.0,) * 4, (200.0, 200.0), (10.0, 10.0))
TARGET = 5.0


def cvodes_between_samples(loop, options):
    """The sampled loop with the car integrated by CVODES over each sample (full sensors, no
    actuator): the implementation's own jump matrices, CVODES in place of the exponential."""
    car, T = loop.plant, loop.T
    y, t, u, tk = ca.SX.sym("y", 4), ca.SX.sym("t"), ca.SX.sym("u"), ca.SX.sym("tk")
    r = loop.road.expression(tk + t)
    acc = car.outputs(y, u, r)["acc"]
    dae = {"x": y, "p": ca.vertcat(u, tk), "t": t, "ode": car.dynamics(y, u, ca.vertcat(r, r)),
           "quad": acc ** 2}
    F = _casadi.integrator("between", dae, 0.0, [T], reltol=1e-10, abstol=1e-12)
    N = int(round(options.t_end / T))
    X = np.zeros(loop.n)
    q = 0.0
    for k in range(N):
        Xj = loop.J @ X
        res = F(x0=Xj[:4], p=[Xj[loop.ih], k * T])
        X = Xj.copy()
        X[:4] = np.array(res["xf"]).ravel()
        q += float(res["qf"])
    return math.sqrt(q / (N * T))


def main():
    ap = argparse.ArgumentParser(description="typical implementation vs ideal simulation; exact "
                                 "sampled-data method vs CVODES between samples")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    car = Vehicle()
    design = Design(car, "dobc", "scaled")
    opts = SimOptions()
    print(f"load average {os.getloadavg()[0]:.2f}, best of {args.repeat}")

    t_ideal, ideal = best_of(lambda: compute_metrics(ClosedLoop(design).simulate(GAINS, opts)), args.repeat)
    t_typ, typ = best_of(lambda: ImplementedLoop(design, GAINS, PRESETS["typical"]).simulate(opts).metrics(),
                         args.repeat)
    ratio = t_typ / t_ideal
    print(f"(a) ideal (CVODES, built + run)      {1e3 * t_ideal:8.1f} ms   acc RMS {ideal['acc_rms']:.4f}")
    print(f"    typical (exact, built + run)     {1e3 * t_typ:8.1f} ms   acc RMS {typ['acc_rms']:.4f}")
    print(f"    ratio typical / ideal            {ratio:8.2f}x   (target <= {TARGET:g}x)"
          + ("" if ratio <= TARGET else "   BELOW TARGET"))

    impl = Implementation(rate_hz=1000.0, delay_samples=1)
    t_exact, ex = best_of(lambda: ImplementedLoop(design, GAINS, impl).simulate(opts).metrics()["acc_rms"],
                          args.repeat)
    loop = ImplementedLoop(design, GAINS, impl)
    t_cv, cv = best_of(lambda: cvodes_between_samples(loop, opts), 1)
    print(f"(b) 1 kHz + 1 sample delay: exact {1e3 * t_exact:.1f} ms, CVODES between samples "
          f"{1e3 * t_cv:.1f} ms: {t_cv / t_exact:.1f}x faster; acc RMS {ex:.6f} vs {cv:.6f} "
          f"(relative difference {abs(ex - cv) / cv:.1e})")


if __name__ == "__main__":
    main()
