"""Any road through the implemented loop (issue 20, item 2): ISO 8608 samples, CSV tables, steps.

References:
- an independent sampled-data loop written here: the car typed from docs/design.md section 1
  plus a 30 Hz first-order actuator, integrated by scipy's DOP853 (rtol 1e-12) knot interval by
  knot interval on the same first-order hold of the road the loop uses, with observer.py's
  Observer and the design's law at the samples, one sample of delay;
- the project's CVODES loop on the true (analytic) road, for the hold's own error;
- the bump's exosystem, for the road's entry through the practical sensors (wheel acceleration).
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dobtune.analysis.export import linear_part
from dobtune.analysis.implementation import PRESETS, Actuator, Implementation, ImplementedLoop
from dobtune.analysis.implementation.roadinput import knots_per_sample
from dobtune.model.comfort import wk_filter
from dobtune.model.design import Design, Gains
from dobtune.model.observer import Observer
from dobtune.model.road import Bump, ISO8608, Road, SmoothStep, TableRoad, read_road_csv
from dobtune.model.vehicle import Vehicle
from dobtune.sim.metrics import compute_metrics
from dobtune.sim.simulate import ClosedLoop, SimOptions

CAR = Vehicle()
GAINS = Gains((5.0,) * 4, (30.0, 300.0), (10.0, 10.0))   # stable through `typical`
RATE, DELAY, BW = 1000.0, 1, 30.0


def _table(tmp_path):
    """A CSV table with uneven spacing: a ramp, a pothole and a plateau (distance at 10 m/s)."""
    x = np.concatenate([np.linspace(0.0, 2.0, 9), np.linspace(2.05, 4.0, 40), np.linspace(4.1, 8.0, 14)])
    z = 0.01 * np.sin(1.3 * x) - 0.02 * np.exp(-((x - 3.0) / 0.3) ** 2)
    p = tmp_path / "road.csv"
    p.write_text("distance_m,height_m\n" + "".join(f"{a:.6f},{b:.6f}\n" for a, b in zip(x, z)))
    return read_road_csv(p, speed=10.0)


def _reference(design, gains, road, n):
    """The independent sampled loop on the first-order hold of ``road`` (knots as the loop's):
    integrals of acc^2, tire_load^2, force^2 and acc_wk^2 (the Wk filter of model/comfort.py,
    the ISO 2631-1 definition, integrated as ODE states) and the travel after each sample."""
    Mb, Mus, Ka, Kt, Ca = CAR.Mb, CAR.Mus, CAR.Ka, CAR.Kt, CAR.Ca
    g4, m_ = 1 / Mb + 1 / Mus, Mb + Mus
    b1, b2, b3 = -Kt / m_, Kt * Mb / m_, Kt / (Mus * m_)
    b4, b5, g4r = -(Ka * g4 + b3 * Mb), -Ca * g4, -Kt / Mus
    T = 1.0 / RATE
    m = knots_per_sample(road, T)
    tk = np.arange(n * m + 1) * (T / m)
    rk = np.asarray(road(tk), dtype=float)
    wa = 2 * math.pi * BW
    Aq, Bq, Cq, Dq = (np.asarray(a, dtype=float) for a in wk_filter())

    def rhs(t, x, u, i):
        r = rk[i] + (rk[i + 1] - rk[i]) * (t - tk[i]) / (T / m)
        y1, y2, y3, y4, f = x[:5]
        q = x[9:]
        xw = (y1 - Mb * y3) / m_
        acc = (-Ka * y3 - Ca * y4 + f) / Mb
        acc_wk = Cq[0] @ q + Dq[0, 0] * acc
        return [y2, b1 * y1 + b2 * y3 + Kt * r, y4, b3 * y1 + b4 * y3 + b5 * y4 + g4 * f + g4r * r,
                wa * (u - f), acc ** 2, (Kt * (xw - r)) ** 2, f ** 2, acc_wk ** 2, *(Aq @ q + Bq[:, 0] * acc)]
    obs, lam, th = Observer(CAR), np.array(gains.lam), gains.vector()
    x, p, buf, travel = np.zeros(9 + Aq.shape[0]), np.zeros(2), [0.0] * DELAY, []
    for k in range(n):
        y = x[:4]
        dh = np.array(obs.estimate(y, p, lam)).ravel()
        buf.append(float(design.law(y, dh, th)))
        h = buf.pop(0)
        a = np.exp(-lam * T)
        v = np.array(obs.dynamics(y, p, h, lam)).ravel() + lam * p
        p = a * p + (1 - a) / lam * v
        travel.append(x[2])
        for j in range(m):
            i = k * m + j
            x = solve_ivp(rhs, (tk[i], tk[i + 1]), x, "DOP853", rtol=1e-12, atol=1e-15, args=(h, i)).y[:, -1]
    return x[5:9], np.array(travel)


@pytest.mark.parametrize("which", ["iso", "csv", "step"])
def test_sampled_loop_on_a_road_equals_an_independent_solve_ivp_loop(which, tmp_path):
    """1 kHz, one sample of delay, a 30 Hz actuator, full sensors: RMS values (acc, tire load,
    force, Wk-weighted acc) and the travel
    after each sample against the DOP853 loop to 1e-9 (measured: 1e-14 to 7e-14; the reference
    integrates at rtol 1e-12 over a few thousand knot intervals)."""
    road = {"iso": ISO8608(speed=20.0, fade=0.2), "csv": _table(tmp_path),
            "step": SmoothStep(height=0.03, start=0.1, rise=0.05)}[which]
    t_end = 0.6
    design = Design(CAR, "dobc", "scaled")
    impl = Implementation(rate_hz=RATE, delay_samples=DELAY, actuator=Actuator(bandwidth_hz=BW))
    run = ImplementedLoop(design, GAINS, impl, road).simulate(SimOptions(t_end=t_end, dt=1.0 / RATE))
    q, travel = _reference(design, GAINS, road, int(round(t_end * RATE)))
    for i, name in enumerate(("acc", "tire_load", "force", "acc_wk")):
        assert abs(math.sqrt(run.integrals[name] / q[i]) - 1) < 1e-9, name
    assert np.max(np.abs(run.signals["travel"] - travel)) < 1e-9 * np.max(np.abs(travel))


def test_the_hold_of_an_iso_road_is_near_the_true_road():
    """Continuous control (ideal implementation) on the hold of an ISO road against the project's
    CVODES loop on the analytic road: the hold's error (knots 1/32 of the fastest period apart,
    about 0.5% on that component, which carries little of the power) stays below 2e-3."""
    road, opts = ISO8608(speed=20.0, fade=0.2), SimOptions(t_end=1.0)
    design = Design(CAR, "dobc", "scaled")
    ref = compute_metrics(ClosedLoop(design, road=road).simulate(GAINS, opts))
    got = ImplementedLoop(design, GAINS, Implementation(), road).simulate(opts).metrics()
    ref["acc_wk_rms"] = compute_metrics(ClosedLoop(design, road=road, weighting="wk").simulate(GAINS, opts))["acc_wk_rms"]
    for k in ("acc_rms", "acc_wk_rms", "tire_load_rms", "susp_travel_peak", "force_rms"):
        assert abs(got[k] / ref[k] - 1) < 2e-3, k


class _BumpAsInput(Road):
    """The paper's bump as a road the loop takes as an input (not as its exosystem), its knots
    ~31 us apart (32 per 1 ms sample)."""

    breakpoints = Bump().breakpoints

    def piece(self, i, t):
        return Bump().piece(i, t)

    def max_step(self, i):
        return 1e-6

    def __hash__(self):
        return hash("bump-as-input")


def test_the_road_through_practical_sensors_matches_the_bump_exosystem():
    """`typical` without its noise and saturation (practical sensors: the wheel accelerometer
    reads the road at each sample): the input road on 31 us knots against the exact exosystem.
    The hold's error on the bump is h^2 max|r''|/8 = 2e-9 m, 4e-8 of its height: the RMS values
    and signals agree to 5e-7."""
    design, impl = Design(CAR, "dobc", "scaled"), linear_part(PRESETS["typical"])
    opts = SimOptions(t_end=1.5)
    ref = ImplementedLoop(design, GAINS, impl, Bump()).simulate(opts)
    got = ImplementedLoop(design, GAINS, impl, _BumpAsInput()).simulate(opts)
    for name in ("acc", "tire_load", "force", "travel"):
        assert abs(math.sqrt(got.integrals[name] / ref.integrals[name]) - 1) < 5e-7, name
    for name in ("acc", "tire_load", "travel"):
        scale = np.max(np.abs(ref.signals[name]))
        assert np.max(np.abs(got.signals[name] - ref.signals[name])) < 5e-7 * scale, name


def test_noise_driven_wk_mean_square_against_long_noisy_runs():
    """`typical` without saturation on a flat road (a table of zeros): the Wk-weighted acc mean
    square of 20 s noisy runs (two seeds, the exact Wk integral of the simulated run) against the
    stationary one of the augmented discrete Lyapunov equation. Statistical: within 10% (each
    run's own scatter measured 1-3%)."""
    from dataclasses import replace

    noisy = replace(PRESETS["typical"], actuator=replace(PRESETS["typical"].actuator, saturation=None))
    design = Design(CAR, "dobc", "scaled")
    flat = TableRoad(tuple(np.linspace(0.0, 1.0, 5)), (0.0,) * 5)
    ms = ImplementedLoop(design, GAINS, noisy, flat).noise_mean_square("acc_wk")
    runs = [ImplementedLoop(design, GAINS, replace(noisy, sensors=replace(noisy.sensors, seed=s)), flat)
            .simulate(SimOptions(t_end=20.0)) for s in (1, 2)]
    got = np.mean([r.integrals["acc_wk"] / r.t_end for r in runs])
    assert abs(got / ms - 1) < 0.1
