"""A controller family's registry entry (:class:`ControllerFamily` and its parameters) and
the gains types (:class:`Gains` of the recursion, :class:`FamilyGains` of the other families).

Its own module so that the laws (:mod:`dobtune.model.baselines`) and the registry
(:mod:`dobtune.model.design`) both import it and neither imports the other's importer.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from dobtune import PAPER_GAINS
from dobtune.errors import InputError

@dataclass(frozen=True)
class Parameter:
    """One parameter (gain) of a controller family, as its registry entry declares it.

    Attributes
    ----------
    name : str
        The name users write (``--gain NAME=VALUE``, ``--fix``, ``--bound``, study ``gains:``,
        ``tune: fixed/bounds/initial``), JSON keys and table columns.
    unit : str or None
    default : float or callable
        Its value when none is given; a callable of the design's :class:`Vehicle` where it
        depends on the car (the passive car's spring and damper).
    bounds : (float, float) or callable
        The default search box of a tuning (a callable of the Vehicle where it depends on it).
    doc : str
    log : bool
        Tuned as log(value), so positive (``bounds`` must be positive); False: tuned linearly
        (value / its largest bound magnitude), either sign.
    allow_inf : bool
        Whether ``inf`` is a value (eps_j: no Young's term).
    """

    name: str
    unit: object
    default: object
    bounds: object
    doc: str
    log: bool = True
    allow_inf: bool = False

    def default_value(self, vehicle):
        return float(self.default(vehicle) if callable(self.default) else self.default)

    def default_bounds(self, vehicle):
        lo, hi = self.bounds(vehicle) if callable(self.bounds) else self.bounds
        return float(lo), float(hi)

    def check_value(self, value, key):
        """``value`` as a float, or InputError naming ``key``."""
        bad = isinstance(value, bool) or not isinstance(value, numbers.Real) or math.isnan(value)
        if not bad and math.isinf(value):
            bad = not self.allow_inf
        if not bad and self.log:
            bad = value <= 0
        if bad:
            what = ("a positive number" if self.log else "a finite number") + (" or inf" if self.allow_inf else "")
            raise InputError(key=key, expected=what, found=repr(value))
        return float(value)

    def check_bounds(self, lo, hi, key):
        """Refuse a search box the tuning cannot use (log parameters: 0 < low)."""
        ok = (0 < lo < hi < math.inf) if self.log else (-math.inf < lo < hi < math.inf)
        if not ok:
            raise InputError(key=key, expected="0 < low < high < inf" if self.log else "low < high, finite",
                             found=f"[{lo}, {hi}]")


@dataclass(frozen=True)
class ControllerFamily:
    """A controller family of the registry: what it is called, its parameters, and where its law
    is derived by default.

    Attributes
    ----------
    name : str
        The name users write (``--controller``, ``type:`` in studies).
    gains : tuple of str
        The parameters the law depends on (tuned, fixed and shown); the others are ignored.
    tunable : bool
        Whether ``dobtune tune`` / ``tune:`` in a study can tune it.
    tuned_coordinates, fixed_coordinates : str
        Default design coordinates when the gains are tuned and when they are given.
    doc : str
        One line for help texts.
    uses_observer : bool
        Whether the law is fed the disturbance estimates d_hat (the loop then carries the observer).
    synthesize : callable or None
        ``synthesize(design, y, d_hat, p) -> (u, aux[3], young_counts)``: the law as CasADi
        expressions of the loop parameters p (None: u = 0).
    unused : tuple of (name, value)
        Values given to the gains the law ignores (they enter no expression; they keep the gain
        vector computable, e.g. eps = inf, no Young's term).
    parameters : tuple of Parameter
        The family's parameter vector, in order (names, units, defaults, bounds, descriptions).
    to_loop : callable or None
        ``to_loop(design) -> casadi.Function`` from the parameter vector to the vector the law
        and the loop take (the LQR: Riccati weights -> state-feedback gains); None: the same.
    loop_size : int or None
        The length of that loop vector (None: ``len(parameters)``).
    recursion : bool
        Whether the law is the paper's recursion (design coordinates, c/lambda/epsilon gains,
        the :class:`Gains` type and the ``c``/``lambda``/``epsilon`` JSON fields).
    """

    name: str
    gains: tuple
    tunable: bool
    tuned_coordinates: str
    fixed_coordinates: str
    doc: str
    uses_observer: bool = False
    synthesize: object = None
    unused: tuple = ()
    parameters: tuple = ()
    to_loop: object = None
    loop_size: object = None
    recursion: bool = False
    #: without gains the law is u = 0 as an expression (the passive car exactly as it always was:
    #: the same integrator, bit for bit); :class:`Design` ``parametrised=True`` gives the law
    zero_without_gains: bool = False
    #: ``law_states(vehicle) -> LawStates`` (dobtune.model.reference): states the law carries and
    #: the y1 reference the recursion tracks (None: y1_ref = 0, or levelling's when it is on)
    law_states: object = None

    @property
    def names(self):
        """The parameter names, in vector order."""
        return tuple(p.name for p in self.parameters)

    def parameter(self, name):
        return self.parameters[self.names.index(name)]

    def defaults(self, vehicle):
        """{name: default value} for ``vehicle`` (the used gains; the others at their unused value)."""
        out = {p.name: p.default_value(vehicle) for p in self.parameters}
        out.update(dict(self.unused))
        return out

    def gain_groups(self):
        """{'c' | 'lambda' | 'epsilon': whether the law uses that group of gains} (recursion only)."""
        if not self.recursion:
            return {"c": False, "lambda": False, "epsilon": False}
        return {"c": any(g.startswith("c") for g in self.gains),
                "lambda": any(g.startswith("lambda") for g in self.gains),
                "epsilon": any(g.startswith("eps") for g in self.gains)}

    def default_coordinates(self, tuned):
        """The design coordinates used when none are given."""
        return self.tuned_coordinates if tuned else self.fixed_coordinates

    def gains_from_vector(self, v):
        """The gains object of a full parameter vector: :class:`Gains` for the recursion,
        :class:`FamilyGains` otherwise."""
        if self.recursion:
            return Gains.from_vector(v)
        return FamilyGains(self.name, tuple(zip(self.names, (float(x) for x in np.ravel(v)))))

    def gains_from_mapping(self, values, key="gains"):
        """:class:`FamilyGains` from {name: value} (a baseline family; unknown names refused)."""
        out = []
        for name, value in (values or {}).items():
            if name not in self.names:
                raise InputError(f"{self.name} has no gain {name}", key=key,
                                 expected="one of " + ", ".join(self.names), found=repr(name))
            out.append((name, self.parameter(name).check_value(value, f"{key} {name}")))
        return FamilyGains(self.name, tuple(out))


@dataclass(frozen=True)
class FamilyGains:
    """Named parameter values of a family outside the recursion (the baselines): those given;
    :meth:`Design.vector` fills the others with the family's defaults for the design's car."""

    controller: str
    values: tuple = ()

    def as_dict(self):
        return dict(self.values)


@dataclass(frozen=True)
class Gains:
    """The eight design parameters, in the units a user writes them.

    Attributes
    ----------
    c : tuple of 4 float
        c1..c4, 1/s.
    lam : tuple of 2 float
        lambda1, lambda2, observer bandwidths, 1/s.
    eps : tuple of 2 float
        eps1, eps2, Young's-inequality weights (dimensionless in scaled coordinates);
        ``inf`` switches the auxiliary gains off.
    """

    c: tuple = PAPER_GAINS[:4]
    lam: tuple = PAPER_GAINS[4:6]
    eps: tuple = PAPER_GAINS[6:8]

    def __post_init__(self):
        for name, vals, n, allow_inf in (("c", self.c, 4, False), ("lambda", self.lam, 2, False),
                                         ("epsilon", self.eps, 2, True)):
            vals = tuple(vals)
            if len(vals) != n:
                raise InputError(key=name, expected=f"{n} values", found=f"{len(vals)}: {list(vals)}")
            for v in vals:
                if isinstance(v, bool) or not isinstance(v, numbers.Real) or math.isnan(v) \
                        or v <= 0 or (math.isinf(v) and not allow_inf):
                    what = "positive numbers or inf" if allow_inf else "positive finite numbers"
                    raise InputError(key=name, expected=what, found=repr(v))
            object.__setattr__(self, {"c": "c", "lambda": "lam", "epsilon": "eps"}[name],
                               tuple(float(v) for v in vals))

    @classmethod
    def from_vector(cls, v):
        v = [float(x) for x in np.asarray(v, dtype=float).ravel()]
        return cls(tuple(v[:4]), tuple(v[4:6]), tuple(v[6:8]))

    def vector(self):
        """[c1, c2, c3, c4, lambda1, lambda2, eps1, eps2] as a numpy array."""
        return np.array(self.c + self.lam + self.eps, dtype=float)

    def as_dict(self):
        return {"c": list(self.c), "lambda": list(self.lam), "epsilon": list(self.eps)}
