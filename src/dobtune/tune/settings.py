"""How a tuning problem is solved: transcription, IPOPT and multi-start settings (rockit's
problem / method / solver separation). Imports the base layer only.

Each of :class:`TranscriptionSettings`, :class:`IpoptSettings` and :class:`MultiStartSettings`
declares its fields with :func:`dobtune.fields.param` (default, unit, description: the one
source the study schema and the CLI read). :class:`SolverSettings` is the three side by side,
flat (``SolverSettings(starts=4, max_iter=30)``, ``settings.tol``), as every caller and stored
result knows it; :attr:`SolverSettings.transcription`, :attr:`~SolverSettings.solver` and
:attr:`~SolverSettings.multistart` give the parts.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass

from dobtune.errors import InputError
from dobtune.fields import param, spec

_HESSIANS = ("limited-memory", "exact")
_SENSITIVITIES = ("forward", "adjoint")
_CONSTRAINTS = ("aggregate", "pointwise")
#: integer fields and their smallest allowed value
_INT_MIN = {"starts": 0, "jobs": 1, "max_iter": 1, "max_steps": 100}


def _check(obj):
    """Validate every field of ``obj`` that has a rule: max_seconds positive or None, the
    integers of :data:`_INT_MIN` at least their minimum, a field declared with choices one of
    them (one InputError naming the first bad field, in field order)."""
    for f in dataclasses.fields(obj):
        k, v = f.name, getattr(obj, f.name)
        if k == "max_seconds":
            if v is not None and (isinstance(v, bool) or not isinstance(v, numbers.Real)
                                  or not math.isfinite(v) or v <= 0):
                raise InputError(key=k, expected="a positive number of seconds", found=repr(v))
        elif k in _INT_MIN:
            lo = _INT_MIN[k]
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise InputError(key=k, expected=f"an integer >= {lo}", found=repr(v))
        else:
            choices = spec(type(obj), k).choices
            if choices is not None and v not in choices:
                raise InputError(key=k, expected=" | ".join(choices), found=repr(v))


class _Checked:
    """Settings whose fields are checked by their rules when made (:func:`_check`)."""

    def __post_init__(self):
        _check(self)


@dataclass(frozen=True)
class TranscriptionSettings(_Checked):
    """How the problem becomes an NLP: derivatives, how peak limits are imposed, step budget."""

    sensitivity: str = param("forward", choices=_SENSITIVITIES,
                             doc="how the simulation is differentiated: forward (CVODES sensitivity "
                                 "equations) or adjoint")
    constraints: str = param("aggregate", choices=_CONSTRAINTS,
                             doc="how peak limits are imposed: aggregate (one Kreisselmeier-Steinhauser "
                                 "row per limit that provably bounds the grid maximum, conservative by "
                                 "at most log(2N)/ks_rho of the limit) or pointwise (two-sided bounds at "
                                 "every grid point)")
    ks_rho: float = param(2000.0, unit="1/limit", doc="sharpness of the aggregate")
    max_steps: int = param(5000, doc="CVODES step limit per road piece inside the solver (a normal "
                                     "design needs ~300-800); designs needing more are evaluation "
                                     "errors, so IPOPT backs off")



@dataclass(frozen=True)
class IpoptSettings(_Checked):
    """IPOPT's settings for every start, and the time budget of the whole tuning."""

    max_iter: int = param(50, doc="IPOPT iteration limit per start (with an implementation: per trust-region "
                                  "round, at most 4x over a start's rounds, besides its phase-one rounds of 50)")
    tol: float = param(1e-6, doc="IPOPT tolerance")
    hessian: str = param("limited-memory", choices=_HESSIANS, doc="IPOPT's Hessian: limited-memory or exact")
    ipopt: tuple = param((), doc="extra IPOPT options, (key, value) pairs")
    max_seconds: float | None = param(None, unit="s",
                                      doc="time budget of the whole tuning (all starts): no start "
                                          "begins after it is spent, and a running start's IPOPT "
                                          "stops at it (max_wall_time); such a start is not converged")



@dataclass(frozen=True)
class MultiStartSettings(_Checked):
    """The starts: how many, their seed, and the processes that run them."""

    starts: int = param(8, doc="space-filling starts (Latin hypercube in log-gain space); the paper's "
                               "gains projected into the feasible set are always one more start")
    seed: int = param(0, doc="seed of the Latin hypercube")
    jobs: int = param(1, doc="parallel processes for the starts (never changes the result)")



_PARTS = {"multistart": MultiStartSettings, "solver": IpoptSettings, "transcription": TranscriptionSettings}
_OWNER = {f.name: cls for cls in _PARTS.values() for f in dataclasses.fields(cls)}


def _same(name):
    """SolverSettings' field ``name``: the part's own field (its default, unit and description)."""
    f = next(f for f in dataclasses.fields(_OWNER[name]) if f.name == name)
    return dataclasses.field(default=f.default, metadata=f.metadata)


@dataclass(frozen=True)
class SolverSettings(_Checked):
    """How the problem is solved: the transcription, IPOPT and multi-start settings, flat.

    Every field is declared once, in its part (:class:`TranscriptionSettings`,
    :class:`IpoptSettings`, :class:`MultiStartSettings`), and validated there.
    """

    starts: int = _same("starts")
    seed: int = _same("seed")
    jobs: int = _same("jobs")
    max_iter: int = _same("max_iter")
    tol: float = _same("tol")
    hessian: str = _same("hessian")
    sensitivity: str = _same("sensitivity")
    constraints: str = _same("constraints")
    ks_rho: float = _same("ks_rho")
    max_steps: int = _same("max_steps")
    ipopt: tuple = _same("ipopt")
    max_seconds: float | None = _same("max_seconds")

    def _part(self, cls):
        return cls(**{f.name: getattr(self, f.name) for f in dataclasses.fields(cls)})

    @property
    def transcription(self):
        """The :class:`TranscriptionSettings` part."""
        return self._part(TranscriptionSettings)

    @property
    def solver(self):
        """The :class:`IpoptSettings` part."""
        return self._part(IpoptSettings)

    @property
    def multistart(self):
        """The :class:`MultiStartSettings` part."""
        return self._part(MultiStartSettings)

    @classmethod
    def compose(cls, transcription=None, solver=None, multistart=None):
        """The settings made of the three parts (each defaulted when omitted)."""
        kw = {}
        for part in (transcription or TranscriptionSettings(), solver or IpoptSettings(),
                     multistart or MultiStartSettings()):
            kw.update({f.name: getattr(part, f.name) for f in dataclasses.fields(part)})
        return cls(**kw)
