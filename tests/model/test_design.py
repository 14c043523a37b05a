"""The synthesis recursion (design.py) against closed forms and spectral references.

References:
* the corrected closed form of the paper's eq. (33) (docs/design.md 2.5), typed below by hand;
* the first two auxiliary gains of the dobc recursion, derived by hand in physical coordinates;
* the closed-loop spectrum: for this recursion the poles are eig(A_z)*omega U {-lambda1, -lambda2}
  (nominal observer) or U {-lambda1*Kt, -lambda2*g4r} (printed observer), because the loop is
  block triangular in (z1, z2, M, P, d_hat) coordinates;
* the scaled design model from docs/design.md section 4.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from dobtune.model.design import Coordinates, Design, Gains
from dobtune.errors import InputError
from dobtune.sim.simulate import ClosedLoop

INF = float("inf")

# relative tolerance of the spectral comparisons: each matched pair must satisfy
# |a - b| <= EIG_RTOL*|a| + EIG_FLOOR*max|a| (observed errors: <4e-11 relative)
EIG_RTOL = 1e-8
EIG_FLOOR = 1e-13


def _paired(ref, got):
    """Pair eigenvalues by optimal assignment and return (ref_i, got_i) arrays."""
    from scipy.optimize import linear_sum_assignment
    ref, got = np.asarray(ref, complex), np.asarray(got, complex)
    assert ref.shape == got.shape
    cost = np.abs(ref[:, None] - got[None, :])
    i, j = linear_sum_assignment(cost)
    return ref[i], got[j]


def _assert_spectrum(ref, got):
    a, b = _paired(ref, got)
    tol = EIG_RTOL * np.abs(a) + EIG_FLOOR * np.abs(a).max()
    bad = np.abs(a - b) > tol
    assert not bad.any(), f"eigenvalues differ: ref {a[bad]}, got {b[bad]}"


def _closed_form_33(k, c, y):
    """The corrected eq. (33) (docs/design.md 2.5), physical coordinates, typed by hand."""
    c1, c2, c3, c4 = c
    y1, y2, y3, y4 = y
    g4, b1, b2, b3, b4, b5 = k["g4"], k["b1"], k["b2"], k["b3"], k["b4"], k["b5"]
    gamma1 = c1 * c2 + 1 + b1
    gamma2 = c1 + c2
    gamma3 = b2
    M = gamma1 * y1 + gamma2 * y2 + gamma3 * y3
    alpha1 = c1 + gamma2 * b1
    alpha2 = 1 + gamma1
    alpha3 = gamma2 * b2
    alpha4 = gamma3
    P = c3 * M + alpha1 * y1 + alpha2 * y2 + alpha3 * y3 + alpha4 * y4
    f2 = b1 * y1 + b2 * y3
    f4 = b3 * y1 + b4 * y3 + b5 * y4
    return -(c4 * P + M + c3 * (gamma1 * y2 + gamma2 * f2 + gamma3 * y4)
             + alpha1 * y2 + alpha2 * f2 + alpha3 * y4 + alpha4 * f4) / (alpha4 * g4)


# --------------------------------------------------------------------------------------------
# Backstepping-like law (33)
# --------------------------------------------------------------------------------------------

def test_backstepping_law_equals_corrected_eq33(paper_car, designs, coefficients):
    """AD-derived law == hand-typed corrected (33), relative 1e-9, random c in [1, 100]."""
    d = designs[("backstepping", "physical")]
    rng = np.random.default_rng(20240601)
    for _ in range(25):
        c = tuple(rng.uniform(1.0, 100.0, 4))
        gains = Gains(c, tuple(rng.uniform(1.0, 500.0, 2)), tuple(rng.uniform(0.1, 10.0, 2)))
        # states of road-scale size: y1 ~ 349 kg * 5 cm, y2 ~ its rate, y3 ~ 5 cm, y4 ~ its rate
        y = rng.standard_normal(4) * np.array([20.0, 200.0, 0.05, 1.0])
        ref = _closed_form_33(coefficients, c, y)
        got = float(d.law(y, np.zeros(2), gains.vector()))
        assert got == pytest.approx(ref, rel=1e-9, abs=0)


def test_backstepping_law_ignores_dhat(designs):
    d = designs[("backstepping", "physical")]
    rng = np.random.default_rng(7)
    gains = Gains((12.0, 34.0, 56.0, 78.0))
    for _ in range(10):
        y = rng.standard_normal(4)
        u0 = float(d.law(y, np.zeros(2), gains.vector()))
        for _ in range(3):
            dhat = rng.standard_normal(2) * 1e3
            assert float(d.law(y, dhat, gains.vector())) == u0
    K = d.gain_matrix(gains)
    assert np.all(K[0, 4:] == 0.0)


def test_backstepping_gain_matrix_is_law_jacobian(paper_car, designs, coefficients):
    """K of u = K @ [y; d_hat] reproduces the closed form at unit states (the law is linear)."""
    d = designs[("backstepping", "physical")]
    c = (11.0, 22.0, 33.0, 44.0)
    K = d.gain_matrix(Gains(c))
    for i in range(4):
        e = np.zeros(4)
        e[i] = 1.0
        assert K[0, i] == pytest.approx(_closed_form_33(coefficients, c, e), rel=1e-9)


# --------------------------------------------------------------------------------------------
# dobc recursion: auxiliary gains and Young counts
# --------------------------------------------------------------------------------------------

def test_dobc_first_two_aux_gains_physical(paper_car, designs):
    """c_hat(z2) = Kt^2/(4 eps1); c_hat(M) = (gamma2*Kt + Kt*lambda1)^2/(4 eps1),
    gamma2 = c1 + c2 + Kt^2/(4 eps1) (hand derivation: z2 = c1 y1 + y2, so dz2/dy2 = 1 and
    dz2/d(dhat1) = 0; M = z1 + (c2 + ch2) z2 + L(z2) with L(z2) = c1 y2 + b1 y1 + b2 y3 + Kt dhat1,
    so dM/dy2 = c1 + c2 + ch2, dM/d(dhat1) = Kt, and M does not depend on y4)."""
    d = designs[("dobc", "physical")]
    Kt = paper_car.Kt
    rng = np.random.default_rng(99)
    for _ in range(20):
        c = tuple(rng.uniform(1.0, 100.0, 4))
        lam = tuple(rng.uniform(1.0, 1000.0, 2))
        eps = tuple(rng.uniform(0.01, 10.0, 2))
        aux = np.array(d.aux(Gains(c, lam, eps).vector())).ravel()
        ch2 = Kt**2 / (4 * eps[0])
        gamma2 = c[0] + c[1] + ch2
        ch3 = (gamma2 * Kt + Kt * lam[0]) ** 2 / (4 * eps[0])
        assert aux[0] == pytest.approx(ch2, rel=1e-12)
        assert aux[1] == pytest.approx(ch3, rel=1e-12)


@pytest.mark.parametrize("coordinates", ["physical", "scaled"])
def test_young_counts(designs, coordinates):
    assert designs[("dobc", coordinates)].young_counts == (3, 1)
    assert designs[("backstepping", coordinates)].young_counts is None
    assert designs[("passive", coordinates)].young_counts is None


# --------------------------------------------------------------------------------------------
# Scaled coordinates
# --------------------------------------------------------------------------------------------

def test_scaled_design_model(paper_car):
    v = paper_car
    omega = math.sqrt(v.Kt * v.Mb / (v.Mus * (v.Mb + v.Mus)))
    assert omega == pytest.approx(51.73, abs=5e-3)
    co = Coordinates(v, "scaled")
    assert co.omega == pytest.approx(omega, rel=1e-14)
    np.testing.assert_allclose(co.E[:, 0], [0, 1, 0, 0], atol=1e-14)
    np.testing.assert_allclose(co.E[:, 1], [0, 0, 0, -1], atol=1e-14)
    # docs/design.md 4: dY2/dtau = -(Mus/Mb)*Y1 + Y3 + d1 (= -0.203*Y1 + Y3 + d1 for the paper car)
    assert co.A[1, 0] == pytest.approx(-v.Mus / v.Mb, rel=1e-13)
    assert co.A[1, 0] == pytest.approx(-0.203, abs=5e-4)
    np.testing.assert_allclose(co.A[1], [-v.Mus / v.Mb, 0, 1, 0], rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(co.A[0], [0, 1, 0, 0], atol=1e-14)
    np.testing.assert_allclose(co.A[2], [0, 0, 0, 1], atol=1e-14)
    # every coefficient but the force's is of order one
    nz = np.abs(co.A[co.A != 0])
    assert nz.min() > 0.1 and nz.max() < 10


def _hand_scaling(v, omega):
    b2 = v.Kt * v.Mb / (v.Mb + v.Mus)
    return np.diag([omega**2 / v.Kt, omega / v.Kt, b2 / v.Kt, b2 / (v.Kt * omega)])


@pytest.mark.parametrize("omega", [None, 30.0, 120.0])
def test_scaled_model_matches_plant(paper_car, omega):
    v = paper_car
    co = Coordinates(v, "scaled", omega)
    w = math.sqrt(v.Kt * v.Mb / (v.Mus * (v.Mb + v.Mus))) if omega is None else omega
    assert co.omega == w
    S = _hand_scaling(v, w)
    g4 = 1 / v.Mb + 1 / v.Mus
    b1, b2 = -v.Kt / (v.Mb + v.Mus), v.Kt * v.Mb / (v.Mb + v.Mus)
    b3 = v.Kt / (v.Mus * (v.Mb + v.Mus))
    b4, b5 = -(v.Ka * g4 + b3 * v.Mb), -v.Ca * g4
    rng = np.random.default_rng(3)
    for _ in range(5):
        y = rng.standard_normal(4)
        u, d1, d2 = rng.standard_normal(3) * np.array([1e3, 0.01, 0.01])
        ydot = np.array([y[1], b1 * y[0] + b2 * y[2] + v.Kt * d1, y[3],
                         b3 * y[0] + b4 * y[2] + b5 * y[3] + g4 * u - v.Kt / v.Mus * d2])
        lhs = S @ ydot / w
        rhs = co.A @ (S @ y) + co.B[:, 0] * u + co.E @ np.array([d1, d2])
        np.testing.assert_allclose(rhs, lhs, rtol=1e-12, atol=1e-12 * np.abs(lhs).max())


def test_omega_override_and_physical_rejects_omega(paper_car):
    d = Design(paper_car, "dobc", "scaled", omega=30.0)
    assert d.coordinates.omega == 30.0
    with pytest.raises(InputError):
        Coordinates(paper_car, "physical", 30.0)
    for bad in (0.0, -5.0, float("nan"), INF):
        with pytest.raises(InputError):
            Coordinates(paper_car, "scaled", bad)


# --------------------------------------------------------------------------------------------
# Independent spectral reference
# --------------------------------------------------------------------------------------------

SCALED_DOBC = [
    Gains((40.0,) * 4, (200.0, 200.0), (1.0, 1.0)),
    Gains((40.0,) * 4, (200.0, 200.0), (10.0, 10.0)),
    Gains((40.0,) * 4, (200.0, 200.0), (INF, INF)),
    Gains((40.0,) * 4, (200.0, 300.0), (0.5, 2.0)),
    Gains((25.0, 35.0, 45.0, 55.0), (150.0, 400.0), (3.0, 0.7)),
]


@pytest.mark.parametrize("gains", SCALED_DOBC, ids=lambda g: f"eps={g.eps},lam={g.lam}")
def test_dobc_scaled_closed_loop_poles(designs, az_matrix, gains):
    d = designs[("dobc", "scaled")]
    w = d.coordinates.omega
    ch = np.array(d.aux(gains.vector())).ravel()
    ref = np.concatenate([np.linalg.eigvals(az_matrix(gains.c, ch, w)) * w, -np.array(gains.lam)])
    got = np.linalg.eigvals(ClosedLoop(d).closed_loop_matrix(gains))
    _assert_spectrum(ref, got)


def test_dobc_scaled_poles_with_omega_override(paper_car, az_matrix):
    d = Design(paper_car, "dobc", "scaled", omega=30.0)
    gains = Gains((40.0,) * 4, (200.0, 250.0), (5.0, 5.0))
    ch = np.array(d.aux(gains.vector())).ravel()
    ref = np.concatenate([np.linalg.eigvals(az_matrix(gains.c, ch, 30.0)) * 30.0,
                          -np.array(gains.lam)])
    _assert_spectrum(ref, np.linalg.eigvals(ClosedLoop(d).closed_loop_matrix(gains)))


def test_dobc_physical_eps_inf_poles(designs, az_matrix):
    """eps = inf in physical coordinates: c_hat = 0, a computable cascade design."""
    d = designs[("dobc", "physical")]
    gains = Gains((40.0,) * 4, (200.0, 300.0), (INF, INF))
    ch = np.array(d.aux(gains.vector())).ravel()
    assert np.all(ch == 0)
    ref = np.concatenate([np.linalg.eigvals(az_matrix(gains.c, ch, 1.0)), -np.array(gains.lam)])
    _assert_spectrum(ref, np.linalg.eigvals(ClosedLoop(d).closed_loop_matrix(gains)))


@pytest.mark.parametrize("coordinates", ["scaled", "physical"])
@pytest.mark.parametrize("c", [(40.0,) * 4, (10.0, 20.0, 30.0, 60.0)])
def test_backstepping_closed_loop_poles(designs, az_matrix, coordinates, c):
    d = designs[("backstepping", coordinates)]
    w = d.coordinates.omega
    gains = Gains(c)
    ref = np.linalg.eigvals(az_matrix(c, [0.0, 0.0, 0.0], w)) * w
    A = ClosedLoop(d).closed_loop_matrix(gains)
    assert A.shape == (4, 4)
    _assert_spectrum(ref, np.linalg.eigvals(A))


def test_printed_observer_poles(paper_car, designs, az_matrix):
    """Printed observer (8): the d_hat block has poles -lambda1*Kt and -lambda2*g4r > 0."""
    d = designs[("dobc", "scaled")]
    gains = Gains((40.0,) * 4, (200.0, 300.0), (1.0, 1.0))
    w = d.coordinates.omega
    ch = np.array(d.aux(gains.vector())).ravel()
    g4r = -paper_car.Kt / paper_car.Mus
    ref = np.concatenate([np.linalg.eigvals(az_matrix(gains.c, ch, w)) * w,
                          [-gains.lam[0] * paper_car.Kt, -gains.lam[1] * g4r]])
    got = np.linalg.eigvals(ClosedLoop(d, observer="printed").closed_loop_matrix(gains))
    _assert_spectrum(ref, got)
    worst = got[np.argmax(got.real)]
    assert worst.real == pytest.approx(gains.lam[1] * paper_car.Kt / paper_car.Mus, rel=1e-9)


# --------------------------------------------------------------------------------------------
# Theorem conditions
# --------------------------------------------------------------------------------------------

def test_theorem_conditions_scaled_boundaries(designs):
    d = designs[("dobc", "scaled")]
    w = d.coordinates.omega
    lam1, lam2 = 200.0, 300.0
    e1 = lam1 / w / 3.0  # lambda1/omega > 3*eps1
    e2 = lam2 / w  # lambda2/omega > eps2
    below, above = 1 - 1e-9, 1 + 1e-9
    c = (40.0,) * 4
    assert d.theorem_conditions(Gains(c, (lam1, lam2), (e1 * below, e2 * below))) is True
    assert d.theorem_conditions(Gains(c, (lam1, lam2), (e1 * above, e2 * below))) is False
    assert d.theorem_conditions(Gains(c, (lam1, lam2), (e1 * below, e2 * above))) is False
    # the physical threshold does not apply in scaled coordinates
    assert d.theorem_conditions(Gains(c, (lam1, lam2), (lam1 / 3 * 0.5, lam2 * 0.5))) is False


def test_theorem_conditions_physical_boundaries(designs):
    d = designs[("dobc", "physical")]
    lam1, lam2 = 300.0, 200.0
    below, above = 1 - 1e-9, 1 + 1e-9
    c = (40.0,) * 4
    assert d.theorem_conditions(Gains(c, (lam1, lam2), (100.0 * below, 200.0 * below))) is True
    assert d.theorem_conditions(Gains(c, (lam1, lam2), (100.0 * above, 200.0 * below))) is False
    assert d.theorem_conditions(Gains(c, (lam1, lam2), (100.0 * below, 200.0 * above))) is False
    # the paper's values satisfy them (200 > 3*0.001, 200 > 0.001)
    assert d.theorem_conditions(Gains()) is True


@pytest.mark.parametrize("coordinates", ["physical", "scaled"])
def test_theorem_conditions_inf_and_non_observer(designs, coordinates):
    g_inf = Gains((40.0,) * 4, (200.0, 200.0), (INF, INF))
    g_half = Gains((40.0,) * 4, (200.0, 200.0), (INF, 1e-6))
    assert designs[("dobc", coordinates)].theorem_conditions(g_inf) is False
    assert designs[("dobc", coordinates)].theorem_conditions(g_half) is False
    for ctrl in ("passive", "backstepping"):
        assert designs[(ctrl, coordinates)].theorem_conditions(Gains()) is None


# --------------------------------------------------------------------------------------------
# Gains validation
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs", [
    {"lam": (-1.0, 200.0)},
    {"lam": (0.0, 200.0)},
    {"lam": (200.0,)},
    {"lam": (200.0, 200.0, 200.0)},
    {"lam": (float("nan"), 200.0)},
    {"lam": (INF, 200.0)},
    {"c": (1.0, 2.0, 3.0)},
    {"c": (1.0, 2.0, 3.0, 4.0, 5.0)},
    {"c": (1.0, float("nan"), 3.0, 4.0)},
    {"c": (1.0, -2.0, 3.0, 4.0)},
    {"c": (1.0, 0.0, 3.0, 4.0)},
    {"c": (1.0, INF, 3.0, 4.0)},
    {"eps": (float("nan"), 1.0)},
    {"eps": (0.0, 1.0)},
    {"eps": (-1.0, 1.0)},
    {"eps": (1.0,)},
], ids=lambda k: repr(k))
def test_gains_validation(kwargs):
    with pytest.raises(InputError) as info:
        Gains(**kwargs)
    assert isinstance(info.value, ValueError)


def test_gains_accept_inf_eps():
    g = Gains(eps=(INF, INF))
    assert g.eps == (INF, INF)
    np.testing.assert_array_equal(g.vector(), [40, 40, 40, 40, 200, 200, INF, INF])
