"""The typed seam between the study runner and the report: what a point is (:class:`PointSpec`),
what it produced (:class:`PointResult`) and its sampled trajectory (:class:`TrajectoryRecord`).

A stored point file (``points/<hash>.json``) is exactly ``PointResult.to_dict()`` written as JSON,
and ``PointResult.from_dict`` reads it back: ``from_dict(d).to_dict() == d`` for every file the
runner writes. The file carries its format version under ``format`` (:data:`FORMAT`, the number
the point files have carried since they exist), so the stored JSON is unchanged by the types: the
golden test (tests/test_golden.py) compares it with the pre-restructure files.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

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


def _clean(v):
    """JSON-safe copy: non-finite floats become strings, numpy scalars become Python."""
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, np.ndarray):
        return _clean(v.tolist())
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if math.isfinite(f) else ("inf" if f > 0 else "-inf" if f < 0 else "nan")
    if isinstance(v, np.integer):
        return int(v)
    return v


@dataclass(frozen=True)
class TrajectoryRecord:
    """A stored trajectory: time (s), road height (m) and named signals, 7 significant digits.

    ``from_trajectory`` takes a :class:`dobtune.sim.trajectory.Trajectory`; its stored form is
    the trajectory's own :meth:`~dobtune.sim.trajectory.Trajectory.to_dict`.
    """

    time: list
    road: list
    signals: dict

    @classmethod
    def from_trajectory(cls, traj):
        if traj is None:
            return None
        return cls.from_dict(traj.to_dict())

    def to_dict(self):
        return {"time": self.time, "road": self.road, "signals": self.signals}

    @classmethod
    def from_dict(cls, d):
        return None if d is None else cls(d["time"], d["road"], d["signals"])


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


_OPTIONAL = ("scenario_evaluations", "implementation", "error")  # stored only when present


@dataclass
class PointResult:
    """What a point produced, with the spec it was computed from.

    ``mode``: fixed | tuned | robust | error. ``status``: simulated | refused | unverified (fixed points), the
    tuning status (tuned and robust points) or error. ``result``: the evaluation (fixed) or the
    tuning result (``TuneResult.as_dict()``); ``paper``: the paper's gains evaluated on the same
    problem (tuned points), with its trajectory; ``scenario_evaluations``: a robust design on
    every scenario; ``implementation``: the design (fixed) or the tuned design run through the
    study's implementation (:func:`dobtune.analysis.implementation.assess`: verdict, spectral
    radius, margins, metrics), only when the study has one; ``seconds``: wall time of the point.
    """

    spec: PointSpec
    mode: str
    status: str
    result: dict | None = None
    paper: dict | None = None
    trajectory: TrajectoryRecord | None = None
    scenario_evaluations: list | None = None
    implementation: dict | None = None
    error: str | None = None
    seconds: float | None = None
    format: int = FORMAT
    extra: dict = field(default_factory=dict)  # keys of a stored file this version does not know

    @classmethod
    def failed(cls, spec, error):
        return cls(spec, mode="error", status="error", error=error)

    @property
    def hash(self):
        return self.spec.hash

    @property
    def paper_trajectory(self):
        return TrajectoryRecord.from_dict((self.paper or {}).get("trajectory"))

    def to_dict(self):
        """The stored point document (JSON-safe), keys in the order the runner has always written."""
        out = self.spec.to_dict()
        out["format"] = self.format
        out.update(mode=self.mode, status=self.status, result=self.result)
        if self.scenario_evaluations is not None:
            out["scenario_evaluations"] = self.scenario_evaluations
        if self.implementation is not None:
            out["implementation"] = self.implementation
        out["paper"] = self.paper
        out["trajectory"] = None if self.trajectory is None else self.trajectory.to_dict()
        if self.error is not None:
            out["error"] = self.error
        out.update(self.extra)
        out["seconds"] = self.seconds
        return _clean(out)

    @classmethod
    def from_dict(cls, d):
        known = {f.name for f in fields(PointSpec)} | {f.name for f in fields(cls)}
        return cls(spec=PointSpec.from_dict(d), mode=d.get("mode"), status=d.get("status"),
                   result=d.get("result"),
                   paper=d.get("paper"), trajectory=TrajectoryRecord.from_dict(d.get("trajectory")),
                   scenario_evaluations=d.get("scenario_evaluations"),
                   implementation=d.get("implementation"), error=d.get("error"),
                   seconds=d.get("seconds"), format=d.get("format", FORMAT),
                   extra={k: v for k, v in d.items() if k not in known})
