"""Benchmark: an 8-point study sweep run with one worker and with two (`dobtune run --jobs`).

What it measures
----------------
The wall time of ``dobtune.study.runner.run_study`` on an 8-point sweep: the proposed law (dobc,
scaled coordinates) tuned for each of 8 body masses, 232..348 kg (-20 % .. +20 % of the
published 290 kg), on the paper's bump (T = 3 s, 1 ms grid), limits 8 cm / 2.5 kN, with a
reduced solver budget: ``solver.starts = 0`` (the paper's gains, projected, as the only start:
one IPOPT run per point, so a point is serial work whatever the jobs) and ``solver.max_iter =
80`` (about 1 s of work per point: with much less, the pool's fixed costs -- starting
processes, building each point's integrators -- swamp the work). The study is written to a
temporary folder and run twice, into two fresh temporary results roots:

* ``jobs=1``: points one after the other in this process (the command's default).
* ``jobs=2``: two points at a time in a local process pool (each tuning single-process).

For reference it also times a third run, ``jobs=1`` with each tuning's starts run one after
the other in-process (``os.cpu_count`` reported as 1 during that run, which is what makes
runner.py give the tuning one job): the speed-up of ``jobs=2`` over that run is the gain from
running points in parallel alone. It is printed for information; the target is checked on the
first ratio (the command's default against ``--jobs 2``).

Each time is one run of the whole sweep with time.perf_counter, including the runner's own
work (study.resolved.yaml, the manifest, one atomic JSON file per point) but not the report,
and not loading the study. CasADi builds each point's integrators inside the worker, so both
runs pay the same construction costs.

It prints both wall times, the speed-up jobs=1 / jobs=2 against the target (>= 1.8x on 2 cores;
a miss is printed as BELOW TARGET), the status of every point, and checks that the two runs
give the same results: the largest absolute and relative differences of the 8 metrics and of
the gains over all points (expected 0: the same computation in another process). It also
prints the CPU count and the load average, since a busy machine lowers the speed-up.

The script always exits with status 0: it reports, it does not assert. Run it from the
repository root with the package installed (about half a minute on 2 cores)::

    python bench/bench_sweep.py
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import sys
import tempfile
import time
from unittest import mock

MASSES = [232.0, 248.6, 265.1, 281.7, 298.3, 314.9, 331.4, 348.0]
TARGET = 1.8

STUDY = f"""name: bench_sweep
description: dobc tuned for 8 body masses, reduced budget (benchmark).
vehicle: {{name: paper, body_mass: 290.0, wheel_mass: 59.0, spring_stiffness: 16812.0,
          tire_stiffness: 190000.0, damping: 1000.0}}
scenarios:
  - name: bump
    road: {{type: bump, height: 0.05, start: 0.5, duration: 0.25}}
    t_end: 3.0
    dt: 0.001
controllers:
  - name: dobc-tuned
    type: dobc
    coordinates: scaled
    tune: {{}}
limits: {{travel: 0.08, force: 2500}}
solver: {{starts: 0, seed: 0, max_iter: 80}}
sweep:
  grid:
    vehicle.body_mass: {MASSES}
"""

METRICS = ("acc_rms", "acc_peak", "body_travel_peak", "susp_travel_peak", "wheel_travel_peak",
           "force_peak", "force_rms", "tire_load_rms")


def _results(study_dir):
    """hash -> (label, status, metrics, flat gains) from the point files."""
    out = {}
    with open(os.path.join(study_dir, "manifest.json"), encoding="utf-8") as fh:
        man = json.load(fh)
    for e in man["points"]:
        with open(os.path.join(study_dir, e["file"]), encoding="utf-8") as fh:
            d = json.load(fh)
        g = d["result"]["gains"] or {}
        flat = [float(v) for k in ("c", "lambda", "epsilon") for v in (g.get(k) or [])]
        out[e["hash"]] = (d["label"], d["status"], d["result"]["metrics"] or {}, flat)
    return out


def _diff(a, b):
    """Largest absolute and relative differences of metrics and gains between two runs."""
    worst = {"metrics_abs": 0.0, "metrics_rel": 0.0, "gains_abs": 0.0, "gains_rel": 0.0}
    mismatched = []
    for h in a:
        if h not in b:
            mismatched.append(h)
            continue
        la, sa, ma, ga = a[h]
        lb, sb, mb, gb = b[h]
        if sa != sb or set(ma) != set(mb) or len(ga) != len(gb):
            mismatched.append(la)
            continue
        for kind, xs, ys in (("metrics", [ma[k] for k in sorted(ma)], [mb[k] for k in sorted(mb)]),
                             ("gains", ga, gb)):
            for x, y in zip(xs, ys):
                if math.isinf(x) and x == y:
                    continue
                d = abs(x - y)
                worst[kind + "_abs"] = max(worst[kind + "_abs"], d)
                worst[kind + "_rel"] = max(worst[kind + "_rel"], d / abs(x) if x else d)
    return worst, mismatched + [h for h in b if h not in a]


def main(argv=None):
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " ")).parse_args(argv)
    from dobtune import __version__
    from dobtune._casadi import CASADI_VERSION
    from dobtune.study.runner import run_study
    from dobtune.study import load_study

    print(f"dobtune {__version__}, casadi {CASADI_VERSION}, python {platform.python_version()}, "
          f"{os.cpu_count()} CPU(s), load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory(prefix="bench_sweep-") as tmp:
        path = os.path.join(tmp, "bench_sweep.yaml")
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(STUDY)
        study = load_study(path)
        n = len(study.points())
        print(f"study: {n} points, dobc tuned (scaled), body mass {MASSES[0]:g}..{MASSES[-1]:g} kg, "
              f"T = 3 s, starts = 0 (the paper's gains only), max_iter = 80")
        times, dirs = {}, {}
        for jobs, what in ((1, "jobs=1"), (2, "jobs=2"), ("1s", "jobs=1, starts in-process")):
            root = os.path.join(tmp, f"jobs{jobs}")
            st = load_study(path)
            with mock.patch("os.cpu_count", return_value=1) if jobs == "1s" else contextlib.nullcontext():
                t0 = time.perf_counter()
                man = run_study(st, root, jobs=2 if jobs == 2 else 1, progress=False)
                times[jobs] = time.perf_counter() - t0
            dirs[jobs] = man["dir"]
            print(f"{what:26s} {times[jobs]:7.1f} s wall ({times[jobs] / n:.1f} s per point), "
                  f"manifest status {man['status']}, load average (1 min) after it {os.getloadavg()[0]:.2f}")
        a, b = _results(dirs[1]), _results(dirs[2])
        print()
        print(f"{'point':40s} {'status':>10s} {'acc_rms':>10s} {'susp_travel_peak':>17s} {'force_peak':>11s}")
        for h, (label, status, m, _) in a.items():
            fmt = lambda k: f"{m[k]:.5g}" if k in m else "-"  # noqa: E731
            print(f"{label:40s} {status:>10s} {fmt('acc_rms'):>10s} {fmt('susp_travel_peak'):>17s} "
                  f"{fmt('force_peak'):>11s}")
        print()
        speedup = times[1] / times[2]
        verdict = "OK" if speedup >= TARGET else "BELOW TARGET"
        print(f"speed-up jobs=1 / jobs=2: {speedup:.2f}x (target >= {TARGET}x on 2 cores): {verdict}")
        print(f"for information: jobs=1 with in-process starts / jobs=2: {times['1s'] / times[2]:.2f}x; "
              f"jobs=1 / jobs=1 with in-process starts: {times[1] / times['1s']:.2f}x")
        c = _results(dirs["1s"])
        worst_c, bad_c = _diff(a, c)
        worst, bad = _diff(a, b)
        print(f"max difference jobs=1 vs jobs=2: metrics {worst['metrics_abs']:.3g} abs "
              f"({worst['metrics_rel']:.3g} rel), gains {worst['gains_abs']:.3g} abs "
              f"({worst['gains_rel']:.3g} rel)")
        if bad:
            print(f"DIFFERENT: status or shape differs for {len(bad)} point(s): {', '.join(map(str, bad))}")
        else:
            same = worst["metrics_abs"] == 0.0 and worst["gains_abs"] == 0.0
            print("results identical" if same else "results differ (see the maximum differences above)")
        print(f"max difference jobs=1 vs jobs=1 with in-process starts: metrics {worst_c['metrics_abs']:.3g} abs, "
              f"gains {worst_c['gains_abs']:.3g} abs" + (f"; DIFFERENT for {len(bad_c)} point(s)" if bad_c else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
