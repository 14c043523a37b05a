"""The tuning layer (tune.py): derivatives, constraint aggregates, tuned designs, multi-start.

Independent references used here (never numbers copied from the code under test):

* central finite differences of ``TuningNLP.evaluate_fg`` for the CasADi/CVODES Jacobian;
* the exact LTI response (conftest: matrix exponential of the hand-assembled closed loop, with
  Gauss-Legendre quadrature for the RMS integrals) for every re-simulated metric of a tuned
  design, plus a fresh ``ClosedLoop`` integrated at tighter tolerances;
* omega = sqrt(Kt*Mb/(Mus*(Mb+Mus))) and the Young's-inequality counts n = (3, 1) typed from
  docs/design.md sections 3-4 for the theorem's conditions lambda_j/omega > n_j*eps_j;
* the passive car's exact acc_rms (conftest ``passive_reference``) for the improvement claim;
* the bounds of the Kreisselmeier-Steinhauser function, max|v| <= KS(v) <= max|v| + log(2N)/rho;
* Latin-hypercube stratification counted directly in log space.

The only inputs taken from the package are the feedback row K of a law (``Design.gain_matrix``,
tested against closed forms in test_design.py) and, where stated, a fresh ``ClosedLoop``.
"""
from __future__ import annotations

import copy
import math
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from dobtune import GAIN_NAMES
from dobtune.model.design import Design, Gains
from dobtune.model.road import Bump
from dobtune.sim.simulate import ClosedLoop, SimOptions
from dobtune.tune import (PROJECTION_CAP, Limits, SolverSettings, TuningNLP, TuningProblem, latin_hypercube,
                          start_points, tune)

TRAVEL_LIMIT, FORCE_LIMIT = 0.08, 2500.0
#: Young's-inequality counts of this plant's recursion (docs/design.md 3: lambda1 > 3*eps1, lambda2 > eps2)
YOUNG_COUNTS = (3, 1)
#: the paper's bump (docs/design.md 1): height 0.05 m peak-to-peak (0.025*(1 - cos)), 0.5 s to 0.75 s
BUMP = dict(height=0.05, start=0.5, duration=0.25)
GRID = np.linspace(0.0, 3.0, 3001)  # T = 3 s, dt = 1e-3 s (the default SimOptions)


def _omega(car):
    """docs/design.md 4, typed by hand."""
    return math.sqrt(car.Kt * car.Mb / (car.Mus * (car.Mb + car.Mus)))


@pytest.fixture(scope="module")
def exact(paper_car, hand_loop, exact_response, ref_metrics):
    """exact(controller, coordinates, gains) -> metrics of the design on the paper's bump
    (T = 3 s, dt = 1e-3), by matrix exponential of the hand-assembled closed loop."""
    def run(controller, coordinates, gains):
        K = Design(paper_car, controller, coordinates).gain_matrix(gains)
        loop = hand_loop(paper_car, K, gains.lam, observer=(controller == "dobc"))
        assert np.all(np.linalg.eigvals(loop.A).real < 0), "closed loop not stable"
        X, sig, integ = exact_response(loop, BUMP["height"], BUMP["start"], BUMP["duration"], GRID)
        return ref_metrics(sig, integ, 3.0)
    return run


def _rows(nlp):
    """{group name: (offset, size)} in g."""
    return {name: (off, n) for name, off, n in nlp.groups}


def _fg(nlp, w):
    f, g = nlp.evaluate_fg(np.asarray(w, dtype=float))
    return np.concatenate([[float(f)], np.array(g, dtype=float).ravel()])


# --------------------------------------------------------------------------------------------
# 1. Gradients through CVODES against central finite differences
# --------------------------------------------------------------------------------------------

#: Tolerances of the finite-difference references. reltol 1e-10 / abstol 1e-12 (the brief's
#: suggestion) is not tight enough for the objective row: its quadratures carry an integration
#: noise of about 3e-9 relative from one w to the next, which central differences with h = 1e-4
#: turn into a 2e-4 error (measured). At 1e-12 / 1e-14 that FD error is <= 7e-6, and the CasADi
#: Jacobian agrees with a 4th-order stencil (h = 1e-3) to <= 9e-7.
TIGHT = SimOptions(reltol=1e-12, abstol=1e-14)
FD_STEP = 1e-4     # in log-gain space
GRAD_RTOL = 1e-4   # per row: max_i |J_ad - J_fd| <= GRAD_RTOL * max_i |J_ad|

GRAD_DESIGNS = {
    "c40-lambda200-eps1": (40, 40, 40, 40, 200, 200, 1.0, 1.0),
    "mixed": (5, 10, 20, 30, 100, 800, 0.5, 3.0),
}


@pytest.fixture(scope="module")
def tight_nlp():
    return TuningNLP(TuningProblem(options=TIGHT), SolverSettings())


@pytest.fixture(scope="module")
def fd_jacobians(tight_nlp):
    """Central differences of [f; g] w.r.t. all 8 log-gains, h = 1e-4, at each design."""
    out = {}
    for name, theta in GRAD_DESIGNS.items():
        w = np.log(theta)
        cols = []
        for i in range(len(w)):
            e = np.zeros(len(w))
            e[i] = FD_STEP
            cols.append((_fg(tight_nlp, w + e) - _fg(tight_nlp, w - e)) / (2 * FD_STEP))
        out[name] = np.column_stack(cols)
    return out


def _row_errors(J, ref):
    scale = np.maximum(np.abs(ref).max(axis=1), 1e-300)
    return np.abs(J - ref).max(axis=1) / scale


@pytest.mark.parametrize("name", list(GRAD_DESIGNS))
def test_forward_sensitivity_jacobian_matches_central_differences(tight_nlp, fd_jacobians, name):
    """d[f; g]/dw (all 8 gains, every row: objective, KS travel, KS force, theorem, gain cap)
    from CasADi's forward CVODES sensitivities == central differences, 1e-4 relative per row."""
    nlp = tight_nlp
    assert nlp.free == GAIN_NAMES
    W = ca.MX.sym("w", 8)
    F, G = nlp.evaluate_fg(W)
    jacobian = ca.Function("jacobian_fg", [W], [ca.jacobian(ca.vertcat(F, G), W)])
    w = np.log(GRAD_DESIGNS[name])
    J = np.array(jacobian(w), dtype=float)
    ref = fd_jacobians[name]
    assert J.shape == ref.shape == (1 + nlp.lbg.size, 8)
    rows = _rows(nlp)
    # the rows that go through the integrator really depend on the gains
    for k in (0, 1 + rows["travel"][0], 1 + rows["force"][0]):
        assert np.abs(ref[k]).max() > 1e-6
    err = _row_errors(J, ref)
    assert err.max() <= GRAD_RTOL, f"row errors {err}"
    # the objective's gradient, whole vector, relative to its norm
    assert np.linalg.norm(J[0] - ref[0]) <= GRAD_RTOL * np.linalg.norm(ref[0])


@pytest.mark.parametrize("name", list(GRAD_DESIGNS))
def test_reverse_mode_gradients_match_central_differences(tight_nlp, fd_jacobians, name):
    """Reverse mode through ``evaluate_fg`` (CasADi builds adjoint-sensitivity CVODES
    integrators, ``asens*``, for it): the gradients of the objective and of the KS travel and
    force rows == central differences, 1e-4 relative, at the same tight tolerances."""
    nlp = tight_nlp
    rev = nlp.evaluate_fg.reverse(1)
    w = np.log(GRAD_DESIGNS[name])
    f, g = nlp.evaluate_fg(w)
    ng = nlp.lbg.size
    rows = _rows(nlp)
    ref = fd_jacobians[name]
    for k in (None, rows["travel"][0], rows["force"][0]):
        seed_f, seed_g = (1.0, np.zeros(ng)) if k is None else (0.0, np.eye(ng)[k])
        grad = np.array(rev(w, f, g, seed_f, seed_g), dtype=float).ravel()
        r = ref[0 if k is None else 1 + k]
        assert np.abs(grad - r).max() <= GRAD_RTOL * np.abs(r).max(), (k, grad, r)


@pytest.mark.slow
def test_adjoint_setting_gradient_matches_central_differences(fd_jacobians):
    """``SolverSettings(sensitivity='adjoint')``: the objective's gradient (reverse mode) at
    default tolerances == the tight FD reference, 1e-4 relative (the looser integration moves
    this gradient by ~5e-7).

    Slow: building this TuningNLP takes 100-140 s (casadi 3.8; forward: ~1.3 s), nearly all of
    it in the IPOPT nlpsol construction. With this setting every derivative at reltol 1e-12
    (the FD tolerances) stops with CVodeB CV_TOO_MUCH_WORK at both designs, while the reverse
    mode of the forward-configured integrator works there (previous test).
    """
    nlp = TuningNLP(TuningProblem(), SolverSettings(sensitivity="adjoint"))
    W = ca.MX.sym("w", 8)
    F, _ = nlp.evaluate_fg(W)
    grad = ca.Function("grad_f", [W], [ca.gradient(F, W)])
    for name in GRAD_DESIGNS:
        gf = np.array(grad(np.log(GRAD_DESIGNS[name])), dtype=float).ravel()
        ref = fd_jacobians[name][0]
        assert np.abs(gf - ref).max() <= GRAD_RTOL * np.abs(ref).max(), name


# --------------------------------------------------------------------------------------------
# 2. The KS aggregates bound the grid peaks; the objective is the normalised RMS
# --------------------------------------------------------------------------------------------

def _random_designs(car, n_dobc=4, n_back=2, seed=7):
    """Seeded random designs, rejecting those that are not computable (max|K| > 1e10)."""
    rng = np.random.default_rng(seed)
    out = []
    while sum(1 for d in out if d[0] == "dobc") < n_dobc:
        c = np.exp(rng.uniform(np.log(2.0), np.log(200.0), 4))
        lam = np.exp(rng.uniform(np.log(50.0), np.log(3000.0), 2))
        eps = np.exp(rng.uniform(np.log(0.2), np.log(20.0), 2))
        g = Gains(tuple(c), tuple(lam), tuple(eps))
        if np.abs(Design(car, "dobc", "scaled").gain_matrix(g)).max() < 1e10:
            out.append(("dobc", "scaled", g))
    for _ in range(n_back):
        c = np.exp(rng.uniform(np.log(5.0), np.log(300.0), 4))
        out.append(("backstepping", "physical", Gains(tuple(c))))
    return out


@pytest.fixture(scope="module")
def nlps():
    """TuningNLP per (controller, coordinates), default limits and tolerances."""
    return {("dobc", "scaled"): TuningNLP(TuningProblem(), SolverSettings()),
            ("backstepping", "physical"): TuningNLP(
                TuningProblem(controller="backstepping", coordinates="physical"), SolverSettings())}


def test_ks_aggregates_bound_resimulated_peaks(nlps, paper_car, passive_reference):
    """For random designs: max_k |v_k| <= KS(v) <= max_k |v_k| + log(2N)/rho, v = travel/limit
    and force/limit on the grid of an independent simulation (fresh ClosedLoop, 100x tighter
    tolerances); slack 1e-6 for the integration difference. The objective row equals
    acc_rms/acc_rms(passive, exact) to 1e-5."""
    checked = 0
    for controller, coords, gains in _random_designs(paper_car):
        nlp = nlps[(controller, coords)]
        rho = nlp.settings.ks_rho
        N = GRID.size
        w = np.log(gains.vector()[nlp.index])
        try:
            v = _fg(nlp, w)
        except RuntimeError:  # too stiff for the solver's step budget: not a KS question
            continue
        loop = ClosedLoop(Design(paper_car, controller, coords), road=Bump())
        tr = loop.simulate(gains, SimOptions(reltol=1e-10, abstol=1e-12), fresh=True)
        assert tr.time.size == N
        travel = np.abs(tr.states[2]).max() / TRAVEL_LIMIT  # y3 is the suspension travel
        force = np.abs(tr.signals["force"]).max() / FORCE_LIMIT
        rows = _rows(nlp)
        ks_t, ks_f = v[1 + rows["travel"][0]], v[1 + rows["force"][0]]
        for ks, peak in ((ks_t, travel), (ks_f, force)):
            assert ks >= peak - 1e-6, (controller, gains, ks, peak)
            assert ks <= peak + math.log(2 * N) / rho + 1e-6, (controller, gains, ks, peak)
        acc_rms = math.sqrt(tr.integrals["acc"] / 3.0)
        assert v[0] == pytest.approx(acc_rms / passive_reference["acc_rms"], rel=1e-5)
        checked += 1
    assert checked >= 5


def test_pointwise_rows_are_the_resimulated_signals(paper_car):
    """constraints='pointwise': the travel and force rows are travel_k/limit and u_k/limit at
    every grid point of an independent simulation (to 1e-6 of the limit)."""
    nlp = TuningNLP(TuningProblem(), SolverSettings(constraints="pointwise"))
    gains = Gains((40.0,) * 4, (200.0, 200.0), (1.0, 1.0))
    v = _fg(nlp, np.log(gains.vector()))
    rows = _rows(nlp)
    assert rows["travel"][1] == rows["force"][1] == GRID.size
    loop = ClosedLoop(Design(paper_car, "dobc", "scaled"), road=Bump())
    tr = loop.simulate(gains, SimOptions(reltol=1e-10, abstol=1e-12), fresh=True)
    o, n = rows["travel"]
    assert np.abs(v[1 + o:1 + o + n] - tr.states[2] / TRAVEL_LIMIT).max() <= 1e-6
    o, n = rows["force"]
    assert np.abs(v[1 + o:1 + o + n] - tr.signals["force"] / FORCE_LIMIT).max() <= 1e-6
    # and the bounds are the limits, tightened by a small back-off only
    assert np.all(nlp.ubg[o:o + n] < 1) and np.all(nlp.ubg[o:o + n] > 0.99)


# --------------------------------------------------------------------------------------------
# 3. Tuning the proposed law on the paper's bump
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def tuned_dobc():
    """Reduced budget: only the paper's-gains start (projected), 80 iterations (it converges in
    about 60; with 50 it stops short and the result is 'unconverged')."""
    return tune(TuningProblem(), SolverSettings(starts=0, max_iter=80))


def test_tuned_dobc_honours_limits_and_theorem_and_beats_passive(tuned_dobc, paper_car, exact,
                                                                 passive_reference):
    res = tuned_dobc
    assert res.status == "optimal", res.message
    g = res.gains
    # bounds of the tuning problem
    for name, v in zip(GAIN_NAMES, g.vector()):
        lo, hi = TuningProblem().bound(name)
        assert lo <= v <= hi, name
    # theorem: lambda_j/omega > n_j*eps_j, omega and n_j typed from docs/design.md
    om = _omega(paper_car)
    for lam, n, eps in zip(g.lam, YOUNG_COUNTS, g.eps):
        assert lam / om > n * eps
    # independent re-simulations: exact LTI, and a fresh CVODES loop at 100x tighter tolerances
    ex = exact("dobc", "scaled", g)
    loop = ClosedLoop(Design(paper_car, "dobc", "scaled"), road=Bump())
    tr = loop.simulate(g, SimOptions(reltol=1e-10, abstol=1e-12), fresh=True)
    for travel, force in ((ex["susp_travel_peak"], ex["force_peak"]),
                          (np.abs(tr.states[2]).max(), np.abs(tr.signals["force"]).max())):
        assert travel <= TRAVEL_LIMIT
        assert force <= FORCE_LIMIT
    acc = math.sqrt(tr.integrals["acc"] / 3.0)
    assert acc == pytest.approx(ex["acc_rms"], rel=1e-6)
    # at least 45 % below the passive car (exact reference)
    assert ex["acc_rms"] <= 0.55 * passive_reference["acc_rms"]
    # what the result reports is what the design does (exact reference, 1e-6)
    for k, v in ex.items():
        assert res.metrics[k] == pytest.approx(v, rel=1e-6, abs=1e-9), k
    assert res.constraints["susp_travel_peak"]["value"] == pytest.approx(ex["susp_travel_peak"], rel=1e-6)
    assert res.constraints["force_peak"]["value"] == pytest.approx(ex["force_peak"], rel=1e-6)
    assert res.best.objective == pytest.approx(ex["acc_rms"] / passive_reference["acc_rms"], rel=1e-5)


def test_active_force_limit_is_honoured_and_attained(tuned_dobc, exact, passive_reference):
    """With 1200 N (the default-limit optimum above peaks at ~1240 N) the force limit binds: the
    exact re-simulated peak is <= 1200 N and, because KS overestimates the grid peak by at most
    log(2N)/rho of the limit, >= 1200*(1 - 2e-3 - log(2N)/rho) (2e-3: the documented 1e-3
    back-off plus solver tolerance)."""
    limit = 1200.0
    assert tuned_dobc.metrics["force_peak"] > limit  # the limit really cuts
    st = SolverSettings(starts=2, max_iter=80)
    res = tune(TuningProblem(limits=Limits(force=limit)), st)
    assert res.status == "optimal", res.message
    ex = exact("dobc", "scaled", res.gains)
    lower = limit * (1 - 2e-3 - math.log(2 * GRID.size) / st.ks_rho)
    assert lower <= ex["force_peak"] <= limit
    assert ex["susp_travel_peak"] <= TRAVEL_LIMIT
    assert ex["acc_rms"] <= 0.55 * passive_reference["acc_rms"]


# --------------------------------------------------------------------------------------------
# 4. Tuned backstepping against the published gains under the same limits
# --------------------------------------------------------------------------------------------

def test_tuned_backstepping_beats_published_gains(exact):
    res = tune(TuningProblem(controller="backstepping", coordinates="physical"),
               SolverSettings(starts=1, max_iter=50))
    assert res.status == "optimal", res.message
    g = res.gains
    # only c is tuned; the observer gains of the base vector are not the law's business
    assert np.allclose(g.lam, (1.0, 1.0)) and all(math.isinf(e) for e in g.eps)
    published = exact("backstepping", "physical", Gains())
    tuned = exact("backstepping", "physical", g)
    published_ok = (published["susp_travel_peak"] <= TRAVEL_LIMIT
                    and published["force_peak"] <= FORCE_LIMIT)
    assert (not published_ok) or published["acc_rms"] > tuned["acc_rms"]
    assert tuned["susp_travel_peak"] <= TRAVEL_LIMIT
    assert tuned["force_peak"] <= FORCE_LIMIT
    assert tuned["acc_rms"] < published["acc_rms"]
    assert res.metrics["acc_rms"] == pytest.approx(tuned["acc_rms"], rel=1e-6)


# --------------------------------------------------------------------------------------------
# Infeasible limits
# --------------------------------------------------------------------------------------------

def test_infeasible_limits_reported_infeasible_with_small_budget():
    """No start can meet a 10 N force limit on the 5 cm bump, so the answer is 'infeasible'
    (CLI exit 4), whatever the budget. With 5 iterations the least-violating iterate also
    breaks the gain cap; that must not turn the verdict into 'failed' (exit 5, "a tuned design
    failed its verification"): there is no tuned design to verify."""
    res = tune(TuningProblem(limits=Limits(force=10.0)), SolverSettings(starts=0, max_iter=5))
    assert not any(s.feasible for s in res.starts)
    assert res.status == "infeasible", res.message


# --------------------------------------------------------------------------------------------
# 6. Reproducibility: seeds and parallel starts
# --------------------------------------------------------------------------------------------

def _start_summary(res):
    return [(s.index, s.status, s.iterations, s.objective, np.array(s.gains), np.array(s.start))
            for s in sorted(res.starts, key=lambda s: s.index)]


def _assert_same(a, b, rtol=1e-9):
    assert a.status == b.status
    np.testing.assert_allclose(a.gains.vector(), b.gains.vector(), rtol=rtol)
    sa, sb = _start_summary(a), _start_summary(b)
    assert len(sa) == len(sb)
    for x, y in zip(sa, sb):
        assert x[:3] == y[:3]
        assert x[3] == pytest.approx(y[3], rel=rtol)
        np.testing.assert_allclose(x[4], y[4], rtol=rtol)
        np.testing.assert_allclose(x[5], y[5], rtol=0)


def test_same_seed_same_result_and_jobs_do_not_matter():
    """Same seed twice (jobs=1), and jobs=2, give the same starts, iterates and answer."""
    pb = TuningProblem()
    st = SolverSettings(starts=2, max_iter=6, seed=3)
    first = tune(pb, st)
    again = tune(pb, st)
    par = tune(pb, replace(st, jobs=2))
    assert len(first.starts) == 3
    _assert_same(first, again)
    _assert_same(first, par)
    assert [s.index for s in par.starts] == [0, 1, 2]


def test_different_seed_different_starts(nlps):
    nlp = nlps[("dobc", "scaled")]
    a, b = copy.copy(nlp), copy.copy(nlp)
    a.settings = replace(nlp.settings, starts=5, seed=0)
    b.settings = replace(nlp.settings, starts=5, seed=1)
    pa, pb = start_points(a), start_points(b)
    assert len(pa) == len(pb) == 6
    # Latin-hypercube starts differ in every start; the paper's start (last) does not
    for x, y in zip(pa[:-1], pb[:-1]):
        assert np.abs(np.log(x) - np.log(y)).max() > 1e-3
    np.testing.assert_array_equal(pa[-1], pb[-1])
    np.testing.assert_array_equal(start_points(a)[0], pa[0])  # same seed, same points
    lows, highs = np.full(3, 0.5), np.full(3, 500.0)
    assert not np.allclose(latin_hypercube(4, lows, highs, 0), latin_hypercube(4, lows, highs, 1))


def test_start_points_are_projected_into_the_feasible_set(nlps, paper_car):
    """The default starts (8 + the paper's, seed 0) are what ``TuningNLP.project`` promises:
    inside the bounds, meeting the theorem (checked with the hand omega and n_j = 3, 1) and
    computable (max|K| <= PROJECTION_CAP of the cap); and they are distinct in every gain.

    (Regression guard: before commit 05defe3, 7 of the 8 Latin-hypercube starts came out at
    lambda1 = lambda2 = 9999, eps1 = eps2 = 999.9, breaking both theorem conditions: the
    gain-cap loop doubled eps, the theorem fix then doubled lambda, which raised the gains
    again, until both sat at their upper bounds.)
    """
    nlp = nlps[("dobc", "scaled")]
    assert (nlp.settings.starts, nlp.settings.seed) == (8, 0)
    om = _omega(paper_car)
    design = Design(paper_car, "dobc", "scaled")
    pts = start_points(nlp)
    assert len(pts) == 9
    bad = []
    for k, th in enumerate(pts):
        for name, v in zip(GAIN_NAMES, th):
            lo, hi = nlp.problem.bound(name)
            assert lo <= v <= hi, name
        g = Gains.from_vector(th)
        if not all(lam / om > n * eps for lam, n, eps in zip(g.lam, YOUNG_COUNTS, g.eps)) \
                or np.abs(design.gain_matrix(g)).max() > PROJECTION_CAP * nlp.problem.gain_cap:
            bad.append((k, np.round(th, 4).tolist()))
    assert not bad, f"{len(bad)} of {len(pts)} starts outside the set project() promises: {bad}"
    # distinct starts in every coordinate (a space-filling design, not one corner)
    P = np.log(np.array(pts[:-1]))
    for d in range(8):
        # starts the projection pushed onto a bound may coincide there; the others must differ
        lo, hi = np.log(nlp.problem.bound(GAIN_NAMES[d]))
        inner = P[(P[:, d] > lo + 1e-9) & (P[:, d] < hi - 1e-9), d]
        assert np.unique(np.round(inner, 6)).size == inner.size, GAIN_NAMES[d]
        assert inner.size >= P.shape[0] // 2, GAIN_NAMES[d]
    # the paper's c survive the projection (within bounds; eps is what makes them computable)
    np.testing.assert_allclose(pts[-1][:4], [40, 40, 40, 40])


# --------------------------------------------------------------------------------------------
# 7. Latin hypercube
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("n,seed", [(1, 0), (5, 1), (8, 0), (13, 42)])
def test_latin_hypercube_one_point_per_stratum(n, seed):
    lows = np.array([0.5, 1.0, 1e-2, 3.0])
    highs = np.array([500.0, 1e4, 1e3, 4.0])
    pts = latin_hypercube(n, lows, highs, seed)
    assert pts.shape == (n, 4)
    assert np.all(pts >= lows) and np.all(pts <= highs)
    u = (np.log(pts) - np.log(lows)) / (np.log(highs) - np.log(lows))
    strata = np.floor(u * n).astype(int)
    for d in range(4):
        assert sorted(strata[:, d]) == list(range(n)), (d, strata[:, d])
    np.testing.assert_array_equal(pts, latin_hypercube(n, lows, highs, seed))


# --------------------------------------------------------------------------------------------
# 8. Honest statuses, gains at the bounds of the search box, the time budget
# --------------------------------------------------------------------------------------------

IPOPT_CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@pytest.mark.parametrize("problem,settings", [
    (TuningProblem(), SolverSettings(starts=1, max_iter=5)),
    (TuningProblem(controller="backstepping", coordinates="physical"), SolverSettings(starts=0, max_iter=50)),
], ids=["dobc-5-iterations", "backstepping-50-iterations"])
def test_status_follows_ipopt_return_status_of_each_start(problem, settings):
    """Each start's status is IPOPT's own return_status (re-run from the same start on a fresh
    NLP, read from solver.stats()); the tuning is 'optimal' only if a start IPOPT reports as
    converged ended (not kept its start: gains != start) at the best feasible objective (to
    1e-5), otherwise a feasible verified answer is 'unconverged'."""
    res = tune(problem, settings)
    fresh = TuningNLP(problem, settings)
    converged_at = []
    for s in res.starts:
        again = fresh.solve(np.array(s.start))
        raw = fresh.solver.stats()["return_status"]
        assert s.status.split(" (")[0] == raw, (s.index, s.status, raw)
        assert again.status == s.status
        kept = np.array_equal(np.array(s.gains), np.array(s.start))
        assert s.converged == (raw in IPOPT_CONVERGED and not kept)
        converged_at.append(raw in IPOPT_CONVERGED and not kept and s.feasible)
    fmin = min(s.objective for s in res.starts if s.feasible)
    expect_optimal = any(c and s.objective <= fmin + 1e-5 * max(1.0, abs(fmin))
                         for c, s in zip(converged_at, res.starts))
    assert res.status == ("optimal" if expect_optimal else "unconverged"), res.message
    if settings.max_iter == 5:
        assert res.status == "unconverged"  # 5 iterations converge nothing here
    else:
        assert res.status == "optimal"


def test_start_kept_is_not_converged():
    """A start whose IPOPT run ended worse (the start design kept) did not converge to its
    reported design, whatever IPOPT said about its own end point."""
    from dobtune.tune import StartResult
    args = dict(objective=1.0, iterations=3, seconds=0.1, violation=0.0, gains=[1.0] * 8, start=[1.0] * 8)
    assert StartResult(status="Solve_Succeeded", **args).converged
    assert StartResult(status="Solved_To_Acceptable_Level", **args).converged
    assert not StartResult(status="Solve_Succeeded (start kept)", **args).converged
    assert not StartResult(status="Maximum_Iterations_Exceeded", **args).converged
    assert not StartResult(status="Maximum_WallTime_Exceeded", **args).converged


def test_at_bounds_against_the_box_given():
    """A free gain within 1e-3 (relative) of a bound of its box is reported at it; 2e-3 away
    it is not; fixed gains are never reported (they are not searched)."""
    from dobtune.tune import at_bounds
    pb = TuningProblem(bounds=(("lambda1", (100.0, 1000.0)), ("c2", (2.0, 50.0))), fixed=(("eps1", 1.0),))
    v = dict(zip(GAIN_NAMES, [0.5 * (1 + 9e-4), 2.0 * (1 + 2e-3), 500.0 * (1 - 9e-4), 37.0,
                              1000.0, 100.0, 1.0, 1e3]))
    got = at_bounds(pb, v)
    # the box: c1 [0.5, 500], c2 [2, 50], c3 [0.5, 500], lambda1 [100, 1000], lambda2 [1, 1e4],
    # eps2 [1e-2, 1e3]; eps1 fixed at 1 (= its value, not a bound)
    assert got == {"c1": "lower", "c3": "upper", "lambda1": "upper", "eps2": "upper"}
    assert at_bounds(pb, [v[n] for n in GAIN_NAMES]) == got  # a vector in GAIN_NAMES order
    v["lambda1"] = 100.0 * (1 + 5e-4)
    assert at_bounds(pb, v)["lambda1"] == "lower"


def test_tuned_result_lists_its_gains_at_bounds(tuned_dobc):
    """at_bounds in the JSON is the free gains within 1e-3 of the default box, recomputed here
    from the box; this design's c1..c3 end on their lower bound 0.5."""
    got = tuned_dobc.as_dict()["at_bounds"]
    ref = {n: ("lower" if abs(v - lo) <= 1e-3 * lo else "upper")
           for n, v in zip(GAIN_NAMES, tuned_dobc.gains.vector())
           for lo, hi in [TuningProblem().bound(n)]
           if abs(v - lo) <= 1e-3 * lo or abs(v - hi) <= 1e-3 * hi}
    assert got == ref
    assert {"c1", "c2", "c3"} <= set(got) and all(got[c] == "lower" for c in ("c1", "c2", "c3"))


@pytest.mark.parametrize("jobs", [1, 2])
def test_time_budget_stops_starts_and_ipopt(jobs):
    """A budget already spent by building the NLP: one start runs (so there is an answer), IPOPT
    stops at its wall-time limit (its own status Maximum_WallTime_Exceeded), the other starts are
    not run, and the result is not 'optimal'."""
    pb = TuningProblem(controller="backstepping", coordinates="physical")
    res = tune(pb, SolverSettings(starts=3, max_iter=50, jobs=jobs, max_seconds=1e-3))
    assert len(res.starts) == 1 and res.starts_skipped == 3
    assert res.starts[0].status.startswith("Maximum_WallTime_Exceeded"), res.starts[0].status
    assert res.status != "optimal"
    budget = res.as_dict()["time_budget"]
    assert budget == {"max_seconds": 1e-3, "starts_run": 1, "starts_skipped": 3, "exceeded": True}
    assert "3 of 4 starts were not run" in res.message


def test_generous_time_budget_changes_nothing():
    pb = TuningProblem(controller="backstepping", coordinates="physical")
    st = SolverSettings(starts=0, max_iter=50)
    free, budget = tune(pb, st), tune(pb, replace(st, max_seconds=1e4))
    assert budget.status == free.status == "optimal"
    np.testing.assert_allclose(budget.gains.vector()[:4], free.gains.vector()[:4], rtol=1e-12)
    assert budget.as_dict()["time_budget"]["exceeded"] is False
    assert free.as_dict()["time_budget"] is None


@pytest.mark.parametrize("bad", [0, -1.0, math.inf, math.nan, True, "10"])
def test_time_budget_must_be_positive(bad):
    from dobtune.errors import InputError
    with pytest.raises(InputError, match="max_seconds"):
        SolverSettings(max_seconds=bad)
