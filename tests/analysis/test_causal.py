"""The causal limit (`bound --causal`) against references that do not share its code.

- the H2 optimum at the weights it found, rebuilt here by hand (car matrices from the vehicle's
  parameters, the Wk filter from ISO 2631-1's transfer functions through scipy.signal, a
  different realisation from the project's), solved with scipy's solve_continuous_are (QZ, with
  the cross term through ``s``) and solve_continuous_lyapunov;
- its band-limited figures through the paper's coordinates (vehicle.matrices) and
  analysis/frequency.py, and its evaluator against a ``statefb`` design judged by the project's
  closed loop (CasADi Jacobians of the simulated loop);
- the KKT conditions: active limits met, and the weights are the sensitivities of the optimum;
- no baseline design lies below the limit at its own travel and tire-load RMS.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import signal
from scipy.linalg import solve_continuous_are, solve_continuous_lyapunov

from dobtune import cli
from dobtune.analysis.causal import (CausalInfeasible, CausalLimits, causal_limit, h2_plant, road_model)
from dobtune.analysis.frequency import LinearModel, judge, lyapunov_rms, stationary_metrics, stationary_rms
from dobtune.model.design import FamilyGains
from dobtune.model.road import ISO8608
from dobtune.model.vehicle import Vehicle
from testkit import PAPER_YAML

ROAD = ISO8608(road_class="C", speed=20.0)
CAR = Vehicle()
NAMES = ("acc_rms", "acc_wk_rms", "susp_travel_rms", "tire_load_rms", "force_rms")


@pytest.fixture(scope="module")
def wk_1100():
    return causal_limit(CAR, ROAD, CausalLimits(tire_load_rms=1100.0), "acc_wk_rms")


@pytest.fixture(scope="module")
def acc_1100():
    return causal_limit(CAR, ROAD, CausalLimits(tire_load_rms=1100.0), "acc_rms")


def _wk_by_hand():
    """Wk of ISO 2631-1 Annex A as one transfer function (numpy polynomials) -> scipy tf2ss."""
    w = {k: 2 * math.pi * f for k, f in (("1", 0.4), ("2", 100.0), ("3", 12.5), ("4", 12.5), ("5", 2.37),
                                        ("6", 3.35))}
    q4, q5, q6 = 0.63, 0.91, 0.91
    r2 = math.sqrt(2)
    num = np.polymul([1, 0, 0], [w["2"] ** 2])                                      # H_h, H_l numerators
    den = np.polymul([1, r2 * w["1"], w["1"] ** 2], [1, r2 * w["2"], w["2"] ** 2])
    num = np.polymul(num, np.array([1 / w["3"], 1]) * w["4"] ** 2)                  # H_t
    den = np.polymul(den, [1, w["4"] / q4, w["4"] ** 2])
    # H_s: (1 + s/(Q5 w5) + s^2/w5^2) / (1 + s/(Q6 w6) + s^2/w6^2) * (w5/w6)^2, monic over monic
    num = np.polymul(num, [1, w["5"] / q5, w["5"] ** 2])
    den = np.polymul(den, [1, w["6"] / q6, w["6"] ** 2])
    return signal.tf2ss(num, den)


def _reference(res, wk):
    """RMS of acc, acc_wk, travel, tire load, force and the H2 cost, solved here from scratch."""
    Mb, Mus, Ka, Kt, Ca = CAR.Mb, CAR.Mus, CAR.Ka, CAR.Kt, CAR.Ca
    # z = [xs - r, xs', xw - r, xw'], white road velocity w: z1' = z2 - w, z3' = z4 - w
    A = np.array([[0, 1, 0, 0], [-Ka / Mb, -Ca / Mb, Ka / Mb, Ca / Mb], [0, 0, 0, 1],
                  [Ka / Mus, Ca / Mus, -(Ka + Kt) / Mus, -Ca / Mus]])
    B = np.array([[0], [1 / Mb], [0], [-1 / Mus]])
    E = np.array([[-1.0], [0], [-1], [0]])
    acc_c, acc_d = A[1:2], B[1:2]
    Aw, Bw, Cw, Dw = _wk_by_hand()
    assert abs(Dw[0, 0]) < 1e-12  # Wk is strictly proper: acc_wk has no direct force term
    n, m = 4, Aw.shape[0]
    Af = np.block([[A, np.zeros((n, m))], [Bw @ acc_c, Aw]])
    Bf = np.vstack([B, Bw @ acc_d])
    Ef = np.vstack([E, np.zeros((m, 1))])
    pad = np.zeros((1, m))
    rows = {"acc": (np.hstack([acc_c, pad]), acc_d), "acc_wk": (np.hstack([np.zeros((1, n)), Cw]), 0 * acc_d),
            "travel": (np.hstack([[[1.0, 0, -1, 0]], pad]), 0 * acc_d),
            "tire_load": (np.hstack([[[0, 0, Kt, 0]], pad]), 0 * acc_d), "force": (0 * Bf.T, 1 + 0 * acc_d)}
    wts = res.weights
    keep = slice(None) if wk else slice(0, n)  # acc_rms: the filter only reports, it is not fed back
    Q = sum(wts[k] * rows[k][0][:, keep].T @ rows[k][0][:, keep] for k in wts)
    N = sum(wts[k] * rows[k][0][:, keep].T @ rows[k][1] for k in wts)
    R = sum(wts[k] * rows[k][1].T @ rows[k][1] for k in wts)
    S = solve_continuous_are(Af[keep, keep], Bf[keep], Q, R, s=N)
    K = np.zeros((1, n + m))
    K[:, keep] = np.linalg.solve(R, Bf[keep].T @ S + N.T)
    Acl = Af - Bf @ K
    Wn = 2 * math.pi ** 2 * 16e-6 * 4 ** 2 * 0.1 ** 2 * 20.0  # G/2, G = 4 pi^2 Gd(n0) n0^2 v, class C
    P = solve_continuous_lyapunov(Acl, -Wn * Ef @ Ef.T)
    rms = {k: math.sqrt(((c - d @ K) @ P @ (c - d @ K).T)[0, 0]) for k, (c, d) in rows.items()}
    cost = Wn * (Ef[keep].T @ S @ Ef[keep])[0, 0]
    return rms, cost


@pytest.mark.parametrize("which", ["acc_1100", "wk_1100"])
def test_matches_an_independent_riccati_and_lyapunov_solution(which, request):
    """Same weights, scipy's QZ-based CARE and Bartels-Stewart Lyapunov on a hand-built system.

    Tolerance 1e-5 relative: the two paths solve the same equations with different algorithms
    and realisations; they agree to about 1e-8 on these cases, and the regularised Wk problem
    has gains up to 1e10 on the filter states (a conditioning of that order): 1e-5 is well within
    the issue's 0.5% and still far below any difference of meaning.
    """
    res = request.getfixturevalue(which)
    ref, cost = _reference(res, wk=res.objective == "acc_wk_rms")
    for k in ("acc", "acc_wk", "travel", "tire_load", "force"):
        assert res.rms[k] == pytest.approx(ref[k], rel=1e-5), k
    # the H2 cost W E'SE is the weighted sum of the closed loop's variances (Riccati vs Lyapunov)
    assert cost == pytest.approx(sum(w * ref[k] ** 2 for k, w in res.weights.items()), rel=1e-6)


def test_band_figures_through_the_paper_coordinates(acc_1100):
    """The optimal loop rebuilt in y = [Mus xw + Mb xs, y1', xs - xw, y3'] (vehicle.matrices)
    under the reported full-state gain, then analysis/frequency.py: the band figures (the same
    quadrature: 1e-8) and the unlimited-band Lyapunov form (kron solve: 1e-6)."""
    from dobtune.model.comfort import wk_filter

    res = acc_1100
    A, B, E = CAR.matrices()
    Er = E.sum(axis=1, keepdims=True)           # d1 = d2 = r
    m = CAR.Mb + CAR.Mus
    # [xs, xs', xw, xw'] = T y (docs/design.md section 1)
    T = np.array([[1, 0, CAR.Mus, 0], [0, 1, 0, CAR.Mus], [1, 0, -CAR.Mb, 0], [0, 1, 0, -CAR.Mb]]) / m
    K = np.array(res.gain["K"])[None, :]
    Ky, kr, kw = K[:, :4] @ T, K[0, 4], K[:, 5:]
    Aw, Bw, Cw, _ = wk_filter()
    acc_y = np.array([[0, 0, -CAR.Ka, -CAR.Ca]]) / CAR.Mb
    # u = -Ky y - kr r - kw x_wk; acc = acc_y y + u/Mb
    Au = np.hstack([-Ky, -kw])
    Acl = np.block([[A, np.zeros((4, Aw.shape[0]))], [Bw @ acc_y, Aw]]) + np.vstack([B, Bw / CAR.Mb]) @ Au
    Bcl = np.vstack([Er, np.zeros((Aw.shape[0], 1))]) + np.vstack([B, Bw / CAR.Mb]) * (-kr)
    tire = CAR.Kt * T[2:3]
    C = np.vstack([np.hstack([acc_y, 0 * kw]) + Au / CAR.Mb, np.hstack([0 * acc_y, Cw]),
                   np.hstack([[[0, 0, 1, 0]], 0 * kw]), np.hstack([tire, 0 * kw]), Au])
    D = np.array([[-kr / CAR.Mb], [0], [0], [-CAR.Kt], [-kr]])
    model = LinearModel(Acl, Bcl, C, D)
    band = stationary_rms(model, ROAD)
    for k in NAMES:
        assert res.band_rms[k] == pytest.approx(band[k], rel=1e-8), k
    full = lyapunov_rms(model, ROAD)
    for k, row in zip(NAMES, ("acc", "acc_wk", "travel", "tire_load", "force")):
        assert res.rms[row] == pytest.approx(full[k], rel=1e-6), k


def test_evaluator_matches_a_judged_statefb_design():
    """road_model of a full-state gain (0 on r) against the statefb family's simulated loop."""
    k = {"k_body": 4000.0, "k_body_rate": 1500.0, "k_wheel": -2500.0, "k_wheel_rate": 200.0}
    ev = judge("statefb", FamilyGains("statefb", tuple(k.items())))
    want = stationary_metrics(ev, ROAD)
    plant = h2_plant(CAR, ROAD, "acc_wk_rms")
    got = stationary_rms(road_model(plant, [*k.values(), 0.0] + [0.0] * plant.n_wk), ROAD)
    for name in NAMES:
        assert got[name] == pytest.approx(want[name], rel=1e-8), name


def test_limits_and_kkt(acc_1100):
    """Active limits met to 1e-6; each weight is minus the sensitivity of the optimal value to
    its limit squared (envelope theorem), by a central difference of two more solves (step 1e-3:
    second-order error ~1e-6 relative, tolerance 1%)."""
    res = acc_1100
    assert res.active == ["travel_rms", "tire_load_rms"]
    assert res.rms["tire_load"] == pytest.approx(1100.0, rel=1e-6)
    assert res.rms["travel"] == pytest.approx(res.passive["travel"], rel=1e-6)
    T, N, h = res.limits["travel_rms"], 1100.0, 1e-3

    def value(t, n):
        return causal_limit(CAR, ROAD, CausalLimits(t, n), "acc_rms").extra["objective_value"] ** 2

    dn = (value(T, N * (1 + h)) - value(T, N * (1 - h))) / (N ** 2 * ((1 + h) ** 2 - (1 - h) ** 2))
    assert -dn == pytest.approx(res.weights["tire_load"], rel=1e-2)
    # and nudging the weights off the optimum loses: the dual function is maximal at rho*
    plant = h2_plant(CAR, ROAD, "acc_rms")
    from dobtune.analysis.causal import h2_rms, lqr_gain

    def dual(r1, r2):
        K, _ = lqr_gain(plant, (r1, r2))
        v = h2_rms(plant, K)
        return v["acc"] ** 2 + r1 * (v["travel"] ** 2 - T ** 2) + r2 * (v["tire_load"] ** 2 - N ** 2)

    r1, r2 = res.weights["travel"], res.weights["tire_load"]
    best = dual(r1, r2)
    for f1, f2 in ((1.05, 1), (0.95, 1), (1, 1.05), (1, 0.95)):
        assert dual(r1 * f1, r2 * f2) < best


def test_inactive_limit_has_zero_weight():
    loose = causal_limit(CAR, ROAD, CausalLimits(tire_load_rms=5000.0), "acc_rms")
    free = causal_limit(CAR, ROAD, CausalLimits(), "acc_rms")
    assert loose.active == ["travel_rms"] and loose.weights["tire_load"] == 0.0
    assert loose.rms["tire_load"] < 5000.0
    assert loose.rms["acc"] == pytest.approx(free.rms["acc"], rel=1e-9)


@pytest.mark.parametrize("controller, gains", [
    ("passive", None),
    # the skyhook point of `dobtune tune --controller skyhook --road iso8608,road_class=C,speed=20
    # --stationary --objective acc_wk_rms=1 --tire-load-rms-limit 1500 --starts 1`
    ("skyhook", (("c_sky", 10400.738604193357),)),
    ("skyhook-groundhook", None),
    # statefb acting on the travel only (k_body = -k_wheel): finite travel RMS on the white road
    ("statefb", (("k_body", 4000.0), ("k_body_rate", 1500.0), ("k_wheel", -4000.0), ("k_wheel_rate", 200.0))),
])
def test_no_design_beats_the_limit(controller, gains):
    """Each design's unlimited-band figures (frequency.lyapunov_rms, exact for white road
    velocity) against the limit at its own travel and tire-load RMS: eps acc^2 + acc_wk^2 of the
    design is at least the limit's objective value (the exact statement of the regularised
    problem; margin 1e-9 for the solves' rounding)."""
    ev = judge(controller, FamilyGains(controller, gains) if gains else None)
    own = lyapunov_rms(LinearModel.of(ev.loop, ev.gains), ROAD)
    res = causal_limit(CAR, ROAD, CausalLimits(own["susp_travel_rms"], own["tire_load_rms"]), "acc_wk_rms")
    eps = res.extra["regularisation"]
    assert math.sqrt(own["acc_wk_rms"] ** 2 + eps * own["acc_rms"] ** 2) >= res.extra["objective_value"] * (1 - 1e-9)


def test_cli(capsys):
    spec = "iso8608,road_class=C,speed=20"
    assert cli.main(["bound", "--causal", "--road", spec, "--objective", "acc_rms", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for k in ("acc_rms", "acc_wk_rms", "susp_travel_rms", "tire_load_rms", "force_rms", "weights", "limits",
              "road", "gain"):
        assert k in out
    assert out["gain"]["states"][:5] == ["xs", "xs_dot", "xw", "xw_dot", "r"]
    assert out["susp_travel_rms"] == pytest.approx(out["passive"]["susp_travel_rms"], rel=1e-6)
    assert cli.main(["bound", "--causal", "--road", spec, "--tire-load-rms-limit", "100"]) == 4
    assert "tire-load RMS limit 100 N" in capsys.readouterr().err
    for bad in (["--road", "bump"], ["--road", spec, "--travel-rms-limit", "-1"], [],
                ["--road", spec, "--tire-contact"], ["--road", spec, "--dt", "0.01"],
                ["--road", spec, "--travel-limit", "0.05"]):
        assert cli.main(["bound", "--causal", *bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1
    assert cli.main(["bound", "--travel-rms-limit", "0.01"]) == 2


def test_infeasible_api():
    with pytest.raises(CausalInfeasible, match="tire-load RMS limit 100 N"):
        causal_limit(CAR, ROAD, CausalLimits(tire_load_rms=100.0), "acc_rms")


def test_preview_floor_lies_below_the_h2_loop_on_the_band(acc_1100):
    """The H2 loop is one controller within its own band figures: the full-preview floor at those
    band limits cannot exceed its band acc RMS (margin 1e-9 for rounding), and it meets them."""
    from dobtune.analysis.causal import preview_band_limit

    band = acc_1100.band_rms
    lim = CausalLimits(band["susp_travel_rms"], band["tire_load_rms"])
    floor = preview_band_limit(h2_plant(CAR, ROAD, "acc_rms"), ROAD, lim)
    assert floor["acc_rms"] <= band["acc_rms"] * (1 + 1e-9)
    for k, name in (("travel_rms", "susp_travel_rms"), ("tire_load_rms", "tire_load_rms")):
        assert floor[name] <= getattr(lim, k) * (1 + 1e-6)


@pytest.mark.parametrize("gains", [
    None,  # Bryson's weights
    # the lqr point of `dobtune tune --controller lqr --road iso8608,road_class=C,speed=20 --stationary
    # --objective acc_wk_rms=1 --tire-load-rms-limit 1500 --starts 1`
    (("q_acc", 118.99014011679357), ("q_travel", 1.000002051390938e-4), ("q_tire", 3.3754510230192016)),
])
def test_lqr_band_figures_lie_above_the_preview_floor(gains):
    """LQR designs feed back absolute positions: on the white road their travel RMS is infinite,
    so only the band comparison applies, against the floor no controller can pass (1e-9 margin)."""
    from dobtune.analysis.causal import preview_band_limit

    ev = judge("lqr", FamilyGains("lqr", gains) if gains else None)
    band = stationary_metrics(ev, ROAD)
    assert math.isinf(lyapunov_rms(LinearModel.of(ev.loop, ev.gains), ROAD)["susp_travel_rms"])
    floor = preview_band_limit(h2_plant(CAR, ROAD, "acc_wk_rms"), ROAD,
                               CausalLimits(band["susp_travel_rms"], band["tire_load_rms"]))
    assert band["acc_wk_rms"] >= floor["acc_wk_rms"] * (1 - 1e-9)
    with pytest.raises(CausalInfeasible, match="travel RMS limit 0.0001 m is below"):
        causal_limit(CAR, ROAD, CausalLimits(travel_rms=1e-4), "acc_rms")


STATIONARY_STUDY = """
name: causal_tiny
vehicle: %s
scenarios:
  - name: rough
    road: {type: iso8608, road_class: C, speed: 20.0}
    t_end: 1.0
    dt: 0.01
controllers:
  - {name: passive, type: passive}
  - {name: sky, type: skyhook, tune: {}}
  - {name: sg, type: skyhook-groundhook, tune: {}}
limits: {travel: 0.08, force: 2500, stationary: true, tire_load_rms: 1100}
"""


def test_a_study_stores_the_causal_limit_of_its_stationary_points(tmp_path):
    """`dobtune run` gives the stationary tuned points one causal unit per distinct limits (both
    tuned families share it; the untuned passive car has none), computed as the API computes it."""
    from dobtune.study import load_study
    from dobtune.study.bounds import compute_bound, study_bounds

    path = tmp_path / "s.yaml"
    path.write_text(STATIONARY_STUDY % PAPER_YAML)
    study = load_study(str(path))
    units = study_bounds(study)
    assert len(units) == 1
    (cfg, points), = units.values()
    assert cfg["kind"] == "causal" and cfg["objective"] == "acc_rms" and len(points) == 2
    doc = compute_bound(cfg, study.source)
    assert doc["status"] == "optimal"
    direct = causal_limit(CAR, ROAD, CausalLimits(tire_load_rms=1100.0), "acc_rms").as_dict()
    assert doc["result"]["acc_rms"] == pytest.approx(direct["acc_rms"], rel=1e-9)
    assert doc["result"]["preview_band"]["acc_rms"] == pytest.approx(direct["preview_band"]["acc_rms"], rel=1e-9)


@pytest.mark.slow
def test_the_stationary_table_reads_the_stored_causal_limit(tmp_path):
    """After `dobtune run` of a stationary study, the report's stationary table shows each tuned
    point's stored causal limit and full-preview floor (read, not computed: they equal the stored
    document), none for the untuned passive car; the tuned design's band figure lies above the
    floor (about 20 s: a short tuning)."""
    from dobtune.analysis.causal import preview_band_limit
    from dobtune.report.benchmark import stationary_rows
    from dobtune.report.results import load_results
    from dobtune.study import load_study
    from dobtune.study.bounds import read_bound
    from dobtune.study.runner import run_study

    path = tmp_path / "s.yaml"
    path.write_text(STATIONARY_STUDY % PAPER_YAML
                    + "solver: {starts: 0, max_iter: 5}\n")
    manifest = run_study(load_study(str(path)), str(tmp_path / "results"), progress=False)
    (entry,) = manifest["bounds"]
    stored = read_bound(manifest["dir"], entry["hash"])["result"]
    rows = {r["controller"]: r for r in stationary_rows(load_results(manifest["dir"]))}
    assert rows["passive"].get("causal_limit") is None
    for name in ("sky", "sg"):
        assert rows[name]["causal_limit"] == stored["acc_rms"]
        assert rows[name]["preview_floor"] == stored["preview_band"]["acc_rms"]
        # the design's band figures against the floor at its own band travel and tire load
        own = preview_band_limit(h2_plant(CAR, ROAD, "acc_rms"), ROAD,
                                 CausalLimits(rows[name]["susp_travel_rms"], rows[name]["tire_load_rms"]))
        assert rows[name]["acc_rms"] >= own["acc_rms"] * (1 - 1e-9)
