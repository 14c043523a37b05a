"""Tire contact on its physical side. The wheel's equation has +Kt*(r - xw), so the ground's
contact force is (Mb+Mus)*g + Kt*(r - xw) and the tire lifts off when Kt*(r - xw) falls below
-(Mb+Mus)*g. ``tire_load_min`` is the least of Kt*(r - xw) over the grid (not the compression
peak, the least of Kt*(xw - r)); each check here is against an exact linear simulation of the
passive car written below (matrix exponentials of the car with the bump's harmonic oscillator)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from dobtune.analysis.bound import BoundLimits, Discretisation, solve_bound
from dobtune.model.road import Bump
from dobtune.model.vehicle import Vehicle
from dobtune.sim.evaluation import evaluate
from dobtune.sim.simulate import SimOptions
from dobtune.tune import Limits, SolverSettings, TuningNLP, TuningProblem
from dobtune.tune.verify import design_requirements, design_values, honoured

CAR = Vehicle()
T_END = 3.0


def passive_contact_change(car, bump, t):
    """Kt*(r - xw) of the passive car (u = 0) on ``bump`` at the times ``t``, exact: the state
    [xs, xw, vs, vw, q, q', c] with the bump r = q + c on its span (q'' = -w^2 q, q(start) = -h/2,
    c = h/2), propagated piece by piece with matrix exponentials."""
    A = np.zeros((7, 7))
    A[0, 2] = A[1, 3] = 1.0
    A[2, :4] = [-car.Ka, car.Ka, -car.Ca, car.Ca]
    A[2] /= car.Mb
    A[3, :4] = [car.Ka, -car.Ka - car.Kt, car.Ca, -car.Ca]
    A[3] /= car.Mus
    w = 2 * math.pi / bump.duration
    on = A.copy()
    on[3, 4] = on[3, 6] = car.Kt / car.Mus                    # +Kt*r/Mus, r = q + c
    on[4, 5], on[5, 4] = 1.0, -w ** 2
    t0, t1 = bump.start, bump.start + bump.duration
    x1 = np.array([0, 0, 0, 0, -bump.height / 2, 0, bump.height / 2])    # at rest until the bump
    x2 = expm(on * (t1 - t0)) @ x1
    x2[4:] = 0.0                                               # r and r' are back at 0
    out = np.empty(len(t))
    for k, tk in enumerate(t):
        if tk <= t0:
            x, r = np.zeros(7), 0.0
        elif tk < t1:
            x = expm(on * (tk - t0)) @ x1
            r = x[4] + x[6]
        else:
            x, r = expm(A * (tk - t1)) @ x2, 0.0
        out[k] = car.Kt * (r - x[1])
    return out


def _judged(bump):
    """The passive car on ``bump`` under tire contact, judged as a tuning judges a fixed design."""
    pb = TuningProblem(controller="passive", road=bump, options=SimOptions(t_end=T_END),
                       limits=Limits(tire_contact=True))
    ev = evaluate("passive", road=bump, options=pb.options)
    tr = ev.assessment.trajectory
    return design_requirements(pb, ev, tr), design_values(pb, ev, pb.scenario_list()[0], tr), tr


def test_least_contact_change_of_the_passive_car_on_the_bump():
    """The paper's bump: tire_load_min equals the exact least Kt*(r - xw) on the tool's grid to
    1e-4 relative (CVODES at the default tolerances; the exponentials are exact to ~1e-12), about
    -1063 N, not the compression peak min Kt*(xw - r) (about -1768 N); contact_margin is
    (tire_load_min + static)/static; the preview bound's passive car (exact first-order hold on the
    1 ms knots) gives the same to 1e-3 (the road's linear interpolation between knots)."""
    bump = Bump()
    entries, values, tr = _judged(bump)
    ref = passive_contact_change(CAR, bump, tr.time)
    assert values["tire_load_min"] == pytest.approx(ref.min(), rel=1e-4)
    assert entries["tire_load_min"]["value"] == pytest.approx(ref.min(), rel=1e-4)
    assert ref.min() == pytest.approx(-1063.0, abs=1.0)
    compression = float(np.min(-ref))
    assert compression == pytest.approx(-1767.6, abs=1.0)
    assert abs(values["tire_load_min"] - compression) > 600.0
    static = CAR.static_load
    assert values["contact_margin"] == pytest.approx((ref.min() + static) / static, rel=1e-4)
    knots = np.linspace(0.0, T_END, 3001)
    r = np.asarray(bump(knots), dtype=float).ravel()
    passive, _ = Discretisation.build(CAR, 1e-3).evaluate(np.zeros_like(r), r)
    assert passive["tire_load_min"] == pytest.approx(passive_contact_change(CAR, bump, knots).min(), rel=1e-3)


@pytest.mark.parametrize("height, lifts_off", [(0.125, False), (-0.125, True)])
def test_lift_off_is_refused_and_strong_compression_accepted(height, lifts_off):
    """Bumps 2.5x the paper's: upwards the tire is compressed by about 4420 N (more than the static
    load 3423 N) and unloaded by about 2660 N: contact kept; a dip of the same size unloads it by
    about 4420 N: it lifts off. The judged requirement says so, against the exact reference."""
    bump = Bump(height=height)
    entries, values, tr = _judged(bump)
    ref = passive_contact_change(CAR, bump, tr.time)
    static = CAR.static_load
    assert (ref.min() < -static) == lifts_off                 # the reference's own verdict
    assert np.max(np.abs(ref)) > static                        # both compress or unload past it
    assert values["tire_load_min"] == pytest.approx(ref.min(), rel=1e-4)
    assert honoured(entries) == (not lifts_off)
    assert (values["contact_margin"] < 0) == lifts_off


def test_the_ideal_nlp_limits_the_lift_off_side():
    """The ideal NLP's pointwise tire_contact rows are Kt*(xw - r)/static with only an upper
    bound (1 - backoff): their largest times the static load is -tire_load_min of the passive
    car's exact reference (agreeing in sign with the test above), to 1e-4."""
    bump = Bump(height=-0.125)
    pb = TuningProblem(controller="skyhook", coordinates="physical", road=bump,
                       options=SimOptions(t_end=T_END), limits=Limits(tire_contact=True))
    nlp = TuningNLP(pb, SolverSettings(constraints="pointwise"))
    _, start, n = next(grp for grp in nlp.groups if grp[0] == "tire_contact")
    assert np.all(np.isinf(nlp.lbg[start:start + n])) and np.all(nlp.ubg[start:start + n] <= 1.0)
    theta = np.array([1e-6])                                   # c_sky ~ 0: the passive car
    _, g = nlp.evaluate_fg(nlp.to_w(theta))
    rows = np.asarray(g, dtype=float).ravel()[start:start + n]
    ref = passive_contact_change(CAR, bump, np.linspace(0.0, T_END, n))
    assert rows.max() * CAR.static_load == pytest.approx(-ref.min(), rel=1e-3)
    assert rows.max() > 1.0                                    # infeasible: this dip lifts the tire off


def test_the_preview_bound_keeps_the_tire_on_the_road():
    """The dip lifts the passive tire off; the preview bound with tire contact finds a force that
    keeps Kt*(xw - r) <= static at the knots (tire_load_min >= -static) and reports it active."""
    bump = Bump(height=-0.125)
    res = solve_bound(CAR, bump, BoundLimits(travel=None, force=None, tire_contact=True), t_end=1.5, dt=0.005)
    static = CAR.static_load
    assert res.passive["tire_load_min"] < -static
    assert res.metrics["tire_load_min"] >= -static * (1 + 1e-6)
    assert "tire_contact" in res.active


def test_the_sampled_loop_limits_the_lift_off_side():
    """Through `typical` (noise-free), skyhook with c_sky ~ 0 (the passive car) on the dip: the
    sampled loop's pointwise tire_contact rows are Kt*(xw - r)/static at the samples with only an
    upper bound, and their largest times the static load is -tire_load_min of the exact
    reference, to 2e-3 (the 1 ms samples against the reference's 0.1 ms grid near the peak)."""
    from dataclasses import replace

    from dobtune.analysis.implementation import PRESETS
    from dobtune.tune.sampled import ImplementedTuning

    typical = PRESETS["typical"]
    quiet = replace(typical, sensors=replace(typical.sensors, noise=()))
    bump = Bump(height=-0.125)
    pb = TuningProblem(controller="skyhook", coordinates="physical", road=bump, options=SimOptions(t_end=1.0),
                       limits=Limits(tire_contact=True), theorem=False)
    spec = ImplementedTuning(quiet, mass_range=0.0)
    nlp = spec(spec.robust_problem(pb), SolverSettings(starts=0, constraints="pointwise"))
    name, start, n = next(grp for grp in nlp.groups if grp[0].startswith("tire_contact"))
    assert np.all(np.isinf(nlp.lbg[start:start + n])) and np.all(nlp.ubg[start:start + n] <= 1.0)
    _, g = nlp.evaluate_fg(nlp.to_w(np.array([1e-6])))
    rows = np.asarray(g, dtype=float).ravel()[start:start + n]
    ref = passive_contact_change(CAR, bump, np.linspace(0.0, 1.0, 10001))
    assert rows.max() * CAR.static_load == pytest.approx(-ref.min(), rel=2e-3), name
    assert rows.max() > 1.0 and rows.min() > -1.0             # it unloads past static, compresses less


def test_the_preview_bound_with_contact_active_on_a_random_road():
    """The benchmark's ISO C sample (seed 2, 30 components, T = 2 s, dt = 5 ms) with tire contact:
    active, the optimum keeps Kt*(xw - r) <= static at the knots, and HPIPM (which stalls above
    its 1e-10 residuals here and is retried at 1e-9) agrees with OSQP, a first-order ADMM solver
    run to 1e-10, to 1e-6 (they agree to 1e-10; qpOASES too, but it takes 2 minutes)."""
    from dobtune.model.road import ISO8608

    road = ISO8608(road_class="C", speed=20.0, seed=2, components=30)
    lim = BoundLimits(tire_contact=True)
    hp = solve_bound(CAR, road, lim, t_end=2.0, dt=0.005)
    qp = solve_bound(CAR, road, lim, t_end=2.0, dt=0.005, solver="osqp")
    assert hp.acc_rms == pytest.approx(qp.acc_rms, rel=1e-6)
    assert "tire_contact" in hp.active and hp.metrics["tire_load_min"] >= -CAR.static_load * (1 + 1e-6)
