"""Regenerate the golden values of the shipped studies' point files.

Usage (from the checkout)::

    python tests/data/golden/regenerate.py RESULTS_ROOT [STUDY ...]

``RESULTS_ROOT/<study>/points/*.json`` are read (as written by ``dobtune run``) and
``tests/data/golden/<study>.json`` is written: per point hash, a short summary (label, status,
mode, acc_rms) and the point's values (:func:`values`: every leaf by its key path, long numeric
lists as their summary), which tests/study/test_golden.py compares at stated tolerances
(:func:`compare`). Regenerate only when a change of results is intended (see README.md beside
this script).
"""
from __future__ import annotations

import glob
import hashlib
import json
import math
import os
import sys

from dobtune.study.records import TIMING_KEYS, without_timing

HERE = os.path.dirname(os.path.abspath(__file__))
STUDIES = ("paper_reproduction", "sweep_limits", "sweep_vehicle", "robust_iso_roads")
VOLATILE = TIMING_KEYS  # wall-clock keys, at any depth
strip = without_timing
#: numeric lists longer than this (the trajectories on the grid) are stored as their summary
LONG = 32

#: Relative tolerance of every number of a point that is simulated, not tuned. On another CPU
#: with the same package versions the last bits differ: the eigenvalue diagnostics here by up to
#: 1e-11 against the machine that wrote the digests these values replaced (every metric,
#: integral, check and trajectory was bit for bit the same). 1e-9 is 100x that and 10x below
#: CVODES's reltol (1e-8), so a change of the integration itself shows.
RTOL = 1e-9
#: The trajectories are stored rounded to 7 significant digits: a last-bit change can move a
#: sample by one unit of its 7th digit (1e-7 relative); their summaries are compared at 1e-6.
TRAJECTORY_RTOL = 1e-6
#: A tuned point's optimum is known only to the optimiser's accuracy: its objective is verified
#: to ~5e-8 (the "objective agrees to" of its message); across machines and between CVODES
#: linear solvers the tuned objective moved by up to 1.6e-7 (sweep_limits). Its objective terms
#: (the metrics its study's objective weights, and each scenario's objective) are compared at
#: 1e-5.
TUNED_RTOL = 1e-5
#: The converged gains move by up to 0.3% along the objective's flat directions, and a tuned
#: point's other metrics and its trajectory with them: by up to 8e-5 (sweep_vehicle, dobc-tuned
#: at 319 kg, QR against LU in the sensitivities). They are compared at 1e-3.
TUNED_OTHER_RTOL = 1e-3
#: The tolerances above hold at the default CVODES tolerances (reltol 1e-8), where no step
#: decision changed between the two machines. A study run at a looser reltol r is reproducible
#: only to its integration's accuracy: at r = 1e-6 (robust_iso_roads, 30-sinusoid roads) the
#: passive car's metrics differed by up to 3.4e-6 across machines, within their own verified
#: accuracy (the check: 5.8e-6 against a 100x tighter run). Its numbers are compared at no less
#: than LOOSE_FACTOR * r.
DEFAULT_RELTOL = 1e-8
LOOSE_FACTOR = 10.0
#: the modes of a point whose gains an optimiser chose (a robust point is tuned over scenarios)
TUNED_MODES = ("tuned", "robust")
#: What a tuned point's optimiser path decides (its gains along flat directions, each start's
#: iterations and end, the gain-based constraints and diagnostics, the verification's message,
#: the tuned design's paper-coordinates evaluation): not compared.
TUNED_FREE = ("result.gains", "result.at_bounds", "result.starts", "result.message",
              "result.constraints", "result.diagnostics", "paper")


def canonical(doc):
    """The canonical text of a point document: sorted keys, no wall-clock keys, compact."""
    return json.dumps(strip(doc), sort_keys=True, separators=(",", ":"))


def digest(doc):
    return hashlib.sha256(canonical(doc).encode("utf-8")).hexdigest()


def values(doc):
    """{key path: leaf} of a point document without its wall-clock keys; list items by index
    (``starts[3].status``); numeric lists longer than :data:`LONG` as ``path#summary`` [length,
    max |x|, root mean square, mean]."""
    out = {}

    def walk(x, path):
        if isinstance(x, dict):
            for k, v in x.items():
                walk(v, f"{path}.{k}" if path else k)
        elif isinstance(x, list) and len(x) > LONG and all(isinstance(v, (int, float)) for v in x):
            n = len(x)
            out[path + "#summary"] = [n, max(abs(v) for v in x), math.sqrt(sum(v * v for v in x) / n),
                                      sum(x) / n]
        elif isinstance(x, list):
            for i, v in enumerate(x):
                walk(v, f"{path}[{i}]")
        else:
            out[path] = x
    walk(strip(doc), "")
    return out


def tolerance(path, tuned, objective=()):
    """The relative tolerance of a number at ``path``; None: not compared. ``objective``: the
    metrics a tuned point's objective weights."""
    if tuned and path.startswith(TUNED_FREE):
        return None
    if tuned:
        term = path.rsplit(".", 1)[-1]
        objective_term = (term == "objective" or
                          (term in objective and (path.startswith("result.metrics.") or ".metrics." in path)))
        return TUNED_RTOL if objective_term else TUNED_OTHER_RTOL
    return TRAJECTORY_RTOL if path.endswith("#summary") else RTOL


def compare(doc, ref):
    """Differences of a point document from its stored :func:`values` ``ref``: a list of
    'path: now X, golden Y' lines (empty when it matches)."""
    now = values(doc)
    tuned = doc.get("mode") in TUNED_MODES
    config = doc.get("config") or {}
    objective = tuple((config.get("objective") or {}).keys())
    reltol = (config.get("solver") or {}).get("reltol") or DEFAULT_RELTOL
    floor = LOOSE_FACTOR * reltol if reltol > DEFAULT_RELTOL else 0.0
    problems = []
    for path in sorted(set(now) | set(ref)):
        rtol = tolerance(path, tuned, objective)
        if rtol is None:
            continue
        rtol = max(rtol, floor)
        a, b = now.get(path, "(missing)"), ref.get(path, "(missing)")
        if not _close(a, b, rtol):
            problems.append(f"{path}: now {a!r}, golden {b!r} (relative tolerance {rtol:g})")
    return problems


def _close(a, b, rtol):
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b) == 4:
        # a summary [n, max |x|, rms, mean]: each to rtol of the signal's largest value (its mean
        # of a signal that crosses zero is ~0: a relative comparison of it would be noise)
        scale = max(a[1], b[1])
        return a[0] == b[0] and all(abs(x - y) <= rtol * scale for x, y in zip(a[1:], b[1:]))
    numbers = (int, float)
    if isinstance(a, numbers) and isinstance(b, numbers) and not isinstance(a, bool) and not isinstance(b, bool):
        if isinstance(a, int) and isinstance(b, int):
            return a == b
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return a == b or abs(a - b) <= rtol * max(abs(a), abs(b))
    return a == b


def summary(doc):
    result = doc.get("result") or {}
    metrics = result.get("metrics") or {}
    return {"label": doc.get("label"), "status": doc.get("status"), "mode": doc.get("mode"),
            "acc_rms": metrics.get("acc_rms")}


def point_docs(folder):
    """{hash: point document} of ``folder/points/*.json``."""
    docs = {}
    for path in sorted(glob.glob(os.path.join(folder, "points", "*.json"))):
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
        # the derived block (what the run computes for the report after the points) is checked
        # by tests/report/test_report.py, not here: tests/study/test_golden.py leaves it out too
        doc.pop("derived", None)
        docs[doc["hash"]] = doc
    return docs


def golden(folder):
    return {h: {**summary(d), "values": values(d)} for h, d in point_docs(folder).items()}


def main(argv):
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    root, studies = argv[0], argv[1:] or STUDIES
    for name in studies:
        table = golden(os.path.join(root, name))
        if not table:
            print(f"{name}: no points under {root}/{name}/points, skipped", file=sys.stderr)
            continue
        with open(os.path.join(HERE, f"{name}.json"), "w", encoding="utf-8") as fh:
            json.dump(table, fh, indent=1, sort_keys=True)
            fh.write("\n")
        print(f"{name}: {len(table)} points")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
