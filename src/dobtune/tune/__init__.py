"""The tuning layer: the problem, method settings, the NLP, starts, solve, verification, results and the comparison.

May import: the base, model, sim and analysis layers; never study, report or cli (nor yaml, matplotlib, argparse).
"""
from __future__ import annotations

from dobtune.tune.comparison import ComparisonRow, comparison
from dobtune.tune.nlp import BACKOFF, RMS_QUADRATURE, TuningNLP
from dobtune.tune.problem import (DEFAULT_BOUNDS, OBJECTIVE_TERMS, THEOREM_MARGIN, REQUIREMENTS, REST_TOLERANCE, Limits, Scenario, TuningProblem, gains_used,
                                  scenario_objective)
from dobtune.tune.results import (AT_BOUND_RTOL, CONVERGED_STATUSES, STATUS_FAILED, STATUS_INFEASIBLE,
                                  STATUS_OPTIMAL, STATUS_UNCONVERGED, StartResult, TuningResult, at_bounds)
from dobtune.tune.settings import IpoptSettings, MultiStartSettings, SolverSettings, TranscriptionSettings
from dobtune.tune.solve import tune
from dobtune.tune.starts import PROJECTION_CAP, latin_hypercube, project, start_points
from dobtune.tune.verify import SAME_OPTIMUM_RTOL, VERIFY_RTOL, evaluate_scenarios

__all__ = ["AT_BOUND_RTOL", "BACKOFF", "CONVERGED_STATUSES", "DEFAULT_BOUNDS", "OBJECTIVE_TERMS",
           "PROJECTION_CAP", "RMS_QUADRATURE", "SAME_OPTIMUM_RTOL", "STATUS_FAILED", "STATUS_INFEASIBLE",
           "STATUS_OPTIMAL", "STATUS_UNCONVERGED", "THEOREM_MARGIN", "VERIFY_RTOL", "ComparisonRow",
           "IpoptSettings", "Limits", "REQUIREMENTS", "REST_TOLERANCE", "MultiStartSettings", "Scenario", "SolverSettings", "StartResult",
           "TranscriptionSettings", "TuningNLP", "TuningProblem", "TuningResult", "at_bounds", "comparison",
           "evaluate_scenarios", "gains_used", "latin_hypercube", "project", "scenario_objective", "start_points", "tune"]
