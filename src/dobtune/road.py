"""Road profiles: a CasADi expression of time per smooth piece, with the breakpoints between."""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .errors import InputError

#: compiled r(t) per road (roads are immutable and hashable)
_EVALUATORS = {}


class Road:
    """A road height r(t) in m, smooth between its breakpoints.

    Subclasses implement :meth:`piece`, the expression valid on the i-th interval between
    consecutive breakpoints. The simulator integrates piece by piece, so a short event such as a
    bump can never be stepped over by the adaptive integrator.
    """

    #: times (s) where r or one of its derivatives is not smooth, ascending
    breakpoints: tuple = ()

    def piece(self, i, t):
        """Expression of r on interval i (0 is before the first breakpoint)."""
        raise NotImplementedError

    def expression(self, t):
        """r(t) on the whole real line, as one (piecewise) CasADi expression."""
        expr = self.piece(len(self.breakpoints), t)
        for i in reversed(range(len(self.breakpoints))):
            expr = ca.if_else(t < self.breakpoints[i], self.piece(i, t), expr)
        return expr

    def intervals(self, t0, t1):
        """The pieces that meet [t0, t1]: a list of (index, start, end)."""
        edges = [t0] + [b for b in self.breakpoints if t0 < b < t1] + [t1]
        out = []
        for a, b in zip(edges[:-1], edges[1:]):
            i = sum(1 for bp in self.breakpoints if bp <= a)
            out.append((i, a, b))
        return out

    def __call__(self, t):
        """Evaluate r at numeric times (float or array), m."""
        f = _EVALUATORS.get(self)
        if f is None:
            ts = ca.SX.sym("t")
            f = _EVALUATORS[self] = ca.Function("r", [ts], [self.expression(ts)])
        t = np.asarray(t, dtype=float)
        return np.array(f.map(max(t.size, 1))(t.reshape(1, -1))).reshape(t.shape)

    def describe(self):
        """Parameters that define the road, for results."""
        raise NotImplementedError


@dataclass(frozen=True)
class Bump(Road):
    """The paper's isolated bump: r = h/2*(1 - cos(2*pi*(t - start)/duration)) on [start, start+duration).

    With the defaults (h = 0.05 m, start 0.5 s, duration 0.25 s) this is the paper's
    r = 0.025*(1 - cos(8*pi*t)) for 0.5 <= t < 0.75 s (section 4).

    Parameters
    ----------
    height : float
        Peak height h, m.
    start : float
        Time the wheel reaches the bump, s.
    duration : float
        Time the bump lasts, s.
    """

    height: float = 0.05
    start: float = 0.5
    duration: float = 0.25

    def __post_init__(self):
        for k in ("height", "start", "duration"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
                raise InputError(key=f"road.{k}", expected="a finite number", found=repr(v))
        if self.duration <= 0:
            raise InputError(key="road.duration", expected="a positive number of seconds",
                             found=repr(self.duration))
        if self.start < 0:
            raise InputError(key="road.start", expected="a time >= 0 s", found=repr(self.start))

    @property
    def breakpoints(self):
        return (float(self.start), float(self.start + self.duration))

    def piece(self, i, t):
        if i == 1:
            w = 2 * math.pi / self.duration
            return 0.5 * self.height * (1 - ca.cos(w * (t - self.start)))
        return ca.SX(0) if isinstance(t, ca.SX) else 0 * t

    def describe(self):
        return {"type": "bump", "height": self.height, "start": self.start,
                "duration": self.duration}
