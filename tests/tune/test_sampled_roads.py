"""Tuning through an implementation on any road (issue 20, item 2): ISO 8608 samples, CSV
tables and steps in the time domain.

References: the numpy implemented loop (its road response is held against an independent
DOP853 loop in tests/analysis/test_implemented_roads.py) for the NLP's CasADi expressions;
central differences for their gradients; the loop without delay or actuator, whose applied
force after each sample is the command of that sample, for the command row.
"""
import json
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from dobtune import cli
from dobtune.analysis.implementation import PRESETS, Implementation, ImplementedLoop, Sensors
from dobtune.model.design import Design, Gains
from dobtune.model.road import ISO8608, SmoothStep, TableRoad
from dobtune.model.vehicle import Vehicle
from dobtune.sim.metrics import compute_metrics
from dobtune.sim.simulate import ClosedLoop, SimOptions
from dobtune.tune.problem import Limits, TuningProblem
from dobtune.tune.sampled import ImplementedTuning
from dobtune.tune.sampled_loop import SampledSimulation
from dobtune.tune.settings import SolverSettings

CAR = Vehicle()
GAINS = Gains((5.0,) * 4, (30.0, 300.0), (10.0, 10.0))   # stable through `typical`
TYPICAL = PRESETS["typical"]
TYPICAL_LINEAR = replace(TYPICAL, actuator=replace(TYPICAL.actuator, saturation=None),
                         sensors=replace(TYPICAL.sensors, noise=()))
ISO = ISO8608(speed=20.0, fade=0.2)
TABLE = TableRoad(tuple(np.linspace(0.0, 1.0, 41)), tuple(0.01 * np.sin(np.linspace(0.0, 9.0, 41)) ** 3))
STEP = SmoothStep(height=0.03, start=0.1, rise=0.05)


def _rel(a, b):
    a, b = np.asarray(a, dtype=float).ravel(), np.asarray(b, dtype=float).ravel()
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.mark.parametrize("road", [ISO, TABLE, STEP], ids=["iso", "csv", "step"])
@pytest.mark.parametrize("impl", [TYPICAL_LINEAR, Implementation(rate_hz=1000.0, sensors=Sensors(set="practical"))],
                         ids=["typical", "no-delay"])
def test_sampled_expressions_on_a_road_equal_the_numpy_loop(road, impl):
    """The NLP's simulation (CasADi, gains symbolic) against the numpy loop: integrals, signals on
    the grid and the end state to 1e-9 (both are the same exact recurrence, evaluated in another
    order); without delay or actuator the command row is the applied force after each sample."""
    loop = ImplementedLoop(Design(CAR, "dobc", "scaled"), GAINS, impl, road)
    run = loop.simulate(SimOptions(t_end=0.8, dt=1e-3))
    th = ca.MX.sym("th", 8)
    out = SampledSimulation(loop).simulate(th, 0.8, 1e-3)
    f = ca.Function("f", [th], [ca.vertcat(*out["integrals"].values()), out["signals"]["tire_load"],
                                out["signals"]["travel"], out["command"], out["end"]])
    ints, load, travel, command, end = f(loop.design.loop_vector(GAINS))
    for got, name in zip(np.array(ints).ravel(), out["integrals"]):
        assert abs(got / run.integrals[name] - 1) < 1e-9, name
    assert _rel(load, run.signals["tire_load"]) < 1e-9 and _rel(travel, run.signals["travel"]) < 1e-9
    assert _rel(end, run.final) < 1e-9
    if impl.delay_samples == 0 and impl.actuator.bandwidth_hz is None:
        assert _rel(command, run.signals["force"]) < 1e-9


def _nlp(road, limits):
    pb = TuningProblem(controller="skyhook-groundhook", coordinates="physical", road=road, limits=limits,
                       weights=(("acc_wk_rms", 1.0), ("tire_load_rms", 0.5)), options=SimOptions(t_end=1.0),
                       theorem=False)
    spec = ImplementedTuning(TYPICAL, mass_range=0.0)
    return spec(spec.robust_problem(pb), SolverSettings(starts=0))


def test_rows_on_an_iso_road_and_their_gradients_against_central_differences():
    """skyhook-groundhook through `typical` on 1 s of ISO C, acc_wk_rms + 0.5 tire_load_rms, with
    the tire-load RMS limit, tire contact and rest at the end: the tire-load RMS row is the numpy
    loop's expected RMS (the road run's integral plus the noise's stationary mean square) over
    the limit (1e-9), the objective the numpy loop's (1e-7); the
    Jacobian of the objective and every row against central differences (step 1e-5 in the
    log-gains: truncation near 1e-10 relative)."""
    nlp = _nlp(ISO, Limits(tire_load_rms=900.0, tire_contact=True, rest_at_end=0.5))
    theta = np.array([3000.0, 800.0])
    w0 = nlp.to_w(theta)
    f, g = nlp.evaluate_fg(w0)
    design = nlp.loops[0].design
    gains = design.family.gains_from_vector(theta)
    run = ImplementedLoop(design, gains, TYPICAL_LINEAR, ISO, plant=CAR).simulate(SimOptions(t_end=1.0))
    noisy = ImplementedLoop(design, gains, TYPICAL, ISO, plant=CAR)
    ms = run.integrals["tire_load"] / run.t_end + noisy.noise_mean_square("tire_load")
    _, start, _ = next(grp for grp in nlp.groups if grp[0] == "tire_load_rms")
    assert abs(float(np.array(g).ravel()[start]) - np.sqrt(ms) / 900.0) < 1e-9
    # the objective: Wk-weighted acc (the road run's integral plus the noise's stationary mean
    # square of the augmented Lyapunov equation, solved in Kronecker form by numpy, by doubling
    # in the NLP: 1e-7) and the tire load, over the normalisers
    norm = nlp.normaliser_list[0]
    wk = np.sqrt(run.integrals["acc_wk"] / run.t_end + noisy.noise_mean_square("acc_wk"))
    assert abs(float(f) / (wk / norm["acc_wk_rms"] + 0.5 * np.sqrt(ms) / norm["tire_load_rms"]) - 1) < 1e-7
    both = ca.Function("fg", [nlp.w], [ca.vertcat(*nlp.evaluate_fg(nlp.w))])
    J = np.array(ca.Function("J", [nlp.w], [ca.jacobian(both(nlp.w), nlp.w)])(w0), dtype=float)
    h = 1e-5
    for i in range(len(w0)):
        e = np.zeros(len(w0))
        e[i] = h
        fd = (np.array(both(w0 + e), dtype=float) - np.array(both(w0 - e), dtype=float)).ravel() / (2 * h)
        assert np.all(np.abs(J[:, i] - fd) <= 1e-5 * np.abs(fd) + 1e-7 * np.max(np.abs(J))), i


def test_tune_through_typical_on_a_short_iso_record(capsys):
    """`tune --implementation typical --road iso8608,... --objective acc_wk_rms=1` (1 s, one car,
    the default start):
    optimal or infeasible with exit 0 or 4, never an error; an optimal design is stable on the
    car by the eigenvalues and its verified objective is the numpy loop's expected Wk RMS on the
    same road (the noise's stationary mean square added) over the ideal passive car's, 1e-6
    (the normaliser is a CVODES run: two integrators)."""
    code = cli.main(["tune", "--implementation", "typical", "--controller", "skyhook", "--road",
                     "iso8608,road_class=C,speed=20,fade=0.2", "--t-end", "1.0", "--starts", "0",
                     "--max-iter", "20", "--mass-range", "0", "--objective", "acc_wk_rms=1", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert (out["status"], code) in (("optimal", 0), ("infeasible", 4))
    if out["status"] == "optimal":
        design = Design(CAR, "skyhook", "physical", parametrised=True)
        gains = design.family.gains_from_vector(out["gain_vector"])
        loop = ImplementedLoop(design, gains, TYPICAL, ISO)
        assert loop.stable()
        run = ImplementedLoop(design, gains, TYPICAL_LINEAR, ISO).simulate(SimOptions(t_end=1.0))
        ref = np.sqrt(run.integrals["acc_wk"] / run.t_end + loop.noise_mean_square("acc_wk"))
        # the objective's normaliser: the ideal passive car's Wk RMS on the analytic road (CVODES)
        passive = compute_metrics(ClosedLoop(Design(CAR, "passive"), road=ISO, weighting="wk").simulate(
            Gains(), SimOptions(t_end=1.0)))
        assert abs(out["objective_check"] / (ref / passive["acc_wk_rms"]) - 1) < 1e-6


@pytest.mark.slow
def test_tune_through_typical_on_an_iso_record_over_three_cars(capsys):
    """`--mass-range 0.2` on 1.5 s of ISO C with tire contact: three cars, each verified, exit 0 or 4."""
    code = cli.main(["tune", "--implementation", "typical", "--controller", "skyhook-groundhook", "--road",
                     "iso8608,road_class=C,speed=20,fade=0.2", "--t-end", "1.5", "--starts", "0",
                     "--tire-contact", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert (out["status"], code) in (("optimal", 0), ("infeasible", 4))
    assert [r["name"] for r in out["scenarios"]] == ["body mass -20%", "body mass +0%", "body mass +20%"]


def test_noise_driven_wk_mean_square_of_the_nlp_equals_the_numpy_loop():
    """The NLP's noise-driven acc_wk mean square (augmented loop, doubling series) against the
    numpy loop's (Kronecker-form Lyapunov solve): 1e-6 (measured 2e-8, the two solvers'
    rounding); its gradient in the gains against central differences."""
    noisy = replace(TYPICAL, actuator=replace(TYPICAL.actuator, saturation=None))
    loop = ImplementedLoop(Design(CAR, "dobc", "scaled"), GAINS, noisy, ISO)
    th = ca.MX.sym("th", 8)
    ms = SampledSimulation(loop).noise_mean_square(th, "acc_wk")
    f = ca.Function("f", [th], [ms, ca.gradient(ms, th)])
    th0 = np.array(loop.design.loop_vector(GAINS), dtype=float).ravel()
    val, grad = f(th0)
    assert abs(float(val) / loop.noise_mean_square("acc_wk") - 1) < 1e-6
    grad = np.array(grad, dtype=float).ravel()
    for i in range(8):
        h = 1e-6 * abs(th0[i])
        e = np.zeros(8)
        e[i] = h
        fd = (float(f(th0 + e)[0]) - float(f(th0 - e)[0])) / (2 * h)
        assert abs(grad[i] - fd) <= 1e-5 * abs(fd) + 1e-8 * np.max(np.abs(grad)), i


def test_simulate_implementation_runs_on_the_given_road(capsys):
    """`simulate --implementation typical --road step,...`: the implemented metrics are of that
    road (they were of the bump). The passive car applies no force, so through `typical` it is
    the ideal passive car on the road's hold: within 2e-3 of the CVODES metrics (the hold's
    error, tests/analysis/test_implemented_roads.py), and far from the bump's."""
    code = cli.main(["simulate", "--controller", "passive", "--implementation", "typical", "--road",
                     "step,height=0.03,start=0.1,rise=0.05", "--t-end", "1.0", "--json"])
    out = json.loads(capsys.readouterr().out)[0]
    assert code == 0
    ideal, implemented = out["metrics"], out["implementation"]["metrics"]
    for k in ("acc_rms", "tire_load_rms", "susp_travel_peak"):
        assert abs(implemented[k] / ideal[k] - 1) < 2e-3, k


@pytest.mark.slow
def test_bump_and_iso_together_over_three_cars():
    """A multi-scenario tuning through `typical`: the bump and 1.5 s of ISO C, each crossed with
    body mass -20/0/+20% (6 cars), aggregate max, tire contact: optimal or infeasible; its
    verified objective is the largest over the 6 of the numpy loop's expected acc RMS over the
    ideal passive car's on that road and car (CVODES), 1e-6."""
    from dobtune.model.road import Bump
    from dobtune.tune.problem import Scenario
    from dobtune.tune.sampled import tune_implemented

    opts = SimOptions(t_end=1.5)
    pb = TuningProblem(controller="skyhook-groundhook", coordinates="physical", options=opts, theorem=False,
                       limits=Limits(tire_contact=True), aggregate="max",
                       scenarios=(Scenario("bump", CAR, Bump()), Scenario("iso", CAR, ISO)))
    res = tune_implemented(pb, SolverSettings(starts=0, max_iter=30, jobs=1),
                           ImplementedTuning(TYPICAL, mass_range=0.2)).as_dict()
    assert res["status"] in ("optimal", "infeasible") and len(res["scenarios"]) == 6
    design = Design(CAR, "skyhook-groundhook", "physical", parametrised=True)
    gains = design.family.gains_from_vector(res["gain_vector"])
    ratios = []
    for road in (Bump(), ISO):
        for f in (0.8, 1.0, 1.2):
            plant = CAR.scaled(Mb=f)
            passive = compute_metrics(ClosedLoop(Design(CAR, "passive"), plant=plant, road=road).simulate(
                Gains(), opts))["acc_rms"]
            run = ImplementedLoop(design, gains, TYPICAL_LINEAR, road, plant=plant).simulate(opts)
            noise = ImplementedLoop(design, gains, TYPICAL, road, plant=plant).noise_mean_square("acc")
            ratios.append(np.sqrt(run.integrals["acc"] / run.t_end + noise) / passive)
    assert abs(res["objective_check"] / max(ratios) - 1) < 1e-6
