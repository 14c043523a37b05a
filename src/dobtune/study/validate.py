"""Validation of a study document against the schema: the :class:`Checker` (one step per node
kind), did-you-mean suggestions, and the cross-field checks (:func:`semantics`)."""
from __future__ import annotations

import copy
import math
import numbers

# the study's own nodes (the vehicle, the road types, the controllers) are read where a study
# file is checked: a reader of stored results validates its report block with the rest only
from dobtune.study.nodes import did_you_mean as _did_you_mean, show as _show, string as _str
from dobtune.study.nodes import suggest as _suggest

class Checker:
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

    def refuse(self, path, expected, v, message=None):
        """Record that the value ``v`` at ``path`` is not the ``expected``; None (the value
        checked, unusable)."""
        self.add(path, expected, _show(v), message)
        return None

    # -- leaf checks -------------------------------------------------------------------------
    def number(self, v, spec, path):
        integer = spec["kind"] == "integer"
        ok_type = isinstance(v, numbers.Real) and not isinstance(v, bool)
        if isinstance(v, str) and spec.get("allow_inf") and v.strip().lower() in ("inf", ".inf", "infinity"):
            return math.inf
        if not ok_type or (integer and not float(v).is_integer()):
            return self.refuse(path, "an integer" if integer else "a number", v)
        v = int(v) if integer else float(v)
        if math.isnan(v) or (math.isinf(v) and not spec.get("allow_inf")):
            return self.refuse(path, "a finite number", v)
        if spec.get("positive") and v <= 0:
            self.add(path, "a positive number" + (" or inf" if spec.get("allow_inf") else ""), _show(v))
            return None
        if spec.get("minimum") is not None and v < spec["minimum"]:
            return self.refuse(path, f"a number >= {spec['minimum']}", v)
        if spec.get("maximum") is not None and v > spec["maximum"]:
            return self.refuse(path, f"a number <= {spec['maximum']:g}", v)
        return v

    def check(self, v, spec, path):
        """The validated value of ``v`` against the schema node ``spec`` (None after a problem)."""
        return getattr(self, _STEPS[spec["kind"]])(v, spec, path)

    # -- one step per node kind (the schema DSL's kinds, see dobtune.study.schema) ----------------
    def string(self, v, spec, path):
        if not isinstance(v, str):
            return self.refuse(path, "a string", v)
        if spec.get("enum") and v not in spec["enum"]:
            return self.refuse(path, " | ".join(spec["enum"]), v, _suggest(v, spec["enum"]))
        if spec.get("pattern") is not None and not spec["pattern"].match(v):
            return self.refuse(path, "a name of letters, digits, '_', '.', '-' (no '/', no leading '.')", v)
        return v

    def boolean(self, v, spec, path):
        return v if isinstance(v, bool) else self.refuse(path, "true or false", v)

    def numlist(self, v, spec, path):
        if not isinstance(v, list) or len(v) != spec["n"]:
            return self.refuse(path, f"a list of {spec['n']} numbers", v)
        item = {"kind": "number", "positive": True, "allow_inf": spec.get("allow_inf")}
        out = [self.number(x, item, path + [i]) for i, x in enumerate(v)]
        return None if any(x is None for x in out) else out

    def enumlist(self, v, spec, path):
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            return self.refuse(path, "a list of " + " | ".join(spec["enum"]), v)
        bad = [x for x in v if x not in spec["enum"]]
        for x in bad:
            self.add(path, " | ".join(spec["enum"]), _show(x), _suggest(x, spec["enum"]))
        return None if bad else list(v)

    def items(self, v, spec, path):
        if not isinstance(v, list):
            return self.refuse(path, "a list", v)
        if len(v) < spec.get("min_items", 0):
            self.add(path, f"at least {spec['min_items']} item(s)", "an empty list")
            return None
        return [self.check(x, spec["item"], path + [i]) for i, x in enumerate(v)]

    def dict_of(self, v, spec, path):
        if not isinstance(v, dict):
            return self.refuse(path, "a mapping", v)
        out = {}
        for k, x in v.items():
            if spec["keys"] is not None and k not in spec["keys"]:
                self.add(path + [k], "one of " + ", ".join(spec["keys"]), _show(k),
                         f"unknown key '{k}'" + _did_you_mean(k, spec["keys"]))
                continue
            out[k] = self.check(x, spec["value"], path + [k])
        return out

    def values(self, v, spec, path):
        return v if isinstance(v, list) and v else self.refuse(path, "a non-empty list of values", v)

    def overrides(self, v, spec, path):
        return v if isinstance(v, dict) and v else self.refuse(path, "a mapping of dotted keys to values", v)

    def vehicle(self, v, spec, path):
        from dobtune.study.schema import VEHICLE

        if isinstance(v, str):
            return v
        return self.mapping(v, VEHICLE, path)

    def road(self, v, spec, path):
        from dobtune.study.schema import ROAD_TYPES

        if not isinstance(v, dict):
            return self.refuse(path, "a mapping with type: " + " | ".join(ROAD_TYPES), v)
        t = v.get("type", "bump")
        if not isinstance(t, str) or t not in ROAD_TYPES:
            self.add(path + ["type"], " | ".join(ROAD_TYPES), _show(t), _suggest(str(t), ROAD_TYPES))
            return None
        fields = dict(ROAD_TYPES[t], type=_str("road type", default="bump"))
        return self.mapping(v, {"kind": "mapping", "fields": fields}, path)

    def implementation(self, v, spec, path):
        """A preset name or an inline block: its resolved mapping (every default filled in, so
        the point hash sees the values, not the spelling)."""
        from dobtune.analysis.implementation import PRESETS, Implementation
        from dobtune.errors import InputError

        if isinstance(v, str):
            if v not in PRESETS:
                self.add(path, "a preset (" + " | ".join(PRESETS) + ") or a mapping", _show(v),
                         _suggest(v, PRESETS))
                return None
            return PRESETS[v].as_dict()
        try:
            return Implementation.from_mapping(v, name="implementation").as_dict()
        except InputError as err:
            key = (err.key or "implementation").split(".")[1:]
            self.add(path + key, err.expected or "a valid implementation block", err.found, err.detail)
            return None

    def window(self, v, spec, path):
        if v == "auto":
            return v
        if (isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                        and math.isfinite(x) for x in v)
                and 0 <= v[0] < v[1]):
            return [float(x) for x in v]
        return self.refuse(path, "auto or [t0, t1] (s, 0 <= t0 < t1)", v)

    def free(self, v, spec, path):
        return v if isinstance(v, dict) else self.refuse(path, "a mapping", v)

    def mapping(self, v, spec, path):
        if not isinstance(v, dict):
            return self.refuse(path, "a mapping", v)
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
            elif f.get("omit"):
                continue  # not given: left out (a study without it validates, and hashes, as before)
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


# the step (a Checker method) that validates each kind of schema node
_STEPS = {"number": "number", "integer": "number", "string": "string", "bool": "boolean",
          "numlist": "numlist", "enumlist": "enumlist", "mapping": "mapping", "list": "items",
          "dict_of": "dict_of", "values": "values", "overrides": "overrides", "vehicle": "vehicle",
          "road": "road", "free": "free", "implementation": "implementation", "window": "window"}


def semantics(doc, chk):
    """Checks across fields: unique names, gains vs controller type, bounds low < high."""
    from dobtune.errors import InputError
    from dobtune.model.design import CONTROLLERS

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
        if c.get("omega") is not None and c.get("coordinates") != "scaled":
            chk.add(["controllers", i, "omega"], "coordinates: scaled (omega is its time scale)",
                    _show(c.get("coordinates") or "physical"))
        if c.get("levelling") is not None and t in CONTROLLERS and not CONTROLLERS[t].uses_observer:
            chk.add(["controllers", i, "levelling"], "a controller with the disturbance observer (dobc)",
                    _show(t))
        tune = c.get("tune") or {}
        for g, b in (tune.get("bounds") or {}).items():
            if b is not None and not b[0] < b[1]:
                chk.add(["controllers", i, "tune", "bounds", g], "low < high", _show(b))
        used = CONTROLLERS[t].gains if t in CONTROLLERS else ()
        for part in ("bounds", "fixed", "initial"):
            for g in (tune.get(part) or {}):
                if g not in used:
                    chk.add(["controllers", i, "tune", part, g], f"a gain {t} uses ({', '.join(used)})", _show(g))
        fam = CONTROLLERS.get(t)
        for g, val in (tune.get("initial") or {}).items():
            if fam is not None and g in fam.names and val is not None:
                try:  # a start point outside the family's sign is refused, not clipped to the box
                    fam.parameter(g).check_value(val, g)
                except InputError as e:
                    chk.add(["controllers", i, "tune", "initial", g], e.expected, e.found)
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
        for k, val in gains.items():
            if val is None or fam is None:
                continue
            own = fam.names if not fam.recursion else ("c", "lambda", "epsilon")
            if k not in own:
                chk.add(["controllers", i, "gains", k], f"a gain {t} takes ({', '.join(own)})", _show(k))
        groups = CONTROLLERS[t].gain_groups() if t in CONTROLLERS else {}
        if groups.get("c") and any(gains.get(k) is not None and not groups[k] for k in ("lambda", "epsilon")):
            chk.add(["controllers", i, "gains"], "only c for backstepping", "lambda/epsilon")
    _report_semantics(doc, chk)


def _report_semantics(doc, chk):
    """report.tables.designs names controllers of the study (its columns depend on the stored
    rows and are checked by the report)."""
    known = [c.get("name") for c in (doc.get("controllers") or []) if isinstance(c, dict)]
    designs = (((doc.get("report") or {}).get("tables") or {}).get("designs")) or []
    for k, n in enumerate(designs):
        if n is not None and n not in known:
            chk.add(["report", "tables", "designs", k], "names of the study's controllers", _show(n),
                    f"unknown controller '{n}'" + _did_you_mean(str(n), known))


# the names the modules of other developers still import (report/tables.py, cli/options.py): to go
_Checker = Checker
