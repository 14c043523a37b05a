"""Requirements of the tuning NLP (tire-load RMS, tire contact, decay rate, rest at the end) and the
stationary objective: each row against an independent computation, gradients against central
differences, and tunings whose verified designs meet them."""
from __future__ import annotations

import math

import numpy as np
import pytest

from dobtune.model.vehicle import car_vector
from dobtune.sim.evaluation import evaluate
from dobtune.sim.simulate import SimOptions
from dobtune.tune import Limits, SolverSettings, TuningNLP, TuningProblem, tune
from dobtune.tune import requirements as rq

OPTIONS = SimOptions(t_end=1.0)
#: a backstepping design with distinct poles (c_i, 1/s)
THETA = np.array([12.0, 25.0, 40.0, 70.0, 1.0, 1.0, 1.0, 1.0])
LIMITS = Limits(tire_load_rms=300.0, tire_contact=True, decay_rate=10.0, rest_at_end=0.05)


@pytest.fixture(scope="module")
def nlp():
    pb = TuningProblem(controller="backstepping", coordinates="physical", options=OPTIONS, limits=LIMITS)
    return TuningNLP(pb, SolverSettings(constraints="pointwise"))


def _rows(nlp, name, g):
    _, start, n = next(grp for grp in nlp.groups if grp[0] == name)
    return np.asarray(g, dtype=float).ravel()[start:start + n]


def _resimulated(nlp, theta):
    from dobtune.model.design import Gains

    pb = nlp.problem
    e = evaluate(pb.controller, Gains.from_vector(theta), pb.coordinates, vehicle=pb.vehicle, road=pb.road,
                 options=pb.options)
    return e, e.assessment.trajectory


def test_tire_rows_against_resimulation(nlp):
    """tire_load_rms row = RMS/limit from the re-simulated quadrature; tire_contact rows (pointwise)
    = Kt*(xw - r)/static load on the grid (<= 1 - backoff: the contact force (Mb+Mus)*g - Kt*(xw - r)
    stays >= 0, the lift-off side), both to 1e-6."""
    _, g = nlp.evaluate_fg(np.log(THETA[nlp.index]))
    e, tr = _resimulated(nlp, THETA)
    v = nlp.problem.vehicle
    rms = math.sqrt(tr.integrals["tire_load"] / OPTIONS.t_end)
    assert _rows(nlp, "tire_load_rms", g)[0] == pytest.approx(rms / LIMITS.tire_load_rms, rel=1e-6)
    tl = v.Kt * (tr.signals["wheel"] - tr.road)
    np.testing.assert_allclose(_rows(nlp, "tire_contact", g), tl / v.static_load, rtol=1e-5, atol=1e-7)
    _, start, n = next(grp for grp in nlp.groups if grp[0] == "tire_contact")
    assert np.all(np.isinf(nlp.lbg[start:start + n])) and np.all(nlp.ubg[start:start + n] < 1.0)


def test_rest_rows_against_resimulation(nlp):
    """rest_at_end rows = (xs - r, xw - r, xs', xw') at T over the passive car's peaks, the
    velocities by finite differences of the re-simulated positions (independent of the state map)."""
    _, g = nlp.evaluate_fg(np.log(THETA[nlp.index]))
    from dobtune.model.design import Gains

    dt = 1e-4
    opts = SimOptions(t_end=OPTIONS.t_end, dt=dt, reltol=1e-10, abstol=1e-12)
    e = evaluate("backstepping", Gains.from_vector(THETA), "physical", road=nlp.problem.road, options=opts)
    tr = e.assessment.trajectory
    xs, xw, r = tr.signals["body"], tr.signals["wheel"], tr.road
    vel = lambda x: (3 * x[-1] - 4 * x[-2] + x[-3]) / (2 * dt)  # noqa: E731  second-order backward
    ref = np.array([xs[-1] - r[-1], xw[-1] - r[-1], vel(xs), vel(xw)])
    p = evaluate("passive", road=nlp.problem.road, options=opts).assessment.trajectory
    pv = lambda x: np.max(np.abs(np.gradient(x, dt)))  # noqa: E731
    scales = np.array([np.max(np.abs(p.signals["body"] - p.road)), np.max(np.abs(p.signals["wheel"] - p.road)),
                       pv(p.signals["body"]), pv(p.signals["wheel"])])
    np.testing.assert_allclose(_rows(nlp, "rest_at_end", g), ref / scales, rtol=2e-3, atol=1e-6)


@pytest.mark.parametrize("relative", [False, True])
@pytest.mark.parametrize("form", rq.DECAY_FORMS)
@pytest.mark.parametrize("factor, feasible", [(0.999, True), (1.001, False)])
def test_decay_rows_against_eigenvalues(nlp, factor, feasible, form, relative):
    """The decay rows are all >= 0 exactly when numpy's poles are all left of -sigma: at 0.999x
    and 1.001x the numpy decay rate, for both formulations, absolute and relative to the unshifted
    loop's rows (the NLP's)."""
    loop = nlp.loops[0]
    car = car_vector(nlp.problem.vehicle)
    A = np.array(rq.loop_matrix_function(loop)(THETA, car), dtype=float)
    rate = -np.max(np.linalg.eigvals(A).real)
    rows = np.array(rq.decay_function(loop, factor * rate, 1e-2 * rate, form=form, relative=relative)(THETA, car))
    assert bool(np.all(rows >= 0)) is feasible


@pytest.mark.parametrize("family", ["passive", "skyhook", "skyhook-groundhook", "statefb", "lqr"])
def test_decay_rows_of_a_baseline_against_eigenvalues(family):
    """Families whose loop vector is not 8 long (1..4 gains): the decay rows take it, all >= 0 at
    0.999x and not at 1.001x the decay rate of numpy's poles of the loop's closed_loop_matrix
    (absolute rows and relative to the unshifted loop's)."""
    from dobtune.model.design import Design
    from dobtune.model.vehicle import Vehicle
    from dobtune.sim.simulate import ClosedLoop

    car = Vehicle()
    loop = ClosedLoop(Design(car, family, "physical", parametrised=True))
    theta = loop.design.loop_vector()
    rate = -np.max(np.linalg.eigvals(loop.closed_loop_matrix(None)).real)
    assert rate > 0
    for factor, ok in ((0.999, True), (1.001, False)):
        for relative in (False, True):
            rows = np.array(rq.decay_function(loop, factor * rate, relative=relative)(theta, car_vector(car)))
            assert bool(np.all(rows >= 0)) is ok


def test_decay_rate_of_a_companion_matrix():
    """Routh and Lienard-Chipart on a known polynomial: (s+1)(s+2)(s^2+2s+5) (poles -1, -2, -1+-2j):
    the rows change sign at sigma = 1 and the characteristic polynomial is exact."""
    import casadi as ca

    coeffs = np.polymul(np.polymul([1, 1], [1, 2]), [1, 2, 5])
    C = np.zeros((4, 4))
    C[0, :] = -coeffs[1:]
    C[1:, :3] = np.eye(3)
    got = [float(c) for c in rq.characteristic_polynomial(ca.DM(C))]
    np.testing.assert_allclose(got, coeffs, rtol=1e-12)
    for sigma, ok in ((0.99, True), (1.01, False)):
        a = [float(c) for c in rq.characteristic_polynomial(ca.DM(C + sigma * np.eye(4)))]
        assert all(c > 0 for c in rq.routh_column(a)) is ok
        assert all(float(c) > 0 for c in rq.hurwitz_rows(a)) is ok


def test_characteristic_polynomial_of_a_stiff_loop():
    """A stiff dobc loop (entries of A up to 1.6e8, poles -52 to -709 1/s): every coefficient of
    det(sI - (A + 50 I)/0.5) against numpy.poly of numpy's eigenvalues (1e-9) and the constant one
    against numpy's LU determinant (1e-11); Faddeev-LeVerrier had it 1.6% off here."""
    from dobtune.model.design import Design
    from dobtune.model.vehicle import Vehicle
    from dobtune.sim.simulate import ClosedLoop

    loop = ClosedLoop(Design(Vehicle(), "dobc", "scaled"))
    theta = [40.0, 40.0, 40.0, 40.0, 195.834, 65.278, 0.631, 0.631]
    A = np.array(rq.loop_matrix_function(loop)(theta, car_vector(Vehicle())), dtype=float)
    assert np.abs(A).max() > 1e8
    M = (A + 50.0 * np.eye(6)) / 0.5
    got = np.array([float(c) for c in rq.characteristic_polynomial(M)])
    np.testing.assert_allclose(got[:-1], np.real(np.poly(np.linalg.eigvals(M)))[:-1], rtol=1e-9)
    assert got[-1] == pytest.approx(np.linalg.det(M), rel=1e-11)  # (-1)^6 det(M)


@pytest.mark.parametrize("n", [4, 6])
def test_hurwitz_determinant_against_orlando(n):
    """Delta_{n-1} of a monic polynomial against Orlando's formula, (-1)^(n(n-1)/2) times the product
    of the pairwise sums of its roots, and the coefficients against numpy.poly, at random roots
    (complex pairs and real ones), 1e-10 relative."""
    rng = np.random.default_rng(n)
    pairs = rng.uniform(-3, 1, n // 2 - 1) + 1j * rng.uniform(0.5, 4, n // 2 - 1)
    roots = np.concatenate([pairs, pairs.conj(), rng.uniform(-3, 1, 2)])
    a = list(np.real(np.poly(roots)))
    rows = [float(r) for r in rq.hurwitz_rows(a)]
    np.testing.assert_allclose(rows[:n], a[1:], rtol=1e-14)
    i, j = np.triu_indices(n, 1)
    orlando = (-1) ** (n * (n - 1) // 2) * np.real(np.prod(roots[i] + roots[j]))
    assert rows[n] == pytest.approx(orlando, rel=1e-10)
    assert len(rows) == n + (n - 1) // 2


def test_requirement_gradients_central_differences(nlp):
    """The Jacobian of every requirement row against central differences in the log-gains."""
    import casadi as ca

    w = ca.MX.sym("w", len(nlp.free))
    names = ("tire_load_rms", "tire_contact", "decay_rate", "rest_at_end")
    g_fun = nlp.evaluate_fg
    J = ca.Function("J", [w], [ca.jacobian(g_fun(w)[1], w)])
    w0 = np.log(THETA[nlp.index])
    Jn = np.array(J(w0), dtype=float)
    h = 1e-5
    for name in names:
        _, start, n = next(grp for grp in nlp.groups if grp[0] == name)
        fd = np.column_stack([(np.array(g_fun(w0 + h * e)[1]).ravel() - np.array(g_fun(w0 - h * e)[1]).ravel())
                              [start:start + n] / (2 * h) for e in np.eye(len(w0))])
        scale = max(np.max(np.abs(fd)), 1e-8)
        # CVODES sensitivities at the integrator tolerances against differences of step 1e-5
        np.testing.assert_allclose(Jn[start:start + n], fd, rtol=1e-4, atol=1e-5 * scale, err_msg=name)


@pytest.mark.parametrize("t_end, sigma", [(1.0, 145.0), (1.5, 200.0)])
def test_tuning_under_decay_rate_verified_by_eigenvalues(t_end, sigma):
    """A tuning under a decay rate the free optimum violates (~143 1/s, all four poles together):
    its verified design has every pole (numpy) with real part <= -sigma, and the reported decay
    rate is numpy's. At T = 1.5 s, sigma = 200 the Routh rows ended infeasible."""
    pb = TuningProblem(controller="backstepping", coordinates="physical", options=SimOptions(t_end=t_end),
                       limits=Limits(decay_rate=sigma))
    # from the paper's gains: the optimum puts all four poles at -(1 + DECAY_MARGIN) sigma
    res = tune(pb, SolverSettings(starts=0, jobs=1, max_iter=100))
    assert res.status == "optimal", res.message
    A = np.array(rq.loop_matrix_function(res.evaluation.loop)(res.gains.vector(), car_vector(pb.vehicle)))
    poles = np.linalg.eigvals(A)
    assert np.max(poles.real) <= -sigma
    assert res.requirements["decay_rate"] == pytest.approx(-np.max(poles.real), rel=1e-9)
    assert res.constraints["decay_rate"]["value"] >= sigma
    assert res.as_dict()["settings"]["problem"]["limits"]["decay_rate"] == sigma


def test_tuning_under_tire_load_rms_verified():
    """A tire-load RMS limit below the unconstrained optimum's value: the verified design's
    re-simulated tire-load RMS is <= the limit, and the limit is active (within 1%)."""
    limit = 180.0
    pb = TuningProblem(controller="backstepping", coordinates="physical", options=OPTIONS,
                       limits=Limits(tire_load_rms=limit, tire_contact=True))
    res = tune(pb, SolverSettings(starts=0, jobs=1, max_iter=60))
    assert res.status == "optimal", res.message
    _, tr = _resimulated_problem(pb, res.gains)
    rms = math.sqrt(tr.integrals["tire_load"] / OPTIONS.t_end)
    assert rms <= limit and rms >= 0.99 * limit
    # the least contact-force change Kt*(r - xw), from the independent re-simulation's wheel and road
    least = float(np.min(pb.vehicle.Kt * (tr.road - tr.signals["wheel"])))
    assert res.constraints["tire_load_min"]["value"] == pytest.approx(least, rel=1e-4)


def _resimulated_problem(pb, gains):
    e = evaluate(pb.controller, gains, pb.coordinates, vehicle=pb.vehicle, road=pb.road,
                 options=pb.options.tighter())
    return e, e.assessment.trajectory


def test_problem_without_requirements_is_described_as_before():
    """No requirement on: the limits' description has exactly the three keys it always had."""
    assert set(TuningProblem().describe()["limits"]) == {"travel", "force", "tire_load"}
    assert Limits(decay_rate=2.0).requirements() == {"decay_rate": 2.0}


@pytest.mark.parametrize("kw", [{"decay_rate": -1.0}, {"tire_load_rms": 0.0}, {"rest_at_end": float("nan")},
                                {"tire_contact": "yes"}])
def test_bad_requirement_values(kw):
    from dobtune.errors import InputError

    with pytest.raises(InputError, match=next(iter(kw))):
        Limits(**kw)



@pytest.fixture(scope="module")
def stationary_nlp():
    from dobtune.model.road import ISO8608

    pb = TuningProblem(controller="backstepping", coordinates="physical", options=OPTIONS,
                       road=ISO8608("C", 20.0), weights=(("acc_wk_rms", 1.0),), stationary=True,
                       limits=Limits(tire_load_rms=600.0))
    return TuningNLP(pb)


def test_stationary_objective_against_numpy_and_lyapunov(stationary_nlp):
    """The NLP's stationary objective (CasADi) = numpy's stationary acc_wk_rms of the design over
    the passive car's; the tire-load RMS row = numpy's stationary value / limit; and on an
    unlimited band the same CasADi function equals the Lyapunov variance (waviness 2)."""
    from dobtune.analysis.frequency import LinearModel, lyapunov_rms, stationary_function, stationary_rms
    from dobtune.model.design import Design, Gains
    from dobtune.model.road import ISO8608
    from dobtune.sim.simulate import ClosedLoop

    nlp = stationary_nlp
    pb = nlp.problem
    f, g = nlp.evaluate_fg(np.log(THETA[nlp.index]))
    loop = ClosedLoop(Design(pb.vehicle, "backstepping", "physical"), road=pb.road, weighting="wk")
    ploop = ClosedLoop(Design(pb.vehicle, "passive", "physical"), road=pb.road, weighting="wk")
    mine = stationary_rms(LinearModel.of(loop, Gains.from_vector(THETA)), pb.road)
    passive = stationary_rms(LinearModel.of(ploop, Gains()), pb.road)
    assert float(f) == pytest.approx(mine["acc_wk_rms"] / passive["acc_wk_rms"], rel=1e-9)
    assert _rows(nlp, "tire_load_rms", g)[0] == pytest.approx(mine["tire_load_rms"] / 600.0, rel=1e-9)
    wide = ISO8608("C", 20.0, n_min=1e-6, n_max=1e4)
    got = np.array(stationary_function(loop, wide)(THETA)).ravel()
    lyap = lyapunov_rms(LinearModel.of(loop, Gains.from_vector(THETA)), wide)
    assert got[1] == pytest.approx(lyap["acc_wk_rms"], rel=1e-4)
    assert got[3] == pytest.approx(lyap["tire_load_rms"], rel=1e-4)


def test_stationary_objective_gradient(stationary_nlp):
    """d objective / d log-gains of the stationary objective against central differences."""
    import casadi as ca

    nlp = stationary_nlp
    w = ca.MX.sym("w", len(nlp.free))
    grad = ca.Function("grad", [w], [ca.gradient(nlp.evaluate_fg(w)[0], w)])
    w0 = np.log(THETA[nlp.index])
    h = 1e-4  # the quadrature's rounding (~1e-13) swamps steps below ~1e-5
    fd = [(float(nlp.evaluate_fg(w0 + h * e)[0]) - float(nlp.evaluate_fg(w0 - h * e)[0])) / (2 * h)
          for e in np.eye(len(w0))]
    np.testing.assert_allclose(np.array(grad(w0)).ravel(), fd, rtol=1e-6, atol=1e-8)


def test_stationary_needs_iso_roads():
    from dobtune.errors import InputError

    with pytest.raises(InputError, match="stationary"):
        TuningProblem(stationary=True)


@pytest.mark.parametrize("argv, needle", [
    (["--decay-rate", "-1"], "--decay-rate"),
    (["--road", "iso8608,road_class=Q"], "--road"),
    (["--stationary"], "--stationary: needs a stationary random road: add --road iso8608"),
    (["--objective", "acc_rms=x"], "--objective acc_rms: expected a number"),
])
def test_tune_cli_bad_requirements_one_line(capsys, argv, needle):
    """Bad requirement options: one `dobtune: error:` line naming the option, exit 2, nothing tuned."""
    from dobtune.cli import main

    assert main(["tune", "--controller", "backstepping", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dobtune: error:") and needle in err[0]


def test_objective_gradient_with_a_tire_load_rms_limit_central_differences():
    """d objective / d log c_sky of skyhook on the bump with a (slack) 900 N tire-load RMS limit
    against central differences (1e-4 relative), as it holds without the limit. The tire load
    squared integrated beside the acceleration squared spoilt the latter's sensitivity (-0.264
    against -0.208) while CVODES's Newton systems were solved by QR (see
    dobtune.sim.loop.SENSITIVITY_LINEAR_SOLVER). The reference: central differences (h = 1e-3)
    of the same NLP built with 1000x tighter tolerances: truncation ~h^2/6 ~ 2e-7 relative, noise
    ~ reltol |f| / (h |f'|) ~ 5e-8. (At the default reltol 1e-8 the differences' noise is ~5e-5
    at this step and ~5e-3 at h = 1e-5: the tire-load integral, ~1e5 N^2 s, takes part in
    CVODES's error test, so the steps change between the two points.)"""
    import casadi as ca

    opts = SimOptions(t_end=2.0, dt=0.005)
    grads = {}
    for limit in (None, 900.0):
        nlps = [TuningNLP(TuningProblem(controller="skyhook", coordinates="physical", options=o,
                                        limits=Limits(decay_rate=3.0, tire_load_rms=limit)),
                          SolverSettings(starts=0)) for o in (opts, opts.tighter(1000.0))]
        w = ca.MX.sym("w", 1)
        df = ca.Function("df", [w], [ca.jacobian(nlps[0].evaluate_fg(w)[0], w)])
        w0 = np.log([5490.0])
        h = 1e-3
        fd = (float(nlps[1].evaluate_fg(w0 + h)[0]) - float(nlps[1].evaluate_fg(w0 - h)[0])) / (2 * h)
        grads[limit] = (float(df(w0)), fd)
    for limit, (ad, fd) in grads.items():
        assert ad == pytest.approx(fd, rel=1e-4), limit
