"""The constraint rows of a tuning NLP, built once for both transcriptions (the CVODES
simulation of :mod:`dobtune.tune.nlp` and the sampled loop of :mod:`dobtune.tune.sampled`):
peak limits, the road-holding and settling requirements, the theorem's conditions and the gain
cap. A transcription supplies the signals (CasADi expressions of the gains); the rows, their
bounds and their names are made here.

Imports the base, model and sim layers and tune.problem / tune.requirements.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from dobtune import _casadi
from dobtune.tune.problem import THEOREM_MARGIN
from dobtune.tune.requirements import end_map

#: constraints are tightened by this fraction of the limit so that the solver's own
#: feasibility tolerance cannot put the re-simulated peak above the limit
BACKOFF = 1e-3


class Constraints:
    """Named groups of rows lo <= g <= hi, in the order they were added.

    Attributes
    ----------
    groups : list of (name, first row, number of rows)
    exprs, lower, upper : lists
        Per group: the rows (a CasADi column), their lower and upper bounds (numpy).
    """

    def __init__(self):
        self.groups, self.exprs, self.lower, self.upper = [], [], [], []

    def add(self, name, expr, lo, hi):
        """Append the group ``name``: lo <= vec(expr) <= hi."""
        n = expr.numel()
        self.groups.append((name, sum(e.numel() for e in self.exprs), n))
        self.exprs.append(ca.vec(expr))
        self.lower.append(np.full(n, lo))
        self.upper.append(np.full(n, hi))

    def peak(self, name, v, *, two_sided=True, pointwise=False, rho=None):
        """|v| <= 1 - BACKOFF on the grid (one-sided: v <= 1 - BACKOFF); v a row of a signal over its
        limit. Pointwise, or one Kreisselmeier-Steinhauser row KS(v) = logsumexp(rho [v; -v])/rho >=
        max_k |v_k| (it exceeds the maximum by at most log(2N)/rho): it provably bounds the peak."""
        if pointwise:
            self.add(name, v.T, -(1 - BACKOFF) if two_sided else -math.inf, 1 - BACKOFF)
            return
        both = ca.vertcat(v.T, -v.T) if two_sided else v.T
        self.add(name, ca.logsumexp(rho * both) / rho, -math.inf, 1 - BACKOFF)

    def tire_load_rms(self, tag, value, limit):
        """The dynamic tire-load RMS of a scenario at most ``limit`` N."""
        self.add("tire_load_rms" + tag, value / limit, -math.inf, 1 - BACKOFF)

    def rms_limits(self, tag, rms, limits):
        """The RMS requirements of ``limits`` on one scenario, from its RMS expressions ``rms``
        ({term: expression}, :data:`RMS_LIMITS` terms): the dynamic tire load (N) and the
        suspension travel (m), each when imposed."""
        if limits.tire_load_rms is not None:
            self.tire_load_rms(tag, rms["tire_load_rms"], limits.tire_load_rms)
        if limits.travel_rms is not None:
            self.add("susp_travel_rms" + tag, rms["susp_travel_rms"] / limits.travel_rms, -math.inf, 1 - BACKOFF)

    def rest_at_end(self, tag, vehicle, y_end, r_end, scales, tolerance):
        """At T the car rests on the road: every component of (xs - r, xw - r, xs', xw') within
        ``tolerance`` of the passive car's peak ``scales`` (y_end: the plant state y1..y4 at T)."""
        E = ca.DM(np.array(end_map(vehicle.Mb, vehicle.Mus), dtype=float))
        e = ca.mtimes(E, y_end) - ca.DM([r_end, r_end, 0.0, 0.0])
        tol = tolerance * (1 - BACKOFF)
        self.add("rest_at_end" + tag, e / ca.DM(np.asarray(scales, dtype=float)), -tol, tol)

    def theorem(self, design, theta):
        """The theorem's conditions lambda_j/omega > n_j*eps_j, linear in the log-gains."""
        om = design.coordinates.omega
        logs = ca.log(theta)
        for j, n in enumerate(design.young_counts):
            self.add(f"theorem{j + 1}", logs[4 + j] - math.log(om) - math.log(n) - logs[6 + j],
                     THEOREM_MARGIN, math.inf)

    def gain_cap(self, design, theta, cap):
        """|K| <= cap for every feedback gain (so every design stays computable)."""
        self.add("gain_cap", ca.vec(design.feedback(theta)) / cap, -1.0, 1.0)

    def call(self, name, first, sym, value, extra):
        """Make the rows of the groups from ``first`` on that depend on the symbol ``sym``, and
        the expressions ``extra``, the outputs of one CasADi Function of ``sym`` called at
        ``value``, differentiated by its own Jacobian
        (:func:`dobtune._casadi.differentiated_by_jacobian`: a simulation's few rows of the gains
        in reverse mode). The values are unchanged. Returns the outputs standing for ``extra``."""
        keep = [k for k in range(first, len(self.exprs)) if ca.depends_on(self.exprs[k], sym)]
        extra = list(extra)
        fn = _casadi.differentiated_by_jacobian(name, [sym], extra + [self.exprs[k] for k in keep])
        out = fn.call([value])
        for k, v in zip(keep, out[len(extra):]):
            self.exprs[k] = v
        return out[:len(extra)]

    def select(self, prefixes):
        """(rows, lower, upper) of the groups whose names start with one of ``prefixes``: lists,
        empty when none."""
        keep = [k for k, (name, _, _) in enumerate(self.groups) if name.startswith(tuple(prefixes))]
        return ([self.exprs[k] for k in keep], [self.lower[k] for k in keep], [self.upper[k] for k in keep])

    def vector(self):
        """(g, lbg, ubg) of every row."""
        g = ca.vertcat(*self.exprs) if self.exprs else ca.MX(0, 1)
        lo = np.concatenate(self.lower) if self.lower else np.zeros(0)
        hi = np.concatenate(self.upper) if self.upper else np.zeros(0)
        return g, lo, hi


#: the RMS requirements of :class:`~dobtune.tune.problem.Limits` and the RMS term each limits
RMS_LIMITS = {"tire_load_rms": "tire_load_rms", "travel_rms": "susp_travel_rms"}


def rms_limit_terms(limits):
    """The RMS terms the active RMS requirements of ``limits`` need, in order."""
    return [t for k, t in RMS_LIMITS.items() if getattr(limits, k) is not None]
