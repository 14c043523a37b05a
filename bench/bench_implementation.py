"""Benchmark: tuning through the `typical` implementation against the ideal tuning.

What it measures
----------------
(a) One objective + constraints + Jacobian evaluation of the NLP through `typical` (3 cars:
body mass -20/0/+20 %, sampled loop as CasADi expressions, dobtune.tune.sampled) against one of
the ideal NLP (one car, CVODES with forward sensitivities, dobtune.tune.nlp), both dobc in
scaled coordinates at the moderate design (c = 10, lambda = 200, eps = 10); construction of each
NLP timed apart.
(c) The evaluation of (a) of the `typical` NLP (the noise-driven acc in the objective, the
default; in epigraph form the objective terms are rows of g) against one without it
(``noise_in_objective=False``).
(b) One single-start tuning of each (``--max-iter`` IPOPT iterations, default 20), phase one of
the implemented tuning included.
(d) With ``--full``: the default problems with the default settings (9 starts, ``--jobs``
processes), `dobtune tune` against `dobtune tune --implementation typical`: wall and CPU times
(workers included), their ratios, the verified objectives (issue 20's speed target) and the three
best starts. On a loaded machine the CPU ratio is the figure to read.
(e) With ``--mixed``: the bump and the ISO C road at 20 m/s (stationary, Wk-weighted) tuned
together through `typical` over 3 cars (body mass -20/0/+20%, mean; docs/implementation.md,
mixed scenarios: tire contact on the bump, travel RMS at most passive's 0.0133 m and tire-load
RMS at most 1.6x passive's on the road), dobc, ``--mixed-starts`` space-filling starts (default
2) + the paper's: one evaluation of g and its Jacobian (wall and CPU; also of the ISO C tuning
alone, acc_wk_rms over 3 cars, issue 20's must-show) and the whole tuning (wall, CPU,
iterations, verified objective, each start), each against the ideal NLP and the ideal default
tune measured in the same run (issue 20's target: at most 2 minutes on 2 idle cores).
The one `typical` simulation against one ideal simulation is bench/bench_assess.py (a).

Each figure of (a) is the best of ``--repeat`` runs (default 3). The script always exits 0.

    python bench/bench_implementation.py [--repeat N] [--max-iter N] [--full [--jobs N]] [--mixed [--mixed-starts N]]
"""
from __future__ import annotations

import argparse
import resource
import time
from dataclasses import replace

import numpy as np

from dobtune.analysis.implementation import PRESETS
from dobtune.tune import SolverSettings, TuningProblem, tune
from dobtune.tune.nlp import TuningNLP
from dobtune.tune.sampled import ImplementedTuning, tune_implemented
from benchkit import best_of

MODERATE = np.array([10.0] * 4 + [200.0, 200.0, 10.0, 10.0])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--max-iter", type=int, default=20)
    ap.add_argument("--full", action="store_true", help="also time the default tunings (about 2 minutes on 2 idle cores)")
    ap.add_argument("--jobs", type=int, default=2, help="processes of the --full tunings")
    ap.add_argument("--mixed", action="store_true", help="also time the bump + ISO C (stationary) tuning over 3 cars")
    ap.add_argument("--mixed-starts", type=int, default=2, help="space-filling starts of the --mixed tuning")
    args = ap.parse_args()
    problem = TuningProblem()
    settings = SolverSettings(starts=0, max_iter=args.max_iter, jobs=1)
    spec = ImplementedTuning(PRESETS["typical"])
    t = time.perf_counter()
    ideal = TuningNLP(problem, settings)
    t_ideal_build = time.perf_counter() - t
    t = time.perf_counter()
    sampled = spec(spec.robust_problem(problem), settings)
    t_sampled_build = time.perf_counter() - t

    def jac(nlp):
        # a new point each call: the ideal NLP's CVODES callback caches the last point's
        # Jacobian, and a repeat at the same point would time the cache (measured: 0.3 ms)
        w, calls = np.log(MODERATE[nlp.index]), [0]

        def once():
            calls[0] += 1
            nlp.solver.get_function("nlp_jac_g")(np.append(w + 1e-6 * calls[0], 1.0), [])
        return once

    t_ideal = best_of(jac(ideal), args.repeat)[0]
    t_sampled = best_of(jac(sampled), args.repeat)[0]
    print("(a) one evaluation of g and its Jacobian (dobc scaled, moderate design)")
    print(f"    ideal NLP (1 car, CVODES sensitivities): {t_ideal * 1e3:8.1f} ms  (build {t_ideal_build:.2f} s)")
    print(f"    typical NLP (3 cars, sampled loop):      {t_sampled * 1e3:8.1f} ms  (build {t_sampled_build:.2f} s)")
    print(f"    ratio typical / ideal: {t_sampled / t_ideal:.2f}")
    quiet = ImplementedTuning(PRESETS["typical"], noise_in_objective=False)
    t = time.perf_counter()
    sampled_quiet = quiet(quiet.robust_problem(problem), settings)
    t_quiet_build = time.perf_counter() - t
    t_noisy_f = best_of(jac(sampled), args.repeat)[0]  # again, back to back with the one without
    t_quiet_f = best_of(jac(sampled_quiet), args.repeat)[0]
    print("(c) the same evaluation of the typical NLP without the noise-driven acc in the objective")
    print(f"    bump only:          {t_quiet_f * 1e3:8.1f} ms  (build {t_quiet_build:.2f} s)")
    print(f"    bump + noise term:  {t_noisy_f * 1e3:8.1f} ms  (build {t_sampled_build:.2f} s)")
    print(f"    ratio with / without: {t_noisy_f / t_quiet_f:.2f}")
    t = time.perf_counter()
    r_ideal = tune(problem, settings)
    t_ti = time.perf_counter() - t
    t = time.perf_counter()
    r_samp = tune_implemented(problem, settings, spec)
    t_ts = time.perf_counter() - t
    print(f"(b) one start, at most {args.max_iter} IPOPT iterations")
    print(f"    ideal tuning:   {t_ti:7.2f} s, status {r_ideal.status}, objective {r_ideal.best.objective:.4g}")
    print(f"    typical tuning: {t_ts:7.2f} s, status {r_samp.status}, objective {r_samp.best.objective:.4g}")
    print(f"    ratio typical / ideal: {t_ts / t_ti:.2f}")
    if args.full:
        full(args.jobs)
    if args.mixed:
        mixed(args.jobs, args.mixed_starts, args.repeat, jac(ideal), t_ideal, jac)


def cpu_seconds():
    """CPU seconds of this process and of its finished children (the start workers)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def timed(fn):
    """(result, wall s, CPU s) of fn(); the CPU of its process pool counts once the pool is shut
    down (tune() closes its pool before it returns)."""
    t, c = time.perf_counter(), cpu_seconds()
    out = fn()
    return out, time.perf_counter() - t, cpu_seconds() - c


def full(jobs):
    """(d) the default problems with the default settings (9 starts), as `dobtune tune` and
    `dobtune tune --implementation typical` run them: wall and CPU times, their ratios (issue 20's
    target: at most 4, or 30 s on 2 idle cores) and the verified objectives."""
    problem, settings = TuningProblem(), SolverSettings(jobs=jobs)
    spec = ImplementedTuning(PRESETS["typical"])
    r_ideal, t_ti, c_ti = timed(lambda: tune(problem, settings))
    r_samp, t_ts, c_ts = timed(lambda: tune_implemented(replace(problem, theorem=False), settings, spec))
    print(f"(d) the default tunings, {settings.starts} + 1 starts, {jobs} process(es)")
    print(f"    ideal tuning:   {t_ti:7.2f} s wall, {c_ti:7.2f} s CPU, status {r_ideal.status}, "
          f"objective {r_ideal.best.objective:.5g}")
    print(f"    typical tuning: {t_ts:7.2f} s wall, {c_ts:7.2f} s CPU, status {r_samp.status}, verified objective "
          f"{r_samp.implemented.objective_check:.5g}")
    print(f"    ratio typical / ideal: {t_ts / t_ti:.2f} wall, {c_ts / c_ti:.2f} CPU")
    wins = sorted(r_samp.starts, key=lambda r: (not r.feasible, r.objective))[:3] if hasattr(r_samp, "starts") else []
    for r in wins:
        print(f"    start {r.index}: objective {r.objective:.5g}, {r.iterations} iterations, {r.status}")


def mixed_problem():
    """The bump (acc_rms) and ISO C at 20 m/s (stationary, acc_wk_rms) together, dobc, with
    issue 21's road limits: tire contact on the bump, travel RMS <= passive's (0.0133 m) and
    tire-load RMS <= 1.6 x passive's (1012 N) on the road."""
    from dobtune.model.road import ISO8608, Bump
    from dobtune.model.vehicle import Vehicle
    from dobtune.tune import Limits, Scenario

    car = Vehicle()
    return TuningProblem(controller="dobc", theorem=False,
                         limits=Limits(tire_contact=True, travel_rms=0.0133, tire_load_rms=1.6 * 1012.0),
                         scenarios=(Scenario("bump", car, Bump()),
                                    Scenario("iso", car, ISO8608(road_class="C", speed=20.0), stationary=True,
                                             weights=(("acc_wk_rms", 1.0),))))


def mixed(jobs, starts, repeat, ideal_jac, t_ideal_jac, jac):
    """(e) the bump + ISO C stationary tuning over 3 cars against the ideal default tune: one
    evaluation of g and its Jacobian (wall and CPU), then the whole tuning (wall and CPU,
    iterations), each with its ratio to the ideal NLP / the ideal default tune of the same run."""
    from dobtune.model.road import ISO8608

    spec = ImplementedTuning(PRESETS["typical"])
    problem = mixed_problem()
    alone = TuningProblem(controller="dobc", theorem=False, road=ISO8608(road_class="C", speed=20.0),
                          stationary=True, weights=(("acc_wk_rms", 1.0),))
    c0 = cpu_seconds()
    t_ideal = min(t_ideal_jac, best_of(ideal_jac, repeat)[0])
    c_ideal = (cpu_seconds() - c0) / repeat
    print("(e) bump + ISO C (stationary) through typical over 3 cars (6 scenarios)")
    print(f"    ideal NLP, g and its Jacobian: {t_ideal * 1e3:.1f} ms wall, {c_ideal * 1e3:.1f} ms CPU")
    for label, pb in (("ISO C alone (stationary, acc_wk_rms)", alone), ("bump + ISO C (mixed)", problem)):
        t = time.perf_counter()
        nlp = spec(spec.robust_problem(pb), SolverSettings(starts=0))
        t_build = time.perf_counter() - t
        once = jac(nlp)
        c0 = cpu_seconds()
        t_eval = best_of(once, repeat)[0]
        c_eval = (cpu_seconds() - c0) / repeat
        print(f"    {label}, g and its Jacobian: {t_eval * 1e3:8.1f} ms wall (best of {repeat}), {c_eval * 1e3:.1f} ms "
              f"CPU (mean), build {t_build:.2f} s; ratio to the ideal NLP {t_eval / t_ideal:.2f} wall, "
              f"{c_eval / c_ideal:.2f} CPU")
    r_ideal, t_ti, c_ti = timed(lambda: tune(TuningProblem(), SolverSettings(jobs=jobs)))
    settings = SolverSettings(starts=starts, jobs=jobs)
    r_mix, t_tm, c_tm = timed(lambda: tune_implemented(problem, settings, spec))
    its = sum(r.iterations for r in r_mix.starts) if hasattr(r_mix, "starts") else None
    print(f"    ideal default tuning: {t_ti:7.2f} s wall, {c_ti:7.2f} s CPU, status {r_ideal.status}")
    print(f"    mixed tuning ({starts} + 1 starts, {jobs} process(es)): {t_tm:7.2f} s wall, {c_tm:7.2f} s CPU, "
          f"{its} iterations, status {r_mix.status}, verified objective {r_mix.implemented.objective_check:.5g}")
    print(f"    ratio mixed / ideal default: {t_tm / t_ti:.2f} wall, {c_tm / c_ti:.2f} CPU")
    for r in sorted(r_mix.starts, key=lambda r: (not r.feasible, r.objective)) if hasattr(r_mix, "starts") else []:
        print(f"    start {r.index}: objective {r.objective:.5g}, {r.iterations} iterations, {r.status}")


if __name__ == "__main__":
    main()
