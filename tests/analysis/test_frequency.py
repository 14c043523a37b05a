"""Frequency response and stationary ISO 8608 metrics (frequency.py, `dobtune response`,
`simulate --stationary`) against independent references: the closed loop typed by hand from
docs/design.md section 1 (references.HandLoop) evaluated as C (sI - A)^-1 B + D, the
passive car's invariant point Kt/Mb at sqrt(Kt/Mus), the ISO 2631-1 Wk weighting typed as a
complex product, a Lyapunov equation (scipy) for the white road velocity, the road's own sum of
sinusoids, CVODES simulations and central finite differences."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov

from dobtune import cli
from dobtune.analysis import frequency as fr
from dobtune.model.design import Gains
from dobtune.sim.evaluation import build_loop
from dobtune.model.road import ISO8608
from dobtune.sim.simulate import SimOptions
from dobtune.model.vehicle import Vehicle

TUNED = Gains((0.5, 0.5, 0.5, 0.5), (33.88, 2829.0), (0.2181, 54.64))
FREQS = np.geomspace(0.2, 80.0, 20)
ROAD = ISO8608("C", 20.0)
QUADS = {"acc_rms": "acc", "acc_wk_rms": "acc_wk", "susp_travel_rms": "travel",
         "tire_load_rms": "tire_load", "force_rms": "force"}


@pytest.fixture(scope="module")
def designs(paper_car):
    """(judged design, its LinearModel) for passive and the default tuned dobc design."""
    out = {}
    for name, g, co in (("passive", Gains(), "physical"), ("dobc", TUNED, "scaled")):
        e = fr.judge(name, g, co, vehicle=paper_car)
        assert e.realizable
        out[name] = (e, fr.LinearModel.of(e.loop, e.gains))
    return out


def _hand_response(hand_loop, paper_car, e, f):
    """|C (sI - A)^-1 B + D| of the hand-typed loop (numpy solves at each s = j 2 pi f), per output
    of fr.OUTPUTS but acc_wk."""
    obs = e.controller == "dobc"
    K = e.loop.design.gain_matrix(e.gains) if e.controller != "passive" else np.zeros(6)
    h = hand_loop(paper_car, K, lam=e.gains.lam, observer=obs)
    out = {}
    for k in ("acc", "travel", "tire_load", "force"):
        row, rc = h.outputs[k]
        H = [row @ np.linalg.solve(2j * np.pi * fi * np.eye(h.n) - h.A, h.b) + rc for fi in f]
        out[k] = np.abs(np.array(H))
    return out


@pytest.mark.parametrize("name", ["passive", "dobc"])
def test_transmissibility_matches_hand_typed_loop(designs, hand_loop, paper_car, name):
    e, model = designs[name]
    res = fr.transmissibility(e, FREQS)
    ref = _hand_response(hand_loop, paper_car, e, FREQS)
    for k, r in ref.items():
        if not np.any(r):  # the passive car's force is zero
            assert np.all(res.magnitude[k] == 0.0)
            continue
        np.testing.assert_allclose(res.magnitude[k], r, rtol=1e-6, err_msg=k)


def test_passive_invariant_point_at_wheel_hop(paper_car):
    """At w = sqrt(Kt/Mus) the passive body acceleration per metre of road is Kt/Mb, whatever Ca
    (summing the two mass equations: Mb xs'' = -Kt (xw - r) + w^2 Mus xw = Kt r there)."""
    f0 = math.sqrt(paper_car.Kt / paper_car.Mus) / (2 * math.pi)
    assert fr.wheel_hop_hz(paper_car) == pytest.approx(f0, rel=1e-14)
    mags = []
    for ca_ in (1000.0, 3500.0):
        car = Vehicle(Mb=290.0, Mus=59.0, Ka=16812.0, Kt=190000.0, Ca=ca_)
        res = fr.transmissibility(fr.judge("passive", vehicle=car), [f0, 2.0])
        mags.append(res.magnitude["acc"])
    assert mags[0][0] == pytest.approx(mags[1][0], rel=1e-9)
    assert mags[0][0] == pytest.approx(190000.0 / 290.0, rel=1e-9)
    assert abs(mags[0][1] - mags[1][1]) > 0.05 * mags[0][1]  # away from it damping matters


def _wk_closed_form(f):
    """ISO 2631-1:1997 Annex A, Wk = H_h H_l H_t H_s, typed as complex arithmetic."""
    s = 2j * np.pi * np.asarray(f)
    w = {k: 2 * np.pi * v for k, v in (("1", 0.4), ("2", 100.0), ("3", 12.5), ("4", 12.5),
                                        ("5", 2.37), ("6", 3.35))}
    q4, q5, q6 = 0.63, 0.91, 0.91
    hh = 1 / (1 + math.sqrt(2) * w["1"] / s + (w["1"] / s) ** 2)
    hl = 1 / (1 + math.sqrt(2) * s / w["2"] + (s / w["2"]) ** 2)
    ht = (1 + s / w["3"]) / (1 + s / (q4 * w["4"]) + (s / w["4"]) ** 2)
    hs = (1 + s / (q5 * w["5"]) + (s / w["5"]) ** 2) / (1 + s / (q6 * w["6"]) + (s / w["6"]) ** 2) \
        * (w["5"] / w["6"]) ** 2
    return np.abs(hh * hl * ht * hs)


@pytest.mark.parametrize("name", ["passive", "dobc"])
def test_wk_weighted_response_is_wk_times_acceleration(designs, name):
    res = fr.transmissibility(designs[name][0], FREQS)
    np.testing.assert_allclose(res.magnitude["acc_wk"], _wk_closed_form(FREQS) * res.magnitude["acc"],
                               rtol=1e-8)


@pytest.mark.parametrize("name", ["passive", "dobc"])
def test_stationary_wide_band_equals_lyapunov(designs, name):
    """w = 2 over an unlimited band: the road velocity is white with one-sided PSD
    4 pi^2 Gd(n0) n0^2 v; outputs that vanish at DC have var = C P C' (scipy's Lyapunov solver
    on the loop driven through A^-1 B). The quadrature over 1e-6..1e4 cycles/m must agree to
    2e-5 (its truncation at 400 panels of 16 nodes), the code's Lyapunov form to 1e-9.

    The reference's accuracy: the Lyapunov operator's condition number is ~2.5e11 here (the
    Wk filter's slow poles beside the wheel hop), and scipy's Bartels-Stewart solution alone was
    3.5e-8 off for the passive car's acc_wk_rms (against an extended-precision refinement). Two
    steps of iterative refinement (the residual A P + P A' + Q, its correction by the same
    solver) bring it within 2e-11 of the code's Kronecker solve for every output (the
    corrections end at ~1e-18 of P); 1e-9 leaves 50x for another CPU's rounding."""
    _, m = designs[name]
    wide = ISO8608("C", 20.0, n_min=1e-6, n_max=1e4)
    got = fr.stationary_rms(m, wide, panels=400, nodes=16)
    G = 4 * math.pi ** 2 * 256e-6 * 0.1 ** 2 * 20.0  # class C: Gd(n0) = 256e-6 m^3
    Bt = np.linalg.solve(m.A, m.B)
    Q = (Bt @ Bt.T) * G / 2
    P = solve_continuous_lyapunov(m.A, -Q)
    for _ in range(2):  # iterative refinement of the reference
        P = P + solve_continuous_lyapunov(m.A, -(m.A @ P + P @ m.A.T + Q))
    names = {"passive": ("acc_rms", "acc_wk_rms", "susp_travel_rms", "tire_load_rms"),
             "dobc": ("acc_rms", "acc_wk_rms", "tire_load_rms")}[name]  # dobc: travel, force H(0) != 0
    lyap = fr.lyapunov_rms(m, wide)
    for k in names:
        row = m.C[fr.OUTPUTS.index(QUADS[k])]
        ref = math.sqrt(row @ P @ row)
        assert got[k] == pytest.approx(ref, rel=2e-5), k
        assert lyap[k] == pytest.approx(ref, rel=1e-9), k
    if name == "dobc":
        assert math.isinf(lyap["susp_travel_rms"]) and math.isinf(lyap["force_rms"])


@pytest.mark.parametrize("name", ["passive", "dobc"])
def test_stationary_equals_the_time_road_spectrum(designs, name):
    """The time-domain road's infinite-record variance is sum_i a_i^2/2 |H(w_i)|^2 over its own
    200 sinusoids (bands of 2.8%): the band integral must agree to 0.5%."""
    _, m = designs[name]
    n, a, _ = ROAD.spectrum()
    H = m.response(n * ROAD.speed)
    discrete = np.sqrt((np.abs(H) ** 2) @ (a ** 2 / 2))
    got = fr.stationary_rms(m, ROAD)
    for k, out in QUADS.items():
        ref = discrete[fr.OUTPUTS.index(out)]
        if ref == 0:
            assert got[k] == 0
        else:
            assert got[k] == pytest.approx(ref, rel=5e-3), k
    # quadrature converged: twice the panels and nodes change nothing
    fine = fr.stationary_rms(m, ROAD, panels=2 * fr.PANELS, nodes=2 * fr.NODES)
    for k in got:
        assert got[k] == pytest.approx(fine[k], rel=1e-10, abs=1e-300)


def test_stationary_function_casadi_and_gradient(designs):
    e, m = designs["dobc"]
    F = fr.stationary_function(e.loop, ROAD)
    th = e.gains.vector()
    val = np.array(F(th)).ravel()
    ref = fr.stationary_rms(m, ROAD)
    np.testing.assert_allclose(val, [ref[k] for k in fr.STATIONARY_METRICS], rtol=1e-9)
    import casadi as ca
    x = ca.MX.sym("x", 8)
    J = ca.Function("J", [x], [ca.jacobian(F(x), x)])
    jac = np.array(J(th))
    # central differences in relative steps of 1e-4 (log-gain derivatives th*dF/dth); the
    # linear solves' rounding makes smaller steps noisy for the insensitive c4 and eps2
    F0 = val
    for i in range(8):
        h = 1e-4 * th[i]
        up, dn = th.copy(), th.copy()
        up[i] += h
        dn[i] -= h
        fd = (np.array(F(up)).ravel() - np.array(F(dn)).ravel()) / (2 * h) * th[i]
        np.testing.assert_array_less(np.abs(jac[:, i] * th[i] - fd), 1e-5 * np.abs(fd) + 1e-7 * F0,
                                     err_msg=f"gain {i}")


def _steady_sum(model, road, t):
    """Steady-state outputs of the road's sinusoids through H, without the fade-in."""
    n, a, ph = road.spectrum()
    w = 2 * np.pi * n * road.speed
    H = model.response(n * road.speed)                                   # [output, component]
    return np.real((H * a) @ np.exp(1j * (np.outer(w, t) + ph[:, None])))  # [output, time]


@pytest.mark.parametrize("name", ["passive", "dobc"])
def test_simulated_road_response_is_steady_state_of_transmissibility(designs, paper_car, name):
    """CVODES on the time-domain ISO road (10 s): after the fade-in and the slowest pole's
    transient (t >= 5 s) every output equals the sum of the sinusoids through H to 0.5% of its
    RMS, and the mean square over [5, 10] s agrees to 0.5%."""
    e, m = designs[name]
    loop = build_loop(e.controller, e.coordinates, "nominal", paper_car, road=ROAD, weighting="wk")
    tr = loop.simulate(e.gains, SimOptions(t_end=10.0, dt=2e-3))
    keep = tr.time >= 5.0
    ref = _steady_sum(m, ROAD, tr.time[keep])
    for i, k in enumerate(fr.OUTPUTS):
        y, r = tr.signals[k][keep], ref[i]
        rms = math.sqrt(np.mean(r ** 2))
        if rms == 0:
            assert np.max(np.abs(y)) == 0
            continue
        assert np.max(np.abs(y - r)) < 5e-3 * rms, k
        assert math.sqrt(np.mean(y ** 2)) == pytest.approx(rms, rel=5e-3), k


def _record_rms(model, road, t_end):
    """RMS over [0, t_end] of the steady-state response to the road's own sinusoids, per output of
    fr.OUTPUTS, in closed form: with y = sum_i A_i cos(w_i t + psi_i) (A_i = a_i |H_i|, psi_i =
    phi_i + arg H_i), mean y^2 = 1/2 sum_ij A_i A_j [C(w_i - w_j, psi_i - psi_j) + C(w_i + w_j,
    psi_i + psi_j)], C(W, c) = (1/T) int_0^T cos(W t + c) dt. The cross terms i != j vanish only
    for neighbours further apart than ~1/T Hz; the stationary value is their phase average."""
    n, a, ph = road.spectrum()
    w = 2 * np.pi * n * road.speed
    H = model.response(n * road.speed)
    out = []
    for h in H:
        A, psi = a * np.abs(h), ph + np.angle(h)
        total = 0.0
        for W, c in ((w[:, None] - w[None], psi[:, None] - psi[None]), (w[:, None] + w[None], psi[:, None] + psi[None])):
            safe = np.where(W == 0, 1.0, W)
            C = np.where(W == 0, np.cos(c), (np.sin(W * t_end + c) - np.sin(c)) / (safe * t_end))
            total += 0.5 * np.sum(np.outer(A, A) * C)
        out.append(math.sqrt(max(total, 0.0)))
    return dict(zip(fr.OUTPUTS, out))


@pytest.mark.slow
def test_stationary_against_60s_simulation(designs, paper_car):
    """The time-domain RMS against the stationary value within 3%: passive over 60 s, dobc over
    300 s. dobc suspension travel has H(0) != 0 (the law holds y1 = 0, so the body follows -Mus/Mb
    of the road): it is dominated by the road's lowest components, 0.006 Hz apart at 0.22 Hz, which
    60 s cannot resolve, so a 60 s record of one realisation scatters about the stationary value
    (seed 0: +10.7%, std 5.5% over seeds 0-99; 300 s: +1.8%). Every simulation is also held to 1% of
    the closed-form RMS of its own finite record (_record_rms: the start transient and fade-in
    are the rest), which shows the 60 s dobc travel excess is the record, not the model."""
    for name, t_ends in (("passive", (60.0,)), ("dobc", (60.0, 300.0))):
        e, m = designs[name]
        loop = build_loop(e.controller, e.coordinates, "nominal", paper_car, road=ROAD, weighting="wk")
        st = fr.stationary_rms(m, ROAD)
        for t_end in t_ends:
            # the integrals are CVODES states (independent of the output grid): a coarse grid
            tr = loop.simulate(e.gains, SimOptions(t_end=t_end, dt=1e-2))
            rec = _record_rms(m, ROAD, t_end)
            for k, q in QUADS.items():
                td = math.sqrt(tr.integrals[q] / t_end)
                if st[k] == 0:
                    assert td == pytest.approx(0.0, abs=1e-9)
                    continue
                assert td == pytest.approx(rec[q], rel=0.01), (name, t_end, k)
                if (name, k, t_end) == ("dobc", "susp_travel_rms", 60.0):
                    assert abs(rec[q] / st[k] - 1) > 0.03  # the record's own scatter, as above
                    continue
                assert td == pytest.approx(st[k], rel=0.03), (name, t_end, k)


def _cli(capsys, argv):
    code = cli.main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


TUNED_ARGS = ["--coordinates", "scaled", "--c", "0.5,0.5,0.5,0.5", "--lambda", "33.88,2829",
              "--epsilon", "0.2181,54.64"]


def test_cli_response_json(capsys, designs, hand_loop, paper_car):
    code, out, err = _cli(capsys, ["response", "--controller", "passive,dobc", *TUNED_ARGS,
                                   "--freq", ",".join(f"{f:.12g}" for f in FREQS), "--json"])
    assert code == 0, err
    res = json.loads(out)
    assert [r["controller"] for r in res] == ["passive", "dobc"]
    assert res[1]["gains"]["lambda"] == [33.88, 2829.0]
    for r, name in zip(res, ("passive", "dobc")):
        f = np.array(r["frequency_hz"])
        np.testing.assert_allclose(f, FREQS, rtol=1e-11)
        assert set(r["magnitude"]) == set(fr.OUTPUTS)
        ref = _hand_response(hand_loop, paper_car, designs[name][0], f)
        np.testing.assert_allclose(r["magnitude"]["acc"], ref["acc"], rtol=1e-6)


def test_cli_stationary_json(capsys, designs):
    code, out, err = _cli(capsys, ["simulate", "--road", "iso8608,road_class=C,speed=20", "--stationary",
                                   "--controller", "passive,dobc", *TUNED_ARGS, "--json"])
    assert code == 0, err
    res = json.loads(out)
    for r, name in zip(res, ("passive", "dobc")):
        n, a, _ = ROAD.spectrum()
        H = designs[name][1].response(n * ROAD.speed)
        ref = np.sqrt((np.abs(H) ** 2) @ (a ** 2 / 2))   # the road's own spectrum, as above
        for k, out_name in QUADS.items():
            v = ref[fr.OUTPUTS.index(out_name)]
            assert r["metrics"][k] == pytest.approx(v, rel=5e-3, abs=1e-12), (name, k)
        assert r["settings"]["road"]["road_class"] == "C"


def test_parse_road_spec_is_the_study_road(tmp_path):
    """The --road mapping is what a study file's road resolves to, defaults filled in, and
    builds the same road as the ISO8608 dataclass with those arguments."""
    from dobtune.study import load_study, make_road

    got = cli.parse_road_spec("iso8608,road_class=B,speed=15,seed=3")
    study = tmp_path / "s.yaml"
    study.write_text("name: s\nscenarios:\n  - name: r\n    road: {type: iso8608, road_class: B, speed: 15, seed: 3}\n"
                     "controllers:\n  - {name: passive, type: passive}\n")
    assert got == load_study(str(study)).resolved()["scenarios"][0]["road"]
    assert make_road(got, str(study)) == ISO8608("B", 15.0, seed=3)


@pytest.mark.parametrize("argv, needle", [
    (["response", "--freq", "1,x"], "--freq"),
    (["response", "--freq", "-2"], "--freq"),
    (["simulate", "--stationary"], "--stationary"),
    (["simulate", "--road", "iso8608,road_clas=C", "--stationary"], "road_class"),
    (["simulate", "--road", "iso8608,speed=-1", "--stationary"], "road.speed"),
    (["simulate", "--road", "iso8608,speed", "--stationary"], "--road"),
    (["simulate", "--road", "bump", "--stationary"], "--stationary"),
])
def test_cli_bad_input_one_line(capsys, argv, needle):
    code, out, err = _cli(capsys, argv)
    assert code == 2
    assert err.startswith("dobtune: error: ") and needle in err and err.count("\n") == 1
