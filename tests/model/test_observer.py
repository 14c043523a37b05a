"""Disturbance observers (observer.py): the error dynamics of docs/design.md 2.1, derived by hand.

Nominal observer: d_hat_j = p_j + l_j*y_(2j), p_j' = -l_j*(f + g*u + g_jr*d_hat_j), l_j = lambda_j/g_jr
  => d_hat_j' = l_j*(y_(2j)' - f - g*u - g_jr*d_hat_j) = l_j*g_jr*(d_j - d_hat_j) = lambda_j*(d_j - d_hat_j).
Printed observer (8): d_hat_j = lambda_j*(y_(2j) - p_j), p_j' = f + g*u + g_jr*d_hat_j
  => d_hat_j' = lambda_j*g_jr*(d_j - d_hat_j); g_2r = g4r = -Kt/Mus < 0, so d_hat_2 diverges.
"""
from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dobtune import cli
from dobtune.model.design import Gains
from dobtune.model.observer import Observer
from dobtune.sim.simulate import ClosedLoop


def _plant(v):
    """Hand-typed eq. (5) (docs/design.md section 1)."""
    g4 = 1 / v.Mb + 1 / v.Mus
    b1, b2 = -v.Kt / (v.Mb + v.Mus), v.Kt * v.Mb / (v.Mb + v.Mus)
    b3 = v.Kt / (v.Mus * (v.Mb + v.Mus))
    b4, b5 = -(v.Ka * g4 + b3 * v.Mb), -v.Ca * g4
    g4r = -v.Kt / v.Mus

    def f(y, u, d):
        return ca.vertcat(y[1], b1 * y[0] + b2 * y[2] + v.Kt * d[0], y[3],
                          b3 * y[0] + b4 * y[2] + b5 * y[3] + g4 * u + g4r * d[1])
    return f, g4r


def _dhat_rate(v, kind):
    """CasADi Function (y, p, u, d, lam) -> (d/dt d_hat along plant + observer, d_hat)."""
    obs = Observer(v, kind)
    f, _ = _plant(v)
    y, p, d, lam = ca.SX.sym("y", 4), ca.SX.sym("p", 2), ca.SX.sym("d", 2), ca.SX.sym("lam", 2)
    u = ca.SX.sym("u")
    dhat = obs.estimate(y, p, lam)
    rate = ca.mtimes(ca.jacobian(dhat, y), f(y, u, d)) + \
        ca.mtimes(ca.jacobian(dhat, p), obs.dynamics(y, p, u, lam))
    return ca.Function("rate", [y, p, u, d, lam], [rate, dhat])


def _random_points(n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        y = rng.standard_normal(4) * np.array([20.0, 200.0, 0.05, 1.0])
        p = rng.standard_normal(2) * np.array([0.05, 50.0])
        u = rng.standard_normal() * 2e3
        d = rng.standard_normal(2) * 0.05
        lam = rng.uniform(1.0, 1000.0, 2)
        yield y, p, u, d, lam


def test_nominal_observer_error_dynamics_chain_rule(paper_car):
    """d_hat' = lambda*(d - d_hat) for any y, p, u, d: relative 1e-10."""
    F = _dhat_rate(paper_car, "nominal")
    for y, p, u, d, lam in _random_points(50, 11):
        rate, dhat = (np.array(o, dtype=float).ravel() for o in F(y, p, u, d, lam))
        ref = lam * (d - dhat)
        np.testing.assert_allclose(rate, ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())


def test_printed_observer_error_dynamics_chain_rule(paper_car):
    """Printed (8): d_hat_j' = lambda_j*g_jr*(d_j - d_hat_j), g_1r = Kt, g_2r = g4r = -Kt/Mus."""
    F = _dhat_rate(paper_car, "printed")
    gr = np.array([paper_car.Kt, -paper_car.Kt / paper_car.Mus])
    for y, p, u, d, lam in _random_points(50, 12):
        rate, dhat = (np.array(o, dtype=float).ravel() for o in F(y, p, u, d, lam))
        ref = lam * gr * (d - dhat)
        np.testing.assert_allclose(rate, ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())
        # the second channel runs away from d2: its error grows
        if d[1] != dhat[1]:
            assert np.sign(rate[1]) == -np.sign(d[1] - dhat[1])


def test_nominal_observer_integrated_step(paper_car):
    """Plant + observer under a constant step d and an arbitrary u(t): d_hat(t) = d*(1 - exp(-lambda t))
    (y(0) = 0, p(0) = 0, so d_hat(0) = 0). DOP853 at rtol 1e-12; compared to 1e-6*|d|."""
    v = paper_car
    obs = Observer(v, "nominal")
    f, _ = _plant(v)
    lam = np.array([200.0, 350.0])
    dstep = np.array([0.02, -0.013])
    x, t = ca.SX.sym("x", 6), ca.SX.sym("t")
    u = 300.0 * ca.sin(40.0 * t) + 150.0 * ca.cos(7.0 * t)
    y, p = x[:4], x[4:]
    rhs = ca.Function("rhs", [t, x], [ca.vertcat(f(y, u, ca.DM(dstep)), obs.dynamics(y, p, u, ca.DM(lam)))])
    est = ca.Function("est", [x], [obs.estimate(y, p, ca.DM(lam))])
    ts = np.linspace(0.0, 0.05, 101)
    sol = solve_ivp(lambda tt, xx: np.array(rhs(tt, xx)).ravel(), (0.0, 0.05), np.zeros(6),
                    method="DOP853", t_eval=ts, rtol=1e-12, atol=1e-14)
    assert sol.success
    dhat = np.array(est.map(ts.size)(sol.y), dtype=float)
    ref = dstep[:, None] * (1.0 - np.exp(-lam[:, None] * ts[None, :]))
    for j in range(2):
        np.testing.assert_allclose(dhat[j], ref[j], rtol=0, atol=1e-6 * abs(dstep[j]))


def test_printed_observer_closed_loop_unstable(paper_car, designs):
    """Its closed loop has a pole at +lambda2*Kt/Mus (block-triangular d_hat dynamics)."""
    gains = Gains((40.0,) * 4, (200.0, 200.0), (1.0, 1.0))
    loop = ClosedLoop(designs[("dobc", "scaled")], observer="printed")
    ev = np.linalg.eigvals(loop.closed_loop_matrix(gains))
    worst = ev[np.argmax(ev.real)]
    assert worst.real == pytest.approx(200.0 * paper_car.Kt / paper_car.Mus, rel=1e-9)
    assert abs(worst.imag) <= 1e-9 * abs(worst.real)
    assert np.sum(ev.real > 0) == 1


def test_unknown_observer_rejected(paper_car):
    from dobtune.errors import InputError
    with pytest.raises(InputError):
        Observer(paper_car, "luenberger")


def test_cli_printed_observer_refused(capsys):
    code = cli.main(["simulate", "--controller", "dobc", "--coordinates", "scaled",
                     "--epsilon", "1,1", "--observer", "printed", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 3
    assert len(out) == 1
    res = out[0]
    assert res["observer"] == "printed"
    assert res["diagnostics"]["stable"] is False
    assert res["realizable"] is False
    assert res["metrics"] is None
    assert isinstance(res["reason"], str) and res["reason"]
    # the fastest pole is the printed observer's -lambda1*Kt (lambda1 = 200 by default)
    assert res["diagnostics"]["fastest_pole"] == pytest.approx(200.0 * 190000.0, rel=1e-9)
