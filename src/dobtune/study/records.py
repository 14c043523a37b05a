"""The typed seam between the study runner and the report: what a point is (:class:`PointSpec`),
what it produced (:class:`PointResult`, its trajectories as :class:`~dobtune.sim.trajectory.Trajectory`)
and what a report prints of it beyond that (:class:`Derived`).

A stored point file (``points/<hash>.json``) is exactly ``PointResult.to_dict()`` written as JSON,
and ``PointResult.from_dict`` reads it back: ``from_dict(d).to_dict() == d`` for every file the
runner writes. The file carries its format version under ``format`` (:data:`FORMAT`, the number
the point files have carried since they exist), so the stored JSON is unchanged by the types: the
golden test (tests/study/test_golden.py) compares it with the pre-restructure files.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field, fields

import numpy as np

from dobtune.analysis.response import Transmissibility
from dobtune.sim.trajectory import Trajectory

FORMAT = 1  # version of the stored point file; a change of its keys or meanings raises it
#: the keys of a stored document that hold wall-clock time (compute seconds, timestamps), at any depth
TIMING_KEYS = frozenset({"seconds", "started", "finished"})


def without_timing(doc):
    """``doc`` (a stored point or manifest mapping) without its :data:`TIMING_KEYS` at any depth:
    what two runs of the same point must agree on exactly."""
    if isinstance(doc, dict):
        return {k: without_timing(v) for k, v in doc.items() if k not in TIMING_KEYS}
    if isinstance(doc, list):
        return [without_timing(v) for v in doc]
    return doc


def clean(v):
    """JSON-safe copy: non-finite floats become strings, numpy scalars become Python."""
    if isinstance(v, dict):
        return {str(k): clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [clean(x) for x in v]
    if isinstance(v, np.ndarray):
        return clean(v.tolist())
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if math.isfinite(f) else ("inf" if f > 0 else "-inf" if f < 0 else "nan")
    if isinstance(v, np.integer):
        return int(v)
    return v


_clean = clean  # the name the modules of other developers still import (to go)


def content_hash(obj):
    """sha256 of the canonical JSON form, first 16 hex digits."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_json_default)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _json_default(v):
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return str(v)


def stored_trajectory(d):
    """The :class:`~dobtune.sim.trajectory.Trajectory` of a stored mapping (None stays None)."""
    return None if d is None else Trajectory.from_dict(d)


#: the one trajectory type (a name the report's figures still import)
TrajectoryRecord = Trajectory


@dataclass(frozen=True)
class PointSpec:
    """What a point is: its hash, labels and the resolved configuration it was computed from."""

    hash: str
    study: str
    case: int
    overrides: dict
    label: str
    scenario: str | None
    controller: str
    controller_type: str
    config: dict            # the point's resolved configuration (the study schema's shape)
    input_files: dict       # {path as written in the study: sha256 of its bytes}

    @classmethod
    def from_point(cls, point, study_name):
        """The spec of a :class:`dobtune.study.points.Point`."""
        return cls(hash=point.hash, study=study_name, case=point.case, overrides=_clean(point.overrides),
                   label=point.label, scenario=point.scenario["name"], controller=point.controller["name"],
                   controller_type=point.controller["type"], config=_clean(point.config),
                   input_files=point.input_files)

    def to_dict(self):
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, d):
        """The spec of a stored document (keys a damaged file lacks read as None; ``hash`` is required)."""
        return cls(**{f.name: d[f.name] if f.name == "hash" else d.get(f.name) for f in fields(cls)})


def _doc(design):
    return None if design is None else design.to_dict()


_OPTIONAL = ("scenario_evaluations", "implementation", "error", "derived")  # stored only when present

#: the fields of a stored design a report reads (None where the mapping has none)
STORED_DESIGN_FIELDS = ("gains", "coordinates", "metrics", "realizable", "status", "reason", "message",
                        "diagnostics", "theorem_conditions", "at_bounds", "requirements", "implementation",
                        "scenarios", "aggregate")


class StoredDesign:
    """One stored design, typed as a report reads it: a fixed point's evaluation (the
    `dobtune simulate --json` object), the published gains beside a tuned point (with their
    trajectory and requirement values), or a tuning's result (either method's).

    ``doc`` is the stored mapping itself (what :meth:`to_dict` gives back, key order included);
    the attributes of :data:`STORED_DESIGN_FIELDS` read its keys (None where it has none) and
    ``trajectory`` is its stored trajectory as a :class:`~dobtune.sim.trajectory.Trajectory`.
    ``get`` and ``[]`` read ``doc`` for the modules that still take a mapping. The fields are a
    view of ``doc``, not state of their own, so the two cannot disagree.
    """

    __slots__ = ("doc", "trajectory")

    def __init__(self, doc):
        self.doc = doc
        self.trajectory = stored_trajectory(doc.get("trajectory"))

    def __getattr__(self, name):
        if name in STORED_DESIGN_FIELDS:
            return self.doc.get(name)
        raise AttributeError(f"{type(self).__name__} has no field {name!r}")

    def __eq__(self, other):
        return isinstance(other, StoredDesign) and self.doc == other.doc

    __hash__ = None

    def __repr__(self):
        return f"StoredDesign({self.doc!r})"

    @classmethod
    def from_dict(cls, d):
        """The design of a stored mapping (None stays None; a StoredDesign is returned as it is)."""
        if d is None or isinstance(d, cls):
            return d
        return cls(d)

    def to_dict(self):
        return self.doc

    def get(self, key, default=None):
        return self.doc.get(key, default)

    def __getitem__(self, key):
        return self.doc[key]

    def __contains__(self, key):
        return key in self.doc

    def __bool__(self):
        return bool(self.doc)


#: version of a point's ``derived`` block (:class:`Derived`)
DERIVED_FORMAT = 1


@dataclass
class DesignData:
    """What a report prints of one shown design of a point beyond its stored result.

    Attributes
    ----------
    requirements : dict or None
        Every requirement value the report judges it on (static load, decay rate, least tire
        load, tire-load RMS, end state; :func:`dobtune.study.derived.requirement_values`); None
        when its point imposes none.
    transmissibility : Transmissibility or None
        On the scenario's car (None: refused there, or not drawn for this design).
    stationary : dict or None
        {iso8608 scenario of the study: stationary RMS metrics, None where refused}.
    active : list or None
        The bound limits a tuned design meets (:func:`dobtune.study.derived.bound_active`).
    """

    requirements: dict | None = None
    transmissibility: Transmissibility | None = None
    stationary: dict | None = None
    active: list | None = None

    def to_dict(self):
        out = {"requirements": self.requirements, "stationary": self.stationary, "active": self.active}
        if self.transmissibility is not None:
            out["transmissibility"] = self.transmissibility.to_dict()
        return {k: v for k, v in out.items() if v is not None}

    @classmethod
    def from_dict(cls, d):
        return cls(d.get("requirements"), Transmissibility.from_dict(d.get("transmissibility")),
                   d.get("stationary"), d.get("active"))


@dataclass
class Derived:
    """A point's ``derived`` block: :class:`DesignData` per shown design (role ``fixed``, ``paper``
    or ``tuned``) and of the passive car beside them (``reference``: its transmissibility on the
    scenario's car, its stationary values on the study's random roads); ``key``: the context it
    was computed in (:func:`dobtune.study.derived.context_key`)."""

    key: str
    designs: dict
    reference: DesignData
    format: int = DERIVED_FORMAT

    def design(self, role):
        """The :class:`DesignData` of ``role`` (an empty one when that design is not shown)."""
        return self.designs.get(role) or DesignData()

    def to_dict(self):
        return {"format": self.format, "key": self.key,
                "designs": {k: v.to_dict() for k, v in self.designs.items()}, "reference": self.reference.to_dict()}

    @classmethod
    def from_dict(cls, d):
        """The block :meth:`to_dict` stored (None stays None; another format reads as None: the
        report then asks for the study to be run again)."""
        if d is None or d.get("format") != DERIVED_FORMAT:
            return None
        return cls(d["key"], {k: DesignData.from_dict(v) for k, v in d["designs"].items()},
                   DesignData.from_dict(d.get("reference") or {}), d["format"])


@dataclass
class PointResult:
    """What a point produced, with the spec it was computed from.

    ``mode``: fixed | tuned | robust | error. ``status``: simulated | refused | unverified (fixed points), the
    tuning status (tuned and robust points) or error. ``result``: the evaluation (fixed) or the
    tuning result (``TuneResult.as_dict()``); ``paper``: the paper's gains evaluated on the same
    problem (tuned points), with its trajectory; ``scenario_evaluations``: a robust design on
    every scenario; ``implementation``: the design (fixed) or the tuned design run through the
    study's implementation (:func:`dobtune.analysis.implementation.assess`: verdict, spectral
    radius, margins, metrics), only when the study has one; ``derived``: what a report prints
    beyond these (:class:`Derived`, computed by the run after the points); ``seconds``: wall time
    of the point.
    """

    spec: PointSpec
    mode: str
    status: str
    result: StoredDesign | None = None
    paper: StoredDesign | None = None
    trajectory: Trajectory | None = None
    scenario_evaluations: list | None = None
    implementation: dict | None = None
    error: str | None = None
    derived: Derived | None = None
    seconds: float | None = None
    format: int = FORMAT
    extra: dict = field(default_factory=dict)  # keys of a stored file this version does not know

    def __post_init__(self):
        # the runner hands over mappings (JSON-safe): they are read as typed designs
        self.result = StoredDesign.from_dict(self.result)
        self.paper = StoredDesign.from_dict(self.paper)

    @classmethod
    def failed(cls, spec, error):
        return cls(spec, mode="error", status="error", error=error)

    @property
    def hash(self):
        return self.spec.hash

    @property
    def paper_trajectory(self):
        return None if self.paper is None else self.paper.trajectory

    def to_dict(self):
        """The stored point document (JSON-safe), keys in the order the runner has always written."""
        out = self.spec.to_dict()
        out["format"] = self.format
        out.update(mode=self.mode, status=self.status, result=_doc(self.result))
        if self.scenario_evaluations is not None:
            out["scenario_evaluations"] = self.scenario_evaluations
        if self.implementation is not None:
            out["implementation"] = self.implementation
        out["paper"] = _doc(self.paper)
        out["trajectory"] = None if self.trajectory is None else self.trajectory.to_dict()
        if self.error is not None:
            out["error"] = self.error
        if self.derived is not None:
            out["derived"] = self.derived.to_dict()
        out.update(self.extra)
        out["seconds"] = self.seconds
        return clean(out)

    @classmethod
    def from_dict(cls, d):
        known = {f.name for f in fields(PointSpec)} | {f.name for f in fields(cls)}
        return cls(spec=PointSpec.from_dict(d), mode=d.get("mode"), status=d.get("status"),
                   result=d.get("result"),
                   paper=d.get("paper"), trajectory=stored_trajectory(d.get("trajectory")),
                   scenario_evaluations=d.get("scenario_evaluations"),
                   implementation=d.get("implementation"), error=d.get("error"),
                   derived=Derived.from_dict(d.get("derived")), seconds=d.get("seconds"), format=d.get("format", FORMAT),
                   extra={k: v for k, v in d.items() if k not in known})
