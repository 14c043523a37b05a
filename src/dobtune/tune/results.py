"""What a tuning returns: one start's run, the verified result, its status.

Imports the base, model and sim layers and tune.problem / tune.settings.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, asdict

from dobtune import GAIN_NAMES, __version__, _casadi
from dobtune.model.design import Gains
from dobtune.tune.problem import TuningProblem
from dobtune.tune.settings import SolverSettings

STATUS_OPTIMAL, STATUS_INFEASIBLE, STATUS_FAILED = "optimal", "infeasible", "failed"
#: a verified feasible design that no start converged to (IPOPT ran out of iterations or time)
STATUS_UNCONVERGED = "unconverged"
#: IPOPT return statuses that count as a converged start
CONVERGED_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: a gain within this fraction (relative) of a bound of its search box is reported as at it
AT_BOUND_RTOL = 1e-3


def at_bounds(problem, gains):
    """The free gains of ``problem`` on a bound of their search box: {name: 'lower' | 'upper'}.

    ``gains`` is a full gain vector (GAIN_NAMES order) or a {name: value} mapping. A gain is at a
    bound when it is within :data:`AT_BOUND_RTOL` (relative) of it: the optimum would go further
    if the box let it.
    """
    values = gains if isinstance(gains, dict) else dict(zip(problem.family.names, gains))
    out = {}
    for name in problem.free:
        v = values.get(name)
        if v is None or not math.isfinite(v):
            continue
        lo, hi = problem.bound(name)
        width = max(abs(lo), abs(hi))  # a signed box or one ending at 0: relative to its size
        if abs(v - lo) <= AT_BOUND_RTOL * (abs(lo) or width):
            out[name] = "lower"
        elif abs(v - hi) <= AT_BOUND_RTOL * (abs(hi) or width):
            out[name] = "upper"
    return out


@dataclass
class StartResult:
    """One multi-start run."""

    status: str
    objective: float
    iterations: int
    seconds: float
    violation: float
    gains: list
    start: list
    index: int = -1
    #: the names of the gain vector's entries (the family's parameters)
    names: tuple = GAIN_NAMES

    @property
    def converged(self):
        """IPOPT reported success or an acceptable level, and its end point is the result (not
        a start kept because the end point was worse)."""
        return self.status in CONVERGED_STATUSES

    @property
    def feasible(self):
        return math.isfinite(self.violation) and self.violation <= 1e-6 and math.isfinite(self.objective)

    def as_dict(self):
        f = self.objective if math.isfinite(self.objective) else None
        return {"index": self.index, "status": self.status, "objective": f, "iterations": self.iterations,
                "seconds": round(self.seconds, 3),
                "violation": self.violation if math.isfinite(self.violation) else None,
                "gains": dict(zip(self.names, self.gains))}


@dataclass
class ImplementedSummary:
    """What a tuning through an implementation adds to its :class:`TuningResult`.

    Attributes
    ----------
    implementation : str
        The implementation's name.
    tuning : dict
        The :class:`~dobtune.tune.sampled.ImplementedTuning` (cars, certificate rate, loop limits).
    objective_check : float
        The objective recomputed on fresh numpy loops (nan when a car is unstable).
    acc_rms, acc_rms_passive, acc_rms_ideal : float or None
        The nominal car's acc RMS through the implementation, the passive car's, the ideal loop's.
    ladder : list of dict
        The ladder's rungs the implementation contains (:meth:`Rung.as_dict`).
    theorem_note : str
        Why the theorem's conditions are off by default under an implementation.
    """

    implementation: str
    tuning: dict
    objective_check: float
    acc_rms: float | None
    acc_rms_passive: float | None
    acc_rms_ideal: float | None
    ladder: list
    theorem_note: str


@dataclass
class TuningResult:
    """A tuned design, verified, with the settings that produced it.

    Attributes
    ----------
    status : {'optimal', 'unconverged', 'infeasible', 'failed'}
        optimal: the best start converged (IPOPT success or acceptable level) and passed the
        verification; unconverged: verified and within the limits, but no start converged to it.
    gains : Gains or FamilyGains
    metrics : dict or None
        From the independent re-simulation.
    constraints : dict
        name -> {'value', 'limit'} from the re-simulation.
    starts : list of StartResult
    best : StartResult or None
    evaluation : Evaluation
        The independent re-simulation (fresh integrator; its own tighter check inside).
    message : str
    problem : TuningProblem
    settings : SolverSettings
    seconds : float
    """

    status: str
    gains: Gains
    metrics: dict | None
    constraints: dict
    starts: list
    best: object
    evaluation: object
    message: str
    problem: TuningProblem
    settings: SolverSettings
    seconds: float
    theorem_conditions: bool | None = None
    scenario_results: list = field(default_factory=list)
    starts_skipped: int = 0
    #: the achieved requirement values (dobtune.tune.verify.achieved; through an implementation a
    #: list, one per scenario), None without a design
    requirements: dict | list | None = None
    #: what a tuning through an implementation adds (None: the ideal loop's tuning)
    implemented: ImplementedSummary | None = None
    #: one-line notes on what the result can say, each with its fix (dobtune.tune.judge)
    notes: list = field(default_factory=list)

    @property
    def at_bounds(self):
        """Free gains of the result on a bound of their search box: {name: 'lower' | 'upper'}."""
        if not self.evaluation:
            return {}
        return at_bounds(self.problem, self.evaluation.loop.design.vector(self.gains))

    def time_budget(self):
        """The time budget and what it did, or None without one."""
        if self.settings.max_seconds is None:
            return None
        return {"max_seconds": self.settings.max_seconds, "starts_run": len(self.starts),
                "starts_skipped": self.starts_skipped,
                "exceeded": self.starts_skipped > 0 or any("WallTime" in s.status for s in self.starts)}

    def _implemented_dict(self):
        """The JSON of a tuning through an implementation (`tune --implementation --json`)."""
        pb, s = self.problem, self.implemented
        return {"controller": pb.controller, "coordinates": pb.coordinates,
                **({"levelling": pb.levelling} if pb.levelling is not None else {}), "status": self.status,
                "message": self.message, "gains": self.evaluation.gains_dict(),
                "gain_vector": [float(v) for v in self.best.gains], "objective": self.best.objective,
                "objective_check": s.objective_check, "aggregate": pb.aggregate, "theorem": pb.theorem,
                "theorem_note": s.theorem_note, "implementation": s.implementation, "tuning": s.tuning,
                "acc_rms": s.acc_rms, "acc_rms_passive": s.acc_rms_passive, "acc_rms_ideal": s.acc_rms_ideal,
                "ideal_metrics": self.metrics, "metrics": self.metrics, "scenarios": self.scenario_results,
                "ladder": s.ladder, "constraints": self.constraints, "starts": [r.as_dict() for r in self.starts],
                **({"requirements": self.requirements} if self.requirements else {}),
                "seconds": round(self.seconds, 3)}

    def as_dict(self):
        if self.implemented is not None:
            return self._implemented_dict()
        pb = self.problem
        return {"controller": pb.controller, "coordinates": pb.coordinates,
                **({"levelling": pb.levelling} if pb.levelling is not None else {}), "status": self.status,
                "message": self.message,
                "gains": self.evaluation.gains_dict() if self.evaluation else None,
                "at_bounds": self.at_bounds,
                "metrics": self.metrics, "constraints": self.constraints,
                "theorem_conditions": self.theorem_conditions,
                "diagnostics": self.evaluation.assessment.diagnostics.as_dict() if self.evaluation else None,
                "starts": [s.as_dict() for s in self.starts],
                "scenarios": self.scenario_results,
                "aggregate": pb.aggregate,
                "time_budget": self.time_budget(),
                "notes": list(self.notes),
                # a result of a problem without requirements is stored exactly as before them
                **({"requirements": self.requirements}
                   if pb.limits.requirements() or pb.any_stationary else {}),
                "seconds": round(self.seconds, 3),
                # the number of processes never changes the result, so a stored result does not
                # depend on how it was run (an interrupted and rerun study equals an uninterrupted one)
                "settings": {"problem": pb.describe(),
                             "solver": {k: v for k, v in asdict(self.settings).items() if k != "jobs"},
                             "dobtune": __version__, "casadi": _casadi.CASADI_VERSION}}
