"""Quarter-car parameters and the affine model of paper eq. (5), as CasADi expressions."""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields, replace

import casadi as ca
import numpy as np

from dobtune.errors import InputError, did_you_mean
from dobtune.fields import param, spec

GRAVITY = 9.80665  # m/s^2

#: the side of the dynamic tire load ``tire_load`` = Kt*(xw - r) on which the tire lifts off.
#: The wheel's equation has -Kt*(xw - r), so the ground pushes the wheel up with the contact
#: force (Mb+Mus)*g - tire_load: it reaches zero when tire_load rises to the static load. Tire
#: contact is therefore LIFT_OFF_SIDE * tire_load <= (Mb+Mus)*g (the upper side; the lower side
#: only limits the compression).
LIFT_OFF_SIDE = 1


def least_contact_change(tire_load):
    """``tire_load_min``: the least dynamic change of the ground's contact force on the wheel, N.

    The contact force is (Mb+Mus)*g - tire_load (see :data:`LIFT_OFF_SIDE`), so its least
    dynamic change over the grid is min(-tire_load) = -max(tire_load); below -(Mb+Mus)*g the
    tire lifts off. It is not the compression peak min(tire_load).

    Parameters
    ----------
    tire_load : array_like
        The signal ``tire_load`` Kt*(xw - r) on a grid (N).

    Returns
    -------
    float
    """
    return -float(np.max(LIFT_OFF_SIDE * np.asarray(tire_load, dtype=float)))


def contact_margin(least_change, static_load):
    """The fraction of the static load (Mb+Mus)*g left in the contact force at its least,
    (tire_load_min + static) / static from :func:`least_contact_change`; < 0: the tire lifts off."""
    return (least_change + static_load) / static_load

#: file key (study files, ``--json``) -> attribute of :class:`Vehicle`; units and descriptions
#: are the attributes' field metadata (``dobtune.fields.spec(Vehicle, "Mb")``)
FILE_KEYS = {
    "body_mass": "Mb",
    "wheel_mass": "Mus",
    "spring_stiffness": "Ka",
    "tire_stiffness": "Kt",
    "damping": "Ca",
}
#: the label :meth:`Vehicle.from_mapping` gives a car read from a file without a ``name``
FILE_NAME = "vehicle"


@dataclass(frozen=True)
class Vehicle:
    """Quarter-car parameters in SI units (paper eq. 1).

    Attributes
    ----------
    Mb, Mus : float
        Body (sprung) and wheel (unsprung) mass, kg.
    Ka, Kt : float
        Suspension spring and tire stiffness, N/m.
    Ca : float
        Suspension damping, N s/m.
    name : str
        A label for tables.
    """

    Mb: float = param(290.0, unit="kg", doc="Mb")
    Mus: float = param(59.0, unit="kg", doc="Mus")
    Ka: float = param(16812.0, unit="N/m", doc="Ka")
    Kt: float = param(190000.0, unit="N/m", doc="Kt")
    Ca: float = param(1000.0, unit="N s/m", doc="Ca")
    name: str = param("paper", doc="label for tables")

    def __post_init__(self):
        for f in fields(self):
            if f.name == "name":
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v <= 0:
                key = next(k for k, (a, _) in _KEYS.items() if a == f.name)
                raise InputError(key=key, expected="a positive finite number", found=repr(v))
            object.__setattr__(self, f.name, float(v))

    @classmethod
    def from_mapping(cls, data, source=None):
        """Build from a mapping with the file keys (``body_mass`` ...); unknown keys are errors."""
        if not isinstance(data, dict):
            raise InputError(source=source, expected="a mapping of vehicle parameters",
                             found=type(data).__name__)
        unknown = sorted(set(data) - set(_KEYS) - {"name"})
        if unknown:
            raise InputError(f"unknown key '{unknown[0]}'" + did_you_mean(unknown[0], ["name", *_KEYS]),
                             source=source, key=unknown[0],
                             expected="one of " + ", ".join(["name", *_KEYS]))
        missing = [k for k in _KEYS if k not in data]
        if missing:
            raise InputError(f"missing key '{missing[0]}'", source=source, key=missing[0],
                             expected=f"a positive number in {_KEYS[missing[0]][1]}")
        kw = {}
        for k, (attr, unit) in _KEYS.items():
            v = data[k]
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v <= 0:
                raise InputError(source=source, key=k, expected=f"a positive number in {unit}",
                                 found=repr(v))
            kw[attr] = float(v)
        name = data.get("name", FILE_NAME)
        if not isinstance(name, str):
            raise InputError(source=source, key="name", expected="a string", found=repr(name))
        return cls(name=name, **kw)

    def to_mapping(self):
        """The file form (inverse of :meth:`from_mapping`)."""
        out = {"name": self.name}
        out.update({k: getattr(self, a) for k, (a, _) in _KEYS.items()})
        return out

    def scaled(self, **factors):
        """A variant with parameters multiplied by factors, e.g. ``scaled(Mb=1.2)``."""
        return replace(self, **{k: getattr(self, k) * v for k, v in factors.items()})

    # Coefficients of eq. (5); names follow the paper (beta_i written b_i).
    @property
    def g4(self):
        return 1.0 / self.Mb + 1.0 / self.Mus

    @property
    def g4r(self):
        return -self.Kt / self.Mus

    @property
    def b1(self):
        return -self.Kt / (self.Mb + self.Mus)

    @property
    def b2(self):
        return self.Kt * self.Mb / (self.Mb + self.Mus)

    @property
    def b3(self):
        return self.Kt / (self.Mus * (self.Mb + self.Mus))

    @property
    def b4(self):
        return -(self.Ka * self.g4 + self.b3 * self.Mb)

    @property
    def b5(self):
        return -self.Ca * self.g4

    @property
    def omega(self):
        """Time scale of the scaled design coordinates, sqrt(Kt*Mb/(Mus*(Mb+Mus))), rad/s."""
        return math.sqrt(self.Kt * self.Mb / (self.Mus * (self.Mb + self.Mus)))

    @property
    def static_load(self):
        """Static tire load (Mb+Mus)*g, N."""
        return (self.Mb + self.Mus) * GRAVITY

    def matrices(self):
        """(A, B, E) of eq. (5): dy = A y + B u + E [d1, d2], numpy arrays."""
        A = np.array([
            [0.0, 1.0, 0.0, 0.0],
            [self.b1, 0.0, self.b2, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [self.b3, 0.0, self.b4, self.b5],
        ])
        B = np.array([[0.0], [0.0], [0.0], [self.g4]])
        E = np.array([[0.0, 0.0], [self.Kt, 0.0], [0.0, 0.0], [0.0, self.g4r]])
        return A, B, E

    def dynamics(self, y, u, d):
        """Right-hand side of eq. (5) as a CasADi expression; ``d`` is [d1, d2].

        Written with plain arithmetic on the parameters, so it also serves a car whose
        parameters are CasADi symbols (see :func:`symbolic_car`).
        """
        return ca.vertcat(y[1], self.b1 * y[0] + self.b2 * y[2] + self.Kt * d[0], y[3],
                          self.b3 * y[0] + self.b4 * y[2] + self.b5 * y[3] + self.g4 * u
                          + self.g4r * d[1])

    def outputs(self, y, u, r):
        """Physical outputs, exact in y (docs/design.md section 1), as a dict of CasADi expressions.

        Keys: ``body`` xs and ``wheel`` xw (m), ``travel`` xs - xw (m), ``acc`` body
        acceleration (m/s^2, includes u), ``tire_load`` dynamic tire load Kt*(xw - r) (N): the
        ground's contact force is (Mb+Mus)*g - tire_load (:func:`least_contact_change`).
        """
        m = self.Mb + self.Mus
        xw = (y[0] - self.Mb * y[2]) / m
        xs = (y[0] + self.Mus * y[2]) / m
        acc = (-self.Ka * y[2] - self.Ca * y[3] + u) / self.Mb
        return {"body": xs, "wheel": xw, "travel": y[2], "acc": acc,
                "tire_load": self.Kt * (xw - r)}


# file key -> (attribute, unit), derived from the two above
_KEYS = {k: (a, spec(Vehicle, a).unit) for k, a in FILE_KEYS.items()}


PARAMETER_NAMES = ("Mb", "Mus", "Ka", "Kt", "Ca")


class SymbolicCar:
    """A car whose five parameters are CasADi symbols: the model and outputs of :class:`Vehicle`
    evaluated on symbols, so one integrator serves every car variant (robust tuning)."""

    def __init__(self, symbols):
        for k, name in enumerate(PARAMETER_NAMES):
            setattr(self, name, symbols[k])
        self.name = "symbolic"


for _name in ("g4", "g4r", "b1", "b2", "b3", "b4", "b5"):
    setattr(SymbolicCar, _name, getattr(Vehicle, _name))
SymbolicCar.dynamics = Vehicle.dynamics
SymbolicCar.outputs = Vehicle.outputs


def car_vector(vehicle):
    """[Mb, Mus, Ka, Kt, Ca] of a Vehicle, numpy."""
    return np.array([getattr(vehicle, n) for n in PARAMETER_NAMES], dtype=float)
