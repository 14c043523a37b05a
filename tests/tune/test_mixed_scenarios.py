"""Mixed problems: a time-domain scenario (the paper's bump) beside a stationary one (ISO C,
judged on its PSD) in one tuning, on the ideal loop and through an implementation.

References: each scenario's objective tuned alone (its own single-scenario NLP at the same
gains); the mixed problem's objective must be their mean (aggregate mean) or their maximum
(aggregate max), and each scenario must carry only its own rows.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dobtune.analysis.implementation import PRESETS
from dobtune.model.design import Gains
from dobtune.model.road import ISO8608, Bump
from dobtune.model.vehicle import Vehicle
from dobtune.tune import Limits, Scenario, SolverSettings, TuningProblem
from dobtune.tune.nlp import TuningNLP
from dobtune.tune.sampled import ImplementedTuning

ROAD = ISO8608(road_class="C", speed=20.0)
#: a design that runs through `typical` (the default dobc tuning through it, rounded)
SOFT = Gains((0.5, 0.5, 34.09, 177.8), (13.66, 1.0), (1000.0, 16.12))
LIMITS = Limits(tire_contact=True, tire_load_rms=1600.0, travel_rms=0.0133)
WK = (("acc_wk_rms", 1.0),)


def _mixed(aggregate="mean", **kw):
    car = Vehicle()
    return TuningProblem(controller="dobc", theorem=False, limits=LIMITS, aggregate=aggregate,
                         scenarios=(Scenario("bump", car, Bump()),
                                    Scenario("iso", car, ROAD, stationary=True, weights=WK)), **kw)


def _f(nlp, gains):
    """(objective, per-scenario objectives, constraint rows) of the NLP at a design."""
    vec = np.array(nlp.design.loop_vector(gains), dtype=float)
    w = nlp.to_w(vec[nlp.index])
    f, g = nlp.evaluate_fg(w)
    return float(f), np.asarray(nlp.evaluate_scenarios(w), dtype=float).ravel(), np.asarray(g, dtype=float).ravel()


def _alone(pb, k, build):
    """Scenario k of the mixed problem ``pb`` as a problem of its own (its limits, objective)."""
    sc = pb.scenario_list()[k]
    return build(replace(pb, scenarios=(), road=sc.road, stationary=sc.stationary,
                         weights=pb.weights_at(sc), limits=pb.scenario_limits(sc)))


@pytest.mark.parametrize("method", ["ideal", "typical"])
def test_mixed_objective_is_the_aggregate_of_the_scenarios_alone(method):
    """At the same gains the mixed problem's objective is the mean (or, aggregate max, the
    largest) of the scenarios' objectives tuned alone, each normalised by the passive car on its
    own scenario. The stationary scenario's is the same expression (1e-9). The bump's differs by
    the CVODES runs that the stationary scenario's acc_wk changes: the mixed problem integrates
    the Wk filter's states too (the passive car that normalises the bump, and on the ideal loop
    the bump itself), so the adaptive steps differ: measured 2e-8 (typical) and 6e-7 (ideal)
    relative, 1e-5 allowed (reltol 1e-8 over 3 s). The stationary one adds no
    peak or tire-contact row and no second stability certificate, and the bump no RMS row."""
    settings = SolverSettings(starts=0)
    if method == "ideal":
        def build(pb):
            return TuningNLP(pb, settings)
    else:
        spec = ImplementedTuning(PRESETS["typical"], mass_range=0.0)

        def build(pb):
            return spec(spec.robust_problem(pb), settings)
    pb = _mixed()
    mixed = build(pb)
    f, per, _ = _f(mixed, SOFT)
    alone = [_f(_alone(pb, k, build), SOFT)[0] for k in (0, 1)]
    assert abs(per[0] - alone[0]) <= 1e-5 * alone[0] and abs(per[1] - alone[1]) <= 1e-9 * alone[1]
    assert abs(f - np.mean(per)) <= 1e-12 * f
    names = [grp for grp, _, _ in mixed.groups]
    bump = [n for n in names if n.endswith("bump]") or n.endswith("bump, body mass +0%]")]
    iso = [n for n in names if "[iso" in n]
    assert all(n.split("[")[0] in ("tire_load_rms", "susp_travel_rms") for n in iso), iso
    assert {"tire_load_rms", "susp_travel_rms"} <= {n.split("[")[0] for n in iso}
    assert not any(n.split("[")[0] in ("tire_load_rms", "susp_travel_rms") for n in bump), bump
    assert any(n.startswith("tire_contact") for n in bump)
    if method == "typical":
        worst = build(_mixed("max"))
        assert abs(_f(worst, SOFT)[0] - max(alone)) <= 1e-9 * max(alone)


STUDY = """name: mixed
scenarios:
  - name: bump
  - name: iso
    road: {type: iso8608, road_class: C, speed: 20.0}
    stationary: true
    objective: {acc_wk_rms: 1.0}
controllers:
  - name: dobc-both
    type: dobc
    tune: {aggregate: max}
implementation: typical
objective: {acc_rms: 1.0}
limits: {tire_contact: true, tire_load_rms: 1600.0, travel_rms: 0.0133}
"""


def test_a_study_states_a_mixed_problem_through_an_implementation(tmp_path):
    """A study's bump + stationary ISO scenarios (`scenarios[].stationary`, `scenarios[].objective`)
    tuned together through `typical` make one robust point whose problem is the mixed one: each
    scenario with its own kind, objective and limits (the RMS limits on the stationary road, tire
    contact on the bump), crossed with body mass -20/0/+20% (6 scenarios, 3 certificates)."""
    from dobtune.study import load_study

    path = tmp_path / "mixed.yaml"
    path.write_text(STUDY)
    pts = load_study(str(path)).points()
    assert len(pts) == 1 and pts[0].robust
    pb = pts[0].objects["problem"]
    bump, iso = pb.scenario_list()
    assert pb.mixed and not pb.is_stationary(bump) and pb.is_stationary(iso) and pb.aggregate == "max"
    assert pb.weights_at(bump) == (("acc_rms", 1.0),) and pb.weights_at(iso) == WK
    assert pb.scenario_limits(bump).tire_contact and pb.scenario_limits(bump).tire_load_rms is None
    assert pb.scenario_limits(iso).travel_rms == 0.0133 and not pb.scenario_limits(iso).tire_contact
    robust = ImplementedTuning(PRESETS["typical"]).robust_problem(pb)
    assert [sc.stationary for sc in robust.scenario_list()] == [False] * 3 + [True] * 3
    # without `stationary` the random road is a time-domain scenario through the implementation
    # (the road held linearly between knots, docs/implementation.md)
    path.write_text(STUDY.replace("    stationary: true\n", ""))
    (pt,) = [p for p in load_study(str(path)).points() if p.robust]
    assert not any(pt.objects["problem"].is_stationary(sc) for sc in pt.objects["problem"].scenario_list())
