"""Benchmark: cost of one objective + gradient evaluation of a robust tuning NLP against the
number of scenarios.

What it measures
----------------
For each problem below, a :class:`dobtune.tune.TuningNLP` is built (dobc, scaled coordinates,
all 8 gains free, objective the ISO 2631-1 Wk-weighted body acceleration RMS, aggregate
'mean', limits 8 cm / 2.5 kN, KS-aggregated peak constraints, forward sensitivities integrated
with the states), then the function IPOPT calls for first derivatives is timed, cold (the
simulation's memory of its last evaluation cleared): the constraint Jacobian of the epigraph
NLP (``nlp_jac_g`` of the solver: [g; f - s] and its Jacobian with respect to [w; s]; the
objective's gradient is its last row), i.e. the Jacobian of [f; g] with respect to the log
gains w. Each case is called once to warm up, then timed ``--repeat`` times (best and median,
time.perf_counter, wall clock).

Cases, all with the road and simulation settings of studies/robust_iso_roads.yaml (ISO 8608
at 20 m/s, 30 sinusoids between 0.011 and 1.2 cycles/m, T = 2 s on a 2 ms grid, CVODES reltol
1e-6, abstol 1e-8):

* 1 scenario: the nominal car (290 kg) on the class C road;
* 3 scenarios: body mass 0.8, 1.0, 1.2 x on the class C road (one batched integrator, 3 cars);
* 9 scenarios: body mass 0.8 .. 1.2 x in 9 steps on the class C road (one batched integrator);
* 9 scenarios: 3 roads (classes B, C, D) x 3 cars (0.8, 1.0, 1.2 x): three integrators, each
  batched over 3 cars.

The 1-scenario time is the baseline; the growth factor is time(n) / time(1). Scenarios on one
road share one batched integrator (``ClosedLoop.symbolic_batch``: one CVODES run whose state
stacks every car, with the tolerances divided by sqrt(cars) so each car is as accurate as alone);
CVODES's per-step overhead and the 8 gain sensitivities are then shared, so the cost grows less
than linearly:
the target is 9 scenarios <= 9x one (printed OK, or BELOW TARGET when missed), judged on the
best wall time. The CPU time of the same calls (time.process_time; CasADi runs in this one
thread) is printed beside it, since on a busy machine wall times of short calls scatter. As a
reference for the batching itself, the 9 cars of the 9-car case are also timed one at a time
(each its own 1-scenario problem, their times printed per car since a car variant may need more
or fewer integrator steps than the nominal one); 'batched / one at a time' below 1 means the
shared, batched integrator saves time over separate problems. Construction times (including the passive
normaliser of every scenario) are printed for information.

The script never asserts and always exits 0. Run it from the repository root with the package
installed::

    python bench/bench_scenarios.py [--repeat N]
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time

import numpy as np

TARGET = 9.0  # 9 scenarios cost at most 9x one


def _problem(scenarios):
    from dobtune.sim.simulate import SimOptions
    from dobtune.tune import TuningProblem
    from dobtune.model.vehicle import Vehicle

    # the study's tolerances: at 1e-6 the passive car on road B fails its verification (1.1e-5)
    opts = SimOptions(t_end=2.0, dt=0.002, reltol=1e-7, abstol=1e-9)
    return TuningProblem(controller="dobc", coordinates="scaled", vehicle=Vehicle(), options=opts,
                         weights=(("acc_wk_rms", 1.0),), scenarios=tuple(scenarios), aggregate="mean")


def _cases():
    from dobtune.model.road import ISO8608
    from dobtune.tune import Scenario
    from dobtune.model.vehicle import Vehicle

    car = Vehicle()

    def road(cls, seed):
        return ISO8608(road_class=cls, speed=20.0, seed=seed, components=30, n_max=1.2)

    c = road("C", 2)
    return [
        ("1 scenario (C, 290 kg)", [Scenario("C-nominal", car, c)]),
        ("3 cars on road C", [Scenario(f"C-{f:g}", car.scaled(Mb=f), c) for f in (0.8, 1.0, 1.2)]),
        ("9 cars on road C", [Scenario(f"C-{f:.2f}", car.scaled(Mb=f), c) for f in np.linspace(0.8, 1.2, 9)]),
        ("3 roads (B, C, D) x 3 cars", [Scenario(f"{k}-{f:g}", car.scaled(Mb=f), road(k, s))
                                         for k, s in (("B", 1), ("C", 2), ("D", 3)) for f in (0.8, 1.0, 1.2)]),
    ]


def _jac_function(nlp):
    """(callable w -> None, description): the derivative evaluation IPOPT performs."""
    import casadi as ca

    try:
        jac_g = nlp.solver.get_function("nlp_jac_g")
    except RuntimeError:
        jac_g = None
    if jac_g is not None:
        def call(w):
            for sim in getattr(nlp, "_sims", ()):
                sim.forget()  # time a full evaluation: the simulation's memory of w is cleared
            jac_g(np.append(w, 1.0), [])  # the epigraph variable s does not change the cost
        return call, "solver nlp_jac_g ([g; f - s] and d/d[w; s])"
    W = ca.MX.sym("w", len(nlp.free))
    f, g = nlp.evaluate_fg(W)
    fg = ca.vertcat(f, g)
    F = ca.Function("fg_jac", [W], [fg, ca.jacobian(fg, W)])
    return (lambda w: F(w)), "jacobian of [f; g] w.r.t. w (own function)"


def _time_case(scen, w, repeat):
    """Build the NLP of ``scen`` and time its derivative evaluation: a dict of timings."""
    from dobtune.tune import SolverSettings, TuningNLP

    t0 = time.perf_counter()
    nlp = TuningNLP(_problem(scen), SolverSettings())
    build = time.perf_counter() - t0
    call, what = _jac_function(nlp)
    t0 = time.perf_counter()
    call(w)
    first = time.perf_counter() - t0
    wall, cpu = [], []
    for _ in range(max(1, repeat)):
        t0, c0 = time.perf_counter(), time.process_time()
        call(w)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return {"n": len(scen), "loops": len({id(lp) for lp in nlp.loops.values()}), "build": build,
            "first": first, "best": min(wall), "median": statistics.median(wall), "cpu": min(cpu),
            "what": what}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    ap.add_argument("--repeat", type=int, default=5, help="timed calls per case (default 5)")
    args = ap.parse_args(argv)

    from dobtune import __version__
    from dobtune._casadi import CASADI_VERSION

    print(f"dobtune {__version__}, casadi {CASADI_VERSION}, python {platform.python_version()}, "
          f"{os.cpu_count()} CPU(s), load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("objective + gradient: one evaluation of the Jacobian of [f; g] w.r.t. the 8 log gains; "
          "T = 2 s, dt = 2 ms, reltol 1e-6, abstol 1e-8")
    w = np.log(np.array([40.0, 40.0, 40.0, 40.0, 200.0, 200.0, 1.0, 1.0]))
    cases = _cases()
    rows = [(label, _time_case(scen, w, args.repeat)) for label, scen in cases]
    # reference for the batching: the 9 cars of the 9-car case, each as its own 1-scenario problem
    nine = next(scen for label, scen in cases if label.startswith("9 cars"))
    separate = [_time_case([sc], w, args.repeat) for sc in nine]
    print(f"timed: {rows[0][1]['what']}, best (and median) wall time of {max(1, args.repeat)} calls "
          "after one warm-up call; CPU = best process time of the same calls")
    print()
    base, base_cpu = rows[0][1]["best"], rows[0][1]["cpu"]
    print(f"{'case':30s} {'scen':>4s} {'integr.':>7s} {'build s':>8s} {'first s':>8s} {'best s':>8s} "
          f"{'median s':>9s} {'CPU s':>7s} {'x one':>7s} {'CPU x one':>9s}")
    for label, r in rows:
        print(f"{label:30s} {r['n']:4d} {r['loops']:7d} {r['build']:8.2f} {r['first']:8.3f} {r['best']:8.3f} "
              f"{r['median']:9.3f} {r['cpu']:7.3f} {r['best'] / base:7.2f} {r['cpu'] / base_cpu:9.2f}")
    sep_wall = sum(r["best"] for r in separate)
    sep_cpu = sum(r["cpu"] for r in separate)
    print(f"{'9 cars one at a time (sum)':30s} {9:4d} {9:7d} {sum(r['build'] for r in separate):8.2f} "
          f"{'':8s} {sep_wall:8.3f} {'':9s} {sep_cpu:7.3f} {sep_wall / base:7.2f} {sep_cpu / base_cpu:9.2f}")
    print("  per car, 1-scenario best s: " + ", ".join(f"{sc.vehicle.Mb:.0f} kg {r['best']:.3f}"
                                                     for sc, r in zip(nine, separate)))
    print()
    for label, r in rows[1:]:
        g, gc = r["best"] / base, r["cpu"] / base_cpu
        if r["n"] == 9:
            verdict = "OK" if g <= TARGET else "BELOW TARGET"
            print(f"{label}: {g:.2f}x the 1-scenario wall time for 9 scenarios (CPU {gc:.2f}x; "
                  f"target <= {TARGET:g}x): {verdict}")
        else:
            print(f"{label}: {g:.2f}x the 1-scenario wall time for {r['n']} scenarios (CPU {gc:.2f}x; "
                  "for information)")
    batched = next(r for label, r in rows if label.startswith("9 cars"))
    print(f"9 cars batched / the same 9 cars one at a time: wall {batched['best'] / sep_wall:.2f}x, "
          f"CPU {batched['cpu'] / sep_cpu:.2f}x (below 1: batching saves time)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
