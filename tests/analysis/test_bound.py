"""The physical limit (bound.py) and `dobtune bound` / `--road SPEC` (cli.py).

References: scipy's solve_ivp on the open-loop plant driven by the QP's own optimal force
(independent of the matrix-exponential discretisation and of the QP), the project's CVODES
simulation of the passive car, the passive force as a feasible point, and the study schema.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dobtune import cli
from dobtune.analysis.bound import BoundLimits, Discretisation, physical_bound, solve_bound
from dobtune.model.design import Gains
from dobtune.sim.evaluation import evaluate
from dobtune.model.road import ISO8608, Bump
from dobtune.sim.simulate import SimOptions
from dobtune.study import _Checker, ROAD, make_road
from dobtune.model.vehicle import Vehicle

CAR = Vehicle()
DT = 5e-3  # coarse knots keep the QPs small; the CLI default is 1e-3


def _resimulate(force, road_knots, t, car=CAR):
    """acc RMS, tire-load RMS and knot travel peak of the open-loop plant (eq. 5) driven by the
    piecewise-linear force and road through the knots, integrated interval by interval by DOP853,
    with the integrals of acc^2 and tire_load^2 as two extra states."""
    A, B, E = car.matrices()
    m = car.Mb + car.Mus
    x = np.zeros(6)
    travel = [0.0]
    for k in range(t.size - 1):
        t0, t1 = t[k], t[k + 1]
        su, sr = (force[k + 1] - force[k]) / (t1 - t0), (road_knots[k + 1] - road_knots[k]) / (t1 - t0)

        def rhs(tt, z, k=k, t0=t0, su=su, sr=sr):
            u = force[k] + su * (tt - t0)
            r = road_knots[k] + sr * (tt - t0)
            y = z[:4]
            acc = (-car.Ka * y[2] - car.Ca * y[3] + u) / car.Mb
            tire = car.Kt * ((y[0] - car.Mb * y[2]) / m - r)
            return np.concatenate([A @ y + B[:, 0] * u + E @ [r, r], [acc**2, tire**2]])

        x = solve_ivp(rhs, (t0, t1), x, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
        travel.append(x[2])
    T = t[-1] - t[0]
    return {"acc_rms": math.sqrt(x[4] / T), "tire_load_rms": math.sqrt(x[5] / T),
            "susp_travel_peak": float(np.max(np.abs(travel)))}


def test_optimal_force_resimulated_by_solve_ivp():
    """The QP's metrics are those of its own optimal force, re-simulated independently (1e-6)."""
    res = solve_bound(limits=BoundLimits(travel=0.05, force=2000.0, tire_load_rms=500.0,
                                         tire_contact=True), t_end=1.5, dt=DT)
    ref = _resimulate(res.force, res.road, res.time)
    for k in ("acc_rms", "tire_load_rms", "susp_travel_peak"):
        assert res.metrics[k] == pytest.approx(ref[k], rel=1e-6), k
    assert res.metrics["tire_load_rms"] <= 500.0 * (1 + 1e-9)
    assert res.metrics["tire_load_rms"] >= 500.0 * (1 - 1e-4)  # the limit is met, not overshot
    assert "tire_load_rms_limit" in res.active
    assert res.metrics["susp_travel_peak"] <= 0.05 * (1 + 1e-6)
    assert res.metrics["force_peak"] <= 2000.0 * (1 + 1e-6)


def test_passive_discretisation_matches_cvodes():
    """u = 0 on the exact discretisation agrees with the project's CVODES passive simulation of the
    bump, which uses the true road instead of its interpolant on the knots: the difference is the
    interpolation's O(dt^2) (4e-5 relative at 1e-3 s, a quarter of it at 5e-4 s)."""
    ref = evaluate("passive", Gains(), "physical", observer="nominal", vehicle=CAR, options=SimOptions(dt=5e-4)).metrics
    errors = []
    for n in (3000, 6000):
        t = np.linspace(0.0, 3.0, n + 1)
        r = Bump()(t)
        met, _ = Discretisation.build(CAR, 3.0 / n).evaluate(np.zeros_like(r), r)
        for k in ("acc_rms", "tire_load_rms", "susp_travel_peak", "wheel_travel_peak"):
            assert met[k] == pytest.approx(ref[k], rel=1e-4), k
        errors.append(abs(met["acc_rms"] / ref["acc_rms"] - 1))
    assert errors[1] < errors[0] / 3


def test_bump_bound_falls_toward_zero_without_road_holding_limits():
    """Only travel and force limits: the cancel law u = -Ka*xw - Ca*xw' is feasible (peaks 6.1 cm,
    1.7 kN), so the bound is the discretisation error, falling as dt^2 (about 4x per halving)."""
    out, _ = physical_bound(limits=BoundLimits(), dt=DT)
    passive = out["passive"]["acc_rms"]
    assert out["acc_rms"] < 1e-2 * passive
    assert out["acc_rms_half_dt"] < out["acc_rms"] / 3
    assert not out["converged"] and out["active"] == []
    assert out["susp_travel_peak"] == pytest.approx(0.061, abs=1e-3)
    assert out["force_peak"] == pytest.approx(1720, rel=1e-2)
    assert out["tire_load_rms"] > 3 * out["passive"]["tire_load_rms"]


def test_no_limits_gives_the_cancel_law():
    """Without limits the optimum is the cancel law: acc ~ 0 and the same wheel motion as above."""
    res = solve_bound(limits=BoundLimits(travel=None, force=None), dt=DT)
    assert res.acc_rms < 1e-2 * res.passive["acc_rms"]
    assert res.active == []


def test_tire_load_rms_limit_converges_to_a_positive_value_below_passive():
    """With the passive car's own tire-load RMS as the limit, passive (u = 0) is feasible, so the
    bound is at most the passive acc RMS; it is positive and converged in dt."""
    passive = physical_bound(limits=BoundLimits(), dt=DT)[0]["passive"]
    out, _ = physical_bound(limits=BoundLimits(tire_load_rms=passive["tire_load_rms"]), dt=DT)
    assert out["converged"]
    assert 0.05 < out["acc_rms"] < passive["acc_rms"]
    assert abs(out["acc_rms"] - out["acc_rms_half_dt"]) < 1e-2 * out["acc_rms_half_dt"]
    assert out["active"] == ["tire_load_rms_limit"]


def test_tiny_force_limit_gives_the_passive_car():
    """|u| <= 1 mN: the bound equals the passive acc RMS on the same discretisation (1e-5)."""
    res = solve_bound(limits=BoundLimits(force=1e-3), dt=DT)
    assert res.acc_rms == pytest.approx(res.passive["acc_rms"], rel=1e-5)
    assert res.active == ["force_limit"]


def test_road_spec_maps_onto_the_study_road():
    """--road builds the road a study's road: mapping builds (same schema, same defaults)."""
    checker = _Checker("study.yaml", {})
    spec = checker.check({"type": "iso8608", "road_class": "C", "speed": 20}, ROAD, ["road"])
    assert cli.road_from_spec("iso8608,road_class=C,speed=20") == make_road(spec, "study.yaml")
    assert cli.road_from_spec("iso8608,road_class=C,speed=20") == ISO8608(road_class="C", speed=20.0)
    assert cli.road_from_spec("bump,height=0.03") == Bump(height=0.03)
    assert cli.road_from_spec("bump") == Bump()


@pytest.mark.parametrize("spec, words", [
    ("bumpy", ["--road", "road.type", "did you mean 'bump'"]),
    ("bump,heigth=1", ["--road", "road.heigth", "unknown key", "height"]),
    ("bump,height=abc", ["--road", "road.height", "expected a number", "'abc'"]),
    ("iso8608,road_class=Z", ["--road", "road.road_class", "A | B"]),
    ("bump,height", ["--road", "KEY=VALUE"]),
])
def test_bad_road_spec_one_line_exit_2(capsys, spec, words):
    code = cli.main(["bound", "--road", spec, "--dt", "0.01"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and err.startswith("dobtune: error: ")
    for w in words:
        assert w in err


def test_bound_cli_json_contract(capsys):
    """`dobtune bound --json` prints the contract's fields, equal to physical_bound's result."""
    argv = ["bound", "--road", "step,height=0.02", "--travel-limit", "0.03", "--tire-contact",
            "--t-end", "1.5", "--dt", "0.01", "--json"]
    code = cli.main(argv)
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    for k in ("acc_rms", "dt", "converged", "active", "force_peak", "susp_travel_peak", "tire_load_rms"):
        assert k in out
    ref, _ = physical_bound(road=make_road({"type": "step", "height": 0.02, "start": 0.5, "rise": 0.05}, "x"),
                            limits=BoundLimits(travel=0.03, tire_contact=True), t_end=1.5, dt=0.01)
    assert out["acc_rms"] == pytest.approx(ref["acc_rms"], rel=1e-9)
    assert out["dt"] == 0.01 and isinstance(out["active"], list)
