"""One design through one implementation (:func:`assess`, a :class:`Rung`) and through the
ladder of `dobtune assess` (:func:`ladder`, :func:`assess_ladder`)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dobtune.analysis.implementation.loop import ImplementedLoop
from dobtune.analysis.implementation.spec import (OBSERVER_FORCES, PRESETS, SENSOR_SIGNALS, Actuator,
                                                  Implementation, Sensors)

@dataclass
class Rung:
    """One design through one implementation.

    Attributes
    ----------
    name : str
    stable : bool
        The linear parts of the implemented loop are stable (saturation and noise aside).
    spectral_radius : float or None
        Of the sampled loop's transition matrix (None: continuous controller).
    max_real_pole : float
        Largest real part of the loop's poles, 1/s (sampled: log(spectral radius)/T).
    margins : dict
        :meth:`ImplementedLoop.margins` (crossover rad/s, gain margin factor, phase margin deg,
        delay margin s).
    noise_force_rms : float or None
        Steady-state force RMS from the sensor noise alone, N (None: no noise, or unstable).
    metrics : dict or None
        On the bump (None when unstable).
    implementation : Implementation
    """

    name: str
    stable: bool
    spectral_radius: float | None
    max_real_pole: float
    margins: dict
    noise_force_rms: float | None
    metrics: dict | None
    implementation: Implementation

    def as_dict(self):
        f = lambda v: v if v is None or math.isfinite(v) else None  # noqa: E731
        mg = self.margins
        return {"name": self.name, "stable": bool(self.stable), "spectral_radius": f(self.spectral_radius),
                "max_real_pole": f(self.max_real_pole), "crossover": f(mg["crossover"]) if mg["crossover"] else None,
                "margins": {"gain": mg["gain_margin"], "phase_deg": mg["phase_margin"],
                            "delay_s": mg["delay_margin"]},
                "noise_force_rms": self.noise_force_rms, "metrics": self.metrics,
                "implementation": self.implementation.as_dict()}


def assess(design, gains, implementation, options=None, *, road=None, plant=None):
    """Stability, margins, noise-driven force RMS and (when stable) the bump metrics of a design
    run through ``implementation`` (on ``plant``, default the design car): a :class:`Rung`."""
    loop = ImplementedLoop(design, gains, implementation, road, plant=plant)
    stable = loop.stable()
    metrics = None
    if stable:
        metrics = loop.simulate(options).metrics()
    return Rung(implementation.name, stable, loop.spectral_radius(), loop.max_real_pole(), loop.margins(),
                loop.noise_force_rms(), metrics, implementation)


def noise_levels(vehicle, fraction=0.01, road=None):
    """``fraction`` of the passive car's peaks of the full sensor set's signals (body and wheel
    positions and velocities) on the bump: design-independent noise RMS levels,
    ((signal, rms, None), ...)."""
    from dobtune.model.design import Design, Gains
    loop = ImplementedLoop(Design(vehicle, "passive"), Gains(), Implementation(), road)
    run = loop.simulate()
    # passive: no force, and these signals do not depend on the road
    peaks = np.max(np.abs(run.states[:, :4] @ loop.plant_matrices.M[:, :4].T), axis=0)
    return tuple((name, float(fraction * p), None) for name, p in zip(SENSOR_SIGNALS["full"], peaks))


def ladder(vehicle, road=None):
    """The rungs of `dobtune assess`: ideal; 5 kHz, 1 kHz, 500 Hz with and without one sample of
    delay; continuous-time control with 100, 30, 10 Hz actuators (observer fed the commanded,
    then the measured force); 1% noise (5 kHz, full sensors, RMS 1% of the passive car's peaks);
    body mass and tire stiffness -20% and +20% (continuous-time control); `typical`."""
    rungs = [Implementation()]
    for rate in (5000.0, 1000.0, 500.0):
        for d in (0, 1):
            rungs.append(Implementation(name=f"{rate / 1000:g} kHz" + (", 1 sample delay" if d else ""),
                                        rate_hz=rate, delay_samples=d))
    for force in OBSERVER_FORCES:
        for bw in (100.0, 30.0, 10.0):
            rungs.append(Implementation(name=f"actuator {bw:g} Hz ({force} force)",
                                        actuator=Actuator(bandwidth_hz=bw, observer_force=force)))
    rungs.append(Implementation(name="noise 1%", rate_hz=5000.0,
                                sensors=Sensors(noise=noise_levels(vehicle, 0.01, road))))
    for key, label in (("body_mass", "body mass"), ("tire_stiffness", "tire stiffness")):
        for f in (0.8, 1.2):
            rungs.append(Implementation(name=f"{label} {100 * (f - 1):+.0f}%", plant=((key, f),)))
    rungs.append(PRESETS["typical"])
    return rungs


def assess_ladder(design, gains, options=None, *, road=None, rungs=None):
    """:func:`assess` on every rung of :func:`ladder` (or ``rungs``): a list of :class:`Rung`."""
    rungs = rungs if rungs is not None else ladder(design.vehicle, road)
    return [assess(design, gains, impl, options, road=road) for impl in rungs]
