"""A validated study and its points: hashing, the objects a point builds for the core, roads and
scenario vehicles."""
from __future__ import annotations

import copy
import os

from dobtune.errors import InputError
from dobtune.model.design import CONTROLLERS
from dobtune.study.records import content_hash
from dobtune.study.schema import ROAD_TYPES, STUDY, StudyError
from dobtune.study.sweeps import MAX_SAMPLES, set_path, check_sizes, expand_sweep
from dobtune.study.validate import Checker
from dobtune.tune import REQUIREMENTS

#: limits keys that are off by default: left out of a point's hash while off
OPTIONAL_LIMITS = (*REQUIREMENTS, "stationary")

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
        chk = Checker(self.source, {})
        combos = expand_sweep(self.doc, chk)
        points = []
        for k, combo in enumerate(combos):
            doc = copy.deepcopy(self.doc)
            for key, value in combo.items():
                set_path(doc, key, value)
            # re-validate the swept document so a bad swept value is caught before running
            sub = Checker(self.source, {})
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


class Point:
    """One run of a study: a sweep combination, a scenario and a controller."""

    def __init__(self, study, case, overrides, doc, scenario, controller, tuned_over=None,
                 evaluated_on=None):
        self.study, self.case, self.overrides = study, case, dict(overrides)
        if "levelling" in controller and controller["levelling"] is None:
            # levelling off is the law as it always was: same controller mapping, same hash
            controller = {k: v for k, v in controller.items() if k != "levelling"}
        self.doc, self.scenario, self.controller = doc, scenario, controller
        self.tuned_over = tuned_over          # robust points: the scenarios tuned over
        self.evaluated_on = evaluated_on      # robust points: every scenario of the study
        # requirements that are off do not enter the hash (a study without them hashes as before)
        limits = {k: v for k, v in doc["limits"].items() if k not in OPTIONAL_LIMITS or v not in (None, False)}
        self.config = {"vehicle": doc["vehicle"], "scenario": scenario, "controller": controller,
                       "objective": doc["objective"] or {"acc_rms": 1.0}, "limits": limits,
                       "solver": doc["solver"], "comfort_weighting": self.weighting}
        if tuned_over is not None:
            self.config["scenario"] = None
            self.config["scenarios"] = {"tuned_over": tuned_over, "evaluated_on": evaluated_on}
        if controller.get("tune") is None:
            # settings that cannot change a simulated (untuned) point do not enter its hash
            self.config = {k: v for k, v in self.config.items() if k not in ("objective", "solver")}
            self.config["solver"] = {k: doc["solver"][k] for k in ("reltol", "abstol")}
            self.config["limits"] = {"gain_cap": doc["limits"]["gain_cap"],
                                     "travel": doc["limits"]["travel"], "force": doc["limits"]["force"]}
        if doc.get("implementation") is not None:
            # only when given: a point without one keeps its hash (and its stored file)
            self.config["implementation"] = doc["implementation"]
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
        if self.controller.get("design") is not None:  # its bytes enter the hash, as a CSV road's
            from dobtune.study.designs import design_file_path
            refs.append((self.controller["design"], design_file_path(self.controller["design"], self.study.source)))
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
        from dobtune.sim.simulate import SimOptions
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
            if self.doc.get("implementation") is not None:
                from dobtune.analysis.implementation import Implementation
                self.objects["implementation"] = Implementation.from_mapping(
                    self.doc["implementation"], source=self.study.source)
            scen_objs = ()
            if self.robust:
                from dobtune.tune import Scenario
                for other in self.evaluated_on:
                    if (other["t_end"], other["dt"]) != (sc["t_end"], sc["dt"]):
                        raise InputError(f"scenario '{other['name']}' has another t_end/dt than "
                                         f"'{sc['name']}'", key="scenarios",
                                         expected="one horizon and grid for a robust tuning")

                def scenario(o):
                    return Scenario(o["name"], scenario_vehicle(self.doc["vehicle"], o, self.study.source),
                                    make_road(o["road"], self.study.source))

                scen_objs = tuple(scenario(o) for o in self.tuned_over)
                self.objects["evaluate_on"] = [scenario(o) for o in self.evaluated_on]
            if self.tuned and "implementation" in self.objects and self.doc["limits"].get("stationary"):
                # every road is simulated through the sampled loop in the time domain (the bump
                # as its exosystem, any other as a held input); a study does not yet plumb the
                # stationary metrics of the sampled loop (the CLI does)
                raise InputError(key="implementation", expected="a time-domain tuned point (limits.stationary "
                                 "through an implementation is `dobtune tune --stationary` only)",
                                 found="limits.stationary: true")
            if self.tuned:
                self.objects.update(self._tuning(v, road, options, coords, scen_objs))
            elif c.get("design") is not None:  # design: FILE (docs/export.md)
                from dobtune.study.designs import fixed_design
                self.controller = fixed_design(self, c)
            else:
                self.objects["gains"] = _fixed_gains(c)
        except InputError as err:
            where = f"{self.study.source}: point '{self.label}'"
            raise StudyError([f"{where}: {err}"]) from None
        return self.objects


    def _tuning(self, v, road, options, coords, scenarios):
        """The problem, solver settings and initial gains of a tuned point (``scenarios``: the
        robust tuning's, else ())."""
        from dobtune.tune import SolverSettings, TuningProblem

        c, lim, solver = self.controller, self.doc["limits"], self.doc["solver"]
        tune = c["tune"]
        weights = tuple((self.doc["objective"] or {"acc_rms": 1.0}).items())
        problem = TuningProblem(
            controller=c["type"], coordinates=coords, vehicle=v, road=road, options=options,
            observer=c["observer"], omega=c.get("omega"), levelling=c.get("levelling"),
            fixed=tuple(sorted((tune.get("fixed") or {}).items())),
            bounds=tuple(sorted((k, tuple(b)) for k, b in (tune.get("bounds") or {}).items())),
            limits=limits_of(lim),
            stationary=bool(lim.get("stationary")), weights=weights,
            theorem=lim["theorem"], gain_cap=lim["gain_cap"], scenarios=scenarios,
            aggregate=tune.get("aggregate") or "mean", warm_start=tune.get("warm_start"))
        settings = SolverSettings(
            starts=solver["starts"], seed=solver["seed"], max_iter=solver["max_iter"],
            tol=solver["tol"], constraints=solver["constraints"],
            ipopt=tuple(sorted((solver.get("ipopt") or {}).items())),
            max_seconds=solver.get("max_seconds"))
        return {"problem": problem, "settings": settings, "initial": dict(tune.get("initial") or {})}


def _fixed_gains(c):
    """The gains of a fixed controller entry ``c``: a baseline family's given gains (None: its
    defaults), the recursion's c, lambda, epsilon with the paper's where not given."""
    from dobtune import PAPER_GAINS
    from dobtune.model.design import Gains

    g = c.get("gains") or {}
    family = CONTROLLERS[c["type"]]
    if not family.recursion:
        given = {k: v for k, v in g.items() if k in family.names and v is not None}
        return family.gains_from_mapping(given) if given else None
    return Gains(tuple(g.get("c") or PAPER_GAINS[:4]), tuple(g.get("lambda") or PAPER_GAINS[4:6]),
                 tuple(g.get("epsilon") or PAPER_GAINS[6:8]))

def limits_of(lim):
    """The :class:`dobtune.tune.Limits` of a validated ``limits`` mapping (requirements absent: off)."""
    from dobtune.tune import Limits

    return Limits(lim["travel"], lim["force"], lim["tire_load"],
                  **{k: lim.get(k) or (False if k == "tire_contact" else None) for k in REQUIREMENTS})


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
            raise InputError("the file is missing", key="road.file", expected="an existing CSV file", found=repr(kw["file"]))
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
