"""A design as data: family, coordinates, gains by name, levelling and the car it was designed
for, the content of a design file (docs/export.md).

:class:`DesignFile` validates the mapping a YAML/JSON design file holds (the study layer reads
the file: the core never imports yaml) and gives back the objects the core takes (:meth:`design`,
:meth:`gains_object`), so that a design passes from one command to another without copying
gains onto a command line.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

from dobtune import GAIN_NAMES, PAPER_GAINS
from dobtune.errors import InputError
from dobtune.model.design import COORDINATES, CONTROLLERS, Design, FamilyGains, Gains, check_levelling
from dobtune.model.vehicle import Vehicle

#: the ``format`` of a design file
DESIGN_FORMAT = "dobtune-design/1"
OBSERVER_FORMS = ("nominal", "printed")
#: the keys of a design file
DESIGN_KEYS = ("format", "controller", "coordinates", "omega", "observer", "levelling", "gains", "vehicle",
               "provenance")


def _inf_out(v):
    return "inf" if v == math.inf else v


@dataclass(frozen=True)
class DesignFile:
    """One design: what ``tune --save-design`` and ``run`` write, and ``--design FILE`` takes.

    Attributes
    ----------
    controller : str
        A family of :data:`~dobtune.model.design.CONTROLLERS`.
    gains : tuple of (name, value)
        The gains the law uses, by the family's parameter names (``c1`` .. ``eps2`` for the
        recursion); empty for the passive car without gains (u = 0).
    vehicle : Vehicle
        The car the design was derived for.
    coordinates : {'physical', 'scaled'}
    omega : float or None
        Time scale of scaled coordinates, rad/s (None: the car's own).
    observer : {'nominal', 'printed'}
    levelling : float or None
        Levelling time constant, s (None: off).
    provenance : dict
        What produced the design (tool version, command or study point, its metrics); kept as
        written, never used to rebuild the design.
    """

    controller: str
    gains: tuple
    vehicle: Vehicle
    coordinates: str = "physical"
    omega: float | None = None
    observer: str = "nominal"
    levelling: float | None = None
    provenance: dict = field(default_factory=dict, compare=False)

    @classmethod
    def from_design(cls, design, gains, observer="nominal", provenance=None):
        """The file form of a :class:`~dobtune.model.design.Design` and its gains."""
        family = design.family
        co = design.coordinates
        omega = co.omega if co.kind == "scaled" and co.omega != design.vehicle.omega else None
        if family.zero_without_gains and not design.parametrised and not isinstance(gains, FamilyGains):
            values = ()
        else:
            vector = dict(zip(family.names, (float(v) for v in design.vector(gains))))
            values = tuple((n, vector[n]) for n in family.gains)
        return cls(design.controller, values, design.vehicle, co.kind, omega, observer, design.levelling,
                   dict(provenance or {}))

    def gains_object(self):
        """The gains :func:`~dobtune.sim.evaluation.evaluate` and the implementation take:
        :class:`Gains` (the recursion; unused gains at the paper's values), :class:`FamilyGains`,
        or None (the passive car without gains)."""
        family = CONTROLLERS[self.controller]
        given = dict(self.gains)
        if family.recursion:
            v = [given.get(n, p) for n, p in zip(GAIN_NAMES, PAPER_GAINS)]
            return Gains(tuple(v[:4]), tuple(v[4:6]), tuple(v[6:8]))
        if not given:
            return None
        return FamilyGains(self.controller, tuple((n, given[n]) for n in family.names if n in given))

    def design(self):
        """The :class:`~dobtune.model.design.Design` (the law derived for :attr:`vehicle`)."""
        return Design(self.vehicle, self.controller, self.coordinates, self.omega,
                      parametrised=isinstance(self.gains_object(), FamilyGains), levelling=self.levelling)

    def to_dict(self):
        """The file form (JSON-safe: an infinite eps is written ``"inf"``)."""
        return {"format": DESIGN_FORMAT, "controller": self.controller, "coordinates": self.coordinates,
                "omega": self.omega, "observer": self.observer, "levelling": self.levelling,
                "gains": {n: _inf_out(v) for n, v in self.gains}, "vehicle": self.vehicle.to_mapping(),
                "provenance": dict(self.provenance)}

    @classmethod
    def from_mapping(cls, data, source=None):
        """Validate the mapping of a design file: unknown keys, wrong types, an unknown family, a
        gain the family does not have or lacks: :class:`InputError` naming ``source`` and the key."""
        try:
            return cls._parse(data)
        except InputError as err:
            if err.source is None:
                raise InputError(err.detail, source=source, key=err.key, expected=err.expected,
                                 found=err.found) from None
            raise

    @classmethod
    def _parse(cls, data):
        if not isinstance(data, dict):
            raise InputError(expected="a mapping with the keys " + ", ".join(DESIGN_KEYS),
                             found=type(data).__name__)
        unknown = [k for k in data if k not in DESIGN_KEYS]
        if unknown:
            raise InputError(f"unknown key '{unknown[0]}'", key=str(unknown[0]),
                             expected="one of " + ", ".join(DESIGN_KEYS))
        if data.get("format", DESIGN_FORMAT) != DESIGN_FORMAT:
            raise InputError(key="format", expected=repr(DESIGN_FORMAT), found=repr(data["format"]))
        for k in ("controller", "vehicle"):
            if k not in data:
                raise InputError(f"missing key '{k}'", key=k, expected="a family name" if k == "controller"
                                 else "the car's mapping (body_mass, wheel_mass, ...)")
        name = data["controller"]
        if not isinstance(name, str) or name not in CONTROLLERS:
            raise InputError(key="controller", expected=" | ".join(CONTROLLERS), found=repr(name))
        family = CONTROLLERS[name]
        vehicle = _vehicle(data["vehicle"])
        coords = _choice(data, "coordinates", COORDINATES, family.fixed_coordinates)
        observer = _choice(data, "observer", OBSERVER_FORMS, OBSERVER_FORMS[0])
        omega = data.get("omega")
        if omega is not None and (isinstance(omega, bool) or not isinstance(omega, numbers.Real)
                                  or not math.isfinite(omega) or omega <= 0):
            raise InputError(key="omega", expected="a positive number in rad/s or null", found=repr(omega))
        if omega is not None and coords != "scaled":
            raise InputError(key="omega", expected="coordinates: scaled (omega is its time scale)",
                             found=f"coordinates: {coords}")
        levelling = check_levelling(data.get("levelling"), name)
        provenance = data.get("provenance") or {}
        if not isinstance(provenance, dict):
            raise InputError(key="provenance", expected="a mapping", found=type(provenance).__name__)
        gains = _gains(family, data.get("gains"))
        return cls(name, gains, vehicle, coords, None if omega is None else float(omega), observer,
                   levelling, provenance)


def _vehicle(data):
    try:
        return Vehicle.from_mapping(data)
    except InputError as err:
        raise InputError(err.detail, key="vehicle" + (f".{err.key}" if err.key else ""),
                         expected=err.expected, found=err.found) from None


def _choice(data, key, choices, default):
    v = data.get(key)
    if v is None:
        return default
    if v not in choices:
        raise InputError(key=key, expected=" | ".join(choices), found=repr(v))
    return v


def _gains(family, given):
    """((name, value), ...) of a ``gains:`` mapping, in the family's order; every gain the law
    uses is required (the passive car alone may have none: u = 0)."""
    if given is None:
        given = {}
    if not isinstance(given, dict):
        raise InputError(key="gains", expected="a mapping of gain names to values", found=type(given).__name__)
    for k in given:
        if k not in family.names:
            raise InputError(f"{family.name} has no gain {k}", key=f"gains.{k}",
                             expected="one of " + ", ".join(family.gains))
    if not given and family.zero_without_gains:
        return ()
    missing = [n for n in family.gains if n not in given]
    if missing:
        raise InputError(f"missing gain '{missing[0]}'", key=f"gains.{missing[0]}",
                         expected=f"a value for every gain {family.name} uses ({', '.join(family.gains)})")
    out = []
    for n in family.names:
        if n in given:
            v = given[n]
            if isinstance(v, str) and v.strip().lower() in ("inf", ".inf", "infinity"):
                v = math.inf
            out.append((n, family.parameter(n).check_value(v, f"gains.{n}")))
    return tuple(out)
