"""The progress lines of ``dobtune tune`` (both methods): one line per finished start."""
from __future__ import annotations

import math
import sys


def tuning_progress(label):
    """``progress(k, n, StartResult)`` printing one line on stderr per finished start of the
    tuning of ``label`` (a controller name, or what is tuned)."""
    from dobtune.model.design import CONTROLLERS

    family = CONTROLLERS.get(label)
    # the last start: the published gains of the paper's laws, a baseline family's defaults
    last = "default gains" if family is not None and not family.recursion else "paper's gains"

    def report(k, n, r):
        obj = f"{r.objective:.5g}" if math.isfinite(r.objective) else "-"
        which = last if r.index == n - 1 else f"start {r.index + 1}"
        print(f"[{label}] {k}/{n} done ({which}): {r.status}, objective {obj}, "
              f"{r.iterations} iterations, {r.seconds:.1f} s", file=sys.stderr, flush=True)
    return report
