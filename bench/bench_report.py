"""Benchmark: `dobtune report` of the paper and robust studies, as a ratio to the `run` of the
same study, in the same process tree and on the same machine.

What it measures
----------------
For each study (``studies/paper_reproduction.yaml``, ``studies/robust_iso_roads.yaml``), in a
fresh temporary results root:

* ``run``: ``dobtune run STUDY --quiet`` (the points, then the report with its figures);
* ``report``: ``dobtune report DIR`` right after it, the figures' inputs unchanged (they are
  kept: only the tables, the README and the check of the figures' inputs are written);
* ``report, redraw``: ``dobtune report DIR`` after deleting the figures' record
  (``.report-figures.json``): every figure drawn again;
* ``tables``: the tables alone, in this process (``load_results`` + ``write_tables``), the part
  of the report that is the report's own work besides Matplotlib.

Each time is the wall time of a fresh process (time.perf_counter around subprocess.run),
imports included, best of ``--repeat`` for the reports. It prints the times, the ratios to
``run`` and the target (``report`` of the paper study under 3 s: BELOW TARGET otherwise), and
the load average (a busy machine stretches every time alike). The script exits 0: it reports,
it does not assert. ``--quick`` cuts the solver budget and horizons (for the smoke test); the
full budget takes a few minutes on 2 cores (the robust study dominates)::

    python bench/bench_report.py [--quick] [--studies paper,robust] [--repeat N]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STUDIES = {"paper": ("paper_reproduction", ["bump"]),
           "robust": ("robust_iso_roads", ["B-light", "B-nominal", "B-heavy", "C-light", "C-nominal", "C-heavy"])}
TARGET = 3.0  # s, the paper study's report


def _cli(*args):
    env = dict(os.environ, MPLBACKEND="Agg")
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "dobtune", *args], capture_output=True, text=True, env=env,
                         cwd=REPO)
    dt = time.perf_counter() - t0
    if out.returncode not in (0, 5, 7):
        print(f"  dobtune {' '.join(args)} exited {out.returncode}: {out.stderr.strip()[-500:]}")
    return dt


def _tables_only(directory):
    from dobtune.report import load_results, write_tables

    t0 = time.perf_counter()
    results = load_results(directory)
    write_tables(results, os.path.join(directory, "report"), ["csv", "markdown", "latex", "json"])
    return time.perf_counter() - t0


def bench(key, quick, repeat):
    name, scenarios = STUDIES[key]
    sets = []
    if quick:
        sets = ["solver.starts=0", "solver.max_iter=1"] + [f"scenarios.{s}.t_end=1.0" for s in scenarios]
    with tempfile.TemporaryDirectory() as root:
        args = ["run", os.path.join(REPO, "studies", f"{name}.yaml"), "--out", root, "--quiet"]
        for s in sets:
            args += ["--set", s]
        t_run = _cli(*args)
        d = os.path.join(root, name)
        t_rep = min(_cli("report", d) for _ in range(repeat))
        t_redraw = []
        for _ in range(repeat):
            cache = os.path.join(d, ".report-figures.json")
            if os.path.exists(cache):
                os.unlink(cache)
            t_redraw.append(_cli("report", d))
        t_tab = min(_tables_only(d) for _ in range(repeat))
    print(f"{name}{' (--quick budget)' if quick else ''}:")
    print(f"  run                  {t_run:7.2f} s")
    print(f"  report               {t_rep:7.2f} s   {t_rep / t_run:6.3f} x run"
          + (f"   target < {TARGET:g} s: {'ok' if t_rep < TARGET else 'BELOW TARGET'}" if key == "paper" else ""))
    print(f"  report, redraw       {min(t_redraw):7.2f} s   {min(t_redraw) / t_run:6.3f} x run")
    print(f"  tables (in process)  {t_tab:7.2f} s   {t_tab / t_run:6.3f} x run")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smallest solver budget and 1 s horizons")
    ap.add_argument("--studies", default="paper,robust", help="paper, robust or both (default)")
    ap.add_argument("--repeat", type=int, default=2, help="reports timed N times, best kept (2)")
    args = ap.parse_args(argv)
    print(f"bench_report: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    for key in [k.strip() for k in args.studies.split(",") if k.strip()]:
        bench(key, args.quick, max(1, args.repeat))
    return 0


if __name__ == "__main__":
    sys.exit(main())
