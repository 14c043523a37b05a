"""The tuning NLP's differentiable simulation (dobtune.sim.simulate.DifferentiableSimulation).

Independent references: the plain simulation of the same loop (values), CasADi's own forward
differentiation of the integrators (``ClosedLoop.symbolic(..., 'forward')``), and central
finite differences of the values (Jacobian). Tolerances are stated with each check.
"""
from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest

from dobtune.model.design import Design, FamilyGains, Gains
from dobtune.sim.simulate import ClosedLoop, DifferentiableSimulation, SimOptions
from dobtune.sim.sensitivity import StateSimulation
from dobtune.model.vehicle import Vehicle, car_vector

GAINS = Gains((40.0,) * 4, (200.0, 200.0), (1.0, 1.0))  # computable dobc, scaled coordinates
TIGHT = SimOptions(t_end=1.5, dt=2e-3, reltol=1e-10, abstol=1e-12)


@pytest.fixture(scope="module")
def loop(paper_car):
    return ClosedLoop(Design(paper_car, "dobc", "scaled"))


def _cars(paper_car, K):
    return np.column_stack([car_vector(paper_car.scaled(Mb=f)) for f in np.linspace(0.8, 1.2, K)])


def _row_rel(a, b):
    """max over rows of max|a - b| / max|b| (rows cross zero: pointwise ratios are meaningless)."""
    return float(np.max(np.max(np.abs(a - b), axis=1) / np.max(np.abs(b), axis=1)))


def test_values_are_the_plain_simulation(loop, paper_car):
    """Evaluating it is the plain simulation of each car: states and quadratures to 1e-12."""
    cars = _cars(paper_car, 2)
    sim = DifferentiableSimulation(loop, TIGHT, cars)
    X, Q = (np.array(v, dtype=float) for v in sim(GAINS.vector()))
    N = TIGHT.grid().size
    for k in range(2):
        car = paper_car.scaled(Mb=(0.8, 1.2)[k])
        # the batched integrator divides the tolerances by sqrt(2): compare with the same
        ref = ClosedLoop(loop.design, plant=car).simulate(GAINS, TIGHT)
        assert np.max(np.abs(X[:, k * N:(k + 1) * N] - ref.states)) <= 1e-8 * np.max(np.abs(ref.states))
        for i, name in enumerate(loop.quad_names):
            assert Q[i, k] == pytest.approx(ref.integrals[name], rel=1e-8)


@pytest.mark.parametrize("K, quads", [(1, None), (3, ("acc", "travel"))])
def test_jacobian_matches_casadi_forward_sensitivities(loop, paper_car, K, quads):
    """The sensitivity equations integrated as states agree with CasADi's own forward
    differentiation of the integrators: 1e-5 relative to each row's largest entry, for states
    on the whole grid and for the quadratures (at reltol 1e-10)."""
    cars = _cars(paper_car, K)
    th = ca.MX.sym("th", 8)
    sim = DifferentiableSimulation(loop, TIGHT, cars, quads=quads)
    X, Q = sim(th)
    if K > 1:
        F = loop.symbolic_batch(TIGHT, K, "forward")
        X2, Q2 = F(ca.DM.zeros(loop.nx, K), th, ca.DM(cars))
    else:
        X2, Q2 = loop.symbolic(TIGHT, "forward", family=True)(ca.DM.zeros(loop.nx), th, ca.DM(cars[:, 0]))
    if quads:
        Q2 = Q2[[loop.quad_names.index(q) for q in quads], :]
    out = [ca.vec(X), ca.vec(Q)]
    out2 = [ca.vec(X2), ca.vec(Q2)]
    J = ca.Function("J", [th], [ca.jacobian(e, th) for e in out])(GAINS.vector())
    J2 = ca.Function("J2", [th], [ca.jacobian(e, th) for e in out2])(GAINS.vector())
    nx, N = loop.nx, TIGHT.grid().size
    JX, JX2 = (np.array(j, dtype=float) for j in (J[0], J2[0]))
    # rows of X's Jacobian: one per (state, time, car); compare per state and car over time
    for k in range(K):
        for i in range(nx):
            rows = i + nx * (np.arange(N) + N * k)
            a, b = JX[rows], JX2[rows]
            assert np.max(np.abs(a - b)) <= 1e-5 * np.max(np.abs(b)), (k, i)
    assert _row_rel(np.array(J[1]), np.array(J2[1])) <= 1e-5


def test_jacobian_matches_central_differences(loop, paper_car):
    """Against central differences of the values in log-gain space (h = 1e-4, at reltol 1e-10):
    each state's sensitivities to the 8 gains over the bump and after to 1e-4 of their largest
    value, and each quadrature's gradient to 1e-4 of its largest entry. (The differences'
    truncation error is ~h^2 ~ 1e-8 relative; their noise, ~reltol*|x|/h, swamps the tiny
    sensitivities to c4 and eps2 entry by entry, so entries are not compared one by one.)"""
    cars = _cars(paper_car, 1)
    sim = DifferentiableSimulation(loop, TIGHT, cars)
    w = ca.MX.sym("w", 8)
    X, Q = sim(ca.exp(w))
    cols = list(range(250, 500, 10))
    pick = ca.vertcat(ca.vec(X[:, cols]), ca.vec(Q))
    f = ca.Function("f", [w], [pick])
    J = np.array(ca.Function("J", [w], [ca.jacobian(pick, w)])(np.log(GAINS.vector())))
    w0, h = np.log(GAINS.vector()), 1e-4
    fd = np.column_stack([(np.array(f(w0 + h * e)) - np.array(f(w0 - h * e))).ravel() / (2 * h)
                          for e in np.eye(8)])
    nx, nt = loop.nx, len(cols)
    JX, FX = J[: nx * nt].reshape(nt, nx, 8), fd[: nx * nt].reshape(nt, nx, 8)
    scale = np.max(np.abs(FX), axis=(0, 2))  # per state, over time and gains
    assert np.all(scale > 0)
    assert np.max(np.max(np.abs(JX - FX), axis=(0, 2)) / scale) <= 1e-4
    JQ, FQ = J[nx * nt:], fd[nx * nt:]
    assert _row_rel(JQ, FQ) <= 1e-4


def test_last_evaluation_is_remembered_exactly(loop, paper_car):
    """The same input gives the remembered outputs (identical); another input or forget()
    computes afresh (and a new input gives different outputs)."""
    sim = DifferentiableSimulation(loop, SimOptions(t_end=1.0, dt=1e-2), _cars(paper_car, 1))
    g = GAINS.vector()
    X1, Q1 = (np.array(v) for v in sim(g))
    assert sim._memo is not None
    X2, Q2 = (np.array(v) for v in sim(g))
    assert np.array_equal(X1, X2) and np.array_equal(Q1, Q2)
    g2 = g.copy()
    g2[0] *= 1.01
    _, Q3 = (np.array(v) for v in sim(g2))
    assert not np.allclose(Q3, Q1, rtol=1e-6)
    sim.forget()
    assert sim._memo is None
    _, Q4 = (np.array(v) for v in sim(g))
    assert np.allclose(Q4, Q1, rtol=1e-12)


def test_eager_jacobian_gives_the_same_values_and_jacobian(loop, paper_car):
    """With ``eager_jacobian`` one integration of states + sensitivities answers both the
    evaluation and the Jacobian call that follows (no second integration: the Jacobian comes
    from memory). Its values agree with the values-only integration to 1e-8 of each state's
    largest value and the quadratures to 1e-8 relative (100x reltol: the error test and
    Newton iterations see the extra rows, so the steps differ slightly), and its Jacobian is
    the non-eager one (the same integration) to 1e-12 of each row's largest entry."""
    cars = _cars(paper_car, 2)
    th = ca.MX.sym("th", 8)
    plain = DifferentiableSimulation(loop, TIGHT, cars, quads=("acc", "force"))
    eager = DifferentiableSimulation(loop, TIGHT, cars, quads=("acc", "force"))
    eager.eager_jacobian = True
    fns = [ca.Function("f", [th], [*s(th), *(ca.jacobian(ca.vec(e), th) for e in s(th))])
           for s in (plain, eager)]
    runs = []
    real_run = eager._run
    eager._run = lambda theta, sens: runs.append(sens) or real_run(theta, sens)
    a, b = ([np.array(v, dtype=float) for v in F(GAINS.vector())] for F in fns)
    assert runs == ["states"]  # one integration served the values and the Jacobian
    X, Xe = a[0], b[0]
    assert np.max(np.max(np.abs(Xe - X), axis=1) / np.max(np.abs(X), axis=1)) <= 1e-8
    np.testing.assert_allclose(b[1], a[1], rtol=1e-8)
    for J, Je in zip(a[2:], b[2:]):
        keep = np.max(np.abs(J), axis=1) > 0
        assert _row_rel(Je[keep], J[keep]) <= 1e-12


def test_signals_output_and_its_jacobian(loop, paper_car):
    """With ``signals``, the first output is those signals on the grid: equal to the plain
    simulation's signals (1e-8 of each signal's largest value, the same tolerance as the
    states); its Jacobian, C dx/dgains + dC/dgains [x; r] computed in numpy, equals CasADi's
    differentiation of C(gains, car) [X; r] built from the states output (the same
    integration, so only the algebra is compared: to 1e-8 of each signal's largest
    sensitivity, the rounding bound for the force row, whose terms cancel by ~3e6)."""
    names = ("travel", "force")
    cars = _cars(paper_car, 2)
    N = TIGHT.grid().size
    sim = DifferentiableSimulation(loop, TIGHT, cars, quads=("acc",), signals=names)
    states = DifferentiableSimulation(loop, TIGHT, cars, quads=("acc",))
    # X from the same integration as dX/dgains: the force row of C holds gains of 1e9 and its
    # sensitivities cancel by a factor ~3e6, so the 1e-9 difference between a values-only and
    # a values + sensitivities integration would show as 1e-5 here
    states.eager_jacobian = sim.eager_jacobian = True
    th = ca.MX.sym("th", 8)
    Y, _ = sim(th)
    X, _ = states(th)
    rows = [loop.signal_names.index(n) for n in names]
    road = ca.DM(np.asarray(loop.road(TIGHT.grid()), dtype=float).reshape(1, -1))
    Y2 = ca.hcat([ca.mtimes(loop.signal_matrix_family(th, ca.DM(cars[:, k]))[rows, :],
                            ca.vertcat(X[:, k * N:(k + 1) * N], road)) for k in range(2)])
    F = ca.Function("F", [th], [Y, ca.jacobian(ca.vec(Y), th), ca.jacobian(ca.vec(Y2), th)])
    y, J, J2 = (np.array(v, dtype=float) for v in F(GAINS.vector()))
    for k in range(2):
        ref = ClosedLoop(loop.design, plant=paper_car.scaled(Mb=(0.8, 1.2)[k])).simulate(GAINS, TIGHT)
        for i, n in enumerate(names):
            got = y[i, k * N:(k + 1) * N]
            assert np.max(np.abs(got - ref.signals[n])) <= 1e-8 * np.max(np.abs(ref.signals[n])), (k, n)
            r = i + len(names) * (np.arange(N) + N * k)  # rows of vec(Y) for signal i, car k
            assert np.max(np.abs(J[r] - J2[r])) <= 1e-8 * np.max(np.abs(J2[r])), (k, n)


def test_aggregate_output_and_its_gradient(loop, paper_car):
    """With ``aggregate``, the first output is KS(v) = logsumexp(rho [v; -v]) / rho of v =
    signal / scale per signal and car: equal to CasADi's logsumexp of the signals output (1e-12
    relative: the same integration), and its gradient, contracted over time in numpy, equals
    CasADi's differentiation of that logsumexp (1e-8 of each row's largest entry, the force
    row's rounding bound as in the signals test)."""
    names, rho = ("travel", "force"), 2000.0
    cars = _cars(paper_car, 2)
    N = TIGHT.grid().size
    scales = np.array([[0.08, 0.07], [2500.0, 2000.0]])
    agg = DifferentiableSimulation(loop, TIGHT, cars, quads=("acc",), signals=names, aggregate=(rho, scales))
    sig = DifferentiableSimulation(loop, TIGHT, cars, quads=("acc",), signals=names)
    agg.eager_jacobian = sig.eager_jacobian = True  # values and sensitivities from one integration
    th = ca.MX.sym("th", 8)
    K_, _ = agg(th)
    Y, _ = sig(th)
    ref = ca.vertcat(*[ca.logsumexp(rho * ca.vertcat(v.T, -v.T)) / rho
                       for k in range(2) for i in range(2)
                       for v in [Y[i, k * N:(k + 1) * N] / scales[i, k]]])
    F = ca.Function("F", [th], [ca.vec(K_), ref, ca.jacobian(ca.vec(K_), th), ca.jacobian(ref, th)])
    k1, k2, J1, J2 = (np.array(v, dtype=float) for v in F(GAINS.vector()))
    np.testing.assert_allclose(k1, k2, rtol=1e-12)
    assert np.all(k1 > 0.05)  # real peaks: 5 % of the scales or more
    assert _row_rel(J1, J2) <= 1e-8


def test_one_meaning_per_output(loop, paper_car):
    """The three simulations each return one thing: states, signals or aggregates; each equals
    what the general callback gives for the same request, bit for bit."""
    from dobtune.sim.sensitivity import AggregateSimulation, SignalSimulation, StateSimulation

    cars = _cars(paper_car, 1)
    opts = SimOptions(t_end=1.0, dt=1e-2)
    theta = np.array(GAINS.vector(), dtype=float)
    names = ("travel", "force")
    scales = np.ones((2, 1))
    pairs = [(StateSimulation(loop, opts, cars, quads=("acc",)),
              DifferentiableSimulation(loop, opts, cars, quads=("acc",)), "X"),
             (SignalSimulation(loop, opts, cars, names, quads=("acc",)),
              DifferentiableSimulation(loop, opts, cars, quads=("acc",), signals=names), "Y"),
             (AggregateSimulation(loop, opts, cars, names, 50.0, scales, quads=("acc",)),
              DifferentiableSimulation(loop, opts, cars, quads=("acc",), signals=names,
                                       aggregate=(50.0, scales)), "KS")]
    for new, old, first in pairs:
        assert new.name_out(0) == first
        for a, b in zip(new(theta), old(theta)):
            assert np.array_equal(np.array(a), np.array(b))
    with pytest.raises(ValueError):
        SignalSimulation(loop, opts, cars, ())


# --------------------------------------------------------------------------------------------
# Every integral a tuning can ask for, in every combination, against central differences
# --------------------------------------------------------------------------------------------

#: the tuning's horizon and tolerances (the defect showed in the decay after the bump: T = 1.5 s
#: hid it), a coarse grid (the integrals do not depend on it)
TUNING_OPTIONS = SimOptions(t_end=3.0, dt=1e-2)
#: the reference: 1000x tighter tolerances, central differences in log-gain space at h and 2h,
#: combined by Richardson extrapolation (4 D(h) - D(2h)) / 3
REFERENCE_OPTIONS = SimOptions(t_end=3.0, dt=1e-2, reltol=1e-11, abstol=1e-13)
FD_STEP = 1e-3
#: (family, its parameters, values, Wk filter): skyhook at the gain whose tuning under a
#: tire-load RMS limit failed; skyhook-groundhook for two gain directions, with and without Wk
#: (acc_wk exists only with it)
FD_CASES = {"skyhook": ("skyhook", ("c_sky",), (5490.0,), None),
            "sg": ("skyhook-groundhook", ("c_sky", "c_gnd"), (5490.0, 500.0), None),
            "sg-wk": ("skyhook-groundhook", ("c_sky", "c_gnd"), (5490.0, 500.0), "wk")}


def _tuning_integrals(weighting):
    """The integrals a tuning's objective terms and RMS limits can take (tune.nlp.RMS_QUADRATURE):
    acc_wk only on a loop with the Wk filter."""
    from dobtune.tune.nlp import RMS_QUADRATURE

    names = ClosedLoop(Design(Vehicle(), "passive", "physical"), weighting=weighting).quad_names
    return tuple(q for q in names if q in set(RMS_QUADRATURE.values()))


def _combinations():
    for case, (_, _, _, weighting) in FD_CASES.items():
        names = _tuning_integrals(weighting)
        for n in range(1, len(names) + 1):
            for combo in itertools.combinations(names, n):
                yield pytest.param(case, combo, id=f"{case}:{'+'.join(combo)}")


@pytest.fixture(scope="module")
def fd_case(paper_car):
    """{case: (the parametrised loop the NLP builds, theta, {integral: reference d integral /
    d log gain})}, the reference from the plain simulation (ClosedLoop.simulate: values only,
    an independent path from the callback's sensitivities), built on first use."""
    cache = {}

    def get(case):
        if case not in cache:
            controller, names, values, weighting = FD_CASES[case]
            theta = np.array(values)
            plain = ClosedLoop(Design(paper_car, controller, "physical"), weighting=weighting)

            def differences(h):
                cols = []
                for e in np.eye(theta.size):
                    up, down = (plain.simulate(FamilyGains(controller, tuple(zip(names, theta * np.exp(s * h * e)))),
                                               REFERENCE_OPTIONS).integrals for s in (1.0, -1.0))
                    cols.append([(up[q] - down[q]) / (2 * h) for q in plain.quad_names])
                return np.array(cols).T
            d1, d2 = differences(FD_STEP), differences(2 * FD_STEP)
            ref = dict(zip(plain.quad_names, (4 * d1 - d2) / 3))
            loop = ClosedLoop(Design(paper_car, controller, "physical", parametrised=True), weighting=weighting)
            cache[case] = (loop, theta, ref)
        return cache[case]
    return get


def test_the_integrals_tested_are_those_a_tuning_takes():
    """The combinations cover every integral a tuning can request (its objective terms and the
    tire-load RMS limit), all of a loop's integrals: a new one enters the test by itself."""
    from dobtune.tune.nlp import RMS_QUADRATURE

    assert set(_tuning_integrals("wk")) == set(RMS_QUADRATURE.values())
    assert _tuning_integrals(None) == ("acc", "force", "tire_load", "travel")


@pytest.mark.parametrize("case, quads", list(_combinations()))
def test_every_integral_sensitivity_in_every_combination(paper_car, fd_case, case, quads):
    """Each integral's gradient (log gains), integrated as sensitivities beside any other
    integrals a tuning can ask for, at the tuning's tolerances, equals the central differences
    to 1e-4 of its largest entry.

    CVODES's Newton systems are solved by LU (sim.loop.SENSITIVITY_LINEAR_SOLVER). With CasADi's
    default QR the acceleration integral's gradient came out wrong beside the tire-load one
    (skyhook: by 120%, skyhook-groundhook: 0.3%; -0.264 against -0.208 in the objective).
    The reference: Richardson's truncation is O(h^4) ~ 1e-12; its noise ~ the values'
    smoothness at reltol 1e-11 over h, measured (against D(h) alone) within 4e-6 of each row's
    largest entry. The sensitivities follow the states' steps at reltol 1e-8 (they are kept out
    of the error test, see DifferentiableSimulation): measured within 7e-6.
    """
    loop, theta, ref = fd_case(case)
    sim = StateSimulation(loop, TUNING_OPTIONS, car_vector(paper_car)[:, None], quads=quads)
    J = np.asarray(sim.jacobian_blocks(theta)[1], dtype=float) * theta  # d Q / d log gain
    for i, q in enumerate(quads):
        assert np.max(np.abs(J[i] - ref[q])) <= 1e-4 * np.max(np.abs(ref[q])), (q, J[i], ref[q])
