"""Levelling (issue 13 item 4, docs/design.md section 7): the dobc law regulating y1 to its static
value on a low-passed road estimate r_lp, r_lp' = (d_hat1 - r_lp)/tau, derived by the same recursion.

References:
* the closed-loop spectrum: in (z1, z2, M, P, e, r_lp) coordinates the loop is block triangular,
  so its poles are eig(A_z)*omega U {-lambda1, -lambda2} U {-1/tau}; checked on the loop
  hand-assembled with numpy from the design's feedback row K (only K comes from the code);
* the first auxiliary gain, derived by hand: k1(z2) = 1 - (Mb+Mus)*lambda1/(Kt*tau) (scaled),
  Kt - (Mb+Mus)*lambda1/tau (physical), c_hat(z2) = k1^2/(4*eps1);
* statics: at rest on a raised level road (y1 = (Mb+Mus)*r, y2 = y3 = y4 = 0, d_hat = r_lp = r)
  the car needs no force, so the levelled law gives u = 0 there; the law without levelling
  settles at y3 = -(1 + Mus/Mb)*r (docs/design.md 7);
* the passive car on the same 4 cm step, simulated on the same grid, for the settling time.
"""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from references import plant_matrices
from dobtune.cli import main
from dobtune.errors import InputError
from dobtune.model.design import Design, Gains
from dobtune.model.road import SmoothStep
from dobtune.sim.simulate import ClosedLoop, SimOptions

INF = float("inf")
MODERATE = Gains((10.0,) * 4, (200.0, 200.0), (10.0, 10.0))
TUNED = Gains((0.5,) * 4, (33.88, 2829.0), (0.2181, 54.64))
CASES = [(MODERATE, 0.5), (MODERATE, 2.0), (TUNED, 0.5), (TUNED, 0.3),
         (Gains((25.0, 35.0, 45.0, 55.0), (150.0, 400.0), (3.0, 0.7)), 1.0),
         (Gains((10.0,) * 4, (200.0, 200.0), (INF, INF)), 0.5)]
EIG_RTOL, EIG_FLOOR = 1e-8, 1e-12
STEP = SmoothStep(height=0.04, start=0.5, rise=0.05)


def _assert_spectrum(ref, got):
    from scipy.optimize import linear_sum_assignment
    ref, got = np.asarray(ref, complex), np.asarray(got, complex)
    assert ref.shape == got.shape
    i, j = linear_sum_assignment(np.abs(ref[:, None] - got[None, :]))
    a, b = ref[i], got[j]
    bad = np.abs(a - b) > EIG_RTOL * np.abs(a) + EIG_FLOOR * np.abs(a).max()
    assert not bad.any(), f"eigenvalues differ: ref {a[bad]}, got {b[bad]}"


def _hand_levelled_loop(car, K, lam, tau):
    """x = [y; p; r_lp] with the nominal observer (d_hat_j = p_j + l_j*y_(2j), l_j = lambda_j/g_jr,
    p_j' = -l_j*(A_r y + B_r u + g_jr*d_hat_j)), r_lp' = (d_hat1 - r_lp)/tau and
    u = K @ [y; d_hat; r_lp], assembled by hand: the closed-loop matrix (road input left out)."""
    Ap, Bp, Ep = plant_matrices(car)
    K = np.asarray(K, dtype=float).ravel()
    gr = np.array([Ep[1, 0], Ep[3, 1]])
    ell = np.asarray(lam, dtype=float) / gr
    D = np.zeros((2, 7))                      # d_hat = D @ x
    D[0, 1], D[1, 3] = ell
    D[0, 4], D[1, 5] = 1.0, 1.0
    U = K[:4] @ np.hstack([np.eye(4), np.zeros((4, 3))]) + K[4:6] @ D
    U[6] += K[6]                              # u = U @ x
    A = np.zeros((7, 7))
    A[:4, :4] = Ap
    A[:4] += np.outer(Bp, U)
    for j, row in enumerate((1, 3)):
        known = np.zeros(7)
        known[:4] = Ap[row]
        known += Bp[row] * U + gr[j] * D[j]
        A[4 + j] = -ell[j] * known
    A[6] = D[0] / tau
    A[6, 6] -= 1.0 / tau
    return A


@pytest.mark.parametrize("gains,tau", CASES, ids=lambda v: str(v))
def test_levelled_poles_closed_form(paper_car, az_matrix, gains, tau):
    """The AD-derived levelled law, in a loop built by hand, has the recursion's poles plus -1/tau."""
    d = Design(paper_car, "dobc", "scaled", levelling=tau)
    w = d.coordinates.omega
    ch = np.array(d.aux(gains.vector())).ravel()
    ref = np.concatenate([np.linalg.eigvals(az_matrix(gains.c, ch, w)) * w, -np.array(gains.lam), [-1.0 / tau]])
    A_hand = _hand_levelled_loop(paper_car, d.gain_matrix(gains), gains.lam, tau)
    _assert_spectrum(ref, np.linalg.eigvals(A_hand))
    A_code = ClosedLoop(d).closed_loop_matrix(gains)
    assert np.allclose(A_code, A_hand, rtol=1e-9, atol=1e-9 * np.abs(A_hand).max())


def test_levelled_physical_poles(paper_car, az_matrix):
    gains, tau = Gains((40.0,) * 4, (200.0, 300.0), (INF, INF)), 0.8
    d = Design(paper_car, "dobc", "physical", levelling=tau)
    ref = np.concatenate([np.linalg.eigvals(az_matrix(gains.c, [0.0] * 3, 1.0)), -np.array(gains.lam), [-1 / tau]])
    _assert_spectrum(ref, np.linalg.eigvals(_hand_levelled_loop(paper_car, d.gain_matrix(gains), gains.lam, tau)))


@pytest.mark.parametrize("coordinates", ["scaled", "physical"])
@pytest.mark.parametrize("tau", [0.2, 0.5, 3.0])
def test_first_aux_gain_closed_form(paper_car, coordinates, tau):
    v = paper_car
    gains = Gains((10.0,) * 4, (200.0, 300.0), (2.0, 5.0))
    d = Design(v, "dobc", coordinates, levelling=tau)
    m = v.Mb + v.Mus
    k1 = 1 - m * 200.0 / (v.Kt * tau) if coordinates == "scaled" else v.Kt - m * 200.0 / tau
    got = float(np.array(d.aux(gains.vector())).ravel()[0])
    assert got == pytest.approx(k1 ** 2 / (4 * 2.0), rel=1e-12)


@pytest.mark.parametrize("gains,tau", CASES[:4], ids=lambda v: str(v))
def test_levelled_law_needs_no_force_at_rest_on_a_raised_road(paper_car, gains, tau):
    v, r = paper_car, 0.04
    x = np.array([(v.Mb + v.Mus) * r, 0, 0, 0, r, r, r])
    K = Design(v, "dobc", "scaled", levelling=tau).gain_matrix(gains).ravel()
    assert abs(K @ x) <= 1e-12 * np.abs(K).max() * r * 10
    K0 = Design(v, "dobc", "scaled").gain_matrix(gains).ravel()
    assert abs(K0 @ x[:6]) > 1.0  # the law without levelling pulls the car down (N)


def test_young_counts_and_theorem(paper_car):
    """The augmented recursion spends the same inequalities: z2, M, P couple with e1, P with e2."""
    d = Design(paper_car, "dobc", "scaled", levelling=0.5)
    assert d.young_counts == (3, 1)
    w = d.coordinates.omega
    assert d.theorem_conditions(Gains((10.0,) * 4, (200.0, 200.0), (200 / w / 3 * 0.99, 1.0))) is True
    assert d.theorem_conditions(Gains((10.0,) * 4, (200.0, 200.0), (200 / w / 3 * 1.01, 1.0))) is False


def _settled_after(traj, band):
    """The time after which |travel| stays within ``band`` m (the grid's first point if always)."""
    out = np.nonzero(np.abs(traj.signals["travel"]) > band)[0]
    return traj.time[out[-1] + 1] if out.size else traj.time[0]


@pytest.mark.parametrize("gains", [MODERATE, TUNED], ids=["moderate", "tuned"])
def test_step_travel_back_within_5mm_in_3s(paper_car, gains):
    opts = SimOptions(t_end=6.0, dt=0.005)
    lev = ClosedLoop(Design(paper_car, "dobc", "scaled", levelling=0.5), road=STEP).simulate(gains, opts)
    off = ClosedLoop(Design(paper_car, "dobc", "scaled"), road=STEP).simulate(gains, opts)
    passive = ClosedLoop(Design(paper_car, "passive"), road=STEP).simulate(gains, opts)
    t_lev, t_passive = _settled_after(lev, 0.005), _settled_after(passive, 0.005)
    assert t_lev - STEP.start <= 3.0
    assert t_passive - STEP.start <= 3.0  # the reference: the passive car settles within the same window
    assert t_lev <= t_passive + 0.1       # and levelling is no slower than the passive car
    assert abs(lev.signals["travel"][-1]) < 2e-4  # back at static (passive car at rest: 0)
    # without levelling the law holds the suspension compressed by (1 + Mus/Mb)*height for good
    held = -(1 + paper_car.Mus / paper_car.Mb) * STEP.height
    assert off.signals["travel"][-1] == pytest.approx(held, rel=1e-4)


def test_levelling_refused_clearly(paper_car):
    for bad in (0.0, -1.0, INF, float("nan"), True, "0.5"):
        with pytest.raises(InputError, match="levelling"):
            Design(paper_car, "dobc", "scaled", levelling=bad)
    with pytest.raises(InputError, match="levelling"):
        Design(paper_car, "backstepping", "physical", levelling=0.5)


def test_cli_levelling(capsys):
    import json
    code = main(["simulate", "--controller", "passive,dobc", "--coordinates", "scaled", "--c", "10,10,10,10",
                 "--lambda", "200,200", "--epsilon", "10,10", "--levelling", "0.5", "--road", "step,height=0.04",
                 "--t-end", "1", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert "levelling" not in out[0] and out[1]["levelling"] == 0.5
    assert main(["simulate", "--controller", "backstepping", "--levelling", "0.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dobtune: error: --levelling")
    assert main(["simulate", "--levelling", "soon"]) == 2
    assert "--levelling" in capsys.readouterr().err


STUDY_TEXT = """name: levelling
vehicle: {vehicle}
scenarios:
  - name: step
    road: {{type: step, height: 0.04, start: 0.5, rise: 0.05}}
    t_end: 4.0
    dt: 0.005
controllers:
  - name: plain
    type: dobc
    coordinates: scaled
    gains: {{c: [10, 10, 10, 10], lambda: [200, 200], epsilon: [10, 10]}}
  - name: plain-null
    type: dobc
    coordinates: scaled
    levelling: null
    gains: {{c: [10, 10, 10, 10], lambda: [200, 200], epsilon: [10, 10]}}
  - name: levelled
    type: dobc
    coordinates: scaled
    levelling: 0.5
    gains: {{c: [10, 10, 10, 10], lambda: [200, 200], epsilon: [10, 10]}}
"""


def test_study_levelling_entry(tmp_path, paper_yaml):
    """`levelling: TAU` on a study's controller: part of the point hash (absent and null are
    the same point, the law as before), run by the runner, shown in the point's result."""
    from dobtune.study import StudyError, load_study
    from dobtune.study.runner import run_study

    path = tmp_path / "levelling.yaml"
    path.write_text(STUDY_TEXT.format(vehicle=paper_yaml), encoding="utf-8")
    study = load_study(str(path))
    points = {p.controller["name"]: p for p in study.points()}
    assert "levelling" not in points["plain-null"].config["controller"]
    assert points["levelled"].config["controller"]["levelling"] == 0.5
    strip = {k: v for k, v in points["plain"].config["controller"].items() if k != "name"}
    assert strip == {k: v for k, v in points["plain-null"].config["controller"].items() if k != "name"}
    assert points["levelled"].hash != points["plain"].hash
    manifest = run_study(study, out_root=str(tmp_path / "out"), jobs=1, progress=False)
    docs = {}
    for name in os.listdir(os.path.join(manifest["dir"], "points")):
        with open(os.path.join(manifest["dir"], "points", name), encoding="utf-8") as fh:
            doc = json.load(fh)
        docs[doc["controller"]] = doc
    assert docs["levelled"]["result"]["levelling"] == 0.5 and "levelling" not in docs["plain"]["result"]
    held = -(1 + 59.0 / 290.0) * 0.04
    assert docs["plain"]["result"]["metrics"]["susp_travel_peak"] >= abs(held) * 0.999
    bad = tmp_path / "bad.yaml"
    bad.write_text(STUDY_TEXT.format(vehicle=paper_yaml).replace("type: dobc\n    coordinates: scaled\n    levelling: 0.5",
                                                                 "type: backstepping\n    coordinates: scaled\n    levelling: 0.5"),
                   encoding="utf-8")
    with pytest.raises(StudyError, match="levelling"):
        load_study(str(bad))


def test_implementation_carries_levelling(paper_car):
    """The implementation model discretises r_lp with the controller: continuous, it is the
    CVODES loop (2e-6); sampled at 50 kHz without delay, within 1e-3 of it."""
    from dobtune.analysis.implementation import Implementation, ImplementedLoop
    from dobtune.sim.metrics import compute_metrics

    d = Design(paper_car, "dobc", "scaled", levelling=0.5)
    ref = compute_metrics(ClosedLoop(d).simulate(MODERATE))
    cont = ImplementedLoop(d, MODERATE, Implementation()).simulate().metrics()
    fast = ImplementedLoop(d, MODERATE, Implementation(rate_hz=50000.0)).simulate().metrics()
    for k in ("acc_rms", "force_peak", "susp_travel_peak"):
        assert cont[k] == pytest.approx(ref[k], rel=2e-6), k
        assert fast[k] == pytest.approx(ref[k], rel=1e-3), k
    # and levelling changed the law (the comparison is not the unlevelled loop's)
    off = compute_metrics(ClosedLoop(Design(paper_car, "dobc", "scaled")).simulate(MODERATE))
    assert abs(off["tire_load_rms"] - ref["tire_load_rms"]) > 1e-2 * ref["tire_load_rms"]


def test_tuning_problem_levelling(paper_car):
    from dobtune.tune import TuningProblem

    pb = TuningProblem(levelling=0.5)
    assert pb.describe()["levelling"] == 0.5 and "levelling" not in TuningProblem().describe()
    with pytest.raises(InputError, match="levelling"):
        TuningProblem(controller="backstepping", coordinates="physical", levelling=0.5)


def test_tuning_gradient_through_levelled_loop(paper_car):
    """What `tune --levelling` differentiates: the quadratures' gradient in log-gains through the
    levelled loop on the step, against central differences of the values (h = 1e-4, reltol 1e-10;
    to 1e-4 of each row's largest entry, as tests/sim/test_sensitivity.py)."""
    import casadi as ca
    from dobtune.model.vehicle import car_vector
    from dobtune.sim.simulate import DifferentiableSimulation

    opts = SimOptions(t_end=1.5, dt=2e-3, reltol=1e-10, abstol=1e-12)
    loop = ClosedLoop(Design(paper_car, "dobc", "scaled", levelling=0.5), road=STEP)
    sim = DifferentiableSimulation(loop, opts, car_vector(paper_car).reshape(-1, 1))
    w = ca.MX.sym("w", 8)
    _, Q = sim(ca.exp(w))
    f = ca.Function("f", [w], [ca.vec(Q)])
    w0, h = np.log(MODERATE.vector()), 1e-4
    J = np.array(ca.Function("J", [w], [ca.jacobian(ca.vec(Q), w)])(w0))
    fd = np.column_stack([(np.array(f(w0 + h * e)) - np.array(f(w0 - h * e))).ravel() / (2 * h) for e in np.eye(8)])
    assert np.all(np.max(np.abs(fd), axis=1) > 0)
    assert np.max(np.max(np.abs(J - fd), axis=1) / np.max(np.abs(fd), axis=1)) <= 1e-4


@pytest.mark.parametrize("gains,tau", [(MODERATE, 2.0), (TUNED, 0.5)], ids=["moderate-2s", "tuned-0.5s"])
def test_decay_rate_requirement_sees_the_levelling_pole(paper_car, az_matrix, gains, tau):
    """What the decay-rate requirement reads (tune/requirements.py): the levelled loop's 7 states,
    its decay rate -max Re of the closed-form spectrum eig(A_z)*omega U {-lambda} U {-1/tau}
    (1e-8), and Lienard-Chipart rows all >= 0 at 0.98 of that rate, not all at 1.02."""
    from dobtune.model.vehicle import car_vector
    from dobtune.tune.requirements import decay_function, decay_rate, loop_matrix_function

    d = Design(paper_car, "dobc", "scaled", levelling=tau)
    w = d.coordinates.omega
    ch = np.array(d.aux(gains.vector())).ravel()
    ref = np.concatenate([np.linalg.eigvals(az_matrix(gains.c, ch, w)) * w, -np.array(gains.lam), [-1.0 / tau]])
    sigma = -np.max(ref.real)
    loop = ClosedLoop(d)
    car = car_vector(paper_car)
    th = d.loop_vector(gains)
    assert np.array(loop_matrix_function(loop)(th, car)).shape == (7, 7)
    assert decay_rate(loop, th, car) == pytest.approx(sigma, rel=1e-8)
    assert np.all(np.array(decay_function(loop, 0.98 * sigma)(th, car)) >= 0)
    assert np.any(np.array(decay_function(loop, 1.02 * sigma)(th, car)) < 0)


def test_decay_rate_beyond_the_levelling_pole_refused(paper_car, capsys):
    """-1/tau is a pole whatever the gains: a decay rate the NLP's rows (1% margin) cannot reach
    with it is refused before tuning, naming --decay-rate on the CLI."""
    from dobtune.tune import Limits, TuningProblem

    assert TuningProblem(levelling=0.5, limits=Limits(decay_rate=1.9)).limits.decay_rate == 1.9
    for sigma in (1.99, 2.0, 5.0):
        with pytest.raises(InputError, match="decay_rate.*levelling 0.5 s"):
            TuningProblem(levelling=0.5, limits=Limits(decay_rate=sigma))
    assert main(["tune", "--levelling", "0.5", "--decay-rate", "2", "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dobtune: error: ") and "--decay-rate" in err[0]


def test_sampled_tuning_carries_levelling(paper_car):
    """The sampled-loop NLP's CasADi bump simulation of a levelled design (r_lp among the
    controller states) against the numpy ImplementedLoop's exact one (1e-9), on the typical
    implementation's linear parts (practical sensors: w = [p; xe; r_lp], 7 states) and the full
    sensor set at 1 kHz (w = [p; r_lp])."""
    from dataclasses import replace

    import casadi as ca
    from dobtune.analysis.implementation import PRESETS, Implementation, ImplementedLoop
    from dobtune.tune.sampled import SampledSimulation

    typical = PRESETS["typical"]
    linear = replace(typical, actuator=replace(typical.actuator, saturation=None),
                     sensors=replace(typical.sensors, noise=()))
    names = ("acc", "force", "tire_load", "travel")
    for impl in (linear, Implementation(rate_hz=1000.0)):
        loop = ImplementedLoop(Design(paper_car, "dobc", "scaled", levelling=0.5), MODERATE, impl)
        assert loop.nw == (7 if impl is linear else 3)
        th = ca.MX.sym("th", 8)
        out = SampledSimulation(loop).simulate(th, 1.5, 1e-3)
        got = ca.Function("f", [th], [out["integrals"][k] for k in names])(MODERATE.vector())
        run = loop.simulate(SimOptions(t_end=1.5))
        for k, name in enumerate(names):
            assert abs(float(got[k]) / run.integrals[name] - 1) < 1e-9, name


def test_sampled_tuning_refuses_a_levelling_slower_than_its_certificate(paper_car, capsys):
    """r_lp's pole bounds the sampled loop's decay rate by 1/tau: a tau at or above
    1/decay_min cannot be certified, refused before tuning (--levelling on the CLI)."""
    from dobtune.analysis.implementation import PRESETS
    from dobtune.tune import SolverSettings, TuningProblem
    from dobtune.tune.sampled import ImplementedTuning, tune_implemented

    spec = ImplementedTuning(PRESETS["typical"])
    with pytest.raises(InputError, match="levelling"):
        tune_implemented(TuningProblem(levelling=1 / spec.decay_min), SolverSettings(starts=0), spec)
    assert main(["tune", "--implementation", "typical", "--levelling", "20", "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dobtune: error: --levelling")


def test_report_judges_a_stored_levelled_design(paper_car):
    """The run judges a stored point's design again for the report's stationary and response
    rows (dobtune.study.derived): a levelled point's loop is the levelled one (7 states; its
    closed-loop matrix the one the hand-built loop checks above), not the law without levelling."""
    from dobtune.sim.evaluation import evaluate
    from dobtune.study.derived import judge_stored

    result = evaluate("dobc", MODERATE, "scaled", vehicle=paper_car, levelling=0.5,
                      options=SimOptions(t_end=0.1)).as_dict()
    ev = judge_stored(paper_car, {"type": "dobc", "observer": "nominal", "levelling": 0.5}, result, paper_car)
    assert ev.loop.nx_loop == 7 and ev.as_dict()["levelling"] == 0.5
    ref = ClosedLoop(Design(paper_car, "dobc", "scaled", levelling=0.5)).closed_loop_matrix(MODERATE)
    np.testing.assert_allclose(ev.loop.closed_loop_matrix(ev.gains)[:7, :7], ref, rtol=1e-12, atol=1e-12)
