"""Benchmark: one paper-scenario closed-loop simulation, dobtune (CVODES) vs scipy.

What it measures
----------------
The wall time of ``ClosedLoop(design).simulate(gains, SimOptions(...))`` for a computable dobc
design -- ``Design(Vehicle(), 'dobc', 'scaled')`` with c_i = 40, lambda_j = 200, eps_j = 1 --
on the paper's bump road, T = 3 s, output grid dt = 1e-3 s (3001 points), reltol 1e-8,
abstol 1e-10. The integrators are built once and warmed up with one call (ClosedLoop caches
them per SimOptions), so the timed calls exclude construction; construction is reported
separately. The dobtune time is the whole ``simulate`` call: integration of the states and the
four integrals (as scaled extra states, see ``dobtune.sim.simulate.QUAD_SCALE``), the road on the
grid and the eight output signals.

It is compared with ``scipy.integrate.solve_ivp`` (methods 'LSODA' and 'Radau') on the same
closed loop written in numpy, x' = A_cl @ x + b * r(t), where A_cl = loop.closed_loop_matrix(gains)
and b = d(rhs)/dr (the right-hand side is affine in the road height r). scipy gets the same
tolerances, the same output grid (t_eval), the constant Jacobian (jac=A_cl) and the road's
breakpoints: it integrates piecewise over [0, 0.5], [0.5, 0.75], [0.75, 3] like dobtune does.
scipy computes states only (no quadratures, no signals), so the comparison favours scipy.

The integrator alone is then timed layer by layer (bare states with output only at the road
pieces' ends; the states on the grid; plus the integrals as CVODES quadratures, for scale; the
integrators simulate runs; simulate itself), each against LSODA, in wall time (best of) and in
CPU time (interleaved rounds, medians, against cpu_ratios' LSODA median): if even the bare
states are not 10x faster than LSODA, no CVODES simulation through CasADi can be.

Then what CasADi timing its own calls costs (``casadi_timing``): it reads ``std::clock()``, a system
call, before and after every right-hand-side and Jacobian evaluation; the calls are counted from
CVODES's statistics and one call is timed, which bounds the ratio to LSODA at these step counts.

Last, what bounding the step by the road's features costs (``road_features``): the same design
on the bump with its bound, on the bump without it (the baseline, the integrator as it ran before
roads bounded their steps), and on a 10 000-knot table sampling the bump, each with its steps.

Each method is timed as the best (minimum) of several repeats with time.perf_counter. On a
shared machine wall time measures the other processes as much as this one, so the comparison is
repeated in CPU time (time.thread_time), interleaved, medians over the rounds (``cpu_ratios``). The
results are checked against each other (suspension travel y3 and body displacement). Targets:
dobtune at least 10x faster than LSODA and 50x faster than Radau; a missed target is printed as
BELOW TARGET. The script always exits with status 0: it reports, it does not assert.

Run from the repository root, with the package installed (``make bench`` does this)::

    python bench/bench_simulate.py             # 5 repeats for dobtune, 3 for scipy
    python bench/bench_simulate.py --repeat 10 # N repeats for dobtune and for scipy
"""
from __future__ import annotations

import argparse
import math
import platform
import sys
import time

import casadi as ca
import numpy as np

import dobtune
from dobtune.model.design import Design, Gains
from dobtune.model.road import Bump
from dobtune.sim.simulate import ClosedLoop, SimOptions
from dobtune.model.vehicle import Vehicle
from benchkit import best_of

TARGETS = {"LSODA": 10.0, "Radau": 50.0}
GAINS = Gains(c=(40.0,) * 4, lam=(200.0, 200.0), eps=(1.0, 1.0))
OPTIONS = SimOptions(t_end=3.0, dt=1e-3, reltol=1e-8, abstol=1e-10)


def road_numpy(road):
    """The bump r(t) as a plain Python function of a float (what scipy's rhs calls)."""
    if not isinstance(road, Bump):
        raise TypeError("this benchmark only knows the bump road")
    h, t0, dur = road.height, road.start, road.duration
    w = 2.0 * math.pi / dur

    def r(t):
        return 0.5 * h * (1.0 - math.cos(w * (t - t0))) if t0 <= t < t0 + dur else 0.0

    return r


def linear_model(loop, gains):
    """(A_cl, b) with x' = A_cl x + b r, from the loop's own CasADi right-hand side."""
    A = loop.closed_loop_matrix(gains)
    x = ca.SX.sym("x", loop.nx)
    th = ca.SX.sym("gains", loop.design.n_gains)
    r = ca.SX.sym("r")
    xdot = loop.rhs(x, th, r)[0]
    drdx = ca.Function("b", [x, th, r], [ca.jacobian(xdot, r)])
    b = np.array(drdx(np.zeros(loop.nx), loop.design.loop_vector(gains), 0.0), dtype=float).ravel()
    # affine in r: check against a finite difference at a nonzero state
    x1 = np.linspace(0.1, 0.6, loop.nx)
    f = lambda rv: np.array(loop.rhs(x1, loop.design.loop_vector(gains), rv)[0], dtype=float).ravel()
    if not np.allclose(f(0.01), A @ x1 + b * 0.01, rtol=1e-10, atol=1e-8 * np.abs(A @ x1).max()):
        print("WARNING: the casadi rhs is not A_cl x + b r; the scipy comparison is not like for like")
    return A, b


def scipy_runner(loop, gains, options, method, with_jac=True):
    """A zero-argument callable integrating the numpy closed loop piecewise on the output grid."""
    from scipy.integrate import solve_ivp

    A, b = linear_model(loop, gains)
    r = road_numpy(loop.road)
    grid = options.grid()
    pieces = loop.road.intervals(0.0, options.t_end)

    def rhs(t, x):
        return A @ x + b * r(t)

    def jac(t, x):
        return A

    def run():
        X = np.empty((loop.nx, grid.size))
        X[:, 0] = 0.0
        xk = np.zeros(loop.nx)
        nfev = njev = nlu = 0
        for _, a, e in pieces:
            sel = np.nonzero((grid > a + 1e-12) & (grid <= e + 1e-12))[0]
            t_eval = np.clip(grid[sel], a, e)
            if t_eval.size == 0 or abs(t_eval[-1] - e) > 1e-12:
                t_eval = np.append(t_eval, e)  # always return the state at the piece's end
            sol = solve_ivp(rhs, (a, e), xk, method=method, t_eval=t_eval,
                            jac=jac if with_jac else None,
                            rtol=options.reltol, atol=options.abstol)
            if not sol.success:
                raise RuntimeError(f"scipy {method} failed: {sol.message}")
            X[:, sel] = sol.y[:, : sel.size]
            xk = sol.y[:, -1]
            nfev += sol.nfev
            njev += sol.njev
            nlu += sol.nlu
        return X, {"nfev": nfev, "njev": njev, "nlu": nlu}

    return run


def max_rel_diff(a, b):
    """max|a - b| / max|a| (the trajectories cross zero, so pointwise ratios are meaningless)."""
    return float(np.max(np.abs(a - b)) / np.max(np.abs(a)))


def time_dobtune(controller, coordinates, gains, options, repeat):
    """Construction costs, then the best-of-``repeat`` warm simulate time."""
    t0 = time.perf_counter()
    design = Design(Vehicle(), controller, coordinates)
    t_design = time.perf_counter() - t0
    t0 = time.perf_counter()
    loop = ClosedLoop(design)
    t_loop = time.perf_counter() - t0
    t0 = time.perf_counter()
    loop.segments(options)  # builds and caches the three CVODES integrators
    t_segments = time.perf_counter() - t0
    t0 = time.perf_counter()
    loop.simulate(gains, options)  # warm-up (first call also allocates CVODES memory)
    t_warm = time.perf_counter() - t0
    # the best of ``repeat`` calls, and where that call spent its time: the integrator calls
    # (its stats['seconds']) vs. everything after them
    best, traj, cvodes = math.inf, None, math.nan
    for _ in range(repeat):
        t0 = time.perf_counter()
        tr = loop.simulate(gains, options)
        dt = time.perf_counter() - t0
        if dt < best:
            best, traj, cvodes = dt, tr, tr.stats["seconds"]
    grid = options.grid()
    t_road, road = best_of(lambda: loop.road(grid), repeat)
    t_sig, _ = best_of(lambda: loop.signals.map(grid.size)(traj.states, loop.design.loop_vector(gains),
                                                           road.reshape(1, -1)), repeat)
    return {"loop": loop, "traj": traj, "seconds": best, "cvodes": cvodes, "road": t_road,
            "signals": t_sig,
            "design": t_design, "closed_loop": t_loop, "integrators": t_segments, "warm_up": t_warm}


def cvodes_floor(loop, gains, options, repeat):
    """What the integrator alone costs, layer by layer, on the same loop, road pieces,
    tolerances and step budget as ``simulate``: (a) the bare states, output only at each road
    piece's end; (b) the states on the output grid; (c) the states on the grid and the four
    integrals as CVODES quadratures (how ``simulate`` computed them before it carried them as
    scaled states); (d) the integrators ``simulate`` runs (the integrals as scaled extra states);
    (e) ``simulate`` itself. All are called through CasADi's zero-copy buffers, like
    ``simulate``. Timed in ``repeat`` interleaved rounds: {label: (best wall seconds, median CPU
    seconds (time.thread_time))}."""
    from dobtune import _casadi
    from dobtune.sim.loop import BufferedCall

    x, th, r, P = loop.symbols
    t = ca.SX.sym("t")
    grid = options.grid()
    pv = np.concatenate([loop.design.loop_vector(gains), loop.car])
    runs = {}
    for label, on_grid, quads in (("bare states, piece ends only", False, False),
                                  ("states on the grid", True, False),
                                  ("states on the grid + CVODES quadratures", True, True)):
        calls = []
        for i, a, b in loop.road.intervals(0.0, options.t_end):
            xdot, quad = loop.rhs_family(x, th, P, loop.road.piece(i, t))
            dae = {"x": x, "p": ca.vertcat(th, P), "t": t, "ode": xdot}
            if quads:
                dae["quad"] = quad
            inside = [float(g) for g in grid if a + 1e-12 < g < b - 1e-12] if on_grid else []
            F = _casadi.integrator(f"floor{i}", dae, a, inside + [b], reltol=options.reltol,
                                   abstol=options.abstol, max_num_steps=options.max_num_steps)
            calls.append(BufferedCall(F, np.arange(1, len(inside) + 2)))

        def run(calls=calls):
            xk = np.zeros(loop.nx)
            for c in calls:
                xk = c(xk, pv)[:, -1].copy()
            return xk

        runs[label] = run
    # what simulate itself runs: the integrals as scaled extra states (dobtune.sim.simulate.QUAD_SCALE)
    calls = [BufferedCall(seg.F, seg.idx, seg.coef) for seg in loop.segments(options)]
    z0 = np.zeros(calls[0].x0.size)

    def run_simulate_integrators():
        zk = z0
        for c in calls:
            zk = c(zk, pv)[:, -1].copy()
        return zk

    runs["states on the grid + integrals as states"] = run_simulate_integrators
    runs["simulate (+ signals, copies, stats)"] = lambda: loop.simulate(gains, options)
    wall, cpu = {k: [] for k in runs}, {k: [] for k in runs}
    for _ in range(repeat):
        for k, run in runs.items():
            t0, c0 = time.perf_counter(), time.thread_time()
            run()
            cpu[k].append(time.thread_time() - c0)
            wall[k].append(time.perf_counter() - t0)
    return {k: (min(wall[k]), float(np.median(cpu[k]))) for k in runs}


def print_dobtune(d, grid):
    """The construction costs and the warm simulate of :func:`time_dobtune`'s result ``d``."""
    st = d["traj"].stats
    print("dobtune construction (not in the timings below):")
    print(f"  Design(...)            {d['design'] * 1e3:9.2f} ms")
    print(f"  ClosedLoop(...)        {d['closed_loop'] * 1e3:9.2f} ms")
    print(f"  3 CVODES integrators   {d['integrators'] * 1e3:9.2f} ms")
    print(f"  warm-up simulate       {d['warm_up'] * 1e3:9.2f} ms")
    print(f"dobtune warm simulate: {d['seconds'] * 1e3:.2f} ms (CVODES: {st['nsteps']} steps, "
          f"{st['nfevals']} rhs evals, {st['nlinsetups']} lin. setups)")
    print(f"  integrator calls + copies (stats['seconds'])  {d['cvodes'] * 1e3:7.2f} ms")
    print(f"  rest of simulate                              {(d['seconds'] - d['cvodes']) * 1e3:7.2f} ms"
          f"  (alone: Road.__call__(grid) {d['road'] * 1e3:.2f} ms, "
          f"signals.map({grid.size}) {d['signals'] * 1e3:.2f} ms)")
    print()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=None, metavar="N",
                    help="repeats per method, best taken (default: 5 for dobtune, 3 for scipy)")
    args = ap.parse_args(argv)
    rep_d = args.repeat if args.repeat else 5
    rep_s = args.repeat if args.repeat else 3
    if rep_d < 1:
        ap.error("--repeat must be at least 1")

    grid = OPTIONS.grid()
    print(f"dobtune {dobtune.__version__}, casadi {ca.__version__}, numpy {np.__version__}, "
          f"python {platform.python_version()}")
    print(f"scenario: dobc (scaled) c=40 lambda=200 eps=1, bump road, T={OPTIONS.t_end} s, "
          f"dt={OPTIONS.dt} s ({grid.size} points), reltol={OPTIONS.reltol:g}, "
          f"abstol={OPTIONS.abstol:g}")
    print(f"repeats: dobtune {rep_d}, scipy {rep_s} (best of)")
    print()

    d = time_dobtune("dobc", "scaled", GAINS, OPTIONS, rep_d)
    loop, traj = d["loop"], d["traj"]
    print_dobtune(d, grid)

    rows = [("dobtune (CVODES)", d["seconds"], None)]
    checks = []
    try:
        import scipy
    except ImportError:
        scipy = None
        print("scipy is not installed: no comparison (pip install scipy)")
    if scipy is not None:
        th = GAINS.vector()
        road = traj.road.reshape(1, -1)
        # The setup is the same numpy right-hand side; scipy then estimates the
        # Jacobian by finite differences. Giving it the exact constant Jacobian is shown too.
        for method in ("LSODA", "Radau"):
            for with_jac in (False, True):
                run = scipy_runner(loop, GAINS, OPTIONS, method, with_jac)
                secs, (X, info) = best_of(run, rep_s)
                S = np.array(loop.signals.map(grid.size)(X, th, road), dtype=float)
                label = f"{method}{' +jac' if with_jac else ''}"
                checks.append((label, max_rel_diff(traj.states[2], X[2]),
                               max_rel_diff(traj.signals["body"], S[2]), info))
                rows.append((f"scipy {label} (scipy {scipy.__version__})", secs, (method, with_jac)))

    print(f"{'method':<34}{'seconds':>12}{'ratio to dobtune':>20}")
    for name, secs, _ in rows:
        print(f"{name:<34}{secs:>12.5f}{secs / d['seconds']:>19.1f}x")
    print()
    for method, dy3, dbody, info in checks:
        print(f"agreement with {method}: max rel. diff travel y3 {dy3:.2e}, body {dbody:.2e} "
              f"(scipy: {info['nfev']} rhs evals, {info['njev']} jac evals, {info['nlu']} LUs)")
    for name, secs, key in rows:
        if key is None:
            continue
        method, with_jac = key
        ratio, target = secs / d["seconds"], TARGETS[method]
        flag = "" if ratio >= target else "  BELOW TARGET"
        how = "given the exact Jacobian" if with_jac else "same rhs, scipy's own Jacobian"
        print(f"speed-up vs {method} ({how}): {ratio:.1f}x (target >= {target:g}x){flag}")

    cpu = cpu_ratios(loop, rep_s) if scipy is not None else {}
    # How far down could a CVODES simulation through CasADi go? The integrator alone, layer by
    # layer: if even the bare states are not 10x faster than LSODA, no simulate can be.
    lsoda = min((secs for _, secs, key in rows if key and key[0] == "LSODA"), default=None)
    print()
    print("the integrator alone (CasADi CVODES, same loop, pieces and tolerances; buffers), "
          "best wall | median CPU, interleaved:")
    for label, (secs, cpu_secs) in cvodes_floor(loop, GAINS, OPTIONS, max(rep_d, 10)).items():
        vs = f"   LSODA / this: {lsoda / secs:5.1f}x" if lsoda else ""
        if cpu.get("scipy LSODA"):
            vs += f"  | CPU {cpu_secs * 1e3:6.2f} ms, LSODA / this: {cpu['scipy LSODA'] / cpu_secs:4.1f}x"
        print(f"  {label:<42}{secs * 1e3:8.2f} ms{vs}")
    print()
    casadi_timing(loop, cpu.get("scipy LSODA"))
    p = time_dobtune("passive", "physical", GAINS, OPTIONS, rep_d)
    print(f"passive (physical), same scenario: {p['seconds'] * 1e3:.2f} ms warm simulate "
          f"(integrator calls + copies {p['cvodes'] * 1e3:.2f} ms, {p['traj'].stats['nsteps']} steps)")
    print()
    road_features(rep_d)
    return 0


def casadi_timing(loop, lsoda_cpu, rounds=7, n=2000):
    """What bounds the ratio to LSODA: CasADi's OracleFunction::calc_function reads
    ``std::clock()`` (``clock_gettime(CLOCK_PROCESS_CPUTIME_ID)``, a system call) before and
    after every right-hand-side and Jacobian evaluation, unconditionally in CasADi 3.8. CVODES's
    every linear setup evaluates the Jacobian (CasADi's default ``always_recalculate_jacobian``),
    so a simulation makes 2 (nfevals + nlinsetups) such calls, as ``strace -c`` counts them.

    In CPU time (time.thread_time), interleaved: each round times one simulate and ``n`` calls
    of time.process_time (the same system call), less ``n`` of time.perf_counter (the Python
    call around it: a vDSO read, no system call); medians over the rounds. ``lsoda_cpu`` is
    LSODA's CPU-time median from :func:`cpu_ratios` (None: no ratios)."""
    def batch(fn):
        t0 = time.thread_time()
        for _ in range(n):
            fn()
        return (time.thread_time() - t0) / n

    sim, clock = [], []
    for _ in range(rounds):
        t0 = time.thread_time()
        traj = loop.simulate(GAINS, OPTIONS)
        sim.append(time.thread_time() - t0)
        clock.append(batch(time.process_time) - batch(time.perf_counter))
    st, sim, clock = traj.stats, float(np.median(sim)), float(np.median(clock))
    calls = 2 * (st["nfevals"] + st["nlinsetups"])
    secs = calls * clock
    print(f"CasADi timing its own calls (std::clock() around every RHS and Jacobian evaluation), "
          f"CPU time, median of {rounds} rounds:")
    print(f"  2 x ({st['nfevals']} rhs + {st['nlinsetups']} Jacobian evals) = {calls} clock() calls, "
          f"{clock * 1e6:.2f} us each here: {secs * 1e3:.2f} ms of the simulate's {sim * 1e3:.2f} ms "
          f"({100 * secs / sim:.0f}%)")
    if lsoda_cpu:
        print(f"  LSODA / simulate {lsoda_cpu / sim:.1f}x; the simulate less those calls "
              f"{(sim - secs) * 1e3:.2f} ms: LSODA / that {lsoda_cpu / (sim - secs):.1f}x")
    print()


def cpu_ratios(loop, rounds):
    """The same comparison in CPU time (time.thread_time: what this process computed, not what
    it waited for on a shared machine), interleaved: each round runs simulate, LSODA and Radau
    (scipy's own Jacobian) once; medians over the rounds, and the ratios of the medians.
    Returns the medians by name."""
    runs = {"dobtune simulate": lambda: loop.simulate(GAINS, OPTIONS),
            "scipy LSODA": scipy_runner(loop, GAINS, OPTIONS, "LSODA", False),
            "scipy Radau": scipy_runner(loop, GAINS, OPTIONS, "Radau", False)}
    cpu = {k: [] for k in runs}
    for _ in range(max(rounds, 5)):
        for k, run in runs.items():
            t0 = time.thread_time()
            run()
            cpu[k].append(time.thread_time() - t0)
    med = {k: float(np.median(v)) for k, v in cpu.items()}
    base = med["dobtune simulate"]
    print(f"CPU time, interleaved, median of {len(cpu['scipy LSODA'])} rounds:")
    for k, v in med.items():
        print(f"  {k:<20}{v * 1e3:9.2f} ms  {v / base:6.1f}x")
    print()
    return med


class _UnboundedBump(Bump):
    """The paper's bump without a step bound (Road.max_step inf on every piece): the integrator
    as it ran before roads bounded their steps, the baseline of :func:`road_features`."""

    def max_step(self, i):
        return math.inf


def road_features(repeat):
    """What bounding the step by the road's features costs: the warm simulate of the dobc design
    on the paper's bump (its bump piece bounded by duration/4), on the same bump without a bound
    (the baseline), and on a 10 000-knot table sampling the bump (one piece, the step bounded
    by the 0.3 ms knot spacing). Verification runs (fresh, 100x tighter, half the shortest
    feature on every piece) are timed for the bump and the table."""
    from dobtune.sim.metrics import assess
    from dobtune.model.road import TableRoad

    design = Design(Vehicle(), "dobc", "scaled")
    t = np.linspace(0.0, OPTIONS.t_end, 10000)
    bump = Bump()
    roads = {"bump, no step bound (before)": _UnboundedBump(), "bump (duration/4 on the bump)": bump,
             "10 000-knot table of the bump": TableRoad(tuple(t), tuple(bump(t)), "bench")}
    print("road features (dobc scaled, T = 3 s, 1 ms grid): warm simulate, best of", repeat)
    base = None
    for label, road in roads.items():
        loop = ClosedLoop(design, road=road)
        loop.simulate(GAINS, OPTIONS)
        secs, tr = best_of(lambda: loop.simulate(GAINS, OPTIONS), repeat)
        base = base or secs
        acc = math.sqrt(tr.integrals["acc"] / OPTIONS.t_end)
        line = (f"  {label:<34}{secs * 1e3:8.2f} ms  {secs / base:5.2f}x  {tr.stats['nsteps']:6d} steps "
                f"{tr.stats['pieces']} pieces  acc_rms {acc:.6g}")
        if not isinstance(road, _UnboundedBump):
            t0 = time.perf_counter()
            a = assess(loop, GAINS, OPTIONS)
            line += f"  assess {time.perf_counter() - t0:.2f} s (check max rel. diff {a.check['max_relative_difference']:.1e})"
        print(line)


if __name__ == "__main__":
    main()
    sys.exit(0)
