"""Timing helpers shared by the bench/ scripts (not a bench script itself).

The scripts are run as ``python bench/bench_X.py``, so this folder is first on their import path.
"""
from __future__ import annotations

import math
import time


def best_of(fn, repeat):
    """(minimum wall time over ``repeat`` calls of ``fn``, the last call's result).

    The minimum, not the mean: on a shared machine the noise only ever adds time.
    """
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out
