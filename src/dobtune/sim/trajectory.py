"""What a simulation is set up with and what it computed: SimOptions and Trajectory.

May import the base and model layers only.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, asdict

import numpy as np

from dobtune.errors import InputError
from dobtune.fields import param


#: the loosest reltol and abstol accepted: at reltol 1e-5 (abstol 1e-10) or abstol 1e-4 (reltol
#: 1e-8) every family's metrics on the paper's bump are already 2e-5 to 2e-4 off the exact
#: solution, beyond the 1e-5 the independent check allows (docs/verification.md), so looser
#: tolerances can only give unverified numbers
LOOSEST_TOLERANCE = 1e-5


@dataclass(frozen=True)
class SimOptions:
    """Horizon, output grid and CVODES settings; recorded with every result.

    Attributes
    ----------
    t_end : float
        Horizon T, s (metrics are over [0, T]).
    dt : float
        Output grid spacing, s (peaks are taken on this grid).
    reltol, abstol : float
        CVODES relative and absolute tolerances.
    max_num_steps : int
        CVODES step limit per road piece.
    """

    t_end: float = param(3.0, unit="s", doc="horizon T (metrics are over [0, T])")
    dt: float = param(1e-3, unit="s", doc="output grid spacing (peaks are taken on this grid)")
    reltol: float = param(1e-8, doc="CVODES relative tolerance")
    abstol: float = param(1e-10, doc="CVODES absolute tolerance")
    max_num_steps: int = param(100000, doc="CVODES step limit per road piece")

    def __post_init__(self):
        for k in ("t_end", "dt", "reltol", "abstol"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v <= 0:
                raise InputError(key=k, expected="a positive number", found=repr(v))
        for k in ("reltol", "abstol"):
            if getattr(self, k) > LOOSEST_TOLERANCE:
                raise InputError("too loose to give numbers that agree with a tight solution to 1e-5",
                                 key=k, expected=f"at most {LOOSEST_TOLERANCE:g} (default "
                                 f"{type(self).__dataclass_fields__[k].default:g})", found=repr(getattr(self, k)))
        if self.dt > self.t_end:
            raise InputError(key="dt", expected=f"at most t_end = {self.t_end}", found=repr(self.dt))

    def grid(self):
        n = int(round(self.t_end / self.dt))
        return np.linspace(0.0, self.t_end, n + 1) if abs(n * self.dt - self.t_end) < 1e-9 * self.t_end \
            else np.append(np.arange(0.0, self.t_end, self.dt), self.t_end)

    def tighter(self, factor=100.0):
        """The same settings with both tolerances divided by ``factor``."""
        return SimOptions(self.t_end, self.dt, self.reltol / factor, self.abstol / factor,
                          self.max_num_steps * 4)

    def as_dict(self):
        return asdict(self)


@dataclass
class Trajectory:
    """What one simulation computed.

    Attributes
    ----------
    time : ndarray (N,)
        Output grid, s.
    states : ndarray (nx, N)
        y1..y4 then the observer state p (if any).
    signals : dict of ndarray (N,)
        :data:`SIGNALS` on the grid, SI units.
    road : ndarray (N,)
        r on the grid, m.
    integrals : dict of float
        Time integrals over [0, T] of the squares in :data:`QUAD_NAMES` (from quadratures).
    stats : dict
        CVODES statistics summed over the road pieces, and wall time.
    options : SimOptions
    gains : Gains
    """

    time: np.ndarray
    states: np.ndarray
    signals: dict
    road: np.ndarray
    integrals: dict
    stats: dict
    options: SimOptions
    gains: object

    #: version of the stored form (:meth:`to_dict`); the point document that holds a trajectory
    #: records it, the trajectory's own mapping stays as results have always stored it
    FORMAT = 1

    def to_dict(self):
        """The stored form: {'time', 'road', 'signals': {name: list}}, every value rounded to 7
        significant digits (what a point result's 'trajectory' holds)."""
        return {"time": _rounded(self.time), "road": _rounded(self.road),
                "signals": {k: _rounded(v) for k, v in self.signals.items()}}

    @classmethod
    def from_dict(cls, d, format=FORMAT):
        """A Trajectory from :meth:`to_dict`'s mapping (stored form ``format``): time, road and
        signals; states, integrals, statistics, options and gains are not stored (None / empty)."""
        if format != cls.FORMAT:
            raise ValueError(f"trajectory format {format!r}, expected {cls.FORMAT}")
        return cls(np.asarray(d["time"], dtype=float), None,
                   {k: np.asarray(v, dtype=float) for k, v in d["signals"].items()},
                   np.asarray(d["road"], dtype=float), {}, {}, None, None)


def _rounded(values):
    return [float(f"{x:.7g}") for x in values]
