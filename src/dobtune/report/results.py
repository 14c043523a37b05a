"""Reading a study's stored results (manifest, resolved study, point files) with integrity
checks: :class:`StoredResults`, :func:`load_results`, and the report's progress lines."""
from __future__ import annotations

import contextlib
import json
import os
import re
import sys
import threading
import time
from dataclasses import dataclass, field

from dobtune.errors import InputError
from dobtune.study import expand_sweep
from dobtune.study.records import PointResult

REPORT_DIR = "report"
#: units of the sweep keys users commonly sweep (others are shown without a unit)
KEY_UNITS = {"limits.travel": "m", "limits.force": "N", "vehicle.body_mass": "kg",
             "vehicle.wheel_mass": "kg", "vehicle.spring_stiffness": "N/m",
             "vehicle.tire_stiffness": "N/m", "vehicle.damping": "N s/m"}
#: limit keys whose sweep makes the objective-versus-travel front meaningful
PARETO_KEYS = ("limits.travel", "limits.force")
#: tuning outcomes whose re-simulated design is shown (unconverged and infeasible: flagged)
SHOWN_TUNED = ("optimal", "unconverged", "infeasible")
_STALE = re.compile(r"^(gains|metrics|comparison|bound|stationary|front)\.(csv|md|tex|json|csv\.json)$"
                    r"|^response_.*\.(png|pdf|svg|json|csv|txt)$"
                    r"|^(responses|force|disturbance|sweep|pareto|tradeoff|overlay|front)_.*\.(png|pdf|svg|txt)$"
                    r"|^\.tmp-.*\.(png|pdf|svg|csv|md|tex|json|txt)$")  # a write a killed process left


# ---------------------------------------------------------------------------------------------
# Reading stored results
# ---------------------------------------------------------------------------------------------

@dataclass
class StoredResults:
    """What a results folder holds, read once.

    Attributes
    ----------
    directory : str
    manifest : dict
    study : dict
        The resolved study (``study.resolved.yaml``).
    points : list of StoredPoint
        The stored points in manifest order, each with its manifest layout.
    missing : list of str
        Manifest entries without a readable, matching point file (label: why).
    unreadable : list of str
        The same entries naming their file: ``<path>: <label>: why``, one per missing,
        corrupt or mismatched point file.
    """

    directory: str
    manifest: dict
    study: dict
    points: list
    missing: list = field(default_factory=list)
    unreadable: list = field(default_factory=list)

    @property
    def provenance(self):
        """Study name, study hash, versions and commit, from the manifest."""
        m = self.manifest
        return {"study": m.get("study"), "study_hash": m.get("study_hash"), "dobtune": m.get("dobtune"),
                "casadi": m.get("casadi"), "git_commit": m.get("git_commit"),
                "run_finished": m.get("finished"), "run_status": m.get("status")}

    def provenance_text(self):
        """One line: study, hash, versions."""
        p = self.provenance
        return (f"study {p['study']} (study hash {p['study_hash']}), dobtune {p['dobtune']}, "
                f"CasADi {p['casadi']}")

    @property
    def sweep_keys(self):
        """Swept dotted keys, in the study's order."""
        keys = []
        for combo in expand_sweep(self.study):
            keys += [k for k in combo if k not in keys]
        return keys


@dataclass(frozen=True)
class StoredPoint:
    """A stored point (:class:`~dobtune.study.records.PointResult`) where the manifest lays it out:
    sweep case, its overrides, scenario and controller name (points that are the same
    configuration share one file and appear once per manifest entry)."""

    record: PointResult
    case: int
    overrides: dict
    scenario: str
    controller: str

    @property
    def spec(self):
        return self.record.spec

    @property
    def hash(self):
        return self.record.spec.hash

    @property
    def status(self):
        return self.record.status

    @property
    def mode(self):
        return self.record.mode

    @property
    def result(self):
        return self.record.result


def _read_json(path, what):
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except OSError as err:
        raise InputError(source=path, expected=what, found=err.strerror or "unreadable") from None
    except ValueError as err:
        raise InputError(source=path, expected=what, found=f"invalid JSON ({err})") from None


def _read_study(directory):
    import yaml

    path = os.path.join(directory, "study.resolved.yaml")
    try:
        with open(path, encoding="utf-8") as fh:
            doc = yaml.safe_load(fh)
    except OSError as err:
        raise InputError(source=path, expected="the resolved study written by dobtune run",
                         found=err.strerror or "unreadable") from None
    except yaml.YAMLError:
        raise InputError(source=path, expected="the resolved study (YAML)", found="invalid YAML") from None
    if not isinstance(doc, dict):
        raise InputError(source=path, expected="a mapping", found=type(doc).__name__)
    return doc


def load_results(directory, progress=None):
    """Read a study's results folder (no simulation).

    Parameters
    ----------
    directory : str
        ``<results root>/<study>``, holding ``manifest.json``.
    progress : ReportProgress, optional
        Told after each point file read.

    Returns
    -------
    StoredResults
    """
    mpath = os.path.join(directory, "manifest.json")
    manifest = _read_json(mpath, "the manifest written by dobtune run")
    entries = manifest.get("points") if isinstance(manifest, dict) else None
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise InputError(source=mpath, expected="the manifest written by dobtune run (a points list)",
                         found="another JSON document")
    study = _read_study(directory)
    points, missing, unreadable, cache = [], [], [], {}
    for k, entry in enumerate(entries):
        if progress is not None:
            progress("reading point files", k, len(entries))
        path = os.path.join(directory, str(entry.get("file") or f"points/{entry.get('hash')}.json"))
        if path not in cache:
            try:
                cache[path] = _read_json(path, "a point result")
            except InputError as err:
                cache[path] = err
        doc = cache[path]
        why = _point_problem(doc, entry, path)
        if why:
            missing.append(f"{entry.get('label')}: {why}")
            unreadable.append(f"{path}: point '{entry.get('label')}': {why}")
            continue
        # the manifest entry says which case, scenario and controller it is (entries that are
        # the same point share one file); the point file says the same for its first entry
        src = entry if "controller" in entry and "case" in entry else doc
        points.append(StoredPoint(PointResult.from_dict(doc), case=src["case"],
                                  overrides=src.get("overrides") or {}, scenario=src["scenario"],
                                  controller=src["controller"]))
    return StoredResults(directory, manifest, study, points, missing, unreadable)


_POINT_KEYS = ("hash", "status", "mode", "case", "scenario", "controller")


def _point_problem(doc, entry, path):
    """Why a stored point cannot be used for its manifest entry (None: it can)."""
    if isinstance(doc, InputError):
        if not os.path.exists(path):
            return "the result file is missing (not run yet)"
        return f"unreadable ({doc.found})"
    if not isinstance(doc, dict) or any(k not in doc for k in _POINT_KEYS):
        return "corrupt (not a point result: " + ("missing " + ", ".join(
            k for k in _POINT_KEYS if k not in doc) if isinstance(doc, dict) else type(doc).__name__) + ")"
    if doc.get("hash") != entry.get("hash"):
        return "result file of another configuration"
    return None


class ReportProgress:
    """A progress line on ``stream`` once the report has taken more than a second, then at
    most one a second: ``report: <stage> k/n, elapsed s`` (``report: <stage>, elapsed s`` every
    few seconds from :meth:`during`, while one long step runs)."""

    def __init__(self, stream=None, clock=time.monotonic, after=1.0):
        self.stream, self.clock, self.after = stream or sys.stderr, clock, after
        self.start = clock()
        self.last = None
        self._lock = threading.Lock()

    def __call__(self, stage, done=None, total=None, every=1.0):
        with self._lock:
            now = self.clock()
            if now - self.start < self.after or (self.last is not None and now - self.last < every):
                return
            self.last = now
            count = f" {done}/{total}" if done is not None else ""
            print(f"report: {stage}{count}, elapsed {now - self.start:.0f} s", file=self.stream, flush=True)

    @contextlib.contextmanager
    def during(self, stage, every=5.0, poll=0.2):
        """While the block runs, a line for ``stage`` once the report has taken more than a
        second and then every ``every`` seconds."""
        stop = threading.Event()

        def beat():
            while not stop.wait(poll):
                self(stage, every=every)

        thread = threading.Thread(target=beat, name="report-progress", daemon=True)
        thread.start()
        try:
            yield
        finally:
            stop.set()
            thread.join()
