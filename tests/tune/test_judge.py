"""The problem judges itself (issue 22, item 3): notes when a tuning's limit is zero, its gains
end on their bounds or no limit is active.

The holding-still law (u cancels the suspension force, the body stays at rest, the wheel rides
the road undamped on the tire) is checked against an independent solution of the wheel's
oscillator, Mus*xw'' = -Kt*(xw - r) with the bump in closed form, by scipy's DOP853 at rtol
1e-11 (its own error far below the 1e-4 asserted; the method under test is a first-order hold
on a 1e-4 s grid, O((w*dt)^2) = 3e-5 with w = sqrt(Kt/Mus) = 56.7 rad/s). Its metrics also equal
the preview bound's on the paper's limits (`dobtune bound`: 0.0612 m, 1721 N, 1075 N), which is
the reason that bound is zero.
"""
from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dobtune import cli
from dobtune.model.road import Bump
from dobtune.model.vehicle import Vehicle
from dobtune.tune import Limits, TuningProblem
from dobtune.tune.judge import active_limits, holding_still, problem_notes, zero_limit


def _reference(vehicle, h=0.05, s=0.5, d=0.25, t_end=3.0):
    def r(t):
        return h / 2 * (1 - math.cos(2 * math.pi * (t - s) / d)) if s <= t <= s + d else 0.0

    def rhs(t, x):
        return [x[1], -vehicle.Kt / vehicle.Mus * (x[0] - r(t))]

    t = np.linspace(0.0, t_end, 30001)
    sol = solve_ivp(rhs, (0.0, t_end), [0.0, 0.0], method="DOP853", rtol=1e-11, atol=1e-14, t_eval=t,
                    max_step=1e-3)
    xw, vw = sol.y
    tire = vehicle.Kt * (xw - np.array([r(x) for x in t]))
    return {"susp_travel_peak": np.max(np.abs(xw)), "force_peak": np.max(np.abs(vehicle.Ka * xw + vehicle.Ca * vw)),
            "tire_load_peak": np.max(np.abs(tire)), "tire_load_rms": math.sqrt(np.mean(tire ** 2))}


def test_holding_still_against_an_independent_solution():
    car = Vehicle()
    got, ref = holding_still(car, Bump(), 3.0), _reference(car)
    for k, v in ref.items():
        assert got[k] == pytest.approx(v, rel=1e-4), k
    # DESIGN section 8: peaks 6.1 cm and 1.7 kN, tire-load RMS about 3.4x the passive car's 316 N
    assert got["susp_travel_peak"] == pytest.approx(0.0612, abs=5e-5)
    assert got["tire_load_rms"] / 315.9 == pytest.approx(3.4, abs=0.05)


def test_zero_limit_only_without_a_requirement_that_excludes_it():
    assert zero_limit(TuningProblem()) is not None  # the paper's limits: 8 cm, 2.5 kN
    assert zero_limit(TuningProblem(limits=Limits(0.08, 2500.0, tire_contact=True))) is not None
    assert zero_limit(TuningProblem(limits=Limits(0.08, 2500.0, decay_rate=3.0))) is None
    assert zero_limit(TuningProblem(limits=Limits(0.08, 2500.0, tire_load_rms=400.0))) is None  # 1075 N
    assert zero_limit(TuningProblem(limits=Limits(0.08, 1500.0))) is None  # it needs 1721 N
    assert zero_limit(TuningProblem(limits=Limits(0.05, 2500.0))) is None  # and 6.1 cm
    assert zero_limit(TuningProblem(weights=(("acc_rms", 1.0), ("force_rms", 0.1)))) is None


def test_active_limits():
    table = {"susp_travel_peak": {"value": 0.07999995, "limit": 0.08},
             "force_peak": {"value": 1200.0, "limit": 2500.0},
             "max_abs_gain": {"value": 1e12, "limit": 1e12},  # not a physical limit
             "decay_rate[bump]": {"value": 3.001, "limit": 3.0, "sense": ">"}}
    assert active_limits(table) == ["susp_travel_peak", "decay_rate[bump]"]
    assert active_limits({"force_peak": {"value": 1200.0, "limit": 2500.0}}) == []


def _result(problem, at_bounds, constraints):
    return SimpleNamespace(metrics={"acc_rms": 0.3}, status="optimal", problem=problem, at_bounds=at_bounds,
                           constraints=constraints)


def test_notes_name_the_fix():
    pb = TuningProblem()
    notes = problem_notes(_result(pb, {n: "lower" for n in ("c1", "c2", "c3", "c4")},
                                  {"force_peak": {"value": 1237.0, "limit": 2500.0}}), passive_tire_rms=315.9)
    zero, bounds, inactive = notes
    assert "limit is zero" in zero and "--decay-rate 3" in zero and "--tire-load-rms-limit 315.9" in zero
    lo, hi = pb.bound("c1")
    assert f"--bound c1={lo / 10:g}:{hi:g}" in bounds and "c2 c3 c4" in bounds
    assert "no limit is active" in inactive
    req = TuningProblem(limits=Limits(0.08, 2500.0, decay_rate=3.0))
    assert problem_notes(_result(req, {}, {"decay_rate": {"value": 3.0, "limit": 3.0, "sense": ">"}})) == []


def test_tune_prints_the_notes(capsys):
    code = cli.main(["tune", "--controller", "skyhook", "--starts", "0", "--t-end", "1.5", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and any("limit is zero" in n for n in out["notes"])
    code = cli.main(["tune", "--controller", "skyhook", "--starts", "0", "--t-end", "1.5", "--decay-rate", "3"])
    text = capsys.readouterr().out
    assert code in (0, 6) and "limit is zero" not in text
