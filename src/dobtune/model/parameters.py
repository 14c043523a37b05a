"""The parameters of every controller family (names, units, defaults and default search boxes),
declared without CasADi: the registry (:mod:`dobtune.model.design`) builds the families from
them, and a reader of stored results (the report's gain units) reads them alone."""
from __future__ import annotations

import math

from dobtune import GAIN_NAMES, PAPER_GAINS
from dobtune.model.family import Parameter

#: reference scales of the LQR cost: body acceleration by g, travel by 1 cm, tire load and force
#: by the static load (Mb+Mus)*g
LQR_TRAVEL_SCALE = 0.01
#: Bryson's rule for the default LQR weights: each output weighted by 1/(its largest acceptable
#: value)^2. Body acceleration 1 m/s^2 (ISO 2631-1, Annex C: 0.5 to 1 m/s^2 "fairly
#: uncomfortable"), suspension travel and force the tuning's default limits (0.08 m, 2500 N), tire
#: deflection force the static load (beyond it the wheel leaves the road); see bryson_weights
BRYSON_ACC = 1.0
BRYSON_TRAVEL = 0.08
BRYSON_FORCE = 2500.0

def bryson_weights(vehicle):
    """[q_acc, q_travel, q_tire] of Bryson's rule: the cost (acc/BRYSON_ACC)^2 +
    (travel/BRYSON_TRAVEL)^2 + (Kt*xw/F0)^2 + (u/BRYSON_FORCE)^2 in the units of
    :func:`lqr_problem` (whose force weight is (u/F0)^2: the whole cost times (BRYSON_FORCE/F0)^2,
    which leaves the Riccati gain unchanged).

    Measured on the paper's car and bump (T = 3 s): acc RMS 0.204 m/s^2 against the passive car's
    0.912, travel 5.6 cm, force peak 1.26 kN; the former unit weights gave 2.80 m/s^2 and 3.5 kN
    (acceleration weighted by 1/g^2 against travel by 1/(1 cm)^2: a travel regulator).
    """
    f0 = vehicle.static_load
    g = f0 / (vehicle.Mb + vehicle.Mus)
    k = (BRYSON_FORCE / f0) ** 2
    return [k * (g / BRYSON_ACC) ** 2, k * (LQR_TRAVEL_SCALE / BRYSON_TRAVEL) ** 2, k]


#: c1..c4, lambda1, lambda2, eps1, eps2: the recursion's parameters (paper defaults, default search box)
RECURSION_PARAMETERS = tuple(
    Parameter(n, None if n.startswith("eps") else "1/s", v,
              (1e-2, 1e3) if n.startswith("eps") else (1.0, 1e4) if n.startswith("lambda") else (0.5, 500.0),
              {"c": "recursion gain", "l": "observer bandwidth", "e": "Young's-inequality weight"}[n[0]],
              allow_inf=n.startswith("eps"))
    for n, v in zip(GAIN_NAMES, PAPER_GAINS))


def spring_floor(v):
    """The stiffness of a 1 Hz body frequency on the body mass Mb, N/m."""
    return v.Mb * (2 * math.pi) ** 2

STATEFB_PARAMETERS = (
    Parameter("k_body", "N/m", 0.0, (-1e5, 1e5), "gain on the body position xs", log=False),
    Parameter("k_body_rate", "N s/m", 0.0, (-2e4, 2e4), "gain on the body velocity xs'", log=False),
    Parameter("k_wheel", "N/m", 0.0, (-1e5, 1e5), "gain on the wheel position xw", log=False),
    Parameter("k_wheel_rate", "N s/m", 0.0, (-2e4, 2e4), "gain on the wheel velocity xw'", log=False),
)
C_SKY = Parameter("c_sky", "N s/m", 2000.0, (1.0, 1e5), "skyhook damping on the body velocity xs'")
C_GND = Parameter("c_gnd", "N s/m", 500.0, (1.0, 1e5), "groundhook damping on the wheel velocity xw'")
LQR_WEIGHTS = tuple(Parameter(n, None, lambda v, i=i: bryson_weights(v)[i], (1e-4, 1e4), doc)
                for i, (n, doc) in enumerate((
                    ("q_acc", "LQR weight on (body acceleration / g)^2 (default: Bryson's rule)"),
                    ("q_travel", "LQR weight on (suspension travel / 1 cm)^2 (default: Bryson's rule)"),
                    ("q_tire", "LQR weight on (tire deflection force Kt*xw / static load)^2 "
                               "(default: Bryson's rule)"))))
PASSIVE_PARAMETERS = (
    Parameter("spring_stiffness", "N/m", lambda v: v.Ka,
              lambda v: (spring_floor(v), max(4 * v.Ka, 2 * spring_floor(v))),
              "the tuned car's spring Ka' (>= the 1 Hz body-frequency stiffness Mb*(2*pi)^2)", log=False),
    Parameter("damping", "N s/m", lambda v: v.Ca, lambda v: (0.0, 10 * v.Ca),
              "the tuned car's damper Ca'", log=False),
)

#: every family's parameters, the recursion's first
#: the reference car of dobc-reference (dobtune.model.reference): spring, damper, skyhook, groundhook
REFERENCE_PARAMETERS = (
    Parameter("k_ref", "N/m", lambda v: v.Ka, lambda v: (0.05 * v.Ka, 5 * v.Ka),
              "reference car's suspension spring"),
    Parameter("c_ref", "N s/m", lambda v: v.Ca, lambda v: (0.05 * v.Ca, 10 * v.Ca),
              "reference car's suspension damper"),
    # the boxes and defaults of the skyhook-groundhook family's c_sky, c_gnd
    Parameter("c_sky_ref", "N s/m", 2000.0, (1.0, 1e5), "reference car's skyhook gain (u_R = -c_sky_ref*xs')"),
    Parameter("c_gnd_ref", "N s/m", 500.0, (1.0, 1e5), "reference car's groundhook gain (u_R = -c_gnd_ref*xw')"),
)

#: the leak of the practical sensors' reconstruction of y1 (rad/s; the implementation model's
#: ``sensors.leak_rad_s`` default, which reads it from here)
PRACTICAL_LEAK_RAD_S = 1.0
#: dobc-reference-leaky (dobtune.model.reference): the corner of the leaky double integration its
#: reference's y1 goes through, the same as the practical sensors' reconstruction of the car's y1
LEAK_REF = Parameter("leak_ref", "1/s", PRACTICAL_LEAK_RAD_S, (0.05, 20.0),
                     "corner of the leaky double integration of the reference's y1 (set it to the "
                     "implementation's sensors.leak_rad_s)")

ALL_PARAMETERS = (*RECURSION_PARAMETERS, *PASSIVE_PARAMETERS, C_SKY, C_GND, *STATEFB_PARAMETERS, *LQR_WEIGHTS,
                  *REFERENCE_PARAMETERS, LEAK_REF)


def parameter_unit(name):
    """The unit a controller family declares for parameter ``name`` (the first that has it), or None."""
    return next((p.unit for p in ALL_PARAMETERS if p.name == name), None)
