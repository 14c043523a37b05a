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
  (``.report-figures.json``): every figure drawn again, in as many processes as there are
  idle cores (the cores less the load average, at most 4: the command's default);
* ``redraw, empty font store``: the same with an empty store of PDF font subsets (a first
  report on a new machine: every subset made again);
* ``redraw, --jobs 1``: the same, drawing every figure in the one process (what a single idle
  core does; its CPU time is the work the figures are);
* ``tables``: the tables alone, in this process (``load_results`` + ``write_tables``), the part
  of the report that is the report's own work besides Matplotlib.

Each time is the wall time of a fresh process (time.perf_counter around subprocess.run),
imports included, best and median of ``--repeat`` for the reports, with the CPU time the process
used (user + system, from getrusage, of the best: the drawing processes included, so with more
than one process it exceeds the wall time). It prints the times, the ratios to ``run`` and the
target (the report of the paper study with every figure drawn, under 3 s wall, best and
median: BELOW TARGET otherwise), and the load average before and after. The script exits 0: it
reports, it does not assert.

Budgets: the paper study runs with its own solver budget; the robust study, by default, with a
reduced one (:data:`REDUCED`: one start, 10 IPOPT iterations; the same scenarios, horizons and
time steps, so the report draws as many samples as after a full run), said in its heading, and
its ``wall/run`` is a ratio to that shorter run. ``--full`` runs both with their own budgets
(minutes on 2 cores, the robust study dominates); ``--quick`` cuts every budget and horizon
(for the smoke test)::

    python bench/bench_report.py [--quick | --full] [--studies paper,robust] [--repeat N]
"""
from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STUDIES = {"paper": ("paper_reproduction", ["bump"]),
           "robust": ("robust_iso_roads", ["B-light", "B-nominal", "B-heavy", "C-light", "C-nominal", "C-heavy"])}
TARGET = 3.0  # s, the paper study's report
#: the robust study's reduced solver budget (without --full): the report's inputs keep their size
REDUCED = {"robust": ["solver.starts=1", "solver.max_iter=10"]}


def _cli(*args, env=None):
    """(wall s, CPU s of the child: user + system) of one `dobtune` command."""
    env = dict(os.environ, MPLBACKEND="Agg", **(env or {}))
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "dobtune", *args], capture_output=True, text=True, env=env,
                         cwd=REPO)
    dt = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode not in (0, 5, 7):
        print(f"  dobtune {' '.join(args)} exited {out.returncode}: {out.stderr.strip()[-500:]}")
    return dt, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def _tables_only(directory):
    from dobtune.report import load_results, write_tables

    t0 = time.perf_counter()
    results = load_results(directory)
    write_tables(results, os.path.join(directory, "report"), ["csv", "markdown", "latex", "json"])
    return time.perf_counter() - t0


def _redrawn(directory, repeat, *options, cold=False):
    """Best and median (wall, CPU) of ``repeat`` reports of ``directory`` with every figure drawn
    again; ``cold``: each with an empty font store (``DOBTUNE_CACHE_DIR``, a new folder), as a
    first report on a new machine."""
    out = []
    for _ in range(repeat):
        cache = os.path.join(directory, ".report-figures.json")
        if os.path.exists(cache):
            os.unlink(cache)
        with tempfile.TemporaryDirectory() as store:
            out.append(_cli("report", directory, *options, env={"DOBTUNE_CACHE_DIR": store} if cold else None))
    out.sort(key=lambda t: t[0])
    return out[0], out[len(out) // 2]


def bench(key, quick, repeat, full=False):
    name, scenarios = STUDIES[key]
    sets = [] if full else list(REDUCED.get(key, []))
    budget = " (reduced solver budget: " + ", ".join(sets) + ")" if sets else ""
    if quick:
        sets = ["solver.starts=0", "solver.max_iter=1"] + [f"scenarios.{s}.t_end=1.0" for s in scenarios]
        budget = " (--quick budget)"
    with tempfile.TemporaryDirectory() as root:
        args = ["run", os.path.join(REPO, "studies", f"{name}.yaml"), "--out", root, "--quiet"]
        for s in sets:
            args += ["--set", s]
        t_run = _cli(*args)
        d = os.path.join(root, name)
        kept = sorted((_cli("report", d) for _ in range(repeat)), key=lambda t: t[0])
        t_rep, m_rep = kept[0], kept[len(kept) // 2]
        t_redraw, m_redraw = _redrawn(d, repeat)
        t_cold, m_cold = _redrawn(d, repeat, cold=True)
        t_jobs, m_jobs = _redrawn(d, repeat, "--jobs", "1")
        t_tab = min(_tables_only(d) for _ in range(repeat))
    print(f"{name}{budget}:")
    print("                                wall   median        CPU   wall/run   CPU/run")

    def line(what, t, median, target=False):
        tail = ""
        if target:  # the best and the median wall
            tail = (f"   target < {TARGET:g} s: best {'ok' if t[0] < TARGET else 'BELOW TARGET'}, "
                    f"median {'ok' if median[0] < TARGET else 'BELOW TARGET'}")
        print(f"  {what:<26} {t[0]:7.2f} s {median[0]:6.2f} s  {t[1]:7.2f} s   {t[0] / t_run[0]:6.3f}    "
              f"{t[1] / t_run[1]:6.3f}" + tail)

    print(f"  run                        {t_run[0]:7.2f} s           {t_run[1]:7.2f} s")
    line("report", t_rep, m_rep)
    line("report, redraw", t_redraw, m_redraw, key == "paper")
    line("redraw, empty font store", t_cold, m_cold, key == "paper")
    line("redraw, --jobs 1", t_jobs, m_jobs, key == "paper")
    print(f"  tables (in process)  {t_tab:7.2f} s             {t_tab / t_run[0]:6.3f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smallest solver budget and 1 s horizons")
    ap.add_argument("--full", action="store_true", help="every study with its own solver budget")
    ap.add_argument("--studies", default="paper,robust", help="paper, robust or both (default)")
    ap.add_argument("--repeat", type=int, default=3, help="reports timed N times, best and median kept (3)")
    args = ap.parse_args(argv)
    print(f"bench_report: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}"
          + ("; PYTHONDONTWRITEBYTECODE is set: every command compiles its modules again"
             if os.environ.get("PYTHONDONTWRITEBYTECODE") else ""))
    for key in [k.strip() for k in args.studies.split(",") if k.strip()]:
        bench(key, args.quick, max(1, args.repeat), args.full)
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
