"""Every bench/ script runs: a minimal run of each (its quick flags) in a fresh process, exit 0.

The benches measure speed and assert nothing; this keeps them from rotting when the code they
call changes (a renamed function or a changed signature fails here, not at the next measurement).
The numbers they print are not checked: timings are not test results. The scripts too long for
the default suite even at their smallest are marked ``slow``.
"""
from __future__ import annotations

import glob
import os
import subprocess
import sys

import pytest

from testkit import REPO_ROOT, subprocess_env

#: script -> its quickest arguments (seconds of work that still pass every code path)
QUICK = {
    "bench_bound.py": ["--smoke"],
    "bench_assess.py": ["--repeat", "1"],
    "bench_report.py": ["--quick", "--studies", "paper", "--repeat", "1"],
    "bench_response.py": ["--t-end", "2", "--repeat", "1"],
    "bench_simulate.py": ["--repeat", "1"],
    "bench_causal.py": ["--repeat", "1"],
}
#: scripts that take tens of seconds at their smallest (several tunings or nine scenarios)
SLOW = {
    "bench_implementation.py": ["--repeat", "1", "--max-iter", "2"],  # builds two NLPs, phase one
    "bench_decay.py": ["--controllers", "backstepping", "--sigmas", "150"],  # two tunings
    "bench_scenarios.py": ["--repeat", "1"],
    "bench_tune.py": ["--quick", "--repeat", "1"],
    "bench_sweep.py": [],
}


def test_every_bench_script_is_listed():
    found = {os.path.basename(p) for p in glob.glob(os.path.join(REPO_ROOT, "bench", "bench_*.py"))}
    assert found == set(QUICK) | set(SLOW)


def _run(script, args):
    env = subprocess_env()
    out = subprocess.run([sys.executable, os.path.join(REPO_ROOT, "bench", script), *args], cwd=REPO_ROOT,
                         capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, f"{script} {' '.join(args)} exited {out.returncode}:\n{out.stderr[-2000:]}"
    assert "Traceback" not in out.stderr
    assert out.stdout.strip(), f"{script} printed nothing"


@pytest.mark.parametrize("script", sorted(QUICK))
def test_bench_runs(script):
    _run(script, QUICK[script])


@pytest.mark.slow
@pytest.mark.parametrize("script", sorted(SLOW))
def test_slow_bench_runs(script):
    _run(script, SLOW[script])
