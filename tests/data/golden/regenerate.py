"""Regenerate the golden digests of the shipped studies' point files.

Usage (from the checkout)::

    python tests/data/golden/regenerate.py RESULTS_ROOT [STUDY ...]

``RESULTS_ROOT/<study>/points/*.json`` are read (as written by ``dobtune run``) and
``tests/data/golden/<study>.json`` is written: per point hash, the sha256 of the point's canonical
JSON (see :func:`canonical`) and a short summary (label, status, acc_rms) for the failure message.
Regenerate only when a change of results is intended (see README.md beside this script).
"""
from __future__ import annotations

import glob
import hashlib
import json
import os
import sys

from dobtune.study.records import TIMING_KEYS, without_timing

HERE = os.path.dirname(os.path.abspath(__file__))
STUDIES = ("paper_reproduction", "sweep_limits", "sweep_vehicle", "robust_iso_roads")
VOLATILE = TIMING_KEYS  # wall-clock keys, at any depth
strip = without_timing


def canonical(doc):
    """The canonical text of a point document: sorted keys, no wall-clock keys, compact."""
    return json.dumps(strip(doc), sort_keys=True, separators=(",", ":"))


def digest(doc):
    return hashlib.sha256(canonical(doc).encode("utf-8")).hexdigest()


def parts(doc, depth=3, prefix=""):
    """{dotted key path: short digest} of every mapping entry down to ``depth`` levels: locates a
    difference without storing the whole file."""
    out = {}
    for key, value in strip(doc).items():
        path = f"{prefix}{key}"
        out[path] = digest(value)[:12]
        if isinstance(value, dict) and depth > 1:
            out.update(parts(value, depth - 1, path + "."))
    return out


def first_difference(doc, stored_parts):
    """The first (sorted) key path whose digest differs from ``stored_parts``, refined to the first
    differing path below it; None if none differs."""
    now = parts(doc)
    differing = sorted(p for p in set(now) | set(stored_parts) if now.get(p) != stored_parts.get(p))
    if not differing:
        return None
    where = differing[0]
    while True:  # down to the deepest stored level that still differs
        below = [p for p in differing if p.startswith(where + ".") and "." not in p[len(where) + 1:]]
        if not below:
            return where
        where = below[0]


def summary(doc):
    result = doc.get("result") or {}
    metrics = result.get("metrics") or {}
    return {"label": doc.get("label"), "status": doc.get("status"), "acc_rms": metrics.get("acc_rms")}


def point_docs(folder):
    """{hash: point document} of ``folder/points/*.json``."""
    docs = {}
    for path in sorted(glob.glob(os.path.join(folder, "points", "*.json"))):
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
        docs[doc["hash"]] = doc
    return docs


def golden(folder):
    return {h: {"sha256": digest(d), **summary(d), "parts": parts(d)} for h, d in point_docs(folder).items()}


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
