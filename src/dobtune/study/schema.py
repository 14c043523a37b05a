"""The study schema: one description (the DSL below) drives validation, defaults, the JSON
Schema and the docs; :func:`json_schema` converts it."""
from __future__ import annotations

import re

from dobtune import GAIN_NAMES
from dobtune.model import road as _road
from dobtune.model.design import CONTROLLERS, PARAMETER_NAMES
from dobtune.sim.simulate import SimOptions
from dobtune.study.nodes import (  # noqa: F401  (re-exported: the schema's names)
    ANALYSIS, FIGURE_FORMATS, FIGURE_TRACES, FIGURES, LATEX_FONTS, OUTPUTS, REPORT, REPORT_FIGURES,
    REPORT_TABLE_NAMES, REPORT_TABLES, TABLE_FORMATS, StudyError)
from dobtune.study.nodes import boolean as _bool, dict_of as _dict_of, field_node as _field
from dobtune.study.nodes import listing as _list, mapping as _map, num as _num, numlist as _numlist
from dobtune.study.nodes import road_fields as _road_fields, string as _str
from dobtune.sim.trajectory import LOOSEST_TOLERANCE
from dobtune.tune import Limits, SolverSettings, TuningProblem

NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
METRICS = ("acc_rms", "acc_peak", "body_travel_peak", "susp_travel_peak", "wheel_travel_peak",
           "force_peak", "force_rms", "tire_load_rms")
OBJECTIVE_TERMS = ("acc_rms", "susp_travel_rms", "tire_load_rms", "force_rms", "acc_wk_rms")


# ---------------------------------------------------------------------------------------------
# The schema: one description drives validation, defaults, the JSON Schema and the docs.
# ---------------------------------------------------------------------------------------------

VEHICLE = _map("Quarter-car parameters, SI units", {
    "name": _str("label for tables", default="vehicle"),
    "body_mass": _num("Mb, kg", required=True),
    "wheel_mass": _num("Mus, kg", required=True),
    "spring_stiffness": _num("Ka, N/m", required=True),
    "tire_stiffness": _num("Kt, N/m", required=True),
    "damping": _num("Ca, N s/m", required=True),
})

# the road dataclass of each road type (dobtune.model.road.ROADS once it is declared there)
ROAD_CLASSES = getattr(_road, "ROADS", None) or {"bump": _road.Bump, "iso8608": _road.ISO8608,
                                                 "step": _road.SmoothStep, "sine_sweep": _road.SineSweep}
_ANY = {"positive": False}          # any finite number
_TIME = {"positive": False, "minimum": 0.0}
# per field of a road dataclass: (description unless the field declares one, kind, checks)
_ROAD_NODES = {
    "bump": {"height": ("bump peak height, m", "number", _ANY), "start": ("time the bump starts, s", "number", _TIME),
             "duration": ("bump duration, s",)},
    "iso8608": {"road_class": ("ISO 8608 class", "string", {"enum": tuple("ABCDEFGH")}),
                "speed": ("vehicle speed, m/s",),
                "seed": ("seed of the phases", "integer", {"positive": False, "minimum": 0}),
                "components": ("number of sinusoids", "integer"),
                "n_min": ("lowest spatial frequency, cycles/m",), "n_max": ("highest spatial frequency, cycles/m",),
                "fade": ("fade-in time, s",)},
    "step": {"height": ("step height, m", "number", _ANY), "start": ("time the step starts, s", "number", _TIME),
             "rise": ("rise time (C2 quintic), s",)},
    "sine_sweep": {"amplitude": ("amplitude, m", "number", _ANY), "f_start": ("start frequency, Hz",),
                   "f_end": ("end frequency, Hz",), "start": ("start time, s", "number", _TIME),
                   "duration": ("sweep duration, s",), "ramp": ("fraction of the duration ramped in and out",)},
}
ROAD_TYPES = {t: _road_fields(ROAD_CLASSES[t], nodes) for t, nodes in _ROAD_NODES.items()}
ROAD_TYPES["csv"] = {
        "file": _str("CSV file (header time_s,height_m or distance_m,height_m), relative to the study",
                     required=True),
        "speed": _num("speed, m/s (needed for a distance column)", default=None),
}
ROAD = {"kind": "road", "desc": "Road profile: type and its parameters", "default": None}

SCENARIO = _map("A road, a horizon and an output grid (and optionally a car variant)", {
    "name": _str("scenario name", required=True, pattern=NAME_RE),
    "road": ROAD,
    "vehicle": _dict_of("overrides of the study's vehicle for this scenario (e.g. body_mass: 232)",
                        _num("value"), ("body_mass", "wheel_mass", "spring_stiffness",
                                        "tire_stiffness", "damping")),
    "t_end": _field(SimOptions, "t_end", "horizon T, s"),
    "dt": _field(SimOptions, "dt", "output grid step, s"),
    "stationary": _bool("a tuning judges this scenario by its exact stationary metrics on the road's PSD "
                        "(iso8608 roads), beside time-domain scenarios (docs/study-format.md, mixed "
                        "scenarios)", False) | {"omit": True},
    "objective": _dict_of("this scenario's own objective weights (default: the study's objective)",
                          _num("weight", positive=False, minimum=0.0), OBJECTIVE_TERMS) | {"omit": True},
})

GAINS = _map("Fixed gains (c in 1/s, lambda in 1/s, epsilon dimensionless or inf; a baseline "
             "family's gains by name)", {
    "c": _numlist("c1..c4", 4),
    "lambda": _numlist("lambda1, lambda2", 2),
    "epsilon": _numlist("eps1, eps2 (inf allowed)", 2, allow_inf=True),
    **{p.name: _num(f"{p.doc} ({', '.join(f.name for f in CONTROLLERS.values() if p.name in f.names)})"
                    + (f", {p.unit}" if p.unit else ""), default=None, positive=p.log) | {"omit": True}
       for p in {q.name: q for f in CONTROLLERS.values() if not f.recursion for q in f.parameters}.values()},
})

_BOUND = _numlist("[low, high]", 2)
TUNE = _map("Tune this controller's gains", {
    "aggregate": _str("tune over several scenarios at once: mean or worst case (max) of the "
                      "per-scenario objective", default=None, enum=("mean", "max")),
    "scenarios": _list("names of the scenarios tuned over (default: all); needs aggregate",
                       _str("scenario name"), default=None),
    "warm_start": _str("tune on this one scenario first and start the full tuning from that "
                       "design too (so the result is never worse there)", default=None),
    "bounds": _dict_of("bounds per gain, [low, high]", _BOUND, PARAMETER_NAMES),
    "fixed": _dict_of("gains held at a value (the family checks the sign)",
                      _num("value", allow_inf=True, positive=False), PARAMETER_NAMES),
    "initial": _dict_of("extra start point (gain values)", _num("value", positive=False), PARAMETER_NAMES),
})

CONTROLLER = _map("A controller to simulate or tune", {
    "name": _str("label", required=True, pattern=NAME_RE),
    "type": _str("controller", required=True, enum=tuple(CONTROLLERS)),
    "coordinates": _str("design coordinates", default=None, enum=("physical", "scaled")),
    "observer": _str("observer form", default="nominal", enum=("nominal", "printed")),
    "omega": _num("time scale of scaled coordinates, rad/s", default=None),
    "levelling": _num("levelling time constant of the law, s (dobc; default off): regulate y1 to its "
                      "static value on a low-passed road estimate (docs/design.md section 7)", default=None),
    "gains": GAINS,
    "tune": TUNE,
    "design": _str("a design file (YAML or JSON; tune --save-design, run's designs/), relative to the study: "
                   "its gains, coordinates, levelling and design car replace gains:, coordinates:, omega: "
                   "and levelling: (docs/export.md)", default=None) | {"omit": True},
})

LIMITS = _map("Limits and admissibility", {
    "travel": _field(Limits, "travel", "|suspension travel| limit, m"),
    "force": _field(Limits, "force", "|u| limit, N"),
    "tire_load": _field(Limits, "tire_load", "|dynamic tire load| <= static load", "bool"),
    "tire_load_rms": _field(Limits, "tire_load_rms", "dynamic tire-load RMS limit, N"),
    "travel_rms": _field(Limits, "travel_rms", "suspension-travel RMS limit, m"),
    "tire_contact": _field(Limits, "tire_contact", "tire never lifts off: Kt*(xw - r) <= (Mb+Mus)*g", "bool"),
    "decay_rate": _field(Limits, "decay_rate", "closed-loop decay rate, 1/s"),
    "rest_at_end": _field(Limits, "rest_at_end", "end-state tolerance (fraction of the passive peak)"),
    "stationary": _field(TuningProblem, "stationary", "stationary objective on iso8608 roads", "bool"),
    "theorem": _field(TuningProblem, "theorem", "impose lambda_j > n_j*eps_j", "bool"),
    "gain_cap": _field(TuningProblem, "gain_cap", "largest |feedback gain| allowed"),
})

SOLVER = _map("Solver settings", {
    "starts": _field(SolverSettings, "starts", "space-filling starts (plus the paper's gains)", "integer",
                     positive=False, minimum=0),
    "seed": _field(SolverSettings, "seed", "seed of the start design", "integer", positive=False, minimum=0),
    "max_iter": _field(SolverSettings, "max_iter", "IPOPT iterations per start", "integer"),
    "tol": _field(SolverSettings, "tol", "IPOPT tolerance"),
    "constraints": _field(SolverSettings, "constraints", "peak constraints", "string",
                          enum=("aggregate", "pointwise")),
    "reltol": _field(SimOptions, "reltol", "CVODES relative tolerance", maximum=LOOSEST_TOLERANCE),
    "abstol": _field(SimOptions, "abstol", "CVODES absolute tolerance", maximum=LOOSEST_TOLERANCE),
    "ipopt": {"kind": "free", "desc": "extra IPOPT options (name: value)", "default": {}},
    "max_seconds": _field(SolverSettings, "max_seconds", "time budget of each tuned point, s (none by default)"),
})

SWEEP = _map("Sweeps over dotted keys (e.g. limits.travel, vehicle.body_mass)", {
    "grid": _dict_of("cartesian product over these keys", {"kind": "values"}, None),
    "zip": _dict_of("paired lists (equal lengths)", {"kind": "values"}, None),
    "cases": _list("explicit overrides, one mapping of dotted keys per case", {"kind": "overrides"}),
})

IMPLEMENTATION = {"kind": "implementation", "default": None,
                  "desc": "run every design through this implementation too (sampling, delay, actuator, "
                          "sensors, noise, actual car; docs/study-format.md): a preset name (typical, ideal) "
                          "or the block's keys inline; fixed designs are assessed on it, tuned points tune "
                          "through it"}

STUDY = _map("A dobtune study", {
    "name": _str("study name (folder under the results root)", required=True, pattern=NAME_RE),
    "description": _str("free text", default=""),
    "vehicle": {"kind": "vehicle", "desc": "a file under configs/ (path) or an inline mapping",
                "default": "configs/vehicles/paper.yaml"},
    "scenarios": _list("scenarios", SCENARIO, default=[{"name": "bump"}], min_items=1),
    "controllers": _list("controllers", CONTROLLER, required=True, min_items=1),
    "objective": _dict_of("weights of the objective terms", _num("weight", positive=False, minimum=0.0),
                          OBJECTIVE_TERMS),
    "limits": LIMITS,
    "solver": SOLVER,
    "sweep": SWEEP,
    "outputs": OUTPUTS,
    "report": REPORT,
    "analysis": ANALYSIS,
    "comfort_weighting": _bool("append the ISO 2631-1 Wk filter and report acc_wk_rms "
                               "(on when the objective uses acc_wk_rms)", False),
    "implementation": IMPLEMENTATION,
})


def json_schema():
    """The study format as JSON Schema (draft 2020-12), for editor completion."""
    schema = _json_node(STUDY)
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "dobtune study"
    return schema


def _inf_number():
    """A number or inf (a new mapping each time: the schema returned is the caller's to change)."""
    return {"anyOf": [{"type": "number"}, {"type": "string", "enum": ["inf", ".inf"]}]}


def _json_number(spec, out):
    out["type"] = spec["kind"]
    if spec.get("allow_inf"):
        out = {"description": out["description"], **_inf_number()}
    elif spec.get("positive"):
        out["exclusiveMinimum"] = 0
    if spec.get("minimum") is not None:
        out["minimum"] = spec["minimum"]
    if spec.get("maximum") is not None:
        out["maximum"] = spec["maximum"]
    return out


def _json_string(spec, out):
    out["type"] = "string"
    if spec.get("enum"):
        out["enum"] = list(spec["enum"])
    if spec.get("pattern") is not None:
        out["pattern"] = spec["pattern"].pattern
    return out


def _json_mapping(spec, out):
    def prop(name, f):
        sub = _json_node(f)
        plain_mapping = f["kind"] == "mapping" and name not in ("gains", "tune")
        if f.get("default") is None and not f.get("required") and not plain_mapping:
            return {"anyOf": [sub, {"type": "null"}], "description": sub.get("description", "")}
        return sub

    out.update({"type": "object", "additionalProperties": False,
                "properties": {k: prop(k, f) for k, f in spec["fields"].items()},
                "required": [k for k, f in spec["fields"].items() if f.get("required")]})
    return out


def _json_dict_of(spec, out):
    out["type"] = "object"
    if spec["keys"]:
        out["properties"] = {k: _json_node(spec["value"]) for k in spec["keys"]}
        out["additionalProperties"] = False
    else:
        out["additionalProperties"] = _json_node(spec["value"])
    return out


def _json_road(spec, out):
    """One object schema per road type, ``type`` required but for the bump (the default)."""
    out["oneOf"] = []
    for t, fields in ROAD_TYPES.items():
        f2 = dict(fields, type={"kind": "string", "desc": "road type", "enum": (t,)})
        sub = _json_node({"kind": "mapping", "desc": f"{t} road", "fields": f2})
        if t == "bump":
            sub["required"] = []
        else:
            sub["required"] = ["type"] + sub["required"]
        out["oneOf"].append(sub)
    return out


#: the JSON Schema of a node of each kind: fn(spec, {"description": ...}) -> the schema
_JSON_KINDS = {
    "number": _json_number,
    "integer": _json_number,
    "string": _json_string,
    "bool": lambda spec, out: dict(out, type="boolean"),
    "numlist": lambda spec, out: dict(out, type="array", items=_inf_number() if spec.get("allow_inf") else
                                      {"type": "number"}, minItems=spec["n"], maxItems=spec["n"]),
    "enumlist": lambda spec, out: dict(out, type="array", items={"type": "string", "enum": list(spec["enum"])}),
    "mapping": _json_mapping,
    "list": lambda spec, out: dict(out, type="array", items=_json_node(spec["item"]),
                                   minItems=spec.get("min_items", 0)),
    "dict_of": _json_dict_of,
    "values": lambda spec, out: dict(out, type="array", minItems=1),
    "overrides": lambda spec, out: dict(out, type="object", minProperties=1),
    "vehicle": lambda spec, out: dict(out, anyOf=[{"type": "string"}, _json_node(VEHICLE)]),
    "road": _json_road,
    "free": lambda spec, out: dict(out, type="object"),
    "implementation": lambda spec, out: dict(out, anyOf=[{"type": "string"}, {"type": "object"}]),
    "window": lambda spec, out: dict(out, anyOf=[{"type": "string", "enum": ["auto"]},
                                                 {"type": "array", "items": {"type": "number", "minimum": 0},
                                                  "minItems": 2, "maxItems": 2}]),
}


def _json_node(spec):
    """The JSON Schema of one schema node (its description, its kind's keys, its default)."""
    kind = spec["kind"]
    out = {"description": spec.get("desc", "")}
    if kind in _JSON_KINDS:
        out = _JSON_KINDS[kind](spec, out)
    if "default" in spec and spec["default"] is not None and kind not in ("mapping",):
        out["default"] = spec["default"]
    return out
