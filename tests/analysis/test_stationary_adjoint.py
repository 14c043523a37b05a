"""The numpy evaluation of the stationary metrics with its exact adjoint
(analysis.implementation.stationary_adjoint), which a tuning through an implementation calls.

References: the CasADi expressions of analysis.implementation.stationary (another formulation:
real 2n LU per node, the Wk states' Sylvester equation and a fixed Lyapunov operator; checked
there against time-domain runs), scipy's Kronecker-form discrete Lyapunov solution, and central
differences.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla

from dobtune.analysis.implementation import PRESETS, ImplementedLoop
from dobtune.analysis.implementation.stationary import STATIONARY_SIGNALS, stationary_expressions
from dobtune.analysis.implementation.stationary_adjoint import StationaryKernel, dlyap, stationary_call
from dobtune.model.design import Design, Gains
from dobtune.model.road import ISO8608
from dobtune.model.vehicle import Vehicle
from dobtune.tune.sampled_loop import SampledSimulation

ROAD = ISO8608(road_class="C", speed=20.0)
#: a design that runs through `typical` (the default dobc tuning through it, rounded)
SOFT = Gains((0.5, 0.5, 34.09, 177.8), (13.66, 1.0), (1000.0, 16.12))
METRICS = tuple(STATIONARY_SIGNALS)


def _both(metrics=METRICS):
    """(loop, gains symbol, the CasADi expressions, the callback's, the design's loop vector)."""
    L = ImplementedLoop(Design(Vehicle(), "dobc", "scaled"), SOFT, PRESETS["typical"])
    sim = SampledSimulation(L)
    th = ca.MX.sym("th", L.design.n_gains)
    J, _, _, _, Gn = sim.matrices(th)
    keep = []
    ex = stationary_expressions(L, ROAD, metrics, J, Gn)
    cb = stationary_call(L, ROAD, metrics, J, Gn, keep)
    x0 = np.array(L.design.loop_vector(SOFT), dtype=float)
    return L, th, ex, cb, keep, x0


def test_dlyap_against_the_kronecker_form():
    """A random stable 24 x 24 loop (spectral radius 0.9995, as `typical`'s) with three right-hand
    sides: the Kronecker-form solution's residual is ~1e-15 here (well scaled), and the two
    agree to 1e-10 (the equation's condition number ~1/(1 - rho^2) = 1e3 times rounding)."""
    rng = np.random.default_rng(0)
    n = 24
    A = rng.standard_normal((n, n))
    A *= 0.9995 / np.max(np.abs(np.linalg.eigvals(A)))
    Qs = np.stack([q @ q.T for q in rng.standard_normal((3, n, n))])
    P = dlyap(A, Qs)
    for Q, X in zip(Qs, P):
        ref = sla.solve_discrete_lyapunov(A, Q, method="direct")
        assert np.abs(X - ref).max() <= 1e-10 * np.abs(ref).max()


def test_values_against_the_casadi_expressions():
    """Every stationary metric through `typical` (noise on, Wk states for acc_wk) equals the
    CasADi expressions' at a stable design. Measured 1e-12 to 1.4e-10 on the road variances, up
    to 4e-8 on the noise's mean squares (the Lyapunov systems' conditioning: spectral radius
    0.9995, states spanning 1e6 in their units), whose share of each RMS makes the RMS agree to
    within 2e-9: 1e-8 asserted."""
    _, th, ex, cb, _, x0 = _both()
    f_ex = ca.Function("e", [th], [ca.vertcat(*ex.values())])
    f_cb = ca.Function("c", [th], [ca.vertcat(*cb.values())])
    ref, got = np.array(f_ex(x0)).ravel(), np.array(f_cb(x0)).ravel()
    assert np.all(ref > 0)
    assert np.allclose(got, ref, rtol=1e-8, atol=0)


def test_jacobian_against_central_differences_and_the_expressions():
    """The callback's Jacobian (the kernel's adjoint, through CasADi's chain rule from the jump
    matrix to the gains) against the expressions' (1e-8 of the largest entry: both exact, the
    values agree to 1e-8) and against central differences of the callback's own values in each
    gain, h = 1e-4 relative: truncation ~h^2 = 1e-8, rounding (the values' noise, ~1e-14 of
    each after refinement) / 1e-4; measured at most 3.5e-9 of the largest entry of each row, 1e-6
    asserted."""
    metrics = ("acc_wk_rms", "tire_load_rms", "susp_travel_rms")
    _, th, ex, cb, _, x0 = _both(metrics)
    e_cb, e_ex = ca.vertcat(*cb.values()), ca.vertcat(*ex.values())
    f = ca.Function("f", [th], [e_cb])
    J_cb = np.array(ca.Function("j", [th], [ca.jacobian(e_cb, th)])(x0))
    J_ex = np.array(ca.Function("j", [th], [ca.jacobian(e_ex, th)])(x0))
    assert np.allclose(J_cb, J_ex, rtol=0, atol=1e-8 * np.abs(J_ex).max())
    scale = np.abs(J_cb).max(axis=1)
    for i in range(x0.size):
        h = 1e-4 * max(abs(x0[i]), 1.0)
        xp, xm = x0.copy(), x0.copy()
        xp[i] += h
        xm[i] -= h
        fd = (np.array(f(xp)) - np.array(f(xm))).ravel() / (2 * h)
        assert np.all(np.abs(J_cb[:, i] - fd) <= 1e-6 * scale), i


def test_kernel_gradient_in_the_matrices_against_central_differences():
    """The kernel's own adjoint w.r.t. the jump and noise-input entries (before CasADi's chain
    rule): the directional derivative along a random direction scaled entrywise by |J|, |Gn|
    against a central difference, t = 1e-7, for every signal. The loop is near its stability
    limit (spectral radius 0.9995), so truncation is large: measured 5e-7 of the value at
    t = 1e-6, hence ~5e-9 at 1e-7; rounding ~1e-14 / 1e-7. Measured at most 2.4e-8: 1e-6."""
    L = ImplementedLoop(Design(Vehicle(), "dobc", "scaled"), SOFT, PRESETS["typical"])
    signals = ["acc_wk", "acc", "tire_load", "force"]
    k = StationaryKernel(L, ROAD, signals)
    idx = L.loop_index
    Jl = L.J[np.ix_(idx, idx)]
    Gl = (L.Sm + np.outer(L.Su, L.Um))[idx]
    rng = np.random.default_rng(3)
    dJ, dG = rng.standard_normal(Jl.shape) * np.abs(Jl), rng.standard_normal(Gl.shape) * np.abs(Gl)
    ms, gJ, gG = k.evaluate(Jl, Gl, gradient=True)
    t = 1e-7
    fd = (k.evaluate(Jl + t * dJ, Gl + t * dG) - k.evaluate(Jl - t * dJ, Gl - t * dG)) / (2 * t)
    got = np.einsum("sij,ij->s", gJ, dJ) + np.einsum("sij,ij->s", gG, dG)
    assert np.allclose(got, fd, rtol=1e-6, atol=1e-9 * np.abs(ms).max())


def test_the_nlp_with_the_callback_equals_the_one_with_the_expressions(monkeypatch):
    """The stationary tuning's NLP (dobc through `typical`, acc_wk_rms and a tire-load RMS limit
    on ISO C, the design car) evaluates the callback; without it (as with an exact Hessian) the CasADi
    expressions. Same objective and rows at a stable design: 1e-8 (the values' agreement)."""
    from dobtune.tune import Limits, SolverSettings, TuningProblem
    from dobtune.tune.sampled import ImplementedTuning, SampledTranscription

    pb = TuningProblem(controller="dobc", road=ROAD, stationary=True, theorem=False,
                       weights=(("acc_wk_rms", 1.0),), limits=Limits(tire_load_rms=1500.0))
    spec = ImplementedTuning(PRESETS["typical"], mass_range=0.0)
    out = []
    for adjoint in (True, False):
        monkeypatch.setattr(SampledTranscription, "stationary_adjoint", adjoint)
        nlp = spec(spec.robust_problem(pb), SolverSettings(starts=0))
        assert bool(nlp.transcription.callbacks) == adjoint
        vec = np.array(nlp.design.loop_vector(SOFT), dtype=float)
        f, g = nlp.evaluate_fg(nlp.to_w(vec[nlp.index]))
        out.append(np.concatenate([np.array(f).ravel(), np.array(g).ravel()]))
    assert np.allclose(out[0], out[1], rtol=1e-8, atol=1e-12)


def test_rms_is_finite_with_a_finite_gradient_where_the_mean_square_is_not_positive():
    """rms(ms) is sqrt(ms) where ms > 0 (closed form, value and derivative 1/(2 sqrt(ms))) and,
    where ms <= 0 (an unstable trial point's periodic or Lyapunov solution), finite with a zero
    gradient: sqrt(fmax(ms, 0)) had the gradient inf * 0 = NaN there, which stopped IPOPT."""
    from dobtune.analysis.implementation.stationary import rms

    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [rms(x), ca.gradient(rms(x), x)])
    for ms in (4.0, 1e-6):
        v, g = (float(o) for o in f(ms))
        assert v == pytest.approx(ms ** 0.5, rel=1e-15) and g == pytest.approx(0.5 / ms ** 0.5, rel=1e-12)
    for ms in (0.0, -3.0):
        v, g = (float(o) for o in f(ms))
        assert np.isfinite(v) and v <= 1e-149 and g == 0.0
