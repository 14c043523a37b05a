"""Start points of the multi-start: a seeded Latin hypercube in log-gain space, projected.

Imports the base and model layers; works on a tune.nlp.TuningNLP.
"""
from __future__ import annotations

import math

import numpy as np

from dobtune.tune.problem import THEOREM_MARGIN

#: starts are projected until their largest feedback gain is below this fraction of the cap
PROJECTION_CAP = 1e-2


def latin_hypercube(n, lows, highs, seed, log=None):
    """n points of a seeded Latin hypercube between the bounds, in log space (linear where
    ``log`` is False: a family's signed parameters)."""
    rng = np.random.default_rng(seed)
    d = len(lows)
    u = (np.argsort(rng.random((d, n)), axis=1).T + rng.random((n, d))) / max(n, 1)
    lows, highs = np.asarray(lows, dtype=float), np.asarray(highs, dtype=float)
    log = np.ones(d, dtype=bool) if log is None else np.asarray(log, dtype=bool)
    lo = np.where(log, np.log(np.where(log, lows, 1.0)), lows)
    hi = np.where(log, np.log(np.where(log, highs, 1.0)), highs)
    x = lo + u * (hi - lo)
    return np.where(log, np.exp(np.where(log, x, 0.0)), x)


def start_points(nlp, extra=None):
    """Projected Latin-hypercube starts, any ``extra`` starts ({gain: value}), then the family's
    defaults (the recursion: the paper's gains) projected (always last)."""
    pb, st = nlp.problem, nlp.settings
    names = pb.family.names
    lows = np.array([pb.bound(n)[0] for n in nlp.free])
    highs = np.array([pb.bound(n)[1] for n in nlp.free])
    defaults = pb.defaults()
    pts = []
    for row in latin_hypercube(st.starts, lows, highs, st.seed, getattr(nlp, "log_mask", None)):
        th = nlp.base.copy()
        th[nlp.index] = row
        pts.append(nlp.project(th))
    for ex in extra or ():
        th = nlp.base.copy()
        th[nlp.index] = defaults[nlp.index]
        for name, value in ex.items():
            th[names.index(name)] = float(value)
        pts.append(nlp.project(th))
    th = nlp.base.copy()
    th[nlp.index] = defaults[nlp.index]
    pts.append(nlp.project(th))
    return pts


def project(nlp, theta):
    """A start inside the bounds, meeting the theorem's conditions and the gain cap.

    Clips to the bounds; where lambda_j/omega <= n_j*eps_j, lowers eps_j to half the
    largest value the theorem allows (raising lambda_j only if eps_j is fixed or at its
    bound); then, while the largest feedback gain exceeds PROJECTION_CAP (1e-2) of the cap, scans a
    scale of eps_j (lambda_j raised to twice the theorem's need) for the smallest largest
    gain, halving c when that is not enough. This is how the paper's gains become a usable
    start.
    """
    th = np.asarray(theta, dtype=float).copy()
    pb, design = nlp.problem, nlp.design
    free = set(nlp.free)
    GAIN_NAMES = pb.family.names

    def clip(i, v):
        lo, hi = pb.bound(GAIN_NAMES[i])
        return min(max(v, lo), hi)

    for n in nlp.free:
        i = GAIN_NAMES.index(n)
        th[i] = clip(i, th[i])
    if not pb.family.recursion:
        return th  # no theorem, and the default boxes keep the gains far below the cap
    counts = design.young_counts or ()
    om = design.coordinates.omega
    for j, n in enumerate(counts if pb.theorem else ()):
        li, ei = 4 + j, 6 + j
        if th[li] / om > n * th[ei] * math.exp(2 * THEOREM_MARGIN):
            continue
        if GAIN_NAMES[ei] in free:
            th[ei] = clip(ei, th[li] / (om * n) / 2)
        if th[li] / om <= n * th[ei] * math.exp(2 * THEOREM_MARGIN) and GAIN_NAMES[li] in free:
            th[li] = clip(li, 2 * n * th[ei] * om)

    def kmax(v):
        return float(np.max(np.abs(np.array(design.feedback(v), dtype=float))))

    # The auxiliary gains behave like (g + lambda/omega)^2/eps: too small an eps and too
    # large a lambda both inflate them, and the theorem ties lambda to eps. So scan a scale
    # of eps (lambda raised to twice the theorem's need where required), keep the smallest
    # largest gain, and halve c when even that is above PROJECTION_CAP of the cap.
    for _ in range(12):
        if kmax(th) < pb.gain_cap * PROJECTION_CAP:
            break
        best, best_k = th, kmax(th)
        for f in np.geomspace(1e-3, 1e3, 31):
            cand = th.copy()
            for j, n in enumerate(counts or (1, 1)):
                li, ei = 4 + j, 6 + j
                if GAIN_NAMES[ei] in free:
                    cand[ei] = clip(ei, th[ei] * f)
                if GAIN_NAMES[li] in free and pb.theorem and counts:
                    cand[li] = clip(li, max(2 * n * cand[ei] * om, pb.bound(GAIN_NAMES[li])[0]))
            ok = not (pb.theorem and counts) or all(
                cand[4 + j] / om > n * cand[6 + j] * math.exp(2 * THEOREM_MARGIN)
                for j, n in enumerate(counts))
            k = kmax(cand)
            if ok and k < best_k:
                best, best_k = cand, k
        th = best
        if best_k >= pb.gain_cap * PROJECTION_CAP:
            for i in range(4):
                if GAIN_NAMES[i] in free:
                    th[i] = clip(i, th[i] / 2)
    return th
