"""Sweeps: dotted keys into a study document, sweep expansion, and the size guards that count the
work a file asks for before any of it is done."""
from __future__ import annotations

import itertools
import math

from dobtune.study.validate import _did_you_mean, _show

def _get_path(doc, dotted):
    """Follow a dotted key; list items (scenarios, controllers) are addressed by name."""
    node = doc
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list):
            match = [x for x in node if isinstance(x, dict) and x.get("name") == part]
            if not match:
                return False, None
            node = match[0]
        else:
            return False, None
    return True, node


def _set_path(doc, dotted, value):
    parts = dotted.split(".")
    node = doc
    for part in parts[:-1]:
        if isinstance(node, list):
            node = next(x for x in node if isinstance(x, dict) and x.get("name") == part)
        else:
            node = node[part]
    last = parts[-1]
    if isinstance(node, list):
        raise KeyError(dotted)
    node[last] = value


_SWEEPABLE_ROOTS = ("vehicle", "scenarios", "controllers", "objective", "limits", "solver")


def _check_sweep_key(doc, key, chk, path):
    if not isinstance(key, str) or key.split(".")[0] not in _SWEEPABLE_ROOTS:
        chk.add(path, "a dotted key under " + ", ".join(_SWEEPABLE_ROOTS), _show(key),
                f"sweep key '{key}' does not exist")
        return False
    ok, node = _get_path(doc, key)
    if not ok or isinstance(node, (dict, list)) and not key.endswith((".c", ".lambda", ".epsilon")):
        parent, _, leaf = key.rpartition(".")
        okp, pnode = _get_path(doc, parent) if parent else (True, doc)
        opts = list(pnode.keys()) if okp and isinstance(pnode, dict) else []
        close = _did_you_mean(leaf, opts)
        if close and parent:  # the full dotted key, to paste into the sweep
            close = close.replace(" '", f" '{parent}.", 1)
        chk.add(path, "a key that exists in the study (with its default)", _show(key),
                f"sweep key '{key}' does not exist" + close)
        return False
    return True


# ---------------------------------------------------------------------------------------------
# Size guards: the work a file asks for is counted before any of it is done
# ---------------------------------------------------------------------------------------------

MAX_POINTS = 1000                    # points of a study (dobtune validate/run --max-points)
MAX_SAMPLES = 1_000_000              # output samples per signal of a scenario (--max-samples)
MAX_POINT_FILE_BYTES = 256 * 2 ** 20  # a point file (points/<hash>.json), estimated from above
# a stored sample is a float printed with 7 significant digits plus ", ": at most 16 characters
_BYTES_PER_VALUE = 16
_POINT_FILE_OVERHEAD = 2 ** 20       # gains, metrics, settings, per-scenario evaluations


def sweep_size(doc):
    """The number of sweep combinations, from the lengths of the lists alone (nothing expanded)."""
    sweep = doc.get("sweep") or {}
    n = math.prod(len(v) for v in (sweep.get("grid") or {}).values())
    zipped = sweep.get("zip") or {}
    if zipped:
        n *= len(next(iter(zipped.values())))
    return n * (len(sweep.get("cases") or []) or 1)


def count_points(doc):
    """(points, tuned points) of a validated study document, without expanding its sweep.

    A robust controller (``tune: {aggregate: ...}``) is one point per sweep combination, any
    other one point per scenario. Exact unless a sweep sets ``tune.aggregate`` (then an upper
    bound: such a controller is counted once per scenario).
    """
    combos = sweep_size(doc)
    swept = set((doc.get("sweep") or {}).get("grid") or {}) | set((doc.get("sweep") or {}).get("zip") or {})
    swept |= {k for case in ((doc.get("sweep") or {}).get("cases") or []) for k in case}
    total = tuned = 0
    for c in doc["controllers"]:
        robust = (c.get("tune") or {}).get("aggregate") and f"controllers.{c['name']}.tune.aggregate" not in swept
        n = 1 if robust else len(doc["scenarios"])
        total += n
        tuned += n if c.get("tune") is not None else 0
    return combos * total, combos * tuned


def _check_point_count(doc, chk, max_points):
    total, _ = count_points(doc)
    if total > max_points:
        combos = sweep_size(doc)
        how = f"{combos} sweep combinations x {total // combos} per combination" if combos > 1 else \
            "controllers x scenarios"
        chk.add(["sweep"] if doc.get("sweep") and combos > 1 else ["controllers"],
                f"at most {max_points} points (the limit; raise it with --max-points N)",
                f"{total} points ({how})", "too many points")


def samples(t_end, dt):
    """Output samples per signal of a horizon and grid step (a float: never overflows)."""
    return math.floor(t_end / dt) + 1.0 if math.isfinite(t_end / dt) else math.inf


def point_file_bytes(doc, scenario):
    """An upper estimate of a point file's size for ``scenario``: every stored trajectory
    (the tuned design and the paper's gains for a tuned point, and a robust design on each
    scenario of the study) holds time, road and each signal."""
    from dobtune.sim.simulate import SIGNALS

    n = samples(scenario["t_end"], scenario["dt"])
    series = len(SIGNALS) + 3  # time, road, the signals, acc_wk
    tunes = [c.get("tune") for c in doc.get("controllers") or [] if c.get("tune") is not None]
    trajectories = 2 if tunes else 1
    if any(t.get("aggregate") for t in tunes):
        trajectories += len(doc.get("scenarios") or [])
    return n * series * trajectories * _BYTES_PER_VALUE + _POINT_FILE_OVERHEAD


def check_sizes(doc, chk, max_samples=MAX_SAMPLES):
    """Each scenario's grid within ``max_samples`` and its point files within
    :data:`MAX_POINT_FILE_BYTES`; problems go to ``chk``."""
    for i, sc in enumerate(doc.get("scenarios") or []):
        if not isinstance(sc, dict) or sc.get("t_end") is None or sc.get("dt") is None:
            continue
        n = samples(sc["t_end"], sc["dt"])
        found = f"t_end {sc['t_end']:g} s / dt {sc['dt']:g} s = {n:.4g} samples"
        if n > max_samples:
            chk.add(["scenarios", i, "dt"], f"at most {max_samples} output samples per signal "
                    "(the limit; raise it with --max-samples N)", found, "grid too large")
        elif point_file_bytes(doc, sc) > MAX_POINT_FILE_BYTES:
            chk.add(["scenarios", i, "dt"], f"point files of at most {MAX_POINT_FILE_BYTES // 2 ** 20} MB",
                    f"about {point_file_bytes(doc, sc) / 2 ** 20:.0f} MB ({found})", "point file too large")


def expand_sweep(doc, chk=None):
    """The list of override mappings {dotted key: value}, one per sweep combination."""
    sweep = doc.get("sweep") or {}
    grid = sweep.get("grid") or {}
    zipped = sweep.get("zip") or {}
    cases = sweep.get("cases") or []
    combos = [{}]
    if grid:
        keys = list(grid)
        combos = [dict(zip(keys, vals)) for vals in itertools.product(*(grid[k] for k in keys))]
    if zipped:
        lens = {k: len(v) for k, v in zipped.items()}
        if len(set(lens.values())) > 1:
            if chk:
                chk.add(["sweep", "zip"], "lists of equal length", _show(lens))
            return [{}]
        n = next(iter(lens.values()))
        zcombos = [{k: zipped[k][i] for k in zipped} for i in range(n)]
        combos = [dict(a, **b) for a in combos for b in zcombos]
    if cases:
        combos = [dict(a, **b) for a in combos for b in cases]
    return combos
