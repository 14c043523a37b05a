"""Benchmark: the cost of the tuning layer (tune.py), derivatives to full multi-start.

What it measures, in one run, on the default problem (dobc in scaled coordinates, paper's car
and bump, T = 3 s on a 1 ms grid, reltol 1e-8 / abstol 1e-10, limits 0.08 m and 2500 N, KS
aggregates), all with warm, cached CasADi functions and time.perf_counter (best of N):

(a) one simulation, ``TuningNLP.evaluate_fg`` (f, g) and the solver's own ``nlp_g``, against
    one objective + gradient evaluation: f, g and the Jacobian of [f; g] w.r.t. the 8
    log-gains. The Jacobian comes from CVODES integrating the forward sensitivity equations as
    states (``dobtune.sim.simulate.DifferentiableSimulation``); the solver's ``nlp_jac_g`` holds
    grad f too (epigraph form). The target row, at most 3x one simulation (``nlp_g``), is what
    a solve pays at a point: ``nlp_g`` then ``nlp_jac_g`` there, with ``eager_jacobian`` on as
    in ``TuningNLP.solve``, so one integration of states + sensitivities serves both. Shown
    beside it, without eager Jacobians: ``casadi.jacobian`` of ``evaluate_fg`` and ``nlp_jac_g``
    from cold (a values-only integration, then the sensitivity integration), and
    ``nlp_jac_g`` right after ``nlp_g`` at the same point (the values from memory). The
    simulation's memory of its last evaluation is cleared before every timed call or pair;
    these calls take milliseconds, so each is the best of at least 25 repeats.
(b) reverse mode through the same functions (it uses the same sensitivity Jacobian); and,
    unless --quick, CasADi's adjoint CVODES: the cost of building
    ``TuningNLP(..., SolverSettings(sensitivity='adjoint'))`` and of its Jacobian. Failures
    (CVODES CV_TOO_MUCH_WORK has been seen) are caught and printed.
(c) central finite differences of [f; g]: 16 extra evaluations, timed as such.
(d) pointwise (two rows per grid point) against aggregate (one KS row per limit)
    constraints: build time, and wall time per IPOPT iteration of one start (the projected
    paper's gains, 15 iterations).
(e) the default 8 + 1 start tuning ``tune(TuningProblem(), SolverSettings(jobs=2))`` and with
    jobs=1, wall time and speed-up; target <= 20 s with jobs=2 on 2 cores. Also the tuned
    acc_rms against the passive car's.

Ratios are against the baseline measured in the same run; a missed target prints BELOW TARGET.
The machine may be shared: the load average at start and end is printed with the results.
The script always exits 0: it reports, it does not assert.

Run from the repository root with the package installed::

    python bench/bench_tune.py            # everything (~4-6 min on 2 cores)
    python bench/bench_tune.py --quick    # skip the adjoint-setting NLP build and jobs=1 tuning
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import casadi as ca
import numpy as np

import dobtune
from dobtune._casadi import silenced  # CasADi dumps a failing function's inputs to stdout
from dobtune.tune import SolverSettings, TuningNLP, TuningProblem, start_points, tune

GRADIENT_TARGET = 3.0     # objective + gradient within 3x one simulation
TUNE_TARGET = 20.0        # s, default 8-start tuning with jobs=2 on 2 cores
W_DESIGN = np.log([40.0, 40.0, 40.0, 40.0, 200.0, 200.0, 1.0, 1.0])


def best_of(fn, repeat):
    """(minimum wall time over ``repeat`` calls, last result); one untimed warm-up call."""
    out = fn()
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return min(ts), out


def short(err):
    lines = [ln for ln in str(err).splitlines() if ln.strip()]
    return (lines[-1] if lines else repr(err))[:160]


def verdict(ratio, target):
    return "OK" if ratio <= target else "BELOW TARGET"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="timed repeats per measurement (5)")
    ap.add_argument("--quick", action="store_true",
                    help="skip building the sensitivity='adjoint' NLP (~100 s) and the jobs=1 tuning")
    args = ap.parse_args(argv)
    R = max(1, args.repeat)
    # (a) times calls of a few ms on a machine that may be shared: the best of more repeats
    RA = max(R, 25)

    print(f"dobtune {dobtune.__version__}, casadi {ca.__version__}, numpy {np.__version__}, "
          f"python {platform.python_version()}, {os.cpu_count()} cores, "
          f"load average at start {os.getloadavg()[0]:.2f}")
    rows = []  # (measurement, seconds, baseline label, ratio, target, verdict)

    # ---------------- (a) simulation vs objective + gradient (forward sensitivities) -------
    t = time.perf_counter()
    nlp = TuningNLP(TuningProblem(), SolverSettings())
    t_build = time.perf_counter() - t
    ng = nlp.lbg.size
    print(f"\nTuningNLP build (forward, aggregate): {t_build:.2f} s; {len(nlp.free)} variables, "
          f"{ng} constraint rows {[(n, k) for n, _, k in nlp.groups]}")
    # The NLP's simulation remembers its last evaluation (DifferentiableSimulation): every
    # timing below except the 'warm' one forgets it first, so each is a full computation.
    def cold(fn):
        def run():
            for sim in getattr(nlp, "_sims", ()):
                sim.forget()
            return fn()
        return run

    t_sim, (f0, g0) = best_of(cold(lambda: nlp.evaluate_fg(W_DESIGN)), RA)
    W = ca.MX.sym("w", len(nlp.free))
    F, G = nlp.evaluate_fg(W)
    jac_fg = ca.Function("jac_fg", [W], [ca.jacobian(ca.vertcat(F, G), W)])
    t_jac, J = best_of(cold(lambda: jac_fg(W_DESIGN)), RA)
    x = np.append(W_DESIGN, float(f0))
    nlp_g = nlp.solver.get_function("nlp_g")
    nlp_jac_g = nlp.solver.get_function("nlp_jac_g")
    t_nlp_g, _ = best_of(cold(lambda: nlp_g(x, [])), RA)
    t_nlp_jac, _ = best_of(cold(lambda: nlp_jac_g(x, [])), RA)
    # what IPOPT does at a point: g, then (at most points) the Jacobian there. During a solve
    # the simulation integrates the sensitivities with every evaluation (eager_jacobian), so
    # the pair costs one integration of states + sensitivities; measured cold, as a pair.
    def pair():
        nlp_g(x, [])
        nlp_jac_g(x, [])
    with nlp._eager_jacobians():
        t_pair, _ = best_of(cold(pair), RA)
    # without eager Jacobians: nlp_jac_g right after nlp_g (the values from memory)
    warm = []
    for _ in range(RA + 1):
        cold(lambda: nlp_g(x, []))()
        t = time.perf_counter()
        nlp_jac_g(x, [])
        warm.append(time.perf_counter() - t)
    t_nlp_jac_warm = min(warm[1:])
    rows.append(("one simulation: evaluate_fg (f, g)", t_sim, "-", 1.0, None, ""))
    rows.append(("one simulation: solver nlp_g", t_nlp_g, "nlp_g", 1.0, None, ""))
    r = t_pair / t_nlp_g
    rows.append(("(a) f, g + d[f;g]/dw as in a solve", t_pair, "nlp_g", r, GRADIENT_TARGET,
                 verdict(r, GRADIENT_TARGET)))
    rows.append(("(a) casadi.jacobian, values then sens.", t_jac, "evaluate_fg", t_jac / t_sim, None, ""))
    rows.append(("(a) nlp_jac_g, values then sens.", t_nlp_jac, "nlp_g", t_nlp_jac / t_nlp_g, None, ""))
    rows.append(("(a) nlp_jac_g after nlp_g, not eager", t_nlp_jac_warm, "nlp_g", t_nlp_jac_warm / t_nlp_g,
                 None, ""))

    # CasADi's own forward differentiation of the integrators (CVODES forward sensitivities,
    # as the 'forward' integrators of ClosedLoop.segments) against DifferentiableSimulation's
    # sensitivity equations integrated as states: the Jacobian of states on the grid and the
    # integrals of one car w.r.t. the 8 gains, both cold
    from dobtune.sim.simulate import DifferentiableSimulation

    loop, opts = nlp.loop, nlp.problem.options
    th = ca.MX.sym("th", 8)
    Xc, Qc = loop.symbolic(opts, "forward", family=True)(ca.DM.zeros(loop.nx), th, ca.DM(loop.car))
    jac_casadi = ca.Function("jc", [th], [ca.jacobian(ca.vertcat(ca.vec(Xc), Qc), th)])
    dsim = DifferentiableSimulation(loop, opts, np.asarray(loop.car).reshape(-1, 1))
    Xd, Qd = dsim(th)
    jac_states = ca.Function("jd", [th], [ca.jacobian(ca.vertcat(ca.vec(Xd), Qd), th)])
    th0 = nlp.theta(W_DESIGN)

    def cold_states():
        dsim.forget()
        return jac_states(th0)

    t_jc, _ = best_of(lambda: jac_casadi(th0), R)
    t_jd, _ = best_of(cold_states, R)
    rows.append(("(a) states + integrals Jacobian, as states", t_jd, "-", 1.0, None, ""))
    rows.append(("(a) the same, CasADi forward sensitivities", t_jc, "as states", t_jc / t_jd, None, ""))

    # ---------------- (b) reverse mode / adjoint ---------------------------------------------
    rev = nlp.evaluate_fg.reverse(1)
    try:
        t_rev1, _ = best_of(cold(lambda: rev(W_DESIGN, f0, g0, 1.0, np.zeros(ng))), R)
        r = t_rev1 / t_sim
        rows.append(("(b) grad f alone, reverse mode", t_rev1, "evaluate_fg", r, None, ""))
    except RuntimeError as err:
        print(f"(b) reverse-mode grad f FAILED: {short(err)}")
    m = 1 + ng
    revm = nlp.evaluate_fg.reverse(m)
    seeds_f = ca.DM(np.eye(m)[0:1, :])
    seeds_g = ca.DM(np.eye(m)[1:, :])
    try:
        t_revm, Jr = best_of(cold(lambda: revm(W_DESIGN, f0, g0, seeds_f, seeds_g)), R)
        Jr = np.array(Jr, dtype=float).T
        err_r = np.max(np.abs(Jr - np.array(J)) / np.maximum(np.abs(np.array(J)).max(axis=1, keepdims=True), 1e-300))
        r = t_revm / t_sim
        rows.append((f"(b) d[f;g]/dw reverse mode, {m} seeds", t_revm, "evaluate_fg", r, None, ""))
        print(f"(b) reverse vs forward Jacobian: largest row-relative difference {err_r:.1e}")
    except RuntimeError as err:
        print(f"(b) reverse-mode Jacobian FAILED: {short(err)}")
    if not args.quick:
        t = time.perf_counter()
        try:
            nlp_a = TuningNLP(TuningProblem(), SolverSettings(sensitivity="adjoint"))
            t_build_a = time.perf_counter() - t
            rows.append(("(b) TuningNLP build, sensitivity='adjoint'", t_build_a, "forward build",
                         t_build_a / t_build, None, ""))
            Fa, Ga = nlp_a.evaluate_fg(W)
            jac_a = ca.Function("jac_a", [W], [ca.jacobian(ca.vertcat(Fa, Ga), W)])
            xa = np.append(W_DESIGN, float(f0))
            grad_a = ca.Function("grad_a", [W], [ca.gradient(Fa, W)])
            for label, fn in (("(b) grad f alone, sensitivity='adjoint'", lambda: grad_a(W_DESIGN)),
                              ("(b) d[f;g]/dw, sensitivity='adjoint'", lambda: jac_a(W_DESIGN)),
                              ("(b) solver nlp_jac_g, sensitivity='adjoint'",
                               lambda: nlp_a.solver.get_function("nlp_jac_g")(xa, []))):
                try:
                    with silenced():
                        ta, _ = best_of(fn, R)
                    r = ta / t_sim
                    rows.append((label, ta, "evaluate_fg", r, GRADIENT_TARGET, verdict(r, GRADIENT_TARGET)))
                except RuntimeError as err:
                    print(f"{label} FAILED: {short(err)}")
            # a stiff design, where adjoint CVODES has been seen to give up
            w_stiff = np.log([100.0, 100.0, 100.0, 100.0, 2000.0, 2000.0, 5.0, 5.0])
            try:
                with silenced():
                    jac_a(w_stiff)
                print("(b) sensitivity='adjoint' at the stiff design c=100, lambda=2000, eps=5: ok")
            except RuntimeError as err:
                print(f"(b) sensitivity='adjoint' at the stiff design c=100, lambda=2000, eps=5 FAILED: "
                      f"{short(err)}")
            try:
                with silenced():
                    jac_fg(w_stiff)
                print("(b) forward at the same stiff design: ok")
            except RuntimeError as err:
                print(f"(b) forward at the same stiff design FAILED: {short(err)}")
        except RuntimeError as err:
            print(f"(b) TuningNLP(sensitivity='adjoint') FAILED: {short(err)}")

    # ---------------- (c) central finite differences ------------------------------------------
    h = 1e-4

    def central():
        cols = []
        for i in range(len(W_DESIGN)):
            e = np.zeros(len(W_DESIGN))
            e[i] = h
            fp, gp = nlp.evaluate_fg(W_DESIGN + e)
            fm, gm = nlp.evaluate_fg(W_DESIGN - e)
            cols.append((np.r_[float(fp), np.array(gp).ravel()] - np.r_[float(fm), np.array(gm).ravel()]) / (2 * h))
        return np.column_stack(cols)

    t_fd, Jfd = best_of(cold(central), max(1, R // 2))
    r = t_fd / t_sim
    rows.append(("(c) central FD, 16 extra evaluations", t_fd, "evaluate_fg", r, None, ""))
    rows.append(("(c) forward sensitivities / central FD", t_jac, "central FD", t_jac / t_fd, None, ""))
    err_fd = np.max(np.abs(Jfd - np.array(J)) / np.maximum(np.abs(np.array(J)).max(axis=1, keepdims=True), 1e-300))
    print(f"(c) central FD (h = {h:g}) vs forward Jacobian at default tolerances: largest row-relative "
          f"difference {err_fd:.1e}")

    # ---------------- (d) pointwise vs aggregate ---------------------------------------------
    per_iter = {}
    for mode in ("aggregate", "pointwise"):
        st = SolverSettings(starts=0, max_iter=15, constraints=mode)
        t = time.perf_counter()
        n = TuningNLP(TuningProblem(), st)
        tb = time.perf_counter() - t
        start = start_points(n)[-1]
        res = n.solve(start)
        per_iter[mode] = res.seconds / max(res.iterations, 1)
        if mode == "aggregate":
            st_ip = n.solver.stats()
            ng, nj = st_ip.get("n_call_nlp_g", 0), st_ip.get("n_call_nlp_jac_g", 0)
            print(f"(d) IPOPT asked for the Jacobian at {nj} of the {ng} points where it evaluated g "
                  f"({100.0 * nj / max(ng, 1):.0f} %): what eager Jacobians bank on")
        print(f"(d) {mode:9s}: build {tb:6.2f} s, {n.lbg.size:5d} rows; one start: {res.iterations} "
              f"iterations in {res.seconds:.2f} s ({res.status}, objective {res.objective:.5g}, "
              f"violation {res.violation:.1e})")
    rows.append(("(d) per IPOPT iteration, aggregate (KS)", per_iter["aggregate"], "-", 1.0, None, ""))
    r = per_iter["pointwise"] / per_iter["aggregate"]
    rows.append(("(d) per IPOPT iteration, pointwise", per_iter["pointwise"], "aggregate", r, None, ""))

    # ---------------- (e) default multi-start tuning -----------------------------------------
    t = time.perf_counter()
    res2 = tune(TuningProblem(), SolverSettings(jobs=2))
    t_tune2 = time.perf_counter() - t
    rows.append(("(e) tune(): 8 + 1 starts, jobs=2", t_tune2, "target 20 s", t_tune2 / TUNE_TARGET, 1.0,
                 verdict(t_tune2, TUNE_TARGET)))
    print(f"(e) jobs=2: {res2.status}; {res2.message}")
    print("    starts: " + ", ".join(f"{s.index}:{s.status[:14]}/{s.iterations}it/{s.seconds:.1f}s"
                                      for s in sorted(res2.starts, key=lambda s: s.index)))
    if not args.quick:
        t = time.perf_counter()
        res1 = tune(TuningProblem(), SolverSettings(jobs=1))
        t_tune1 = time.perf_counter() - t
        rows.append(("(e) tune(): 8 + 1 starts, jobs=1", t_tune1, "jobs=2", t_tune1 / t_tune2, None, ""))
        same = np.allclose(res1.gains.vector(), res2.gains.vector(), rtol=1e-9)
        print(f"(e) jobs=1: {res1.status}; speed-up of jobs=2: {t_tune1 / t_tune2:.2f}x; "
              f"same gains as jobs=2: {same}")
    passive = nlp.normalisers["acc_rms"]
    if res2.metrics:
        a = res2.metrics["acc_rms"]
        print(f"(e) tuned acc_rms {a:.4f} m/s^2 vs passive {passive:.4f} m/s^2: "
              f"{100 * (1 - a / passive):.1f} % lower (target >= 45 %: {'OK' if a <= 0.55 * passive else 'BELOW TARGET'})")

    # ---------------- table ------------------------------------------------------------------
    print(f"\nload average at end {os.getloadavg()[0]:.2f}")
    w1 = max(len(r[0]) for r in rows)
    print(f"\n{'measurement':{w1}s}  {'time [s]':>10s}  {'baseline':>14s}  {'ratio':>8s}  {'target':>7s}  verdict")
    print("-" * (w1 + 60))
    for name, sec, base, ratio, target, v in rows:
        tg = f"<= {target:g}" if target is not None else "-"
        print(f"{name:{w1}s}  {sec:10.4f}  {base:>14s}  {ratio:8.2f}  {tg:>7s}  {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
