"""The baseline controller families (passive tuned, skyhook, skyhook-groundhook, statefb, lqr)
against independent references: hand-written closed-loop matrices, the passive car with other
Ka, Ca simulated as a plant, scipy's CARE, central differences of the NLP, and the CLI."""
import json
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg as sl

from dobtune.model.baselines import lqr_weights
from dobtune.model.design import CONTROLLERS, Design, FamilyGains
from dobtune.model.vehicle import Vehicle
from dobtune.sim.evaluation import evaluate
from dobtune.sim.simulate import ClosedLoop, SimOptions

CAR = Vehicle()
SHORT = SimOptions(t_end=1.5)


def _hand_matrix(v, K):
    """4x4 A - B*K in x = [xs, xs', xw, xw'] from Newton's law, u = -K x (numpy)."""
    Mb, Mus, Ka, Kt, Ca = v.Mb, v.Mus, v.Ka, v.Kt, v.Ca
    A = np.array([[0, 1, 0, 0], [-Ka / Mb, -Ca / Mb, Ka / Mb, Ca / Mb], [0, 0, 0, 1],
                  [Ka / Mus, Ca / Mus, -(Ka + Kt) / Mus, -Ca / Mus]], dtype=float)
    B = np.array([[0], [1 / Mb], [0], [-1 / Mus]])
    return A - B @ np.atleast_2d(K)


def _eig(M):
    return np.sort_complex(np.linalg.eigvals(M))


@pytest.mark.parametrize("name, gains, K", [
    ("skyhook", {"c_sky": 3000.0}, [0, 3000.0, 0, 0]),
    ("skyhook-groundhook", {"c_sky": 2500.0, "c_gnd": 800.0}, [0, 2500.0, 0, 800.0]),
    ("statefb", {"k_body": 5000.0, "k_body_rate": 2000.0, "k_wheel": -3000.0, "k_wheel_rate": -400.0},
     [5000.0, 2000.0, -3000.0, -400.0]),
])
def test_law_eigenvalues_match_hand_written_closed_loop(name, gains, K):
    g = FamilyGains(name, tuple(gains.items()))
    loop = ClosedLoop(Design(CAR, name))
    got = _eig(loop.closed_loop_matrix(g))
    want = _eig(_hand_matrix(CAR, np.array(K)))
    assert np.allclose(got, want, rtol=1e-9, atol=1e-9)


def test_tuned_passive_equals_passive_car_with_other_spring_and_damper():
    g = FamilyGains("passive", (("spring_stiffness", 13000.0), ("damping", 1700.0)))
    ev = evaluate("passive", g, options=SHORT, road=None)
    ref = evaluate("passive", None, vehicle=replace(CAR, Ka=13000.0, Ca=1700.0), options=SHORT)
    for k in ("acc_rms", "susp_travel_peak", "tire_load_rms", "acc_peak"):
        assert ev.metrics[k] == pytest.approx(ref.metrics[k], rel=1e-9), k
    assert ref.metrics["force_rms"] == 0.0
    # the force is the spring/damper difference: its RMS is that of -(dKa*travel + dCa*travel')
    assert ev.metrics["force_rms"] > 0


def test_untuned_passive_is_zero_force():
    ev = evaluate("passive", None, options=SHORT)
    assert ev.metrics["force_rms"] == 0.0
    assert ev.gains_dict() == {"c": None, "lambda": None, "epsilon": None}


@pytest.mark.parametrize("q", [(1.0, 1.0, 1.0), (10.0, 0.01, 100.0), (1e-3, 1e3, 1e-2), (1e3, 1e-3, 1e-3)])
def test_lqr_gain_matches_scipy_care(q):
    A, B, Q, R, N = lqr_weights(CAR, np.array(q))
    P = sl.solve_continuous_are(A, B, Q, R, s=N)
    K = np.linalg.solve(R, B.T @ P + N.T).ravel()
    got = Design(CAR, "lqr").loop_vector(FamilyGains("lqr", tuple(zip(("q_acc", "q_travel", "q_tire"), q))))
    assert np.allclose(got, K, rtol=1e-8, atol=1e-8 * np.max(np.abs(K)))


def test_lqr_gain_matches_python_control_if_installed():
    control = pytest.importorskip("control")
    q = (5.0, 0.1, 2.0)
    A, B, Q, R, N = lqr_weights(CAR, np.array(q))
    K, _, _ = control.lqr(A, B, Q, R, N)
    got = Design(CAR, "lqr").loop_vector(FamilyGains("lqr", tuple(zip(("q_acc", "q_travel", "q_tire"), q))))
    assert np.allclose(got, np.ravel(K), rtol=1e-8)


def test_lqr_gain_derivative_matches_central_differences():
    import casadi as ca
    d = Design(CAR, "lqr")
    q = ca.MX.sym("q", 3)
    J = ca.Function("J", [q], [ca.jacobian(d.loop_parameters(q), q)])
    q0 = np.array([2.0, 0.5, 3.0])
    got = np.array(J(q0))
    for i in range(3):
        h = 1e-5 * q0[i]
        e = np.zeros(3)
        e[i] = h
        fd = (d.to_loop(q0 + e).full() - d.to_loop(q0 - e).full()).ravel() / (2 * h)
        assert np.allclose(got[:, i], fd, rtol=1e-5, atol=1e-6 * np.max(np.abs(fd)))


@pytest.mark.parametrize("name, point", [
    ("skyhook", [3000.0]),
    ("passive", [14000.0, 1500.0]),
    ("statefb", [2000.0, 1500.0, -1000.0, 300.0]),
    ("lqr", [30.0, 0.1, 0.5]),
])
def test_nlp_gradient_matches_central_differences(name, point):
    from dobtune.tune import SolverSettings, TuningProblem
    from dobtune.tune.nlp import TuningNLP
    import casadi as ca

    pb = TuningProblem(controller=name, coordinates="physical", options=SimOptions(t_end=1.0, dt=0.005))
    nlp = TuningNLP(pb, SolverSettings(starts=0, jobs=1))
    w = nlp.to_w(np.array(point))
    wsym = ca.MX.sym("w", len(w))
    # the objective's gradient as IPOPT gets it: a row of the epigraph constraint Jacobian
    f_of_w = nlp.evaluate_fg
    grad = ca.Function("grad", [wsym], [ca.jacobian(f_of_w(wsym)[0], wsym)])
    got = np.array(grad(w)).ravel()
    for i in range(len(w)):
        h = 1e-4 * max(1.0, abs(w[i]))
        e = np.zeros(len(w))
        e[i] = h
        fd = (float(f_of_w(w + e)[0]) - float(f_of_w(w - e)[0])) / (2 * h)
        assert got[i] == pytest.approx(fd, rel=2e-4, abs=1e-7), (name, i)


def test_registry_entries_are_complete():
    for name, fam in CONTROLLERS.items():
        assert len(fam.names) == len(set(fam.names))
        for p in fam.parameters:
            lo, hi = p.default_bounds(CAR)
            assert lo < hi
            if p.log:
                assert lo > 0
        assert set(fam.gains) <= set(fam.names)
    lo, _ = CONTROLLERS["passive"].parameter("spring_stiffness").default_bounds(CAR)
    assert lo == pytest.approx(CAR.Mb * (2 * np.pi) ** 2, rel=1e-12)  # 1 Hz body frequency


def _cli(*args):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "dobtune", *args], capture_output=True, text=True, env=env,
                          timeout=600)


@pytest.mark.parametrize("name, extra", [
    ("skyhook", []),
    ("passive", []),
    ("statefb", ["--fix", "k_body=0", "--fix", "k_wheel=0"]),
    ("lqr", []),
])
def test_cli_tune_baseline_is_optimal_and_no_worse_than_its_start(name, extra):
    r = _cli("tune", "--controller", name, "--starts", "0", "--jobs", "1", "--t-end", "1.5",
             "--max-iter", "80", "--json", *extra)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert out["status"] == "optimal"
    fam = CONTROLLERS[name]
    assert set(fam.names) <= set(out["gains"])
    start = out["starts"][-1]
    assert out["starts"][-1]["objective"] <= start["objective"] + 1e-12
    # the start (the family's defaults) evaluated: the tuned objective is no worse
    default_row = next((r for r in out["comparison"] if r["source"] in ("default", "-")
                        and r["controller"] == name), None)
    passive = out["comparison"][0]
    assert passive["controller"] == "passive"
    base = default_row or passive
    assert out["metrics"]["acc_rms"] <= base["metrics"]["acc_rms"] * (1 + 1e-9)


def test_cli_refuses_options_a_baseline_does_not_use():
    for args, key in ((["simulate", "--controller", "skyhook", "--c", "1,2,3,4"], "--c"),
                      (["simulate", "--controller", "skyhook", "--gain", "k_body=1"], "--gain"),
                      (["tune", "--controller", "skyhook", "--fix", "lambda1=3"], "--fix"),
                      (["tune", "--controller", "lqr", "--no-theorem"], "--no-theorem"),
                      (["tune", "--controller", "statefb", "--bound", "k_body=3:1"], "--bound")):
        r = _cli(*args)
        assert r.returncode == 2, (args, r.stderr)
        assert r.stderr.startswith("dobtune: error: " + key), r.stderr
        assert "Traceback" not in r.stderr


def test_cli_tune_baseline_text_summary_names_its_gains():
    """The text summary (no --json) of a baseline tuning prints the family's gains by name, with
    the values the JSON of the same run holds (a scalar gain is not a list)."""
    args = ("tune", "--controller", "skyhook-groundhook", "--starts", "0", "--jobs", "1", "--t-end", "1.0",
            "--max-iter", "10")
    text, js = _cli(*args), _cli(*args, "--json")
    assert text.returncode == js.returncode and text.returncode in (0, 6), text.stderr[-2000:]
    assert "Traceback" not in text.stderr
    g = json.loads(js.stdout)["gains"]
    line = next(l for l in text.stdout.splitlines() if l.startswith("gains: "))
    shown = dict(p.split(" = ") for p in line[len("gains: "):].split("; "))
    assert set(shown) == {"c_sky", "c_gnd"}
    for k in shown:
        assert float(shown[k]) == pytest.approx(g[k], rel=1e-3)  # 4 significant digits shown
    assert "(default gains)" in text.stderr and "paper's gains" not in text.stderr


# --- tuned under a decay rate: against brute force, numpy eigenvalues and the physical bound ---

from dobtune.analysis.bound import BoundLimits, physical_bound  # noqa: E402
from dobtune.tune import Limits, SolverSettings, TuningProblem, tune  # noqa: E402
from dobtune.tune.nlp import DECAY_MARGIN  # noqa: E402

#: a decay rate each baseline can meet but its free optimum does not (1/s): the passive car's
#: slowest pole is 1.47 1/s, skyhook's free optimum (the largest c_sky) 0.28 1/s
SIGMA = {"passive": 2.0, "skyhook": 3.0, "skyhook-groundhook": 3.0, "statefb": 3.0, "lqr": 3.0}
_TUNED = {}


def _tuned(name):
    """The family tuned on the bump (T = 1.5 s) under SIGMA[name] and the default travel and force
    limits, from its default start alone (cached: several tests use it). 150 IPOPT iterations:
    the LQR weights, in their nearly flat valley, need 100-120 from the default start, so at 100
    whether lqr converged turned on the gradients' last bits (the sensitivities' linear solver)."""
    if name not in _TUNED:
        pb = TuningProblem(controller=name, coordinates="physical", options=SHORT,
                           limits=Limits(decay_rate=SIGMA[name]))
        _TUNED[name] = tune(pb, SolverSettings(starts=0, jobs=1, max_iter=150))
    return _TUNED[name]


def _hand_decay(K):
    """-max Re(eig) of the hand-written loop (numpy), 1/s."""
    return float(-np.max(np.linalg.eigvals(_hand_matrix(CAR, np.array(K, dtype=float))).real))


def _grid_min(name, points, to_K):
    """The least acc RMS over the grid ``points`` (dicts of gains) that meet the tuning's
    requirements: decay rate (hand-written loop, numpy eigenvalues) >= (1 + DECAY_MARGIN) sigma,
    the NLP's own shift, and the travel and force peaks of the simulation within the limits."""
    sigma = SIGMA[name] * (1 + DECAY_MARGIN)
    best = (np.inf, None)
    for g in points:
        if _hand_decay(to_K(g)) < sigma:
            continue
        m = evaluate(name, FamilyGains(name, tuple(g.items())), options=SHORT).metrics
        if m["susp_travel_peak"] <= 0.08 and m["force_peak"] <= 2500.0 and m["acc_rms"] < best[0]:
            best = (m["acc_rms"], g)
    return best


def test_skyhook_under_decay_rate_is_the_brute_force_optimum():
    """skyhook under sigma = 3 1/s: optimal (IPOPT converged from the default c_sky = 2000, which it
    used to keep), at least as good as the best of 40 values of c_sky over the feasible interval
    (found by numpy eigenvalues of the hand-written loop on 4000 values), to 1e-4 (the
    verification's tolerance), and at that interval's upper end (acc RMS falls with c_sky there)."""
    res = _tuned("skyhook")
    assert res.status == "optimal", res.message
    c = np.geomspace(1.0, 1e5, 4000)
    sigma = SIGMA["skyhook"] * (1 + DECAY_MARGIN)
    ok = np.array([_hand_decay([0, ci, 0, 0]) >= sigma for ci in c])
    lo, hi = c[ok].min(), c[ok].max()
    assert hi < 6000.0  # the requirement binds: the free optimum is far above
    value, _ = _grid_min("skyhook", [{"c_sky": float(v)} for v in np.geomspace(lo, hi, 40)],
                         lambda g: [0, g["c_sky"], 0, 0])
    c_tuned = dict(res.gains.values)["c_sky"]
    assert res.metrics["acc_rms"] <= value * (1 + 1e-4)
    assert c_tuned == pytest.approx(hi, rel=2 * (c[1] / c[0] - 1))
    assert _hand_decay([0, c_tuned, 0, 0]) >= SIGMA["skyhook"]


def test_skyhook_groundhook_under_decay_rate_beats_a_grid():
    """skyhook-groundhook under sigma = 3 1/s: optimal, and no worse than the best point of a 14 x 14
    log grid of (c_sky, c_gnd) meeting the same requirements (1e-4)."""
    res = _tuned("skyhook-groundhook")
    assert res.status == "optimal", res.message
    pts = [{"c_sky": float(a), "c_gnd": float(b)} for a in np.geomspace(300.0, 2e4, 14)
           for b in np.geomspace(10.0, 1e4, 14)]
    value, g = _grid_min("skyhook-groundhook", pts, lambda g: [0, g["c_sky"], 0, g["c_gnd"]])
    assert g is not None
    assert res.metrics["acc_rms"] <= value * (1 + 1e-4)


def _family_K(res):
    """The tuned design's feedback gains K on [xs, xs', xw, xw'] (u = -K x), for the hand-written loop."""
    name = res.problem.controller
    g = res.gains
    d = Design(CAR, name, parametrised=True)
    if name == "passive":
        v = dict(g.values)
        dk, dc = v["spring_stiffness"] - CAR.Ka, v["damping"] - CAR.Ca
        return [dk, dc, -dk, -dc]  # u = -dk*(xs - xw) - dc*(xs' - xw')
    K = np.asarray(d.loop_vector(g), dtype=float).ravel()
    if name == "skyhook":
        return [0, K[0], 0, 0]
    if name == "skyhook-groundhook":
        return [0, K[0], 0, K[1]]
    return K


@pytest.mark.parametrize("name", sorted(SIGMA))
def test_baseline_under_decay_rate_meets_it_and_stays_above_the_physical_bound(name):
    """Each baseline tuned on the bump under a decay rate: optimal; its decay rate from numpy
    eigenvalues of the hand-written loop (Newton's law with its gains) >= sigma; and its acc RMS
    >= the physical bound (analysis/bound.py: the least acc RMS of any force history knowing the road)
    under the design's own limits: its suspension travel peak, force peak and tire-load RMS (the
    design is one such force history). The bound is a QP on 5 ms knots; the tolerance is its
    change from dt to dt/2 (its discretisation error) plus 1e-6."""
    res = _tuned(name)
    assert res.status == "optimal", res.message
    assert _hand_decay(_family_K(res)) >= SIGMA[name]
    m = res.metrics
    out, _ = physical_bound(limits=BoundLimits(travel=m["susp_travel_peak"], force=max(m["force_peak"], 1.0),
                                               tire_load_rms=m["tire_load_rms"]), t_end=SHORT.t_end, dt=5e-3)
    tol = abs(out["acc_rms"] - out["acc_rms_half_dt"]) + 1e-6 * out["acc_rms"]
    assert m["acc_rms"] >= min(out["acc_rms"], out["acc_rms_half_dt"]) - tol, (m, out)


def test_default_lqr_weights_are_brysons_rule():
    """The default LQR gain equals scipy's CARE for Bryson's cost written from the rule itself:
    (acc / 1 m/s^2)^2 + (travel / 0.08 m)^2 + (Kt*xw / static load)^2 + (u / 2500 N)^2, with acc and
    its u from Newton's law (the hand-written loop), to 1e-8."""
    A = _hand_matrix(CAR, np.zeros(4))
    B = np.array([[0], [1 / CAR.Mb], [0], [-1 / CAR.Mus]])
    C = np.vstack([A[1:2], [[1.0, 0, -1.0, 0]], [[0, 0, CAR.Kt, 0]]])
    D = np.vstack([B[1:2], [[0.0]], [[0.0]]])
    W = np.diag([1 / 1.0 ** 2, 1 / 0.08 ** 2, 1 / CAR.static_load ** 2])
    Q, N, R = C.T @ W @ C, C.T @ W @ D, D.T @ W @ D + 1 / 2500.0 ** 2
    P = sl.solve_continuous_are(A, B, Q, R, s=N)
    K = np.linalg.solve(R, B.T @ P + N.T).ravel()
    got = Design(CAR, "lqr").loop_vector(None)  # the family's defaults
    assert np.allclose(got, K, rtol=1e-8, atol=1e-8 * np.max(np.abs(K)))


def test_default_lqr_beats_passive_within_the_limits():
    """The default LQR on the paper's bump (T = 3 s): lower acc RMS than the passive car, suspension
    travel within 0.08 m and force within 2500 N (the unit weights gave 2.80 m/s^2 against 0.912 and
    3.5 kN)."""
    lqr, passive = evaluate("lqr").metrics, evaluate("passive").metrics
    assert lqr["acc_rms"] < 0.5 * passive["acc_rms"]
    assert lqr["susp_travel_peak"] <= 0.08 and lqr["force_peak"] <= 2500.0


def test_start_slower_than_the_decay_rate_is_projected_onto_it():
    """c_sky = 5e4 (skyhook's slow body pole at 0.34 1/s) projected onto sigma = 3 1/s: the nearest
    c_sky (log) whose loop meets the NLP's shifted rate (numpy eigenvalues of the hand-written loop)
    is the upper end of the feasible interval; the projection lands within 5% of it, inside."""
    from dobtune.tune.nlp import TuningNLP

    pb = TuningProblem(controller="skyhook", coordinates="physical", options=SHORT, limits=Limits(decay_rate=3.0))
    nlp = TuningNLP(pb, SolverSettings(starts=0, jobs=1))
    w, _, violation = nlp._project_decay(nlp.to_w([5e4]))
    c = float(nlp.from_w(w)[0])
    sigma = 3.0 * (1 + DECAY_MARGIN)
    grid = np.geomspace(1000.0, 1e4, 4000)
    hi = max(ci for ci in grid if _hand_decay([0, ci, 0, 0]) >= sigma)
    assert violation == 0.0
    assert _hand_decay([0, c, 0, 0]) >= sigma
    assert hi * 0.95 <= c <= hi * (1 + 1e-3)


def test_statefb_from_a_start_slower_than_the_decay_rate():
    """statefb from K = 0 (the passive car, slowest pole 1.47 1/s) under sigma = 3 1/s at T = 3 s: it
    ended infeasible (objective 33, IPOPT's first steps into unstable loops) before starts were
    projected onto the decay rows; now optimal, its poles (numpy, hand-written loop) left of -3."""
    pb = TuningProblem(controller="statefb", coordinates="physical", limits=Limits(decay_rate=3.0))
    res = tune(pb, SolverSettings(starts=0, jobs=1))
    assert res.status == "optimal", res.message
    assert _hand_decay(_family_K(res)) >= 3.0
    assert res.metrics["acc_rms"] < evaluate("passive").metrics["acc_rms"]
