"""Study files: YAML parsed once, up front, into validated objects, and swept into points.

Every error in a file is collected and reported at once, each with the key path, the line where
the loader can tell it, what was expected and what was found. Unknown keys are errors (with a
did-you-mean). Only ``yaml.safe_load`` semantics are used; anchors and aliases are refused
(they make alias bombs possible and are never needed in a study).
"""
from __future__ import annotations

import copy
import difflib
import hashlib
import itertools
import json
import math
import numbers
import os
import re

import yaml

from dobtune import GAIN_NAMES
from dobtune._files import CHECKOUT_DIR, DATA_DIR
from dobtune.errors import InputError
from dobtune.model.design import CONTROLLERS

NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
TABLE_FORMATS = ("csv", "markdown", "latex", "json")
FIGURES = ("responses", "force", "disturbance", "sweep", "pareto")
METRICS = ("acc_rms", "acc_peak", "body_travel_peak", "susp_travel_peak", "wheel_travel_peak",
           "force_peak", "force_rms", "tire_load_rms")
OBJECTIVE_TERMS = ("acc_rms", "susp_travel_rms", "tire_load_rms", "force_rms", "acc_wk_rms")


class StudyError(InputError):
    """One or more problems in a study file; ``problems`` lists them, one line each."""

    def __init__(self, problems):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))

    def _format(self):
        return "\n".join(getattr(self, "problems", []) or [self.detail or "invalid study"])


# ---------------------------------------------------------------------------------------------
# The schema: one description drives validation, defaults, the JSON Schema and the docs.
# ---------------------------------------------------------------------------------------------

def _num(desc, default=None, positive=True, minimum=None, allow_inf=False, integer=False, required=False):
    return {"kind": "integer" if integer else "number", "desc": desc, "default": default,
            "positive": positive, "minimum": minimum, "allow_inf": allow_inf, "required": required}


def _str(desc, default=None, enum=None, required=False, pattern=None):
    return {"kind": "string", "desc": desc, "default": default, "enum": enum, "required": required,
            "pattern": pattern}


def _bool(desc, default):
    return {"kind": "bool", "desc": desc, "default": default}


def _map(desc, fields, required=False, default=None):
    return {"kind": "mapping", "desc": desc, "fields": fields, "required": required, "default": default}


def _list(desc, item, required=False, default=None, min_items=0):
    return {"kind": "list", "desc": desc, "item": item, "required": required, "default": default,
            "min_items": min_items}


def _numlist(desc, n, allow_inf=False):
    return {"kind": "numlist", "desc": desc, "n": n, "allow_inf": allow_inf}


def _dict_of(desc, value, keys):
    return {"kind": "dict_of", "desc": desc, "value": value, "keys": keys}


VEHICLE = _map("Quarter-car parameters, SI units", {
    "name": _str("label for tables", default="vehicle"),
    "body_mass": _num("Mb, kg", required=True),
    "wheel_mass": _num("Mus, kg", required=True),
    "spring_stiffness": _num("Ka, N/m", required=True),
    "tire_stiffness": _num("Kt, N/m", required=True),
    "damping": _num("Ca, N s/m", required=True),
})

ROAD_TYPES = {
    "bump": {
        "height": _num("bump peak height, m", default=0.05, positive=False),
        "start": _num("time the bump starts, s", default=0.5, positive=False, minimum=0.0),
        "duration": _num("bump duration, s", default=0.25),
    },
    "iso8608": {
        "road_class": _str("ISO 8608 class", default="C", enum=tuple("ABCDEFGH")),
        "speed": _num("vehicle speed, m/s", default=20.0),
        "seed": _num("seed of the phases", default=0, integer=True, positive=False, minimum=0),
        "components": _num("number of sinusoids", default=200, integer=True),
        "n_min": _num("lowest spatial frequency, cycles/m", default=0.011),
        "n_max": _num("highest spatial frequency, cycles/m", default=2.83),
        "fade": _num("fade-in time, s", default=0.5),
    },
    "step": {
        "height": _num("step height, m", default=0.05, positive=False),
        "start": _num("time the step starts, s", default=0.5, positive=False, minimum=0.0),
        "rise": _num("rise time (C2 quintic), s", default=0.05),
    },
    "sine_sweep": {
        "amplitude": _num("amplitude, m", default=0.01, positive=False),
        "f_start": _num("start frequency, Hz", default=0.5),
        "f_end": _num("end frequency, Hz", default=20.0),
        "start": _num("start time, s", default=0.0, positive=False, minimum=0.0),
        "duration": _num("sweep duration, s", default=10.0),
        "ramp": _num("fraction of the duration ramped in and out", default=0.1),
    },
    "csv": {
        "file": _str("CSV file (header time_s,height_m or distance_m,height_m), relative to the study",
                     required=True),
        "speed": _num("speed, m/s (needed for a distance column)", default=None),
    },
}
ROAD = {"kind": "road", "desc": "Road profile: type and its parameters", "default": None}

SCENARIO = _map("A road, a horizon and an output grid (and optionally a car variant)", {
    "name": _str("scenario name", required=True, pattern=NAME_RE),
    "road": ROAD,
    "vehicle": _dict_of("overrides of the study's vehicle for this scenario (e.g. body_mass: 232)",
                        _num("value"), ("body_mass", "wheel_mass", "spring_stiffness",
                                        "tire_stiffness", "damping")),
    "t_end": _num("horizon T, s", default=3.0),
    "dt": _num("output grid step, s", default=1e-3),
})

GAINS = _map("Fixed gains (c in 1/s, lambda in 1/s, epsilon dimensionless or inf)", {
    "c": _numlist("c1..c4", 4),
    "lambda": _numlist("lambda1, lambda2", 2),
    "epsilon": _numlist("eps1, eps2 (inf allowed)", 2, allow_inf=True),
})

_BOUND = _numlist("[low, high]", 2)
TUNE = _map("Tune this controller's gains", {
    "aggregate": _str("tune over several scenarios at once: mean or worst case (max) of the "
                      "per-scenario objective", default=None, enum=("mean", "max")),
    "scenarios": _list("names of the scenarios tuned over (default: all); needs aggregate",
                       _str("scenario name"), default=None),
    "warm_start": _str("tune on this one scenario first and start the full tuning from that "
                       "design too (so the result is never worse there)", default=None),
    "bounds": _dict_of("bounds per gain, [low, high]", _BOUND, GAIN_NAMES),
    "fixed": _dict_of("gains held at a value", _num("value", allow_inf=True), GAIN_NAMES),
    "initial": _dict_of("extra start point (gain values)", _num("value"), GAIN_NAMES),
})

CONTROLLER = _map("A controller to simulate or tune", {
    "name": _str("label", required=True, pattern=NAME_RE),
    "type": _str("controller", required=True, enum=tuple(CONTROLLERS)),
    "coordinates": _str("design coordinates", default=None, enum=("physical", "scaled")),
    "observer": _str("observer form", default="nominal", enum=("nominal", "printed")),
    "omega": _num("time scale of scaled coordinates, rad/s", default=None),
    "gains": GAINS,
    "tune": TUNE,
})

LIMITS = _map("Limits and admissibility", {
    "travel": _num("|suspension travel| limit, m", default=0.08),
    "force": _num("|u| limit, N", default=2500.0),
    "tire_load": _bool("|dynamic tire load| <= static load", False),
    "theorem": _bool("impose lambda_j > n_j*eps_j", True),
    "gain_cap": _num("largest |feedback gain| allowed", default=1e12),
})

SOLVER = _map("Solver settings", {
    "starts": _num("space-filling starts (plus the paper's gains)", default=8, integer=True,
                   positive=False, minimum=0),
    "seed": _num("seed of the start design", default=0, integer=True, positive=False, minimum=0),
    "max_iter": _num("IPOPT iterations per start", default=50, integer=True),
    "tol": _num("IPOPT tolerance", default=1e-6),
    "constraints": _str("peak constraints", default="aggregate", enum=("aggregate", "pointwise")),
    "reltol": _num("CVODES relative tolerance", default=1e-8),
    "abstol": _num("CVODES absolute tolerance", default=1e-10),
    "ipopt": {"kind": "free", "desc": "extra IPOPT options (name: value)", "default": {}},
    "max_seconds": _num("time budget of each tuned point, s (none by default)", default=None),
})

SWEEP = _map("Sweeps over dotted keys (e.g. limits.travel, vehicle.body_mass)", {
    "grid": _dict_of("cartesian product over these keys", {"kind": "values"}, None),
    "zip": _dict_of("paired lists (equal lengths)", {"kind": "values"}, None),
    "cases": _list("explicit overrides, one mapping of dotted keys per case", {"kind": "overrides"}),
})

OUTPUTS = _map("What the report writes", {
    "tables": {"kind": "enumlist", "desc": "table formats", "enum": TABLE_FORMATS,
               "default": list(TABLE_FORMATS)},
    "figures": {"kind": "enumlist", "desc": "figures", "enum": FIGURES, "default": list(FIGURES)},
})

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
    "comfort_weighting": _bool("append the ISO 2631-1 Wk filter and report acc_wk_rms "
                               "(on when the objective uses acc_wk_rms)", False),
})


# ---------------------------------------------------------------------------------------------
# Loading with line numbers
# ---------------------------------------------------------------------------------------------

class _Loader(yaml.SafeLoader):
    """The safe loader, reading 1e-8 and 1E+12 as numbers (YAML 1.2), not strings (YAML 1.1)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                |\.[0-9_]+(?:[eE][-+][0-9]+)?
                |[-+]?\.(?:inf|Inf|INF)
                |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def _line_map(text):
    """key path (tuple) -> 1-based line, from the composed node tree."""
    lines = {}
    root = yaml.compose(text, Loader=_Loader)

    def walk(node, path):
        lines.setdefault(path, node.start_mark.line + 1)
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                key = k.value if isinstance(k, yaml.ScalarNode) else str(k.value)
                lines[path + (key,)] = k.start_mark.line + 1
                walk(v, path + (key,))
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                walk(v, path + (i,))

    if root is not None:
        walk(root, ())
    return lines


def read_study_file(path):
    """Parse a study file: (data, line map). Raises StudyError with one message on failure."""
    p = os.fspath(path)
    if not os.path.exists(p):
        raise StudyError([f"{p}: no such file; expected a study YAML file"])
    if os.path.isdir(p):
        raise StudyError([f"{p}: is a directory; expected a study YAML file"])
    try:
        with open(p, "rb") as fh:
            raw = fh.read(4_000_001)
    except OSError as err:
        raise StudyError([f"{p}: cannot be read ({err.strerror})"]) from None
    if len(raw) > 4_000_000:
        raise StudyError([f"{p}: larger than 4 MB; expected a study YAML file"])
    if b"\x00" in raw:
        raise StudyError([f"{p}: binary data (NUL bytes); expected a study YAML file"])
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise StudyError([f"{p}: not UTF-8 text (byte {err.start}); expected a study YAML file"]) from None
    try:
        for tok in yaml.scan(text, Loader=yaml.SafeLoader):
            if isinstance(tok, (yaml.AliasToken, yaml.AnchorToken)):
                raise StudyError([f"{p}:{tok.start_mark.line + 1}: YAML anchors and aliases (& and *) "
                                  "are not allowed in study files; write the values out"])
        data = yaml.load(text, Loader=_Loader)  # a SafeLoader subclass: no Python tags
        lines = _line_map(text)
    except yaml.constructor.ConstructorError as err:
        mark = err.problem_mark
        raise StudyError([f"{p}:{mark.line + 1 if mark else '?'}: {err.problem} "
                          "(only plain YAML is allowed: no Python or custom tags)"]) from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        where = f":{mark.line + 1}" if mark is not None else ""
        raise StudyError([f"{p}{where}: not valid YAML ({problem})"]) from None
    if data is None:
        raise StudyError([f"{p}: the file is empty; expected a mapping with name, controllers, ..."])
    if not isinstance(data, dict):
        raise StudyError([f"{p}:1: top level: expected a mapping (name:, controllers:, ...); "
                          f"found a {type(data).__name__}"])
    return data, lines


# ---------------------------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------------------------

class _Checker:
    def __init__(self, source, lines, overridden=()):
        self.source, self.lines, self.problems = source, lines, []
        self.overridden = [tuple(k.split(".")) for k in overridden]  # keys set by --set

    def line(self, path):
        p = tuple(path)
        while p:
            if p in self.lines:
                return self.lines[p]
            p = p[:-1]
        return self.lines.get((), None)

    def add(self, path, expected, found, message=None):
        key = ".".join(str(k) for k in path) or "(top level)"
        ln = self.line(path)
        where = f"{self.source}:{ln}" if ln else f"{self.source}"
        names = tuple(str(k) for k in path)
        if any(names[:len(o)] == o for o in self.overridden):
            where = f"{self.source}: --set"  # the value came from the command line, not the file
        text = f"{where}: {key}: "
        text += message + "; " if message else ""
        text += f"expected {expected}"
        if found is not None:
            text += f"; found {found}"
        self.problems.append(text)

    # -- leaf checks -------------------------------------------------------------------------
    def number(self, v, spec, path):
        integer = spec["kind"] == "integer"
        ok_type = isinstance(v, numbers.Real) and not isinstance(v, bool)
        if isinstance(v, str) and spec.get("allow_inf") and v.strip().lower() in ("inf", ".inf", "infinity"):
            return math.inf
        if not ok_type or (integer and not float(v).is_integer()):
            self.add(path, "an integer" if integer else "a number", _show(v))
            return None
        v = int(v) if integer else float(v)
        if math.isnan(v) or (math.isinf(v) and not spec.get("allow_inf")):
            self.add(path, "a finite number", _show(v))
            return None
        if spec.get("positive") and v <= 0:
            self.add(path, "a positive number" + (" or inf" if spec.get("allow_inf") else ""), _show(v))
            return None
        if spec.get("minimum") is not None and v < spec["minimum"]:
            self.add(path, f"a number >= {spec['minimum']}", _show(v))
            return None
        return v

    def check(self, v, spec, path):
        kind = spec["kind"]
        if kind in ("number", "integer"):
            return self.number(v, spec, path)
        if kind == "string":
            if not isinstance(v, str):
                self.add(path, "a string", _show(v))
                return None
            if spec.get("enum") and v not in spec["enum"]:
                self.add(path, " | ".join(spec["enum"]), _show(v), _suggest(v, spec["enum"]))
                return None
            if spec.get("pattern") is not None and not spec["pattern"].match(v):
                self.add(path, "a name of letters, digits, '_', '.', '-' (no '/', no leading '.')", _show(v))
                return None
            return v
        if kind == "bool":
            if not isinstance(v, bool):
                self.add(path, "true or false", _show(v))
                return None
            return v
        if kind == "numlist":
            if not isinstance(v, list) or len(v) != spec["n"]:
                self.add(path, f"a list of {spec['n']} numbers", _show(v))
                return None
            item = {"kind": "number", "positive": True, "allow_inf": spec.get("allow_inf")}
            out = [self.number(x, item, path + [i]) for i, x in enumerate(v)]
            return None if any(x is None for x in out) else out
        if kind == "enumlist":
            if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
                self.add(path, "a list of " + " | ".join(spec["enum"]), _show(v))
                return None
            bad = [x for x in v if x not in spec["enum"]]
            for x in bad:
                self.add(path, " | ".join(spec["enum"]), _show(x), _suggest(x, spec["enum"]))
            return None if bad else list(v)
        if kind == "mapping":
            return self.mapping(v, spec, path)
        if kind == "list":
            if not isinstance(v, list):
                self.add(path, "a list", _show(v))
                return None
            if len(v) < spec.get("min_items", 0):
                self.add(path, f"at least {spec['min_items']} item(s)", "an empty list")
                return None
            return [self.check(x, spec["item"], path + [i]) for i, x in enumerate(v)]
        if kind == "dict_of":
            if not isinstance(v, dict):
                self.add(path, "a mapping", _show(v))
                return None
            out = {}
            for k, x in v.items():
                if spec["keys"] is not None and k not in spec["keys"]:
                    self.add(path + [k], "one of " + ", ".join(spec["keys"]), _show(k),
                             f"unknown key '{k}'" + _did_you_mean(k, spec["keys"]))
                    continue
                out[k] = self.check(x, spec["value"], path + [k])
            return out
        if kind == "values":
            if not isinstance(v, list) or not v:
                self.add(path, "a non-empty list of values", _show(v))
                return None
            return v
        if kind == "overrides":
            if not isinstance(v, dict) or not v:
                self.add(path, "a mapping of dotted keys to values", _show(v))
                return None
            return v
        if kind == "vehicle":
            if isinstance(v, str):
                return v
            return self.mapping(v, VEHICLE, path)
        if kind == "road":
            if not isinstance(v, dict):
                self.add(path, "a mapping with type: " + " | ".join(ROAD_TYPES), _show(v))
                return None
            t = v.get("type", "bump")
            if not isinstance(t, str) or t not in ROAD_TYPES:
                self.add(path + ["type"], " | ".join(ROAD_TYPES), _show(t), _suggest(str(t), ROAD_TYPES))
                return None
            fields = dict(ROAD_TYPES[t], type=_str("road type", default="bump"))
            return self.mapping(v, {"kind": "mapping", "fields": fields}, path)
        if kind == "free":
            if not isinstance(v, dict):
                self.add(path, "a mapping", _show(v))
                return None
            return v
        raise AssertionError(kind)

    def mapping(self, v, spec, path):
        if not isinstance(v, dict):
            self.add(path, "a mapping", _show(v))
            return None
        fields = spec["fields"]
        out = {}
        for k in v:
            if k not in fields:
                self.add(path + [k], "one of " + ", ".join(fields), None,
                         f"unknown key '{k}'" + _did_you_mean(str(k), fields))
        for name, f in fields.items():
            if name in v and v[name] is None and f["kind"] == "mapping" and name not in ("gains", "tune"):
                out[name] = self.mapping({}, f, path + [name])  # null: the defaults
            elif name in v and v[name] is None and f.get("default") is None and not f.get("required"):
                out[name] = None  # an explicit null means "not given"
            elif name in v:
                out[name] = self.check(v[name], f, path + [name])
            elif f.get("required"):
                self.add(path + [name], f"a value ({f['desc']})", None, f"missing key '{name}'")
            else:
                d = f.get("default")
                if f["kind"] == "road":
                    out[name] = self.check({"type": "bump"}, f, path + [name])
                elif f["kind"] == "mapping" and d is None:
                    out[name] = self.mapping({}, f, path + [name]) if name not in ("gains", "tune") else None
                elif f["kind"] == "dict_of" and d is None:
                    out[name] = {}
                elif f["kind"] == "list" and d is not None:
                    out[name] = self.check(copy.deepcopy(d), f, path + [name])  # defaults resolved too
                else:
                    out[name] = copy.deepcopy(d)
        return out


def _show(v):
    text = repr(v) if not isinstance(v, (dict, list)) else json.dumps(v, default=str)
    return text if len(text) <= 60 else text[:57] + "..."


def _did_you_mean(word, options):
    m = difflib.get_close_matches(str(word), [o for o in options if isinstance(o, str)], n=1, cutoff=0.6)
    return f" (did you mean '{m[0]}'?)" if m else ""


def _suggest(word, options):
    m = difflib.get_close_matches(str(word), [o for o in options if isinstance(o, str)], n=1, cutoff=0.6)
    return f"did you mean '{m[0]}'?" if m else None


# ---------------------------------------------------------------------------------------------
# Resolution: vehicle files, semantic checks, sweeps
# ---------------------------------------------------------------------------------------------

def _configs_root(study_path):
    """Where ``vehicle: configs/...`` paths are looked up: beside the study's folder first."""
    here = os.path.dirname(os.path.abspath(study_path))
    candidates = [os.path.dirname(here), here, os.getcwd(),
                  CHECKOUT_DIR]
    return candidates


def _load_vehicle_ref(ref, study_path, chk, found=None):
    """The vehicle mapping of a file reference; appends (reference, the file's path) to ``found``."""
    from dobtune.study.config import load_yaml

    if os.path.isabs(ref):
        paths = [ref]
    else:
        paths = [os.path.join(root, ref) for root in _configs_root(study_path)]
        pkg = os.path.join(DATA_DIR, os.path.basename(ref))
        paths.append(pkg)
    for p in paths:
        if os.path.isfile(p):
            try:
                data = load_yaml(p, "vehicle YAML file")
            except InputError as err:
                chk.add(["vehicle"], "a readable vehicle file", None, str(err))
                return None
            with open(p, encoding="utf-8") as fh:
                sub = _Checker(p, _line_map(fh.read()))
            out = sub.mapping(data, VEHICLE, [])
            chk.problems.extend(sub.problems)
            if found is not None:
                found.append((ref, p))
            return out
    chk.add(["vehicle"], "an existing vehicle file (e.g. configs/vehicles/paper.yaml) or a mapping",
            _show(ref), "no such file")
    return None


def _get_path(doc, dotted):
    """Follow a dotted key; list items (scenarios, controllers) are addressed by name."""
    node = doc
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list):
            match = [x for x in node if isinstance(x, dict) and x.get("name") == part]
            if not match:
                return False, None
            node = match[0]
        else:
            return False, None
    return True, node


def _set_path(doc, dotted, value):
    parts = dotted.split(".")
    node = doc
    for part in parts[:-1]:
        if isinstance(node, list):
            node = next(x for x in node if isinstance(x, dict) and x.get("name") == part)
        else:
            node = node[part]
    last = parts[-1]
    if isinstance(node, list):
        raise KeyError(dotted)
    node[last] = value


_SWEEPABLE_ROOTS = ("vehicle", "scenarios", "controllers", "objective", "limits", "solver")


def _check_sweep_key(doc, key, chk, path):
    if not isinstance(key, str) or key.split(".")[0] not in _SWEEPABLE_ROOTS:
        chk.add(path, "a dotted key under " + ", ".join(_SWEEPABLE_ROOTS), _show(key),
                f"sweep key '{key}' does not exist")
        return False
    ok, node = _get_path(doc, key)
    if not ok or isinstance(node, (dict, list)) and not key.endswith((".c", ".lambda", ".epsilon")):
        parent, _, leaf = key.rpartition(".")
        okp, pnode = _get_path(doc, parent) if parent else (True, doc)
        opts = list(pnode.keys()) if okp and isinstance(pnode, dict) else []
        chk.add(path, "a key that exists in the study (with its default)", _show(key),
                f"sweep key '{key}' does not exist" + _did_you_mean(leaf, opts))
        return False
    return True


def _semantics(doc, chk):
    """Checks across fields: unique names, gains vs controller type, bounds low < high."""
    for group in ("scenarios", "controllers"):
        names = [x.get("name") for x in (doc.get(group) or []) if isinstance(x, dict)]
        for n in {n for n in names if names.count(n) > 1 and n is not None}:
            chk.add([group], "unique names", _show(n), f"duplicate name '{n}'")
    for i, c in enumerate(doc.get("controllers") or []):
        if not isinstance(c, dict) or c.get("type") is None:
            continue
        t = c["type"]
        if c.get("gains") is not None and c.get("tune") is not None:
            chk.add(["controllers", i], "either gains: or tune:, not both", "both")
        if t == "passive" and c.get("tune") is not None:
            chk.add(["controllers", i, "tune"], "no tune: block for a passive car", "tune:")
        if c.get("omega") is not None and c.get("coordinates") != "scaled":
            chk.add(["controllers", i, "omega"], "coordinates: scaled (omega is its time scale)",
                    _show(c.get("coordinates") or "physical"))
        tune = c.get("tune") or {}
        for g, b in (tune.get("bounds") or {}).items():
            if b is not None and not b[0] < b[1]:
                chk.add(["controllers", i, "tune", "bounds", g], "low < high", _show(b))
        used = {"passive": (), "backstepping": GAIN_NAMES[:4], "dobc": GAIN_NAMES}[t]
        for part in ("bounds", "fixed", "initial"):
            for g in (tune.get(part) or {}):
                if g not in used:
                    chk.add(["controllers", i, "tune", part, g], f"a gain {t} uses ({', '.join(used)})", _show(g))
        theorem = (doc.get("limits") or {}).get("theorem", True)
        for g, val in (tune.get("fixed") or {}).items():
            if theorem and g.startswith("eps") and val is not None and math.isinf(val):
                chk.add(["controllers", i, "tune", "fixed", g], "a finite eps, or limits.theorem: false",
                        "inf", "eps = inf cannot meet the theorem's conditions lambda_j > n_j*eps_j")
        if tune.get("scenarios") is not None:
            if not tune.get("aggregate"):
                chk.add(["controllers", i, "tune", "scenarios"], "aggregate: mean | max beside it",
                        "no aggregate")
            known = [sc.get("name") for sc in (doc.get("scenarios") or []) if isinstance(sc, dict)]
            for n in tune["scenarios"] or []:
                if n not in known:
                    chk.add(["controllers", i, "tune", "scenarios"], "names of the study's scenarios",
                            _show(n), f"unknown scenario '{n}'" + _did_you_mean(str(n), known))
        gains = c.get("gains") or {}
        if t == "backstepping" and (gains.get("lambda") is not None or gains.get("epsilon") is not None):
            chk.add(["controllers", i, "gains"], "only c for backstepping", "lambda/epsilon")


# ---------------------------------------------------------------------------------------------
# Size guards: the work a file asks for is counted before any of it is done
# ---------------------------------------------------------------------------------------------

MAX_POINTS = 1000                    # points of a study (dobtune validate/run --max-points)
MAX_SAMPLES = 1_000_000              # output samples per signal of a scenario (--max-samples)
MAX_POINT_FILE_BYTES = 256 * 2 ** 20  # a point file (points/<hash>.json), estimated from above
# a stored sample is a float printed with 7 significant digits plus ", ": at most 16 characters
_BYTES_PER_VALUE = 16
_POINT_FILE_OVERHEAD = 2 ** 20       # gains, metrics, settings, per-scenario evaluations


def sweep_size(doc):
    """The number of sweep combinations, from the lengths of the lists alone (nothing expanded)."""
    sweep = doc.get("sweep") or {}
    n = math.prod(len(v) for v in (sweep.get("grid") or {}).values())
    zipped = sweep.get("zip") or {}
    if zipped:
        n *= len(next(iter(zipped.values())))
    return n * (len(sweep.get("cases") or []) or 1)


def count_points(doc):
    """(points, tuned points) of a validated study document, without expanding its sweep.

    A robust controller (``tune: {aggregate: ...}``) is one point per sweep combination, any
    other one point per scenario. Exact unless a sweep sets ``tune.aggregate`` (then an upper
    bound: such a controller is counted once per scenario).
    """
    combos = sweep_size(doc)
    swept = set((doc.get("sweep") or {}).get("grid") or {}) | set((doc.get("sweep") or {}).get("zip") or {})
    swept |= {k for case in ((doc.get("sweep") or {}).get("cases") or []) for k in case}
    total = tuned = 0
    for c in doc["controllers"]:
        robust = (c.get("tune") or {}).get("aggregate") and f"controllers.{c['name']}.tune.aggregate" not in swept
        n = 1 if robust else len(doc["scenarios"])
        total += n
        tuned += n if c.get("tune") is not None else 0
    return combos * total, combos * tuned


def _check_point_count(doc, chk, max_points):
    total, _ = count_points(doc)
    if total > max_points:
        combos = sweep_size(doc)
        how = f"{combos} sweep combinations x {total // combos} per combination" if combos > 1 else \
            "controllers x scenarios"
        chk.add(["sweep"] if doc.get("sweep") and combos > 1 else ["controllers"],
                f"at most {max_points} points (the limit; raise it with --max-points N)",
                f"{total} points ({how})", "too many points")


def samples(t_end, dt):
    """Output samples per signal of a horizon and grid step (a float: never overflows)."""
    return math.floor(t_end / dt) + 1.0 if math.isfinite(t_end / dt) else math.inf


def point_file_bytes(doc, scenario):
    """An upper estimate of a point file's size for ``scenario``: every stored trajectory
    (the tuned design and the paper's gains for a tuned point) holds time, road and each signal."""
    from dobtune.sim.simulate import SIGNALS

    n = samples(scenario["t_end"], scenario["dt"])
    series = len(SIGNALS) + 3  # time, road, the signals, acc_wk
    trajectories = 2 if any(c.get("tune") is not None for c in doc.get("controllers") or []) else 1
    return n * series * trajectories * _BYTES_PER_VALUE + _POINT_FILE_OVERHEAD


def check_sizes(doc, chk, max_samples=MAX_SAMPLES):
    """Each scenario's grid within ``max_samples`` and its point files within
    :data:`MAX_POINT_FILE_BYTES`; problems go to ``chk``."""
    for i, sc in enumerate(doc.get("scenarios") or []):
        if not isinstance(sc, dict) or sc.get("t_end") is None or sc.get("dt") is None:
            continue
        n = samples(sc["t_end"], sc["dt"])
        found = f"t_end {sc['t_end']:g} s / dt {sc['dt']:g} s = {n:.4g} samples"
        if n > max_samples:
            chk.add(["scenarios", i, "dt"], f"at most {max_samples} output samples per signal "
                    "(the limit; raise it with --max-samples N)", found, "grid too large")
        elif point_file_bytes(doc, sc) > MAX_POINT_FILE_BYTES:
            chk.add(["scenarios", i, "dt"], f"point files of at most {MAX_POINT_FILE_BYTES // 2 ** 20} MB",
                    f"about {point_file_bytes(doc, sc) / 2 ** 20:.0f} MB ({found})", "point file too large")


def expand_sweep(doc, chk=None):
    """The list of override mappings {dotted key: value}, one per sweep combination."""
    sweep = doc.get("sweep") or {}
    grid = sweep.get("grid") or {}
    zipped = sweep.get("zip") or {}
    cases = sweep.get("cases") or []
    combos = [{}]
    if grid:
        keys = list(grid)
        combos = [dict(zip(keys, vals)) for vals in itertools.product(*(grid[k] for k in keys))]
    if zipped:
        lens = {k: len(v) for k, v in zipped.items()}
        if len(set(lens.values())) > 1:
            if chk:
                chk.add(["sweep", "zip"], "lists of equal length", _show(lens))
            return [{}]
        n = next(iter(lens.values()))
        zcombos = [{k: zipped[k][i] for k in zipped} for i in range(n)]
        combos = [dict(a, **b) for a in combos for b in zcombos]
    if cases:
        combos = [dict(a, **b) for a in combos for b in cases]
    return combos


def parse_override(text):
    """'solver.starts=2' -> ('solver.starts', 2); the value is read as YAML (numbers, lists)."""
    key, sep, value = str(text).partition("=")
    key = key.strip()
    if not sep or not key:
        raise StudyError([f"--set: expected KEY=VALUE (e.g. solver.starts=2); found {text!r}"])
    try:
        v = yaml.load(value, Loader=_Loader)
    except yaml.YAMLError:
        raise StudyError([f"--set {key}: the value is not valid YAML; found {value!r}"]) from None
    return key, v


def _apply_overrides(data, overrides, source):
    problems = []
    for key, value in overrides:
        node, parts = data, key.split(".")
        for part in parts[:-1]:
            if isinstance(node, list):
                match = [x for x in node if isinstance(x, dict) and x.get("name") == part]
                node = match[0] if match else None
            elif isinstance(node, dict):
                node = node.setdefault(part, {}) if part in _OVERRIDABLE or part in node else None
            else:
                node = None
            if node is None:
                break
        if not isinstance(node, dict):
            problems.append(f"{source}: --set {key}: the key does not exist in the study")
            continue
        node[parts[-1]] = value
    if problems:
        raise StudyError(problems)


_OVERRIDABLE = ("limits", "solver", "objective", "outputs", "sweep")


def load_study(path, overrides=(), max_points=MAX_POINTS, max_samples=MAX_SAMPLES):
    """Read, validate and resolve a study file.

    ``overrides`` are (dotted key, value) pairs applied before validation (``dobtune run --set``).
    A study with more than ``max_points`` points (counted from the sweep's lengths, before
    anything is expanded), a scenario with more than ``max_samples`` output samples, or points
    whose result file would exceed :data:`MAX_POINT_FILE_BYTES` is refused.

    Returns
    -------
    Study
    Raises
    ------
    StudyError
        Listing every problem found (one line each).
    """
    data, lines = read_study_file(path)
    if overrides:
        _apply_overrides(data, overrides, os.fspath(path))
    chk = _Checker(os.fspath(path), lines, [k for k, _ in overrides])
    doc = chk.mapping(data, STUDY, [])
    vehicle_file = []
    if doc is not None and isinstance(doc.get("vehicle"), str):
        doc["vehicle"] = _load_vehicle_ref(doc["vehicle"], path, chk, vehicle_file)
    if doc is not None:
        _semantics(doc, chk)
        sweep = doc.get("sweep") or {}
        for part in ("grid", "zip"):
            for key in (sweep.get(part) or {}):
                _check_sweep_key(doc, key, chk, ["sweep", part, key])
        for i, case in enumerate(sweep.get("cases") or []):
            for key in (case or {}):
                _check_sweep_key(doc, key, chk, ["sweep", "cases", i, key])
        zipped = sweep.get("zip") or {}
        lens = {k: len(v) for k, v in zipped.items() if isinstance(v, list)}
        if len(set(lens.values())) > 1:
            chk.add(["sweep", "zip"], "lists of equal length", _show(lens))
        check_sizes(doc, chk, max_samples)
    if not chk.problems:
        _check_point_count(doc, chk, max_points)
    if chk.problems:
        raise StudyError(chk.problems)
    study = Study(doc, os.fspath(path), vehicle_file[0] if vehicle_file else None, max_samples)
    study.points()  # validates every swept value by building each point's objects
    return study


class Study:
    """A validated study: the resolved document and its points."""

    def __init__(self, doc, source, vehicle_file=None, max_samples=None):
        self.doc, self.source = doc, source
        self.max_samples = MAX_SAMPLES if max_samples is None else max_samples
        self.name = doc["name"]
        self.vehicle_file = vehicle_file  # (reference as written, path) of the vehicle file; None: inline
        self.vehicle_ref = vehicle_file[0] if vehicle_file else None
        self._points = None
        self._digests = {}  # path -> sha256 of its bytes, read once per loaded study

    def file_digest(self, path):
        """sha256 of an input file's bytes (cached for this loaded study only: a rerun loads
        the study again and so reads every file again)."""
        from dobtune._files import file_sha256

        if path not in self._digests:
            self._digests[path] = file_sha256(path)
        return self._digests[path]

    def resolved(self):
        """The study with every default filled in and the vehicle inlined."""
        return copy.deepcopy(self.doc)

    def hash(self):
        return content_hash(self.doc)

    def points(self):
        """Every (sweep combination, scenario, controller): a list of :class:`Point`."""
        if self._points is not None:
            return self._points
        chk = _Checker(self.source, {})
        combos = expand_sweep(self.doc, chk)
        points = []
        for k, combo in enumerate(combos):
            doc = copy.deepcopy(self.doc)
            for key, value in combo.items():
                _set_path(doc, key, value)
            # re-validate the swept document so a bad swept value is caught before running
            sub = _Checker(self.source, {})
            doc2 = sub.mapping(doc, STUDY, [])
            if not sub.problems:
                check_sizes(doc2, sub, self.max_samples)
            if sub.problems:
                for p in sub.problems:
                    chk.problems.append(p.replace(f"{self.source}: ", f"{self.source}: sweep case {k}: ", 1))
                continue
            doc2["vehicle"] = doc["vehicle"]
            for ctrl in doc2["controllers"]:
                tune = ctrl.get("tune") or {}
                if tune.get("aggregate"):
                    # robust tuning: one point over several scenarios, evaluated on all of them
                    names = tune.get("scenarios") or [sc["name"] for sc in doc2["scenarios"]]
                    tuned = [sc for sc in doc2["scenarios"] if sc["name"] in names]
                    points.append(Point(self, k, combo, doc2, tuned[0], ctrl, tuned, doc2["scenarios"]))
                    continue
                for scen in doc2["scenarios"]:
                    points.append(Point(self, k, combo, doc2, scen, ctrl))
        if chk.problems:
            raise StudyError(chk.problems)
        for p in points:
            p.build()  # object-level validation (Vehicle, Bump, Gains, TuningProblem ...)
        self._points = points
        return points


def content_hash(obj):
    """sha256 of the canonical JSON form, first 16 hex digits."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_json_default)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _json_default(v):
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return str(v)


class Point:
    """One run of a study: a sweep combination, a scenario and a controller."""

    def __init__(self, study, case, overrides, doc, scenario, controller, tuned_over=None,
                 evaluated_on=None):
        self.study, self.case, self.overrides = study, case, dict(overrides)
        self.doc, self.scenario, self.controller = doc, scenario, controller
        self.tuned_over = tuned_over          # robust points: the scenarios tuned over
        self.evaluated_on = evaluated_on      # robust points: every scenario of the study
        self.config = {"vehicle": doc["vehicle"], "scenario": scenario, "controller": controller,
                       "objective": doc["objective"] or {"acc_rms": 1.0}, "limits": doc["limits"],
                       "solver": doc["solver"], "comfort_weighting": self.weighting}
        if tuned_over is not None:
            self.config["scenario"] = None
            self.config["scenarios"] = {"tuned_over": tuned_over, "evaluated_on": evaluated_on}
        if controller["type"] == "passive" or controller.get("tune") is None:
            # settings that cannot change a simulated (untuned) point do not enter its hash
            self.config = {k: v for k, v in self.config.items() if k not in ("objective", "solver")}
            self.config["solver"] = {k: doc["solver"][k] for k in ("reltol", "abstol")}
            self.config["limits"] = {"gain_cap": doc["limits"]["gain_cap"],
                                     "travel": doc["limits"]["travel"], "force": doc["limits"]["force"]}
        self.input_files = self._input_files()
        roads = {k: v for k, v in self.input_files.items() if k != self.study.vehicle_ref}
        if roads:
            # the bytes of every CSV road the point reads, as sha256: editing one recomputes
            # exactly the points that read it (the vehicle file's content is in the hash already,
            # as the validated mapping inlined under "vehicle")
            self.config["files"] = roads
        from dobtune import __version__
        # the dobtune version is part of the hash: a new release recomputes stored points
        self.hash = content_hash({"config": self.config, "dobtune": __version__})

    def _input_files(self):
        """{path as written in the study: sha256 of the file's bytes} for every file this point
        reads (the vehicle file, CSV roads), recorded with its result; files that do not exist
        are left to :meth:`build` to report."""
        refs = [self.study.vehicle_file] if self.study.vehicle_file is not None else []
        for sc in self.evaluated_on or [self.scenario]:
            road = sc.get("road") or {}
            if road.get("type") == "csv":
                refs.append((road["file"], road_file(road, self.study.source)))
        return {ref: self.study.file_digest(p) for ref, p in refs if os.path.isfile(p)}

    @property
    def robust(self):
        return self.tuned_over is not None

    @property
    def weighting(self):
        obj = self.doc.get("objective") or {}
        return "wk" if self.doc.get("comfort_weighting") or obj.get("acc_wk_rms", 0) > 0 else None

    @property
    def label(self):
        where = (f"[{'+'.join(sc['name'] for sc in self.tuned_over)}]" if self.robust
                 else self.scenario["name"])
        parts = [self.controller["name"], where]
        parts += [f"{k}={v}" for k, v in self.overrides.items()]
        return " ".join(parts)

    @property
    def tuned(self):
        return self.controller.get("tune") is not None

    def build(self):
        """Objects the core needs; raises StudyError naming the point on a bad value."""
        from dobtune.model.design import Gains
        from dobtune.sim.simulate import SimOptions
        from dobtune.tune import Limits, SolverSettings, TuningProblem
        from dobtune.model.vehicle import Vehicle

        try:
            v = Vehicle.from_mapping(self.doc["vehicle"], source=self.study.source)
            sc = self.scenario
            road = make_road(sc["road"], self.study.source)
            solver = self.doc["solver"]
            options = SimOptions(t_end=sc["t_end"], dt=sc["dt"], reltol=solver["reltol"],
                                 abstol=solver["abstol"])
            plant = scenario_vehicle(self.doc["vehicle"], sc, self.study.source)
            c = self.controller
            coords = c["coordinates"] or CONTROLLERS[c["type"]].default_coordinates(c.get("tune") is not None)
            self.objects = {"vehicle": v, "plant": plant, "road": road, "options": options,
                            "coordinates": coords, "weighting": self.weighting}
            scen_objs = ()
            if self.robust:
                from dobtune.tune import Scenario
                for other in self.evaluated_on:
                    if (other["t_end"], other["dt"]) != (sc["t_end"], sc["dt"]):
                        raise InputError(f"scenario '{other['name']}' has another t_end/dt than "
                                         f"'{sc['name']}'", key="scenarios",
                                         expected="one horizon and grid for a robust tuning")
                scen_objs = tuple(Scenario(o["name"], scenario_vehicle(self.doc["vehicle"], o, self.study.source),
                                           make_road(o["road"], self.study.source))
                                  for o in self.tuned_over)
                self.objects["evaluate_on"] = [
                    Scenario(o["name"], scenario_vehicle(self.doc["vehicle"], o, self.study.source),
                             make_road(o["road"], self.study.source)) for o in self.evaluated_on]
            if self.tuned:
                lim = self.doc["limits"]
                tune = c["tune"]
                weights = tuple((self.doc["objective"] or {"acc_rms": 1.0}).items())
                self.objects["problem"] = TuningProblem(
                    controller=c["type"], coordinates=coords, vehicle=v, road=road, options=options,
                    observer=c["observer"], omega=c.get("omega"),
                    fixed=tuple(sorted((tune.get("fixed") or {}).items())),
                    bounds=tuple(sorted((k, tuple(b)) for k, b in (tune.get("bounds") or {}).items())),
                    limits=Limits(lim["travel"], lim["force"], lim["tire_load"]), weights=weights,
                    theorem=lim["theorem"], gain_cap=lim["gain_cap"], scenarios=scen_objs,
                    aggregate=tune.get("aggregate") or "mean", warm_start=tune.get("warm_start"))
                self.objects["settings"] = SolverSettings(
                    starts=solver["starts"], seed=solver["seed"], max_iter=solver["max_iter"],
                    tol=solver["tol"], constraints=solver["constraints"],
                    ipopt=tuple(sorted((solver.get("ipopt") or {}).items())),
                    max_seconds=solver.get("max_seconds"))
                self.objects["initial"] = dict(tune.get("initial") or {})
            else:
                g = c.get("gains") or {}
                from dobtune import PAPER_GAINS
                self.objects["gains"] = Gains(tuple(g.get("c") or PAPER_GAINS[:4]),
                                              tuple(g.get("lambda") or PAPER_GAINS[4:6]),
                                              tuple(g.get("epsilon") or PAPER_GAINS[6:8]))
        except InputError as err:
            where = f"{self.study.source}: point '{self.label}'"
            raise StudyError([f"{where}: {err}"]) from None
        return self.objects


def make_road(spec, source):
    """A Road object from a validated road mapping (file paths relative to the study file)."""
    from dobtune.model.road import ISO8608, Bump, SineSweep, SmoothStep, read_road_csv

    t = spec.get("type", "bump")
    kw = {k: v for k, v in spec.items() if k != "type"}
    if t == "bump":
        return Bump(**kw)
    if t == "iso8608":
        return ISO8608(**kw)
    if t == "step":
        return SmoothStep(height=kw["height"], start=kw["start"], rise=kw["rise"])
    if t == "sine_sweep":
        return SineSweep(**kw)
    if t == "csv":
        path = road_file(spec, source)
        if not os.path.isfile(path):
            raise InputError("no such file", key="road.file", expected="an existing CSV file", found=repr(kw["file"]))
        return read_road_csv(path, kw.get("speed"))
    raise InputError(key="road.type", expected=" | ".join(ROAD_TYPES), found=repr(t))


def road_file(spec, source):
    """The path of a CSV road's file (relative paths are relative to the study file)."""
    path = spec["file"]
    return path if os.path.isabs(path) else os.path.join(os.path.dirname(os.path.abspath(source)), path)


def scenario_vehicle(base, scenario, source):
    """The study's vehicle with the scenario's overrides (a car variant)."""
    from dobtune.model.vehicle import Vehicle

    over = scenario.get("vehicle") or {}
    data = dict(base, **over)
    if over:
        data["name"] = f"{base.get('name', 'vehicle')} ({', '.join(f'{k}={v:g}' for k, v in over.items())})"
    return Vehicle.from_mapping(data, source=source)


def json_schema():
    """The study format as JSON Schema (draft 2020-12), for editor completion."""

    def conv(spec):
        kind = spec["kind"]
        out = {"description": spec.get("desc", "")}
        if kind in ("number", "integer"):
            out["type"] = kind
            if spec.get("allow_inf"):
                out = {"description": out["description"],
                       "anyOf": [{"type": "number"}, {"type": "string", "enum": ["inf", ".inf"]}]}
            elif spec.get("positive"):
                out["exclusiveMinimum"] = 0
            if spec.get("minimum") is not None:
                out["minimum"] = spec["minimum"]
        elif kind == "string":
            out["type"] = "string"
            if spec.get("enum"):
                out["enum"] = list(spec["enum"])
            if spec.get("pattern") is not None:
                out["pattern"] = spec["pattern"].pattern
        elif kind == "bool":
            out["type"] = "boolean"
        elif kind == "numlist":
            item = {"type": "number"} if not spec.get("allow_inf") else {
                "anyOf": [{"type": "number"}, {"type": "string", "enum": ["inf", ".inf"]}]}
            out.update({"type": "array", "items": item, "minItems": spec["n"], "maxItems": spec["n"]})
        elif kind == "enumlist":
            out.update({"type": "array", "items": {"type": "string", "enum": list(spec["enum"])}})
        elif kind == "mapping":
            def prop(name, f):
                sub = conv(f)
                plain_mapping = f["kind"] == "mapping" and name not in ("gains", "tune")
                if f.get("default") is None and not f.get("required") and not plain_mapping:
                    return {"anyOf": [sub, {"type": "null"}], "description": sub.get("description", "")}
                return sub
            out.update({"type": "object", "additionalProperties": False,
                        "properties": {k: prop(k, f) for k, f in spec["fields"].items()},
                        "required": [k for k, f in spec["fields"].items() if f.get("required")]})
        elif kind == "list":
            out.update({"type": "array", "items": conv(spec["item"]), "minItems": spec.get("min_items", 0)})
        elif kind == "dict_of":
            out["type"] = "object"
            if spec["keys"]:
                out["properties"] = {k: conv(spec["value"]) for k in spec["keys"]}
                out["additionalProperties"] = False
            else:
                out["additionalProperties"] = conv(spec["value"])
        elif kind == "values":
            out.update({"type": "array", "minItems": 1})
        elif kind == "overrides":
            out.update({"type": "object", "minProperties": 1})
        elif kind == "vehicle":
            out["anyOf"] = [{"type": "string"}, conv(VEHICLE)]
        elif kind == "road":
            out["oneOf"] = []
            for t, fields in ROAD_TYPES.items():
                f2 = dict(fields, type={"kind": "string", "desc": "road type", "enum": (t,)})
                sub = conv({"kind": "mapping", "desc": f"{t} road", "fields": f2})
                if t == "bump":
                    sub["required"] = []
                else:
                    sub["required"] = ["type"] + sub["required"]
                out["oneOf"].append(sub)
        elif kind == "free":
            out["type"] = "object"
        if "default" in spec and spec["default"] is not None and kind not in ("mapping",):
            out["default"] = spec["default"]
        return out

    schema = conv(STUDY)
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "dobtune study"
    return schema
