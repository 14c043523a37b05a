"""The proposed law tracking a reference car (``dobc-reference``, docs/design.md section 8).

References:
* the closed-loop spectrum: in (z1, z2, M, P, e, x_R) coordinates the loop is block
  triangular (z and the law states are driven by e, not by each other), so its poles are
  eig(A_z)*omega U {-lambda1, -lambda2} U eig(A_R), A_R the reference car's matrix
  typed here from its equations of motion; checked on the loop hand-assembled with numpy from the
  design's feedback row K (only K comes from the code);
* the auxiliary gains by hand: y1_R' holds no d_hat, so c_hat(z2) = 1/(4*eps1) (scaled,
  k1(z2) = 1) as plain dobc's; y1_R'' = -Kt*(xw_R - d_hat1) (one actuator: internal forces cancel)
  holds Kt*d_hat1, which cancels the plant's in M, so k1(M) = (c1 + c2)/omega + c_hat(z2)
  (plain dobc: the same plus lambda1/omega) and c_hat(M) = k1(M)^2/(4*eps1) (M holds no y4);
* statics: on a raised level road with every state at rest on it the law needs no force;
* levelling in the same machinery: the law states of levelling give the levelled law.
"""
from __future__ import annotations

import numpy as np
import pytest

from references import plant_matrices, reference_car_matrix
from dobtune.errors import InputError
from dobtune.model.design import CONTROLLERS, Design, FamilyGains, Gains

INF = float("inf")
NAMES = CONTROLLERS["dobc-reference"].names
REF = {"k_ref": 8000.0, "c_ref": 600.0, "c_sky_ref": 2500.0, "c_gnd_ref": 300.0}
CASES = [((10.0,) * 4, (200.0, 200.0), (10.0, 10.0), REF),
         ((2.0, 3.0, 5.0, 8.0), (300.0, 500.0), (1.0, 2.0), dict(REF, c_gnd_ref=5.0)),
         ((10.0,) * 4, (200.0, 300.0), (INF, INF), dict(REF, k_ref=20000.0, c_sky_ref=50.0))]


def _gains(c, lam, eps, ref):
    values = dict(zip(NAMES, list(c) + list(lam) + list(eps)))
    values.update(ref)
    return FamilyGains("dobc-reference", tuple(values.items()))


def _hand_loop(car, K, lam, ref):
    """x = [y; p; x_R] with the nominal observer, x_R' = A_R x_R + [0, 0, 0, Kt/Mus] d_hat1 and
    u = K @ [y; d_hat; x_R]: the closed-loop matrix (no road)."""
    Ap, Bp, Ep = plant_matrices(car)
    K = np.asarray(K, dtype=float).ravel()
    gr = np.array([Ep[1, 0], Ep[3, 1]])
    ell = np.asarray(lam, dtype=float) / gr
    n = 10
    D = np.zeros((2, n))                       # d_hat = D @ x
    D[0, 1], D[1, 3] = ell
    D[0, 4], D[1, 5] = 1.0, 1.0
    U = K[:4] @ np.eye(4, n) + K[4:6] @ D
    U[6:] += K[6:]                             # u = U @ x
    A = np.zeros((n, n))
    A[:4, :4] = Ap
    A[:4] += np.outer(Bp, U)
    for j, row in enumerate((1, 3)):
        known = np.zeros(n)
        known[:4] = Ap[row]
        known += Bp[row] * U + gr[j] * D[j]
        A[4 + j] = -ell[j] * known
    A[6:, 6:] = reference_car_matrix(car, ref["k_ref"], ref["c_ref"], ref["c_sky_ref"], ref["c_gnd_ref"])
    A[9] += car.Kt / car.Mus * D[0]
    return A


def _assert_spectrum(ref, got, rtol=1e-7):
    from scipy.optimize import linear_sum_assignment
    ref, got = np.asarray(ref, complex), np.asarray(got, complex)
    i, j = linear_sum_assignment(np.abs(ref[:, None] - got[None, :]))
    a, b = ref[i], got[j]
    bad = np.abs(a - b) > rtol * np.abs(a) + 1e-11 * np.abs(a).max()
    assert not bad.any(), f"eigenvalues differ: ref {a[bad]}, got {b[bad]}"


@pytest.mark.parametrize("case", CASES, ids=range(len(CASES)))
def test_reference_law_poles_closed_form(paper_car, az_matrix, case):
    c, lam, eps, ref = case
    d = Design(paper_car, "dobc-reference", "scaled")
    g = _gains(*case)
    w = d.coordinates.omega
    ch = np.array(d.aux(d.vector(g))).ravel()
    A_R = reference_car_matrix(paper_car, ref["k_ref"], ref["c_ref"], ref["c_sky_ref"], ref["c_gnd_ref"])
    expect = np.concatenate([np.linalg.eigvals(az_matrix(c, ch, w)) * w, -np.array(lam), np.linalg.eigvals(A_R)])
    A_hand = _hand_loop(paper_car, d.gain_matrix(g), lam, ref)
    _assert_spectrum(expect, np.linalg.eigvals(A_hand))
    from dobtune.sim.simulate import ClosedLoop
    A_code = ClosedLoop(d).closed_loop_matrix(g)
    assert np.allclose(A_code, A_hand, rtol=1e-9, atol=1e-9 * np.abs(A_hand).max())


@pytest.mark.parametrize("case", CASES[:2], ids=range(2))
def test_aux_gains_closed_form(paper_car, case):
    """c_hat(z2) = 1/(4 eps1) and c_hat(M) = ((c1 + c2)/omega + c_hat(z2))^2/(4 eps1): without
    plain dobc's lambda1/omega in k1(M)."""
    c, lam, eps, ref = case
    d = Design(paper_car, "dobc-reference", "scaled")
    w = d.coordinates.omega
    got = np.array(d.aux(d.vector(_gains(*case)))).ravel()
    ch2 = 1 / (4 * eps[0])
    assert got[0] == pytest.approx(ch2, rel=1e-12)
    assert got[1] == pytest.approx(((c[0] + c[1]) / w + ch2) ** 2 / (4 * eps[0]), rel=1e-12)
    plain = np.array(Design(paper_car, "dobc", "scaled").aux(Gains(c, lam, eps).vector())).ravel()
    assert plain[1] == pytest.approx(((c[0] + c[1] + lam[0]) / w + ch2) ** 2 / (4 * eps[0]), rel=1e-12)


def test_young_counts_and_theorem(paper_car):
    d = Design(paper_car, "dobc-reference", "scaled")
    assert d.young_counts == (3, 1)
    w = d.coordinates.omega
    assert d.theorem_conditions(_gains((10.0,) * 4, (200.0, 200.0), (200 / w / 3 * 0.99, 1.0), REF)) is True
    assert d.theorem_conditions(_gains((10.0,) * 4, (200.0, 200.0), (200 / w / 3 * 1.01, 1.0), REF)) is False


def test_no_force_at_rest_on_a_raised_road(paper_car):
    """Plant, observer and reference car all at rest on r: y1 = (Mb+Mus)*r, d_hat = r,
    xs_R = xw_R = r (the reference car's static state on r), so u = 0."""
    v, r = paper_car, 0.04
    x = np.array([(v.Mb + v.Mus) * r, 0, 0, 0, r, r, r, 0, r, 0])
    d = Design(v, "dobc-reference", "scaled")
    K = d.gain_matrix(_gains(*CASES[0])).ravel()
    assert abs(K @ x) <= 1e-12 * np.abs(K).max() * r * 10


def test_levelling_is_the_first_order_law_state(paper_car):
    """Levelling's law state in the same augmentation: r_lp' = (d_hat1 - r_lp)/tau, y1_ref =
    (Mb+Mus)*r_lp, held exactly over a sample: a = exp(-T/tau)."""
    from dobtune.model.reference import levelling_states
    ls = levelling_states(paper_car, 0.5)
    a, b = ls.exact_hold(1e-3)
    assert a == pytest.approx(np.exp(-1e-3 / 0.5), rel=1e-14) and a + b == pytest.approx(1.0, rel=1e-14)
    d = Design(paper_car, "dobc", "scaled", levelling=0.5)
    assert d.nc == 1 and d.law_states.names == ("r_lp",)


def test_reference_law_refuses_levelling(paper_car):
    with pytest.raises(InputError, match="levelling"):
        Design(paper_car, "dobc-reference", "scaled", levelling=0.5)


def _hand_stationary(car, d, g, lam, ref, road):
    """acc and tire-load RMS of the hand-assembled loop on the road's PSD: H(f) = C (j w I - A)^-1 B
    with the road entering y2' (Kt) and y4' (g4r), summed over the tool's quadrature nodes."""
    from dobtune.analysis.frequency import quadrature
    K = d.gain_matrix(g).ravel()
    A = _hand_loop(car, K, lam, ref)
    Ap, Bp, Ep = plant_matrices(car)
    B = np.zeros(10)
    B[:4] = Ep.sum(axis=1)
    # u = U @ x, the same row _hand_loop closes: recover it from A's plant rows
    U = (A[3, :] - np.r_[Ap[3], np.zeros(6)]) / Bp[3]
    m = car.Mb + car.Mus
    acc = (np.r_[0, 0, -car.Ka, -car.Ca, np.zeros(6)] + U) / car.Mb
    tire_x, tire_r = car.Kt * np.r_[1 / m, 0, -car.Mb / m, 0, np.zeros(6)], -car.Kt
    f, w = quadrature(road)
    out = []
    for C, Dr in ((acc, 0.0), (tire_x, tire_r)):
        H = [C @ np.linalg.solve(2j * np.pi * fi * np.eye(10) - A, B) + Dr for fi in f]
        out.append(float(np.sqrt(np.abs(np.array(H)) ** 2 @ w)))
    return out


def test_cli_stationary_and_design_file(paper_car, tmp_path, capsys):
    """`simulate --stationary --json` of dobc-reference (gains by --gain, and again from a design
    file written by the tool) against the hand-assembled loop on the ISO C PSD."""
    import json
    from dobtune.cli import main
    from dobtune.cli.options import road_from_spec
    from dobtune.model.designfile import DesignFile
    from dobtune.study.designs import save_design_file
    c, lam, eps, ref = CASES[1]
    g = _gains(*CASES[1])
    road = "iso8608,road_class=C,speed=20"
    argv = ["simulate", "--controller", "dobc-reference", "--road", road, "--stationary", "--json"]
    gains = [a for n, val in g.values for a in ("--gain", f"{n}={val}")]
    assert main(argv + gains) == 0
    got = json.loads(capsys.readouterr().out)[0]
    d = Design(paper_car, "dobc-reference", "scaled")
    acc, tire = _hand_stationary(paper_car, d, g, lam, ref, road_from_spec(road))
    # the tool's and the hand loop's H agree to rounding; the same quadrature: 1e-8
    assert got["metrics"]["acc_rms"] == pytest.approx(acc, rel=1e-8)
    assert got["metrics"]["tire_load_rms"] == pytest.approx(tire, rel=1e-8)
    assert got["coordinates"] == "scaled" and got["young_counts"] == [3, 1]
    path = tmp_path / "ref.yaml"
    save_design_file(path, DesignFile.from_design(d, g))
    assert main(["simulate", "--design", str(path), "--road", road, "--stationary", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)[0]
    assert again["metrics"]["acc_rms"] == pytest.approx(acc, rel=1e-8)


def test_sampled_law_states_are_the_bilinear_transform(paper_car):
    """The sampled controller's reference-car update is Tustin's, as scipy's bilinear transform
    of the reference car (typed here) on the input d_hat1 gives it: to rounding."""
    import casadi as ca
    from scipy.signal import cont2discrete
    d = Design(paper_car, "dobc-reference", "scaled")
    th = d.vector(_gains(*CASES[0]))
    T = 1e-3
    xc, dh = ca.SX.sym("x", 4), ca.SX.sym("d", 2)
    nxt = ca.Function("n", [xc, dh], [d.law_states_next(dh, xc, ca.DM(th), T)])
    Ad_code = np.array(ca.Function("J", [xc, dh], [ca.jacobian(nxt(xc, dh), xc)])(0, 0))
    Bd_code = np.array(ca.Function("J", [xc, dh], [ca.jacobian(nxt(xc, dh), dh)])(0, 0))
    A = reference_car_matrix(paper_car, REF["k_ref"], REF["c_ref"], REF["c_sky_ref"], REF["c_gnd_ref"])
    B = np.array([[0.0], [0.0], [0.0], [paper_car.Kt / paper_car.Mus]])
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(4), np.zeros((4, 1))), T, method="bilinear")
    assert np.allclose(Ad_code, Ad, rtol=1e-12, atol=1e-12)
    assert np.allclose(Bd_code[:, 0], Bd[:, 0], rtol=1e-12, atol=1e-15)
    assert np.abs(Bd_code[:, 1]).max() <= 1e-15 * np.abs(Bd_code).max()  # d_hat2 drives nothing


def test_tune_reports_the_theorem_rows(paper_car, capsys):
    """`tune --json` of dobc-reference (two IPOPT iterations on a short coarse bump): the
    theorem's rows are lambda_j/omega against n_j*eps_j of the gains it reports."""
    import json
    from dobtune.cli import main
    from dobtune.cli.options import EXIT_UNCONVERGED
    assert main(["tune", "--controller", "dobc-reference", "--starts", "0", "--max-iter", "2",
                 "--t-end", "1", "--dt", "0.01", "--json"]) == EXIT_UNCONVERGED  # 2 iterations
    out = json.loads(capsys.readouterr().out)
    g, w = out["gains"], paper_car.omega
    assert out["constraints"]["theorem1"]["value"] == pytest.approx(g["lambda1"] / w, rel=1e-12)
    assert out["constraints"]["theorem1"]["limit"] == pytest.approx(3 * g["eps1"], rel=1e-12)
    assert out["constraints"]["theorem2"]["limit"] == pytest.approx(g["eps2"], rel=1e-12)
    assert out["theorem_conditions"] is (g["lambda1"] / w > 3 * g["eps1"] and g["lambda2"] / w > g["eps2"])
