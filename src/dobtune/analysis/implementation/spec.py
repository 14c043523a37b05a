"""What an implementation is: the actuator, the sensors, the sample rate and delay, the car's
factors (:class:`Implementation` and its parts), read from the file form, and the presets.

The model each field stands for is described in :mod:`dobtune.analysis.implementation`.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

from dobtune.errors import InputError
from dobtune.model.parameters import PRACTICAL_LEAK_RAD_S
from dobtune.model.vehicle import FILE_KEYS

SENSOR_SETS = ("full", "practical")
OBSERVER_FORCES = ("commanded", "measured")
#: what the leak of the reconstructed y1 pulls it toward (practical set): ``road``, the
#: road-relative y1 the accelerometers imply through the tire load, or ``zero``
ANCHORS = ("road", "zero")
#: measured signals of each sensor set (a 'force' sensor is added when the observer is fed it)
SENSOR_SIGNALS = {"full": ("body", "wheel", "body_vel", "wheel_vel"),
                  "practical": ("body_acc", "wheel_acc", "deflection")}
#: performance signals, evaluated on the loop's states (SI units)

def _number(key, v, *, positive=True, allow_none=True, integer=False, minimum=None):
    if v is None and allow_none:
        return None
    bad = isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v)
    if not bad and integer and float(v) != int(v):
        bad = True
    if not bad and positive and v <= 0:
        bad = True
    if not bad and minimum is not None and v < minimum:
        bad = True
    if bad:
        what = ("a whole number" if integer else "a number") + (
            " >= %g" % minimum if minimum is not None else " > 0" if positive else "")
        raise InputError(key=f"implementation.{key}", expected=what + (" or null" if allow_none else ""),
                         found=repr(v))
    return int(v) if integer else float(v)


@dataclass(frozen=True)
class Actuator:
    """Actuator between the force command and the car.

    Attributes
    ----------
    bandwidth_hz : float or None
        First-order lag corner, Hz (None: the force is the command).
    rate_limit : float or None
        Largest change of the command, N/s (None: none; needs a sampled controller).
    saturation : float or None
        Largest |command|, N (None: none; needs a sampled controller).
    observer_force : {'commanded', 'measured'}
        The force the observer is fed: the command, or the actuator's measured force.
    """

    bandwidth_hz: float | None = None
    rate_limit: float | None = None
    saturation: float | None = None
    observer_force: str = "commanded"

    def __post_init__(self):
        for k in ("bandwidth_hz", "rate_limit", "saturation"):
            object.__setattr__(self, k, _number(f"actuator.{k}", getattr(self, k)))
        if self.observer_force not in OBSERVER_FORCES:
            raise InputError(key="implementation.actuator.observer_force",
                             expected=" | ".join(OBSERVER_FORCES), found=repr(self.observer_force))


@dataclass(frozen=True)
class Sensors:
    """What is measured, how the law's inputs are reconstructed, and the noise.

    Attributes
    ----------
    set : {'full', 'practical'}
        ``full``: y1..y4 (the paper); ``practical``: ``body_acc``, ``wheel_acc`` (m/s^2) and
        ``deflection`` y3 (m). A ``force`` sensor (N) exists when the observer is fed it.
    noise : tuple of (signal, rms, band_hz)
        Additive noise per measured signal: RMS in the signal's unit, band limit in Hz (None:
        white at the sample rate).
    seed : int
        Seed of the noise.
    quantization : tuple of (signal, step)
        Measured value rounded to a multiple of step (signal's unit).
    leak_rad_s : float
        Corner of the leaky double integration giving y1, y2 (practical set), rad/s.
    filter_hz : float
        Bandwidth of the kinematic observer giving y3, y4 (practical set), Hz.
    """

    set: str = "full"
    noise: tuple = ()
    seed: int = 0
    quantization: tuple = ()
    leak_rad_s: float = PRACTICAL_LEAK_RAD_S
    filter_hz: float = 20.0
    anchor: str = "road"

    def __post_init__(self):
        if self.anchor not in ANCHORS:
            raise InputError(key="implementation.sensors.anchor", expected=" | ".join(ANCHORS),
                             found=repr(self.anchor))
        if self.set not in SENSOR_SETS:
            raise InputError(key="implementation.sensors.set", expected=" | ".join(SENSOR_SETS),
                             found=repr(self.set))
        object.__setattr__(self, "noise", tuple(
            (str(s), _number(f"sensors.noise.{s}.rms", r, allow_none=False),
             _number(f"sensors.noise.{s}.band_hz", b)) for s, r, b in self.noise))
        object.__setattr__(self, "quantization", tuple(
            (str(s), _number(f"sensors.quantization.{s}", q, allow_none=False)) for s, q in self.quantization))
        _number("sensors.seed", self.seed, positive=False, allow_none=False, integer=True, minimum=0)
        _number("sensors.leak_rad_s", self.leak_rad_s, allow_none=False)
        _number("sensors.filter_hz", self.filter_hz, allow_none=False)


@dataclass(frozen=True)
class Implementation:
    """One realistic implementation of a design (the defaults are the ideal loop).

    Attributes
    ----------
    name : str
    rate_hz : float or None
        Controller sample rate, Hz (None: continuous-time controller).
    delay_samples : int
        Computation delay, samples (needs ``rate_hz``).
    actuator : Actuator
    sensors : Sensors
    plant : tuple of (key, factor)
        Factors on the car the law runs on; keys as in vehicle files (``body_mass`` ...).
    """

    name: str = "ideal"
    rate_hz: float | None = None
    delay_samples: int = 0
    actuator: Actuator = field(default_factory=Actuator)
    sensors: Sensors = field(default_factory=Sensors)
    plant: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "rate_hz", _number("rate_hz", self.rate_hz))
        object.__setattr__(self, "delay_samples", _number("delay_samples", self.delay_samples, positive=False,
                                                          allow_none=False, integer=True, minimum=0))
        object.__setattr__(self, "plant", tuple((k, _number(f"plant.{k}", f, allow_none=False))
                                                for k, f in self.plant))
        for k, _ in self.plant:
            if k not in FILE_KEYS:
                raise InputError(key=f"implementation.plant.{k}", expected="one of " + ", ".join(FILE_KEYS),
                                 found=repr(k))
        if self.rate_hz is None:
            needs = [("delay_samples", self.delay_samples), ("actuator.rate_limit", self.actuator.rate_limit),
                     ("actuator.saturation", self.actuator.saturation), ("sensors.noise", self.sensors.noise),
                     ("sensors.quantization", self.sensors.quantization)]
            for k, v in needs:
                if v:
                    raise InputError(key=f"implementation.{k}", expected="a sampled controller (rate_hz)",
                                     found=f"{k} without rate_hz")
        signals = self.measured_signals()
        for what, items in (("noise", self.sensors.noise), ("quantization", self.sensors.quantization)):
            for s, *_ in items:
                if s not in signals:
                    raise InputError(key=f"implementation.sensors.{what}.{s}",
                                     expected="one of " + ", ".join(signals), found=repr(s))

    def measured_signals(self):
        """Names of the measured signals, in the order of the measurement vector."""
        extra = ("force",) if self.actuator.observer_force == "measured" else ()
        return SENSOR_SIGNALS[self.sensors.set] + extra

    @property
    def linear(self):
        """No saturation, rate limit or quantisation: the loop is linear."""
        return not (self.actuator.saturation or self.actuator.rate_limit or self.sensors.quantization)

    def car(self, vehicle):
        """The car the law runs on."""
        return vehicle.scaled(**{FILE_KEYS[k]: f for k, f in self.plant})

    @classmethod
    def from_mapping(cls, data, source=None, name="implementation"):
        """Build from the file form (the docstring of this module names every key)."""
        def mapping(d, key, allowed):
            if d is None:
                return {}
            if not isinstance(d, dict):
                raise InputError(source=source, key=key, expected="a mapping", found=type(d).__name__)
            unknown = sorted(set(d) - set(allowed))
            if unknown:
                raise InputError(f"unknown key '{unknown[0]}'", source=source, key=f"{key}.{unknown[0]}",
                                 expected="one of " + ", ".join(allowed))
            return d
        try:
            d = mapping(data, "implementation", ("name", "rate_hz", "delay_samples", "actuator", "sensors",
                                                 "plant"))
            a = mapping(d.get("actuator"), "implementation.actuator",
                        ("bandwidth_hz", "rate_limit", "saturation", "observer_force"))
            s = mapping(d.get("sensors"), "implementation.sensors",
                        ("set", "noise", "seed", "quantization", "leak_rad_s", "filter_hz", "anchor"))
            noise = []
            for sig, spec in mapping(s.get("noise"), "implementation.sensors.noise", list(s.get("noise") or ())).items():
                spec = mapping(spec, f"implementation.sensors.noise.{sig}", ("rms", "band_hz"))
                if "rms" not in spec:
                    raise InputError("missing key 'rms'", source=source, key=f"implementation.sensors.noise.{sig}")
                noise.append((sig, spec["rms"], spec.get("band_hz")))
            quant = list(mapping(s.get("quantization"), "implementation.sensors.quantization",
                                 list(s.get("quantization") or ())).items())
            plant = list(mapping(d.get("plant"), "implementation.plant", list(FILE_KEYS)).items())
            sens = Sensors(**{k: v for k, v in s.items() if k not in ("noise", "quantization")},
                           noise=tuple(noise), quantization=tuple(quant))
            return cls(name=str(d.get("name", name)), rate_hz=d.get("rate_hz"),
                       delay_samples=d.get("delay_samples", 0), actuator=Actuator(**a), sensors=sens,
                       plant=tuple(plant))
        except InputError as err:
            if err.source is None and source is not None:
                raise InputError(err.detail, source=source, key=err.key, expected=err.expected,
                                 found=err.found) from None
            raise

    def as_dict(self):
        a, s = self.actuator, self.sensors
        return {"name": self.name, "rate_hz": self.rate_hz, "delay_samples": self.delay_samples,
                "actuator": {"bandwidth_hz": a.bandwidth_hz, "rate_limit": a.rate_limit,
                             "saturation": a.saturation, "observer_force": a.observer_force},
                "sensors": {"set": s.set, "noise": {k: {"rms": r, "band_hz": b} for k, r, b in s.noise},
                            "seed": s.seed, "quantization": dict(s.quantization),
                            "leak_rad_s": s.leak_rad_s, "filter_hz": s.filter_hz, "anchor": s.anchor},
                "plant": dict(self.plant)}


#: noise of the practical sensors in the `typical` preset (RMS, white at the sample rate):
#: a body accelerometer at 0.05 m/s^2 (about 5% of the passive car's peak on the bump), a
#: wheel accelerometer at 0.5 m/s^2 and a deflection sensor at 0.1 mm.
TYPICAL_NOISE = (("body_acc", 0.05, None), ("wheel_acc", 0.5, None), ("deflection", 1e-4, None))

PRESETS = {
    "ideal": Implementation(),
    "typical": Implementation(name="typical", rate_hz=1000.0, delay_samples=1,
                              actuator=Actuator(bandwidth_hz=30.0, saturation=2500.0),
                              sensors=Sensors(set="practical", noise=TYPICAL_NOISE)),
}


def preset(name):
    """A named implementation (:data:`PRESETS`)."""
    if name not in PRESETS:
        raise InputError(key="implementation", expected="a file or one of " + ", ".join(PRESETS),
                         found=repr(name))
    return PRESETS[name]
