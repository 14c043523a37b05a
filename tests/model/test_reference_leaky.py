"""``dobc-reference-leaky``: dobc-reference whose reference's y1 goes through the practical
sensors' leaky double integration (docs/design.md section 8, "The leaky reference").

References:
* the closed-loop spectrum: the law states are the reference car and the filter
  q2' = y1_R'' - w*q2, q1' = q2 - w*q1, all driven by d_hat (no row in E), so the loop is block
  triangular as dobc-reference's: eig(A_z)*omega U {-lambda1, -lambda2} U eig(A_R) U {-w, -w};
* the filter's transfer from the reference car's y1_R to the tracked q1 is s^2/(s + w)^2, the
  practical estimator's y1h/y1 (docs: the implementation's y2h' = y1'' - w*y2h,
  y1h' = y2h - w*y1h), computed here from the law states' matrices against the closed form;
* the auxiliary gains: the filter's states enter z only through q1 and its derivatives, whose
  d_hat1 terms are y1_R'''s, so c_hat(z2) and c_hat(M) are dobc-reference's closed forms;
* the sampled update of the six law states is Tustin's (scipy's bilinear transform).
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from references import reference_car_matrix
from dobtune.model.design import CONTROLLERS, Design, FamilyGains

INF = float("inf")
NAME = "dobc-reference-leaky"
NAMES = CONTROLLERS[NAME].names
REF = {"k_ref": 8000.0, "c_ref": 600.0, "c_sky_ref": 2500.0, "c_gnd_ref": 300.0}
CASES = [((10.0,) * 4, (200.0, 200.0), (10.0, 10.0), dict(REF, leak_ref=1.0)),
         ((2.0, 3.0, 5.0, 8.0), (300.0, 500.0), (1.0, 2.0), dict(REF, c_gnd_ref=5.0, leak_ref=0.3)),
         ((0.5, 0.5, 18.0, 1.0), (130.0, 130.0), (INF, INF), dict(REF, leak_ref=4.0))]


def _gains(c, lam, eps, ref):
    values = dict(zip(NAMES, list(c) + list(lam) + list(eps)))
    values.update(ref)
    return FamilyGains(NAME, tuple(values.items()))


def _law_state_matrices(d, th):
    """(A, B) of the law states xc' = A xc + B d_hat, from the design's own dynamics."""
    xc, dh = ca.SX.sym("x", d.nc), ca.SX.sym("d", 2)
    f = d.controller_dynamics(dh, xc, ca.DM(th))
    return (np.array(ca.evalf(ca.substitute(ca.jacobian(f, v), ca.vertcat(xc, dh), ca.DM.zeros(d.nc + 2))))
            for v in (xc, dh))


def _spectrum_equal(ref, got, double, rtol=1e-7):
    """Matched eigenvalues equal to rtol, but the double root ``double``: rounding splits it by
    about sqrt(rounding*|A|) (1e-6 relative here), so its two are held to 1e-4 and their mean,
    which the split leaves alone, to rtol."""
    from scipy.optimize import linear_sum_assignment
    ref, got = np.asarray(ref, complex), np.asarray(got, complex)
    i, j = linear_sum_assignment(np.abs(ref[:, None] - got[None, :]))
    ref, got = ref[i], got[j]
    pair = np.isclose(ref, double, rtol=1e-12, atol=0)
    tol = np.where(pair, 1e-4, rtol) * np.abs(ref) + 1e-11 * np.abs(ref).max()
    bad = np.abs(ref - got) > tol
    assert not bad.any(), f"eigenvalues differ: ref {ref[bad]}, got {got[bad]}"
    assert pair.sum() == 2 and got[pair].mean() == pytest.approx(double, rel=rtol)


@pytest.mark.parametrize("case", CASES, ids=range(len(CASES)))
def test_leaky_law_poles_closed_form(paper_car, az_matrix, case):
    from dobtune.sim.simulate import ClosedLoop
    c, lam, eps, ref = case
    d = Design(paper_car, NAME, "scaled")
    g = _gains(*case)
    w = d.coordinates.omega
    ch = np.array(d.aux(d.vector(g))).ravel()
    A_R = reference_car_matrix(paper_car, ref["k_ref"], ref["c_ref"], ref["c_sky_ref"], ref["c_gnd_ref"])
    leak = ref["leak_ref"]
    expect = np.concatenate([np.linalg.eigvals(az_matrix(c, ch, w)) * w, -np.array(lam), np.linalg.eigvals(A_R),
                             [-leak, -leak]])
    got = np.linalg.eigvals(ClosedLoop(d).closed_loop_matrix(g))
    _spectrum_equal(expect, got, -leak)


@pytest.mark.parametrize("case", CASES, ids=range(len(CASES)))
def test_reference_filter_is_the_practical_reconstruction(paper_car, case):
    """q1/y1_R = s^2/(s + w)^2 from the law states' matrices, from 0.01 to 1000 rad/s (1e-7: at
    0.01 rad/s the ratio is of two responses 1e-3 of their parts, which rounding sets to 1e-9)."""
    d = Design(paper_car, NAME, "scaled")
    A, B = _law_state_matrices(d, d.vector(_gains(*case)))
    v, w = paper_car, case[3]["leak_ref"]
    y1_R = np.array([v.Mb, 0, v.Mus, 0, 0, 0])
    q1 = np.eye(6)[4]
    for s in 1j * np.logspace(-2, 3, 11):
        x = np.linalg.solve(s * np.eye(6) - A, B[:, 0])
        assert (q1 @ x) / (y1_R @ x) == pytest.approx(s ** 2 / (s + w) ** 2, rel=1e-7)
    assert np.abs(B[:, 1]).max() == 0.0                      # d_hat2 drives nothing


@pytest.mark.parametrize("case", CASES[:2], ids=range(2))
def test_aux_gains_are_dobc_reference_closed_forms(paper_car, case):
    c, lam, eps, ref = case
    d = Design(paper_car, NAME, "scaled")
    w = d.coordinates.omega
    got = np.array(d.aux(d.vector(_gains(*case)))).ravel()
    ch2 = 1 / (4 * eps[0])
    assert got[0] == pytest.approx(ch2, rel=1e-12)
    assert got[1] == pytest.approx(((c[0] + c[1]) / w + ch2) ** 2 / (4 * eps[0]), rel=1e-12)


def test_young_counts_and_theorem(paper_car):
    d = Design(paper_car, NAME, "scaled")
    assert d.young_counts == (3, 1)
    w = d.coordinates.omega
    ok = _gains((10.0,) * 4, (200.0, 200.0), (200 / w / 3 * 0.99, 1.0), dict(REF, leak_ref=1.0))
    bad = _gains((10.0,) * 4, (200.0, 200.0), (200 / w / 3 * 1.01, 1.0), dict(REF, leak_ref=1.0))
    assert d.theorem_conditions(ok) is True and d.theorem_conditions(bad) is False


def test_sampled_law_states_are_the_bilinear_transform(paper_car):
    """The six law states sampled as scipy's bilinear transform of the matrices typed here
    (the reference car and the filter on y1_R'' = -Kt*(xw_R - d_hat1)): to rounding."""
    from scipy.signal import cont2discrete
    d = Design(paper_car, NAME, "scaled")
    th = d.vector(_gains(*CASES[1]))
    v, w, T = paper_car, CASES[1][3]["leak_ref"], 1e-3
    A = np.zeros((6, 6))
    A[:4, :4] = reference_car_matrix(v, REF["k_ref"], REF["c_ref"], REF["c_sky_ref"], 5.0)
    A[4, 4], A[4, 5], A[5, 5], A[5, 2] = -w, 1.0, -w, -v.Kt
    B = np.zeros((6, 1))
    B[3, 0], B[5, 0] = v.Kt / v.Mus, v.Kt
    xc, dh = ca.SX.sym("x", 6), ca.SX.sym("d", 2)
    nxt = d.law_states_next(dh, xc, ca.DM(th), T)
    Ad_code = np.array(ca.evalf(ca.substitute(ca.jacobian(nxt, xc), ca.vertcat(xc, dh), ca.DM.zeros(8))))
    Bd_code = np.array(ca.evalf(ca.substitute(ca.jacobian(nxt, dh), ca.vertcat(xc, dh), ca.DM.zeros(8))))
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(6), np.zeros((6, 1))), T, method="bilinear")
    assert np.allclose(Ad_code, Ad, rtol=1e-12, atol=1e-12 * np.abs(Ad).max())
    assert np.allclose(Bd_code[:, 0], Bd[:, 0], rtol=1e-10, atol=1e-12 * np.abs(Bd).max())
