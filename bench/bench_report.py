"""Benchmark: `dobtune report` of the paper study with every figure drawn again, as a ratio to
the `run` of the same study, in the same process tree and on the same machine.

In a fresh temporary results root it runs ``dobtune run studies/paper_reproduction.yaml
--quiet`` (the points, then the report), then ``--repeat`` times (default 5): the record of the
report's outputs is deleted and ``dobtune report DIR`` is timed, so that every table and figure
is written again (the full redraw). Each time is the wall time of a fresh process
(time.perf_counter around subprocess.run), imports included; the CPU time is the process's user
+ system time (getrusage of its children). It prints the median and the best wall time, the
median CPU time, the median's ratio to the run and the target (the median at most 6 s on 2
cores: BELOW TARGET otherwise), with the load average before and after (the machine may be
shared: a busy machine stretches the wall time, not the CPU time). The script exits 0: it
reports, it does not assert. ``--quick`` cuts the solver budget and the horizon (the smoke
test); ``--jobs N`` passes ``--jobs N`` to the report (default 1)::

    python bench/bench_report.py [--quick] [--repeat N] [--jobs N]
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STUDY = "paper_reproduction"
TARGET = 6.0  # s, the median full redraw of the paper study's report on 2 cores


def _cli(*args):
    """(wall s, CPU s of the child: user + system) of one `dobtune` command."""
    env = dict(os.environ, MPLBACKEND="Agg")
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "dobtune", *args], capture_output=True, text=True, env=env,
                         cwd=REPO)
    dt = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode not in (0, 5, 7):
        print(f"  dobtune {' '.join(args)} exited {out.returncode}: {out.stderr.strip()[-500:]}")
    return dt, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def bench(quick, repeat, jobs):
    from dobtune.report.write import REPORT_RECORD

    sets = ["solver.starts=0", "solver.max_iter=1", "scenarios.bump.t_end=1.0"] if quick else []
    with tempfile.TemporaryDirectory() as root:
        args = ["run", os.path.join(REPO, "studies", f"{STUDY}.yaml"), "--out", root, "--quiet"]
        for s in sets:
            args += ["--set", s]
        t_run = _cli(*args)
        d = os.path.join(root, STUDY)
        redraws = []
        for _ in range(repeat):
            record = os.path.join(d, REPORT_RECORD)
            if os.path.exists(record):
                os.unlink(record)
            redraws.append(_cli("report", d, "--jobs", str(jobs)))
    wall = statistics.median(t for t, _ in redraws)
    cpu = statistics.median(c for _, c in redraws)
    ok = "ok" if wall <= TARGET else "BELOW TARGET"
    print(f"{STUDY}" + (" (--quick budget)" if quick else "") + f", report --jobs {jobs}, {repeat} redraws:")
    print(f"  run                  {t_run[0]:7.2f} s wall  {t_run[1]:7.2f} s CPU")
    print(f"  report, full redraw  {wall:7.2f} s wall (median; best {min(t for t, _ in redraws):.2f} s)  "
          f"{cpu:7.2f} s CPU (median)   redraw/run {wall / t_run[0]:.3f}   target <= {TARGET:g} s: {ok}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smallest solver budget and a 1 s horizon")
    ap.add_argument("--studies", default="paper", help="paper (the only one; kept for the old command line)")
    ap.add_argument("--repeat", type=int, default=5, help="redraws timed (5); the median is kept")
    ap.add_argument("--jobs", type=int, default=1, help="report --jobs (1)")
    args = ap.parse_args(argv)
    if args.studies.strip() != "paper":
        ap.error("--studies: expected paper; found " + repr(args.studies))
    print(f"bench_report: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}"
          + ("; PYTHONDONTWRITEBYTECODE is set: every command compiles its modules again"
             if os.environ.get("PYTHONDONTWRITEBYTECODE") else ""))
    bench(args.quick, max(1, args.repeat), max(1, args.jobs))
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
