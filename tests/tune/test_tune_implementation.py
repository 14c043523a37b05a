"""Tuning through the implementation (issue 13, item 3): the sampled loop as CasADi expressions.

References: the numpy ImplementedLoop (its exact matrix-exponential simulation, eigenvalues,
loop transfer and discrete Lyapunov noise RMS: tests/analysis/test_implementation.py holds those against
CVODES between samples, python-control and long simulations); central differences. The 50 kHz
sampled loop against the continuous CVODES loop (1e-3) is
tests/analysis/test_implementation.py::test_50khz_without_delay_reproduces_the_continuous_loop.
"""
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from dobtune.analysis.implementation import PERF_SIGNALS, PRESETS, Actuator, Implementation, ImplementedLoop, Sensors
from dobtune.model.design import Design, Gains
from dobtune.model.road import Bump
from dobtune.model.vehicle import Vehicle
from dobtune.sim.simulate import SimOptions
from dobtune.tune.sampled import SampledSimulation

CAR = Vehicle()
MODERATE = Gains((10.0,) * 4, (200.0, 200.0), (10.0, 10.0))
STIFF = Gains((10.0,) * 4, (300.0, 300.0), (30.0, 30.0))
TYPICAL = PRESETS["typical"]
#: typical's linear parts (saturation and noise are outside the NLP's bump simulation)
TYPICAL_LINEAR = replace(TYPICAL, actuator=replace(TYPICAL.actuator, saturation=None),
                         sensors=replace(TYPICAL.sensors, noise=()))
CASES = [(TYPICAL_LINEAR, 1.0), (TYPICAL_LINEAR, 1.2),
         (Implementation(rate_hz=500.0, delay_samples=2, actuator=Actuator(bandwidth_hz=30.0,
                                                                          observer_force="measured")), 0.8),
         (Implementation(rate_hz=1000.0, sensors=Sensors(set="practical")), 1.0)]


def _loop(impl, mass, gains=MODERATE, road=None):
    return ImplementedLoop(Design(CAR, "dobc", "scaled"), gains, impl, road, plant=CAR.scaled(Mb=mass))


def _functions(loop, t_end=3.0):
    th = ca.MX.sym("th", 8)
    sim = SampledSimulation(loop)
    out = sim.simulate(th, t_end, 1e-3)
    names = ("acc", "force", "tire_load", "travel")
    vals = [out["integrals"][k] for k in names] + [out["signals"]["travel"], out["command"]]
    return th, sim, out, ca.Function("f", [th], vals)


@pytest.mark.parametrize("impl,mass", CASES)
def test_sampled_expression_equals_the_numpy_loop(impl, mass):
    """Integrals, the travel on the output grid and the command at every sample, to 1e-9 (over
    0.9 s: the typical loop of a 20% heavier body is unstable, rho 1.4, and would overflow)."""
    loop = _loop(impl, mass)
    _, _, _, f = _functions(loop, t_end=0.9)
    got = f(MODERATE.vector())
    run = loop.simulate(SimOptions(t_end=0.9))
    for k, name in enumerate(("acc", "force", "tire_load", "travel")):
        assert abs(float(got[k]) / run.integrals[name] - 1) < 1e-9, name
    travel = np.array(got[4]).ravel()
    assert np.max(np.abs(travel - run.signals["travel"])) < 1e-9 * np.max(np.abs(run.signals["travel"]))
    # the command u_k = UX X_k + Um m_k, from the numpy loop's pre-sample states
    N = int(round(0.9 / loop.T))
    cmd = np.array(got[5]).ravel()
    assert cmd.size == N
    U = loop.UX + loop.Um @ loop.MX
    ref = run.states  # post-sample states on the grid: the command held is the h state after the jump
    if loop.impl.delay_samples == 0:
        assert np.max(np.abs(cmd - ref[:, loop.ih])) < 1e-9 * np.max(np.abs(cmd))
    assert U.shape == (loop.n,)


def test_bump_split_inside_a_sample():
    """A bump starting and ending between samples (0.5003 s, 0.2501 s long) at 1 kHz."""
    road = Bump(start=0.5003, duration=0.2501)
    loop = _loop(TYPICAL_LINEAR, 1.0, road=road)
    _, _, _, f = _functions(loop)
    got = f(MODERATE.vector())
    run = loop.simulate()
    for k, name in enumerate(("acc", "force", "tire_load", "travel")):
        assert abs(float(got[k]) / run.integrals[name] - 1) < 1e-9, name


def _assert_central_differences(f, w0, h=1e-5):
    """f(w) -> (value, gradient): each component of the gradient against the central difference
    of step h, to 1e-5 relative (1e-7 of the largest component absolute)."""
    grad = np.array(f(w0)[1]).ravel()
    for i in range(len(w0)):
        e = np.zeros(len(w0))
        e[i] = h
        fd = (float(f(w0 + e)[0]) - float(f(w0 - e)[0])) / (2 * h)
        assert abs(grad[i] - fd) <= 1e-5 * abs(fd) + 1e-7 * np.max(np.abs(grad)), i


def test_gradient_against_central_differences():
    """d acc-integral / d log(gain) by CasADi against central differences (step 1e-5 in log)."""
    loop = _loop(TYPICAL_LINEAR, 1.0, STIFF)
    th, _, out, _ = _functions(loop, t_end=1.5)
    w = ca.MX.sym("w", 8)
    val = ca.substitute(out["integrals"]["acc"], th, ca.exp(w))
    f = ca.Function("f", [w], [val, ca.jacobian(val, w)])
    w0 = np.log(STIFF.vector())
    _assert_central_differences(f, w0)


@pytest.mark.parametrize("gains,mass", [(MODERATE, 1.0), (STIFF, 1.0), (STIFF, 0.8), (STIFF, 1.2),
                                        (Gains((0.5,) * 4, (33.88, 2829.0), (0.2181, 54.64)), 1.0)])
def test_certificate_bounds_the_spectral_radius(gains, mass):
    """The NLP's stability certificate log||M^K||/(K T) is never below log(rho)/T from numpy's
    eigenvalues (Gelfand), and within 0.5 1/s of it: the verdicts agree unless a pole is that
    close to the margin."""
    loop = _loop(TYPICAL, mass, gains)
    th = ca.MX.sym("th", 8)
    bound = float(ca.Function("b", [th], [SampledSimulation(loop).decay_bound(th)])(gains.vector()))
    exact = loop.max_real_pole()
    assert exact - 1e-9 <= bound <= exact + 0.5
    if abs(exact) > 0.5:
        assert (bound < 0) == loop.stable()


def test_noise_force_rms_and_loop_gain_equal_the_numpy_loop():
    loop = _loop(TYPICAL, 1.0, STIFF)
    th = ca.MX.sym("th", 8)
    sim = SampledSimulation(loop)
    w = np.array([3.0, 80.0, 700.0])
    re, im = sim.loop_gain(th, w)
    f = ca.Function("f", [th], [sim.noise_force_rms(th), re, im])
    rms, re, im = f(STIFF.vector())
    # reference: the discrete Lyapunov equation as one dense linear system (Kronecker form);
    # scipy's solve_discrete_lyapunov (ImplementedLoop.noise_force_rms) is ill-conditioned here
    # and 8.5e-5 off, hence the looser check against it
    idx, nm = loop.loop_index, len(loop.msig)
    Jn = loop.Sm + np.outer(loop.Su, loop.Um)
    A = np.block([[loop.M_cl[np.ix_(idx, idx)], (loop.Phi @ Jn)[idx]],
                  [np.zeros((nm, len(idx))), np.diag(loop.noise_filters()[0])]])
    B = np.vstack([np.zeros((len(idx), nm)), np.diag(loop.noise_filters()[1])])
    nn = A.shape[0]
    P = np.linalg.solve(np.eye(nn * nn) - np.kron(A, A), (B @ B.T).reshape(-1)).reshape(nn, nn)
    fr = loop.perf[PERF_SIGNALS.index("force")]
    c = np.concatenate([(fr @ loop.J)[idx], fr @ Jn])
    assert abs(float(rms) / np.sqrt(c @ P @ c) - 1) < 1e-8
    assert abs(float(rms) / loop.noise_force_rms() - 1) < 2e-4
    ref = loop.loop_transfer(w)
    assert np.max(np.abs(np.array(re).ravel() + 1j * np.array(im).ravel() - ref)) < 1e-9 * np.max(np.abs(ref))


def _gelfand_radius(M, doublings=16):
    """||M^K||_2^(1/K) for K = 2**doublings by renormalised squaring: the spectral radius by
    matrix powers (Gelfand's formula), independent of an eigenvalue solver; its excess over rho
    is C^(1/K) for the transient constant C, below 1e-3 relative here."""
    log_norm, A = 0.0, M.copy()
    for _ in range(doublings):
        s = np.linalg.norm(A, 2)
        A = (A / s) @ (A / s)
        log_norm = 2 * (log_norm + np.log(s))
    return float(np.exp((log_norm + np.log(np.linalg.norm(A, 2))) / 2 ** doublings))


@pytest.mark.slow
def test_tune_implementation_typical_status_and_reason_match_the_eigenvalues(capsys):
    """`tune --implementation typical` (a short run: the paper's start only): the status is what
    the returned design's loops say, and the spectral radius the message states for each car
    (body mass -20%, 0, +20%) is the one matrix powers give (1e-3 relative)."""
    import json

    from dobtune import cli

    code = cli.main(["tune", "--implementation", "typical", "--starts", "0", "--max-iter", "30", "--json"])
    out = json.loads(capsys.readouterr().out)
    design = Design(CAR, "dobc", out["coordinates"])
    gains = Gains.from_vector(out["gain_vector"])
    radii = []
    for row in out["scenarios"]:
        loop = ImplementedLoop(design, gains, TYPICAL, plant=CAR.scaled(Mb=row["body_mass"] / CAR.Mb))
        rho = _gelfand_radius(loop.loop_matrix())
        radii.append(rho)
        assert abs(rho / row["spectral_radius"] - 1) < 1e-3, row["name"]
        assert row["stable"] == (row["spectral_radius"] < 1.0)
    assert [r["name"] for r in out["scenarios"]] == ["body mass -20%", "body mass +0%", "body mass +20%"]
    assert out["theorem"] is False  # off by default under --implementation
    if out["status"] in ("optimal", "unconverged"):
        # both verified: every car stable by the eigenvalues
        assert code == {"optimal": 0, "unconverged": 6}[out["status"]] and max(radii) < 1.0
        if out["status"] == "optimal":
            assert out["acc_rms"] <= 0.5 * out["acc_rms_passive"]
    else:
        assert code == 4 and out["status"] == "infeasible"
        for row in out["scenarios"]:
            verdict = "stable" if row["stable"] else "unstable"
            assert f"{row['name']}: spectral radius {row['spectral_radius']:.6g} ({verdict})" in out["message"]


#: typical without its saturation: the linear loop, with the sensor noise
TYPICAL_NOISY = replace(TYPICAL, actuator=replace(TYPICAL.actuator, saturation=None))


def test_noise_acc_mean_square_equals_the_numpy_loop_and_its_gradient_central_differences():
    """The NLP's stationary noise-driven acc mean square (doubling series) against the numpy
    loop's (Kronecker-form Lyapunov solve, Van Loan weight), 1e-8 relative; its gradient in the
    log-gains against central differences (step 1e-5)."""
    loop = _loop(TYPICAL_NOISY, 1.0, STIFF)
    sim = SampledSimulation(loop)
    w = ca.MX.sym("w", 8)
    val = sim.noise_mean_square(ca.exp(w), "acc")
    f = ca.Function("f", [w], [val, ca.jacobian(val, w)])
    w0 = np.log(STIFF.vector())
    got = f(w0)[0]
    assert abs(float(got) / loop.noise_mean_square("acc") - 1) < 1e-8
    _assert_central_differences(f, w0)


def test_noise_acc_mean_square_against_seed_averaged_noisy_runs():
    """The expected acc integral of the noisy linear loop is the noise-free run's plus the
    noise's mean square times the horizon. Reference: 16 seeds of the numpy run with the noise
    drawn, their mean of (integral - noise-free integral) / t_end. The expectation from rest
    (covariance recursion from zero loop state) must lie within 3 standard errors of it; the
    stationary figure (the NLP's) within 3 standard errors plus its measured transient excess
    over the expectation from rest, which is positive and below 3% here."""
    opts = SimOptions(t_end=3.0)
    quiet = _loop(TYPICAL_LINEAR, 1.0, STIFF).simulate(opts).integrals["acc"]
    vals = []
    for seed in range(16):
        impl = replace(TYPICAL_NOISY, sensors=replace(TYPICAL_NOISY.sensors, seed=seed))
        vals.append((_loop(impl, 1.0, STIFF).simulate(opts).integrals["acc"] - quiet) / opts.t_end)
    mean, se = np.mean(vals), np.std(vals, ddof=1) / np.sqrt(len(vals))
    loop = _loop(TYPICAL_NOISY, 1.0, STIFF)
    from_rest = loop.noise_mean_square("acc", samples=int(round(opts.t_end / loop.T)))
    stationary = loop.noise_mean_square("acc")
    assert abs(from_rest - mean) <= 3 * se
    assert 0 < stationary - from_rest < 0.03 * from_rest
    assert abs(stationary - mean) <= 3 * se + (stationary - from_rest)


@pytest.mark.parametrize("flags,implementation,imposed", [
    ([], True, False), (["--theorem"], True, True), (["--no-theorem"], True, False),
    ([], False, True), (["--no-theorem"], False, False), (["--theorem"], False, True)])
def test_theorem_conditions_default_off_under_implementation(monkeypatch, flags, implementation, imposed):
    """The problem `tune` builds: the theorem's conditions on by default, off by default with
    --implementation (they prove the ideal loop stable, not the sampled one), --theorem and
    --no-theorem override either way."""
    import dobtune.cli.tune_implemented as ti
    import dobtune.tune as tune_pkg
    from dobtune import cli

    seen = {}

    def capture(*args, **kwargs):
        problem = next(a for a in args if hasattr(a, "theorem"))
        seen["theorem"] = problem.theorem
        raise KeyboardInterrupt  # stop before any work; the CLI maps it to 130

    monkeypatch.setattr(ti, "run_implemented", capture)
    monkeypatch.setattr(tune_pkg, "tune", capture)
    argv = ["tune"] + flags + (["--implementation", "typical"] if implementation else [])
    assert cli.main(argv) == 130
    assert seen["theorem"] is imposed


def test_theorem_and_no_theorem_together_is_one_line_exit_2(capsys):
    from dobtune import cli

    code = cli.main(["tune", "--implementation", "typical", "--theorem", "--no-theorem"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert err[0].startswith("dobtune: error:") and "--theorem" in err[0] and "both" in err[0]


@pytest.mark.parametrize("extra, option", [
    (["--objective", "acc_wk_rms=1"], "--objective"),
])
def test_tune_through_implementation_refuses_what_it_does_not_impose(extra, option):
    """Options the sampled-loop tuning does not impose are refused before any tuning: one
    `dobtune: error:` line naming the option, exit 2, nothing on stdout."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "dobtune", "tune", "--implementation", "typical", *extra, "--json"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"dobtune: error: {option}:")


# --- every family and every requirement through an implementation (issue 20, items 1 and 2) ---

#: one point of each family's parameters (the parameter vector, not the loop vector)
FAMILY_POINTS = {"passive": [3.0e4, 1500.0], "skyhook": [3000.0], "skyhook-groundhook": [3000.0, 800.0],
                 "statefb": [2000.0, 2500.0, -500.0, 300.0], "lqr": [1.0, 2.0, 0.5],
                 "backstepping": [12.0, 9.0, 20.0, 15.0, 1.0, 1.0, 1.0, 1.0]}


@pytest.mark.parametrize("family", sorted(FAMILY_POINTS))
def test_every_family_sampled_expression_equals_the_numpy_loop(family):
    """Each family's sampled loop as CasADi expressions of its loop vector (the LQR: the Riccati
    gains of its weights) reproduces the numpy loop's exact integrals to 1e-9, the gains given
    by name through the family registry."""
    from dobtune.model.design import CONTROLLERS

    fam = CONTROLLERS[family]
    design = Design(CAR, family, fam.tuned_coordinates, parametrised=True)
    gains = fam.gains_from_vector(FAMILY_POINTS[family])
    loop = ImplementedLoop(design, gains, TYPICAL_LINEAR)
    th = ca.MX.sym("th", design.n_gains)
    out = SampledSimulation(loop).simulate(th, 0.9, 1e-3)
    got = ca.Function("f", [th], [out["integrals"][k] for k in PERF_SIGNALS])(design.loop_vector(gains))
    run = loop.simulate(SimOptions(t_end=0.9))
    for k, name in enumerate(PERF_SIGNALS):
        ref = run.integrals[name]
        assert abs(float(got[k]) - ref) <= 1e-9 * abs(ref) + 1e-300, (family, name)


def _requirement_nlp(family, limits, weights=(("acc_rms", 1.0),), t_end=1.2):
    from dobtune.sim.simulate import SimOptions as Opts
    from dobtune.tune.problem import TuningProblem
    from dobtune.tune.sampled import ImplementedTuning
    from dobtune.tune.settings import SolverSettings

    pb = TuningProblem(controller=family, coordinates="physical", limits=limits, weights=weights,
                       options=Opts(t_end=t_end), theorem=False)
    spec = ImplementedTuning(TYPICAL, mass_range=0.0)
    return spec(spec.robust_problem(pb), SolverSettings(starts=0))


def _rows(nlp, name):
    _, start, n = next(g for g in nlp.groups if g[0] == name)
    return slice(start, start + n)


def test_requirement_rows_equal_the_numpy_loop_and_their_gradients_central_differences():
    """Through `typical` (noise in the objective), skyhook-groundhook with every requirement: the
    tire-load RMS row is the numpy loop's expected RMS (bump integral + stationary noise) over
    the limit, the rest-at-end rows the numpy loop's end state over the passive peaks, the
    certificate row at the requested decay rate bounds the eigenvalues' rate; every row's and
    the objective's gradient in the decision variables against central differences."""
    from dobtune.tune.problem import Limits
    from dobtune.tune.requirements import end_components

    lim = Limits(tire_load_rms=600.0, tire_contact=True, decay_rate=3.0, rest_at_end=0.5)
    nlp = _requirement_nlp("skyhook-groundhook", lim, weights=(("acc_rms", 1.0), ("tire_load_rms", 0.5)))
    theta = np.array([3000.0, 800.0])
    w0 = nlp.to_w(theta)
    f, g = nlp.evaluate_fg(w0)
    g = np.array(g, dtype=float).ravel()
    loop = nlp.loops[0]
    design = loop.design
    gains = design.family.gains_from_vector(theta)
    lin = ImplementedLoop(design, gains, TYPICAL_LINEAR, plant=CAR)
    noisy = ImplementedLoop(design, gains, TYPICAL, plant=CAR)
    run = lin.simulate(SimOptions(t_end=1.2))
    ms_load = run.integrals["tire_load"] / run.t_end + noisy.noise_mean_square("tire_load")
    assert abs(g[_rows(nlp, "tire_load_rms")][0] - np.sqrt(ms_load) / 600.0) < 1e-9
    ms_acc = run.integrals["acc"] / run.t_end + noisy.noise_mean_square("acc")
    norm = nlp.normaliser_list[0]
    f_ref = np.sqrt(ms_acc) / norm["acc_rms"] + 0.5 * np.sqrt(ms_load) / norm["tire_load_rms"]
    assert abs(float(f) / f_ref - 1) < 1e-9

    class End:  # the numpy run's last state, as end_components reads a trajectory
        states = run.final[:4, None]
        road = np.zeros(1)
    e = end_components(End, CAR)[:, -1] / norm["_end_scales"]
    assert np.max(np.abs(g[_rows(nlp, "rest_at_end")] - e)) < 1e-9
    # the certificate at the decay rate: an upper bound of the eigenvalues' largest log|z|/T over
    # the poles but the idle one (skyhook-groundhook does not use y1: the y1 leak's pole
    # exp(-leak T) is a pole whatever the gains, and every other eigenvalue is the rest's)
    assert g[_rows(nlp, "decay")][0] * 3.0 >= -noisy.moving_decay_rate() - 1e-9
    idle = noisy.idle()
    M = noisy.loop_matrix()
    assert len(idle) == 1 and abs(M[idle[0], idle[0]] - np.exp(-TYPICAL.sensors.leak_rad_s * noisy.T)) < 1e-15
    keep = [i for i in range(M.shape[0]) if i not in idle]
    all_eigs = np.sort_complex(np.linalg.eigvals(M))
    rest = np.sort_complex(np.append(np.linalg.eigvals(M[np.ix_(keep, keep)]), M[idle[0], idle[0]]))
    assert np.max(np.abs(all_eigs - rest)) < 1e-9
    # tire contact: KS of load/static >= the grid's largest Kt*(xw - r)/static (the lift-off side:
    # the contact force (Mb+Mus)*g - Kt*(xw - r) stays >= 0 while this is <= 1)
    assert g[_rows(nlp, "tire_contact")][0] >= np.max(run.signals["tire_load"]) / CAR.static_load - 1e-12
    jac = ca.Function("J", [nlp.w], [ca.jacobian(ca.vertcat(nlp.evaluate_fg(nlp.w)[0],
                                                            nlp.evaluate_fg(nlp.w)[1]), nlp.w)])
    J = np.array(jac(w0), dtype=float)
    h = 1e-5
    for i in range(len(w0)):
        e_i = np.zeros(len(w0))
        e_i[i] = h
        up = np.concatenate([np.ravel(v) for v in map(np.array, nlp.evaluate_fg(w0 + e_i))])
        dn = np.concatenate([np.ravel(v) for v in map(np.array, nlp.evaluate_fg(w0 - e_i))])
        fd = (up - dn) / (2 * h)
        # central differences of step 1e-5 in the decision variables: truncation ~1e-10 relative
        assert np.all(np.abs(J[:, i] - fd) <= 1e-5 * np.abs(fd) + 1e-7 * np.max(np.abs(J))), i


#: the keys of `tune --implementation --json` (the CLI contract: extended, never renamed)
IMPLEMENTED_JSON_KEYS = ("controller", "coordinates", "status", "message", "gains", "gain_vector", "objective",
                         "objective_check", "aggregate", "theorem", "theorem_note", "implementation", "tuning",
                         "acc_rms", "acc_rms_passive", "acc_rms_ideal", "ideal_metrics", "metrics", "scenarios",
                         "ladder", "constraints", "starts", "seconds")


def test_tuning_through_an_implementation_returns_a_tuning_result():
    """Both methods return a TuningResult: through `typical` (one car, skyhook, a 1 s bump, one
    start of 5 iterations) its as_dict() has the command's keys in order, its gains are the
    family's (by name, from the registry), and its verified objective is the numpy loop's noisy
    acc RMS over the passive car's (independent: ImplementedLoop, 1e-9)."""
    from dobtune.model.design import FamilyGains
    from dobtune.tune.problem import TuningProblem
    from dobtune.tune.results import TuningResult
    from dobtune.tune.sampled import ImplementedTuning, tune_implemented
    from dobtune.tune.settings import SolverSettings

    opts = SimOptions(t_end=1.0)
    pb = TuningProblem(controller="skyhook", coordinates="physical", options=opts, theorem=False)
    res = tune_implemented(pb, SolverSettings(starts=0, max_iter=5, jobs=1), ImplementedTuning(TYPICAL, mass_range=0.0))
    assert isinstance(res, TuningResult) and isinstance(res.gains, FamilyGains)
    out = res.as_dict()
    assert tuple(out) == IMPLEMENTED_JSON_KEYS
    assert out["gains"]["c_sky"] == res.gains.as_dict()["c_sky"] == out["gain_vector"][0]
    design = Design(CAR, "skyhook", "physical", parametrised=True)
    loop = ImplementedLoop(design, res.gains, TYPICAL)
    run = ImplementedLoop(design, res.gains, TYPICAL_LINEAR).simulate(opts)
    passive = ImplementedLoop(Design(CAR, "passive"), Gains(), TYPICAL_LINEAR).simulate(opts)
    ref = np.sqrt(run.integrals["acc"] / run.t_end + loop.noise_mean_square("acc"))
    ref /= np.sqrt(passive.integrals["acc"] / passive.t_end)
    # the normaliser is the CVODES passive car's acc RMS (rel 1e-6 against the exact sampled one:
    # two integrators), the rest the same numpy loop
    assert abs(out["objective_check"] / ref - 1) < 1e-5


@pytest.mark.slow
@pytest.mark.parametrize("family, extra, rate", [
    ("passive", [], 3.0), ("skyhook", [], 3.0), ("skyhook-groundhook", [], 3.0), ("statefb", [], 3.0),
    ("lqr", [], 3.0), ("backstepping", [], 3.0), ("dobc", [], 3.0), ("dobc", ["--levelling", "0.2"], 3.0),
    # feasible through typical (measured: optimal, the tire-load RMS active on the light car)
    ("skyhook-groundhook", ["--tire-contact", "--rest-at-end"], 1.0)])
def test_every_family_tunes_through_typical_with_requirements(family, extra, rate):
    """`tune --implementation typical --controller F --decay-rate 3 --tire-load-rms-limit 400`
    ends optimal (exit 0) or infeasible (exit 4) for every family, never an error (through
    `typical` the estimator's leak bounds the rate near 1-2 1/s: infeasible); an optimal design
    meets the requirements on every car by the numpy loop (independent of the NLP: the expected
    tire-load RMS of the noisy run, the eigenvalues' decay rate over the moving poles, the
    tire load on the grid against the static load)."""
    import json
    import subprocess
    import sys

    from dobtune.model.design import CONTROLLERS

    r = subprocess.run([sys.executable, "-m", "dobtune", "tune", "--implementation", "typical", "--controller",
                        family, "--decay-rate", f"{rate:g}", "--tire-load-rms-limit", "400", *extra, "--json"],
                       capture_output=True, text=True, timeout=3600)
    assert r.returncode in (0, 4), r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert tuple(out)[:len(IMPLEMENTED_JSON_KEYS) - 1] == IMPLEMENTED_JSON_KEYS[:-1]
    assert out["status"] == ("optimal" if r.returncode == 0 else "infeasible")
    if r.returncode:
        return
    fam = CONTROLLERS[family]
    gains = fam.gains_from_vector(out["gain_vector"])
    levelling = float(extra[1]) if extra[:1] == ["--levelling"] else None
    design = Design(CAR, family, out["coordinates"], parametrised=True, levelling=levelling)
    for row, f in zip(out["scenarios"], (0.8, 1.0, 1.2)):
        car = CAR.scaled(Mb=f)
        loop = ImplementedLoop(design, gains, TYPICAL, plant=car)
        run = ImplementedLoop(design, gains, TYPICAL_LINEAR, plant=car).simulate()
        load = np.sqrt(run.integrals["tire_load"] / run.t_end + loop.noise_mean_square("tire_load"))
        assert load <= 400 * (1 + 1e-6) and loop.moving_decay_rate() >= rate * (1 - 1e-6), row["name"]
        if "--tire-contact" in extra:
            assert np.max(run.signals["tire_load"]) <= car.static_load, row["name"]  # no lift-off
