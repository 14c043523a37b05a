"""Robust multi-scenario tuning: the NLP's per-scenario objectives, their aggregate and its
gradient, shared integrators, and the robust study (runner points, report tables, summary).

Independent references: per-scenario objectives recomputed here from ``evaluate`` (a fresh
closed loop per scenario: the design on the nominal car, the plant a variant) and the passive
car's value on the same scenario as normaliser; central finite differences for gradients;
max/mean and the summary's percentages recomputed from the stored point files.
"""
from __future__ import annotations

import json
import math
import os
import re

import casadi as ca
import numpy as np
import pytest
import yaml

from dobtune import GAIN_NAMES
from dobtune.model.design import Gains
from dobtune.sim.evaluation import evaluate
from dobtune.report import write_report
from dobtune.model.road import ISO8608, Bump, SmoothStep
from dobtune.study.runner import run_study
from dobtune.sim.simulate import SimOptions
from dobtune.study import load_study
from dobtune.tune import Scenario, SolverSettings, TuningNLP, TuningProblem
from dobtune.model.vehicle import Vehicle
from testkit import SHIPPED_STUDIES_DIR, read_points

STUDY = os.path.join(SHIPPED_STUDIES_DIR, "robust_iso_roads.yaml")

#: Forward sensitivities through CVODES are not error-controlled in the NLP (fsens_err_con off),
#: so their accuracy follows the state tolerances: at reltol 1e-10 / abstol 1e-12 the
#: single-scenario gradient already differs from central differences by ~2e-4; at 1e-12 / 1e-14
#: (as tests/tune/test_tune.py) by ~1e-6. The tighter setting is used for the 1e-4 gradient check.
TIGHT = SimOptions(t_end=2.0, dt=1e-3, reltol=1e-12, abstol=1e-14)
WEIGHTS = (("acc_wk_rms", 1.0), ("tire_load_rms", 0.5))
DESIGN = (40.0, 40.0, 40.0, 40.0, 200.0, 200.0, 1.0, 1.0)  # computable dobc, scaled coordinates
FD_STEP = 1e-4   # in log-gain space
GRAD_RTOL = 1e-4  # max_i |J_ad - J_fd| <= GRAD_RTOL * max_i |J_fd|
MASS_FACTORS = (0.8, 1.0, 1.2)

NOMINAL = Vehicle(Mb=290.0, Mus=59.0, Ka=16812.0, Kt=190000.0, Ca=1000.0, name="paper")


def _mass_scenarios(road):
    return tuple(Scenario(f"mass{f:g}", NOMINAL.scaled(Mb=f), road) for f in MASS_FACTORS)


def _independent_objective(scenario, gains, options, weights=WEIGHTS):
    """sum of w_t * term_t(design) / term_t(passive), both evaluated afresh on the scenario."""
    weighting = "wk" if any(t == "acc_wk_rms" for t, _ in weights) else None
    ev = evaluate("dobc", gains, "scaled", vehicle=NOMINAL, plant=scenario.vehicle, road=scenario.road,
                  options=options, weighting=weighting)
    pa = evaluate("passive", vehicle=NOMINAL, plant=scenario.vehicle, road=scenario.road, options=options,
                  weighting=weighting)
    assert ev.realizable and pa.realizable
    return sum(w * ev.metrics[t] / pa.metrics[t] for t, w in weights)


@pytest.fixture(scope="module")
def nlps():
    """The 3-car bump problem, aggregated by mean and by max (built once)."""
    out = {}
    for agg in ("mean", "max"):
        pb = TuningProblem(controller="dobc", coordinates="scaled", vehicle=NOMINAL, options=TIGHT,
                           weights=WEIGHTS, scenarios=_mass_scenarios(Bump()), aggregate=agg)
        out[agg] = TuningNLP(pb, SolverSettings())
    return out


@pytest.fixture(scope="module")
def w0(nlps):
    nlp = nlps["mean"]
    assert nlp.free == GAIN_NAMES
    return np.log(np.array(DESIGN))


@pytest.fixture(scope="module")
def independent(w0):
    gains = Gains.from_vector(np.exp(w0))
    return np.array([_independent_objective(sc, gains, TIGHT) for sc in _mass_scenarios(Bump())])


def test_scenario_objectives_equal_independent_evaluations(nlps, w0, independent):
    for agg, nlp in nlps.items():
        f_s = np.array(nlp.evaluate_scenarios(w0), dtype=float).ravel()
        assert nlp.scenario_names == [f"mass{f:g}" for f in MASS_FACTORS]
        np.testing.assert_allclose(f_s, independent, rtol=1e-6, atol=0)
    # the three cars really differ (otherwise the test could not see a mix-up)
    assert np.ptp(independent) > 1e-3 * np.mean(independent)


def test_aggregate_is_the_mean_or_the_max(nlps, w0, independent):
    f_mean = float(nlps["mean"].evaluate_fg(w0)[0])
    f_max = float(nlps["max"].evaluate_fg(w0)[0])
    assert f_mean == pytest.approx(np.mean(independent), rel=1e-6)
    assert f_max == pytest.approx(np.max(independent), rel=1e-6)
    f_s = np.array(nlps["max"].evaluate_scenarios(w0), dtype=float).ravel()
    assert f_max == pytest.approx(np.max(f_s), rel=1e-14)


@pytest.mark.parametrize("agg", ["mean", "max"])
def test_gradient_of_the_aggregate_matches_central_differences(nlps, w0, agg):
    nlp = nlps[agg]
    W = ca.MX.sym("w", len(w0))
    grad = ca.Function("grad", [W], [ca.jacobian(nlp.evaluate_fg(W)[0], W)])
    J = np.array(grad(w0), dtype=float).ravel()
    fd = np.empty(len(w0))
    for i in range(len(w0)):
        e = np.zeros(len(w0))
        e[i] = FD_STEP
        fd[i] = (float(nlp.evaluate_fg(w0 + e)[0]) - float(nlp.evaluate_fg(w0 - e)[0])) / (2 * FD_STEP)
    assert np.max(np.abs(J - fd)) <= GRAD_RTOL * np.max(np.abs(fd)), (J, fd)
    if agg == "max":
        # the worst scenario is unique here, so the max is differentiable at w0
        f_s = np.sort(np.array(nlp.evaluate_scenarios(w0), dtype=float).ravel())
        assert f_s[-1] - f_s[-2] > 1e3 * FD_STEP * np.max(np.abs(fd))


def test_scenarios_on_one_road_share_one_closed_loop(nlps):
    nlp = nlps["mean"]
    loops = [nlp.loops[k] for k in range(len(MASS_FACTORS))]
    assert all(lp is loops[0] for lp in loops)
    assert nlp.loop is loops[0]


def test_interleaved_roads_map_back_to_their_scenarios():
    """Two roads x two cars, listed road-car interleaved: one loop per road, shared by its cars,
    and each scenario's objective is the independent evaluation of that scenario."""
    opts = SimOptions(t_end=1.5, dt=1e-3, reltol=1e-10, abstol=1e-12)
    light, heavy = NOMINAL.scaled(Mb=0.8), NOMINAL.scaled(Mb=1.2)
    bump, step = Bump(height=0.04), SmoothStep(height=0.03, start=0.3, rise=0.1)
    scen = (Scenario("bump-light", light, bump), Scenario("step-light", light, step),
            Scenario("bump-heavy", heavy, bump), Scenario("step-heavy", heavy, step))
    weights = (("acc_rms", 1.0), ("tire_load_rms", 0.25))
    pb = TuningProblem(controller="dobc", coordinates="scaled", vehicle=NOMINAL, options=opts,
                       weights=weights, scenarios=scen, aggregate="max")
    nlp = TuningNLP(pb, SolverSettings())
    assert nlp.loops[0] is nlp.loops[2] and nlp.loops[1] is nlp.loops[3]
    assert nlp.loops[0] is not nlp.loops[1]
    assert nlp.loops[0].road == bump and nlp.loops[1].road == step
    w = np.log(np.array(DESIGN))
    f_s = np.array(nlp.evaluate_scenarios(w), dtype=float).ravel()
    gains = Gains.from_vector(np.exp(w))
    ref = np.array([_independent_objective(sc, gains, opts, weights) for sc in scen])
    np.testing.assert_allclose(f_s, ref, rtol=1e-6, atol=0)
    assert len(set(np.round(ref, 6))) == 4


# ---------------------------------------------------------------------------------------------
# The shipped study, reduced budget
# ---------------------------------------------------------------------------------------------

def _shipped():
    """The shipped study file read with plain yaml (not dobtune's loader): scenarios by name and
    the objective weights."""
    with open(STUDY, encoding="utf-8") as fh:
        doc = yaml.safe_load(fh)
    return {sc["name"]: sc for sc in doc["scenarios"]}, dict(doc["objective"])


SHIPPED_SCENARIOS, SHIPPED_OBJECTIVE = _shipped()
SCENARIO_NAMES = list(SHIPPED_SCENARIOS)
REDUCED_T, REDUCED_DT, REDUCED_COMPONENTS = 1.0, 0.01, 10
#: 0 space-filling starts (the paper's gains projected, plus the warm start where the study asks
#: for one), 1 IPOPT iteration, a 1 s horizon on a 10 ms grid, 10 sinusoids per road; the force
#: limit is raised so that the start is feasible and every robust point is a verified design
#: with a robust table entry ('unconverged': one iteration converges no start).
REDUCED = [("solver.starts", 0), ("solver.max_iter", 1), ("limits.force", 1.0e4),
           ("outputs.figures", [])]
for _n in SCENARIO_NAMES:
    REDUCED += [(f"scenarios.{_n}.t_end", REDUCED_T), (f"scenarios.{_n}.dt", REDUCED_DT),
                (f"scenarios.{_n}.road.components", REDUCED_COMPONENTS)]


@pytest.fixture(scope="module")
def reduced_run(tmp_path_factory):
    study = load_study(STUDY, overrides=REDUCED)
    man = run_study(study, str(tmp_path_factory.mktemp("robust")), progress=False)
    paths = write_report(man["dir"])
    with open(os.path.join(man["dir"], "report", "robust.json"), encoding="utf-8") as fh:
        table = json.load(fh)
    return {"dir": man["dir"], "manifest": man, "points": read_points(man["dir"]), "table": table,
            "paths": paths}


def _robust_points(points):
    return {h: p for h, p in points.items() if p.get("scenario_evaluations") is not None}


def _expected_objectives(points):
    """{point hash: {scenario: objective}} recomputed from the point files: for each scenario,
    sum of w_t * term_t(design) / term_t(passive point of the same scenario)."""
    passive = {p["scenario"]: p["result"]["metrics"] for p in points.values()
               if p["controller_type"] == "passive"}
    out = {}
    for h, p in _robust_points(points).items():
        out[h] = {e["name"]: sum(w * e["metrics"][t] / passive[e["name"]][t]
                                 for t, w in SHIPPED_OBJECTIVE.items() if w)
                  for e in p["scenario_evaluations"]}
    return out


def test_every_robust_design_is_evaluated_on_all_six_scenarios(reduced_run):
    assert len(SCENARIO_NAMES) == 6
    points = reduced_run["points"]
    robust = _robust_points(points)
    assert sorted(p["controller"] for p in robust.values()) == ["dobc-mean", "dobc-nominal", "dobc-worst"]
    expected = _expected_objectives(points)
    for h, p in robust.items():
        assert p["status"] in ("optimal", "unconverged"), p["result"]["message"]
        evs = p["scenario_evaluations"]
        assert [e["name"] for e in evs] == SCENARIO_NAMES
        for e in evs:
            assert e["status"] == "simulated"
            assert math.isfinite(e["metrics"]["acc_wk_rms"]) and e["metrics"]["acc_wk_rms"] > 0
            assert e["objective"] == pytest.approx(expected[h][e["name"]], rel=1e-9)
        tuned = [s["name"] for s in p["result"]["scenarios"]]
        assert tuned == (["C-nominal"] if p["controller"] == "dobc-nominal" else SCENARIO_NAMES)
        assert p["result"]["aggregate"] == ("max" if p["controller"] == "dobc-worst" else "mean")
    passive = [p for p in points.values() if p["controller_type"] == "passive"]
    assert sorted(p["scenario"] for p in passive) == sorted(SCENARIO_NAMES)


def test_stored_scenario_evaluation_is_the_design_on_that_car_and_road(reduced_run):
    """One stored entry recomputed from the study file's numbers (read with plain yaml): the
    dobc-worst design on C-heavy, and its objective against the passive car there."""
    p = next(p for p in _robust_points(reduced_run["points"]).values() if p["controller"] == "dobc-worst")
    g = p["result"]["gains"]
    gains = Gains(tuple(g["c"]), tuple(g["lambda"]), tuple(float(x) for x in g["epsilon"]))
    spec = SHIPPED_SCENARIOS["C-heavy"]
    road_kw = {k: v for k, v in spec["road"].items() if k != "type"}
    road_kw["components"] = REDUCED_COMPONENTS
    assert spec["road"]["type"] == "iso8608"
    road = ISO8608(**road_kw)
    plant = Vehicle(Mb=float(spec["vehicle"]["body_mass"]), Mus=59.0, Ka=16812.0, Kt=190000.0, Ca=1000.0)
    with open(STUDY, encoding="utf-8") as fh:
        solver = yaml.safe_load(fh)["solver"]  # the study's own tolerances (reltol 1e-7 since issue 22)
    opts = SimOptions(t_end=REDUCED_T, dt=REDUCED_DT, reltol=solver["reltol"], abstol=solver["abstol"])
    ev = evaluate("dobc", gains, "scaled", vehicle=NOMINAL, plant=plant, road=road, options=opts,
                  weighting="wk")
    pa = evaluate("passive", vehicle=NOMINAL, plant=plant, road=road, options=opts, weighting="wk")
    stored = next(e for e in p["scenario_evaluations"] if e["name"] == "C-heavy")
    assert stored["vehicle"]["body_mass"] == plant.Mb
    assert ev.metrics["acc_wk_rms"] == pytest.approx(stored["metrics"]["acc_wk_rms"], rel=1e-6)
    assert SHIPPED_OBJECTIVE == {"acc_wk_rms": 1.0}
    assert stored["objective"] == pytest.approx(ev.metrics["acc_wk_rms"] / pa.metrics["acc_wk_rms"], rel=1e-6)


def _table_rows(run):
    """robust.json rows grouped by point hash: {hash: {scenario: row}}."""
    out = {}
    for r in run["table"]["rows"]:
        out.setdefault(r["point"], {})[r["scenario"]] = r
    return out


def test_robust_table_worst_and_mean_are_max_and_mean_of_the_point_files(reduced_run):
    rows = _table_rows(reduced_run)
    robust = _robust_points(reduced_run["points"])
    expected = _expected_objectives(reduced_run["points"])
    assert set(rows) == set(robust)
    for h, p in robust.items():
        got = rows[h]
        assert set(got) == set(SCENARIO_NAMES) | {"mean", "worst"}
        for e in p["scenario_evaluations"]:
            assert got[e["name"]]["acc_wk_rms"] == pytest.approx(e["metrics"]["acc_wk_rms"], rel=1e-12)
            assert got[e["name"]]["objective"] == pytest.approx(expected[h][e["name"]], rel=1e-9)
        vals = np.array(list(expected[h].values()))
        assert got["worst"]["objective"] == pytest.approx(float(np.max(vals)), rel=1e-9)
        assert got["mean"]["objective"] == pytest.approx(float(np.mean(vals)), rel=1e-9)
        assert got["worst"]["controller"] == p["controller"]


_LINE = re.compile(r"^- (?P<key>.+): worst case (?P<worst>\S+), mean (?P<mean>\S+)$")
_BETTER = re.compile(r"^- worst case of (?P<a>.+) is (?P<pct>-?[0-9.]+)% better than that of (?P<b>.+) "
                     r"\((?P<wa>\S+) against (?P<wb>\S+)\)\.$")


def test_robust_summary_states_consistent_numbers(reduced_run):
    """robust_summary.md: one line per design ('<controller> (<aggregate> over ...): worst case
    W, mean M', 4 significant digits) and, for every ordered pair whose worst cases compare so,
    'worst case of A is P% better than that of B (WA against WB).' with P = 100*(WB - WA)/WB;
    all recomputed from the point files."""
    path = os.path.join(reduced_run["dir"], "report", "robust_summary.md")
    assert os.path.isfile(path)
    assert os.path.isfile(os.path.join(reduced_run["dir"], "report", "robust_scenarios.png"))
    with open(path, encoding="utf-8") as fh:
        lines = fh.read().splitlines()
    expected = _expected_objectives(reduced_run["points"])
    worst, mean, aggregate = {}, {}, {}
    for h, p in _robust_points(reduced_run["points"]).items():
        vals = np.array(list(expected[h].values()))
        c = p["controller"]
        worst[c], mean[c], aggregate[c] = float(vals.max()), float(vals.mean()), p["result"]["aggregate"]

    def controller(label):  # '<controller> (<aggregate> over <scenarios>)'
        name, _, rest = label.partition(" (")
        assert rest.startswith(aggregate[name] + " "), label
        return name

    stated, claims = {}, []
    for line in lines:
        m = _BETTER.match(line)
        if m:
            claims.append((controller(m["a"]), controller(m["b"]), m))
            continue
        m = _LINE.match(line)
        if m:
            stated[controller(m["key"])] = (float(m["worst"]), float(m["mean"]))
    assert set(stated) == set(worst)
    for k, (sw, sm) in stated.items():  # 4 significant digits
        assert sw == pytest.approx(worst[k], rel=5e-4) and sm == pytest.approx(mean[k], rel=5e-4)
    expected_pairs = {(a, b) for a in worst for b in worst if a != b and worst[a] <= worst[b]}
    assert expected_pairs and {(a, b) for a, b, _ in claims} == expected_pairs
    for a, b, m in claims:
        wa, wb = worst[a], worst[b]
        assert float(m["pct"]) == pytest.approx(100 * (wb - wa) / wb, abs=0.05 + 1e-9)
        assert float(m["wa"]) == pytest.approx(wa, rel=5e-4) and float(m["wb"]) == pytest.approx(wb, rel=5e-4)


def test_report_lists_the_robust_files(reduced_run):
    """write_report returns (and README.md lists) every file it wrote, the robust ones too."""
    names = {os.path.basename(p) for p in reduced_run["paths"]}
    for f in ("robust.json", "robust.md", "robust.csv", "robust.tex", "robust_summary.md",
              "robust_scenarios.png"):
        assert f in names
    with open(os.path.join(reduced_run["dir"], "report", "README.md"), encoding="utf-8") as fh:
        readme = fh.read()
    assert "robust_summary" in readme and "robust_scenarios" in readme


def test_robust_points_in_the_metrics_table_are_tuned_designs_with_metrics(reduced_run):
    """A robust point is a tuned design: its row in metrics.json must not be labelled a fixed
    design, and a verified ('optimal') design shows its metrics."""
    with open(os.path.join(reduced_run["dir"], "report", "metrics.json"), encoding="utf-8") as fh:
        rows = json.load(fh)["rows"]
    robust = _robust_points(reduced_run["points"])
    mine = [r for r in rows if r["point"] in robust]
    assert mine
    for r in mine:
        assert r["source"] != "fixed", r
        if r["status"] in ("optimal", "unconverged"):
            assert r["acc_rms"] is not None, r


def test_report_rows_keep_their_scenario_and_controller(tmp_path):
    """Two scenarios x two fixed controllers: every row of metrics.json carries the scenario and
    controller of the point file it was read from (the runner lists points controller by
    controller; the report must not assume another order)."""
    study = tmp_path / "two_by_two.yaml"
    study.write_text(
        "name: two_by_two\n"
        "vehicle: {name: paper, body_mass: 290.0, wheel_mass: 59.0, spring_stiffness: 16812.0,\n"
        "          tire_stiffness: 190000.0, damping: 1000.0}\n"
        "scenarios:\n"
        "  - {name: bump, road: {type: bump}, t_end: 1.0, dt: 0.01}\n"
        "  - {name: step, road: {type: step, start: 0.2}, t_end: 1.0, dt: 0.01}\n"
        "controllers:\n"
        "  - {name: passive, type: passive}\n"
        "  - {name: backstepping, type: backstepping}\n"
        "outputs: {figures: []}\n", encoding="utf-8")
    man = run_study(load_study(str(study)), str(tmp_path / "out"), progress=False)
    write_report(man["dir"])
    points = read_points(man["dir"])
    with open(os.path.join(man["dir"], "report", "metrics.json"), encoding="utf-8") as fh:
        rows = json.load(fh)["rows"]
    assert len(rows) == 4
    for r in rows:
        p = points[r["point"]]
        assert (r["controller"], r["scenario"]) == (p["controller"], p["scenario"])
        assert r["acc_rms"] == pytest.approx(p["result"]["metrics"]["acc_rms"], rel=1e-12)


# ---------------------------------------------------------------------------------------------
# The shipped study at full budget
# ---------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_shipped_study_worst_case_tuning_is_no_worse_in_the_worst_case(tmp_path):
    """studies/robust_iso_roads.yaml as shipped: the design tuned for the worst case over the six
    scenarios has a worst-case objective (per scenario: the study's objective normalised by the
    passive car on that scenario, recomputed from the point files) no larger than the design
    tuned on the nominal car and class C road alone; both are verified designs evaluated on all
    six scenarios."""
    man = run_study(load_study(STUDY), str(tmp_path), progress=False)
    points = read_points(man["dir"])
    expected = _expected_objectives(points)
    worst = {}
    for h, p in _robust_points(points).items():
        assert p["status"] == "optimal", (p["controller"], p["result"]["message"])
        assert [e["name"] for e in p["scenario_evaluations"]] == SCENARIO_NAMES
        worst[p["controller"]] = max(expected[h].values())
    assert worst["dobc-worst"] <= worst["dobc-nominal"] * (1 + 1e-9), worst
