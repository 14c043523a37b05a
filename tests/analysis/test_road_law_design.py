"""The shipped road-law designs (configs/designs/road_law.yaml, dobc-reference-leaky, issue 21's
goal; road_law_reference.yaml, the best dobc-reference design for both roads; road_law_iso.yaml,
dobc-reference for ISO C alone), checked outside the tool's loop.

The design is exported for `typical` (`export_controller`, the matrices `dobtune export` writes)
and closed here with a car written from its parameters: the quarter car and its 30 Hz
first-order actuator flow exactly between samples (matrix exponential; the road is linear over
each of 10 sub-steps of a sample, exact for the piecewise-linear road it is given), the
exported A, B, C, D run at 1 kHz on body acceleration, wheel acceleration and deflection, and
the command is applied one sample late (the delay). Nothing of ImplementedLoop is used for the
reference figures.

- ISO 8608 class C at 20 m/s (full band 0.22-56.6 Hz): a periodic realisation, harmonics on a
  0.04 Hz grid (a_i = sqrt(2 G(f_i) df)), run to its periodic steady state and averaged over one
  period (25 s). Cross terms between harmonics average out exactly over the period (they differ
  by less than the 1 kHz sample rate), so the mean square is the midpoint rule of the road's
  PSD, with the same phases for the passive car. Wk weighting (ISO 2631-1, written here from the
  standard's filter constants) is applied to the body acceleration by its FFT over the period.
  The sensor noise of `typical` (white per sample: 0.05 m/s^2, 0.5 m/s^2, 0.1 mm) is drawn from
  a seeded generator.
- The paper's bump, T = 3 s: acc RMS, travel and force peaks, least dynamic tire load.
- Stability: the exported law with the ZOH car at body mass -20% and +20% (spectral radius).
"""
from __future__ import annotations

import math
import os
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.signal import cont2discrete

from dobtune.analysis.export import export_controller
from dobtune.analysis.implementation import PRESETS, ImplementedLoop
from dobtune.analysis.implementation.stationary import stationary_metrics
from dobtune.model.road import ISO8608
from dobtune.study.designs import load_design_file

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DESIGNS = os.path.join(ROOT, "configs", "designs")
TYPICAL = PRESETS["typical"]
G = 9.81
#: issue 21's goal, as docs/road-law.md states it
GOAL = {"iso_wk": 0.75, "iso_tire": 1.6, "iso_travel": 1.0, "bump_acc": 0.5, "bump_travel": 0.08,
        "bump_force": 2500.0}
#: what docs/road-law.md states each shipped design reaches (independent simulation, rounded to
#: the digits the docs give: ratios to the passive car on the same realisation), and the parts of
#: the goal it misses (the docs say so)
STATED = {"road_law.yaml": ({"iso_wk": 0.686, "iso_tire": 1.441, "iso_travel": 0.976, "bump_acc": 0.384}, ()),
          "road_law_reference.yaml": ({"iso_wk": 0.810, "iso_tire": 1.285, "iso_travel": 0.994, "bump_acc": 0.499},
                                      ("iso_wk",)),
          "road_law_iso.yaml": ({"iso_wk": 0.730, "iso_tire": 1.380, "iso_travel": 0.989, "bump_acc": 0.657},
                                ("bump_acc",))}


def _car(v, bandwidth_hz):
    """x = [xs, xw, vs, vw, f], x' = F x + Gu v + Er r (v the held command, r the road):
    (F, Gu, Er, rows) with rows the measured and performance signals as (state row, road coef)."""
    F = np.zeros((5, 5))
    F[0, 2] = F[1, 3] = 1.0
    susp = np.array([-v.Ka, v.Ka, -v.Ca, v.Ca, 1.0])
    F[2] = susp / v.Mb
    F[3] = (-susp - v.Kt * np.eye(5)[1]) / v.Mus
    w = 2 * math.pi * bandwidth_hz
    F[4, 4] = -w
    Gu, Er = w * np.eye(5)[4], v.Kt / v.Mus * np.eye(5)[3]
    rows = {"body_acc": (F[2], 0.0), "wheel_acc": (F[3], v.Kt / v.Mus), "deflection": (np.eye(5)[0] - np.eye(5)[1], 0.0),
            "tire_load": (v.Kt * np.eye(5)[1], -v.Kt), "force": (np.eye(5)[4], 0.0),
            # the dynamic change of the ground's contact force on the wheel, Kt*(r - xw): the
            # wheel's equation has +Kt*(r - xw); the tire lifts off where it is < -(Mb+Mus)*g
            "contact_change": (-v.Kt * np.eye(5)[1], v.Kt)}
    return F, Gu, Er, rows


def _sample_maps(v, ctrl, sub):
    """The car over one sample, the road linear over each of ``sub`` sub-steps: matrices M_j
    (j = 0..sub) with x(t_k + j h) = M_j z_k, z_k = [x_k; held command; r at the sub-steps of the
    sample (sub + 1 values)], from the exact exponential of the sub-step's flow [x; v; r; r']."""
    T = 1.0 / ctrl.rate_hz
    h = T / sub
    F, Gu, Er, rows = _car(v, TYPICAL.actuator.bandwidth_hz)
    Fa = np.zeros((8, 8))
    Fa[:5, :5], Fa[:5, 5], Fa[:5, 6], Fa[6, 7] = F, Gu, Er, 1.0
    E = sla.expm(Fa * h)
    nz = 6 + sub + 1
    M = [np.eye(5, nz)]
    for j in range(sub):
        rj, rj1 = np.eye(nz)[6 + j], np.eye(nz)[7 + j]
        M.append(E[:5, :5] @ M[-1] + np.outer(E[:5, 5], np.eye(nz)[5]) + np.outer(E[:5, 6], rj)
                 + np.outer(E[:5, 7], (rj1 - rj) / h))
    return M, rows, T


def closed_loop_run(v, ctrl, r, N, sub=10, noise=None):
    """Run the exported law on car ``v`` for N samples on the road heights ``r`` given on the
    sub-step grid (N*sub + 1 values). Returns the signals on that grid (its last point left out)."""
    M, rows, T = _sample_maps(v, ctrl, sub)
    names = [i["name"] for i in ctrl.inputs]
    Cm = np.array([rows[n][0] for n in names])
    Dm = np.array([rows[n][1] for n in names])
    x, xc = np.zeros(5), np.zeros(ctrl.A.shape[0])
    line = [0.0] * ctrl.delay_samples
    Z = np.empty((N, 6 + sub + 1))
    for k in range(N):
        rk = r[k * sub:(k + 1) * sub + 1]
        y = Cm @ x + Dm * rk[0]
        if noise is not None:
            y = y + noise[k]
        u = float((ctrl.C @ xc + ctrl.D @ y)[0])
        xc = ctrl.A @ xc + ctrl.B @ y
        line.append(u)
        Z[k, :5], Z[k, 5], Z[k, 6:] = x, line.pop(0), rk
        x = M[sub] @ Z[k]
    X = np.einsum("jsz,kz->kjs", np.array(M[:sub]), Z).reshape(N * sub, 5)   # states on the grid
    rr = r[:N * sub]
    out = {n: X @ rows[n][0] + rows[n][1] * rr for n in ("body_acc", "tire_load", "force", "contact_change")}
    out["travel"] = X[:, 0] - X[:, 1]
    return np.arange(N * sub) * T / sub, out


def wk_gain(f):
    """|Wk(j 2 pi f)| of ISO 2631-1 (band limiting, acceleration-velocity transition, upward step)."""
    s = 2j * math.pi * np.asarray(f, float)
    w = lambda hz: 2 * math.pi * hz  # noqa: E731
    w1, w2, w3, w4, w5, w6 = w(0.4), w(100.0), w(12.5), w(12.5), w(2.37), w(3.35)
    q4, q5, q6 = 0.63, 0.91, 0.91
    hh = s ** 2 / (s ** 2 + math.sqrt(2) * w1 * s + w1 ** 2)
    hl = w2 ** 2 / (s ** 2 + math.sqrt(2) * w2 * s + w2 ** 2)
    ht = (1 + s / w3) / (1 + s / (q4 * w4) + (s / w4) ** 2)
    hs = (1 + s / (q5 * w5) + (s / w5) ** 2) / (1 + s / (q6 * w6) + (s / w6) ** 2) * (w5 / w6) ** 2
    return np.abs(hh * hl * ht * hs)


def iso_c_road(n_grid, period=25.0, seed=3):
    """A periodic ISO 8608 class C road at 20 m/s over the full band, on ``n_grid`` points of
    one period: harmonics f_i = i/period in [0.011, 2.83]*20 Hz with a_i = sqrt(2 G(f_i) df),
    random phases; the inverse FFT gives the sum of the sines exactly at the grid points."""
    v, df = 20.0, 1.0 / period
    i = np.arange(math.ceil(0.011 * v / df), math.floor(2.83 * v / df) + 1)
    f = i * df
    Gd = 256e-6 * (f / v / 0.1) ** -2 / v                       # temporal one-sided PSD, m^2/Hz
    a = np.sqrt(2 * Gd * df)
    ph = np.random.default_rng(seed).uniform(0, 2 * math.pi, f.size)
    spec = np.zeros(n_grid // 2 + 1, dtype=complex)
    spec[i] = a * np.exp(1j * (ph - math.pi / 2)) * n_grid / 2    # a sin(2 pi f t + ph)
    return np.fft.irfft(spec, n_grid)


def iso_metrics(v, ctrl, period=25.0, warm=40.0, sub=10, seed=0):
    """Wk RMS, tire-load RMS and travel RMS over one period of the periodic steady state."""
    T = 1.0 / ctrl.rate_hz
    N = int(round((warm + period) / T))
    rng = np.random.default_rng(seed)
    sig = dict((n, r) for n, r, _ in TYPICAL.sensors.noise)
    noise = np.column_stack([sig.get(i["name"], 0.0) * rng.standard_normal(N) for i in ctrl.inputs])
    n_per = int(round(period / T)) * sub
    one = iso_c_road(n_per, period)
    r = np.tile(one, N * sub // n_per + 2)[:N * sub + 1]
    _, s = closed_loop_run(v, ctrl, r, N, sub, noise)
    keep = slice(N * sub - n_per, N * sub)                       # the last period, sub-step grid
    acc = s["body_acc"][keep]
    X = np.fft.rfft(acc) / acc.size
    f = np.fft.rfftfreq(acc.size, T / sub)
    P = np.abs(X) ** 2 * wk_gain(f) ** 2
    wk = math.sqrt(P[0] + 2 * P[1:].sum())
    rms = lambda a: math.sqrt(np.mean(a[keep] ** 2))  # noqa: E731
    return {"acc_wk_rms": wk, "tire_load_rms": rms(s["tire_load"]), "susp_travel_rms": rms(s["travel"])}


def bump_metrics(v, ctrl, sub=10):
    """The paper's bump (T = 3 s): acc RMS (the rectangle rule on the 0.1 ms grid), peaks, least
    contact-force change."""
    T = 1.0 / ctrl.rate_hz
    bump = lambda t: np.where((t >= 0.5) & (t < 0.75), 0.025 * (1 - np.cos(8 * math.pi * (t - 0.5))), 0.0)  # noqa: E731
    N = int(round(3.0 / T))
    t = np.arange(N * sub + 1) * T / sub
    _, s = closed_loop_run(v, ctrl, bump(t), N, sub)
    a2 = s["body_acc"] ** 2                                      # left points of the sub-steps
    return {"acc_rms": math.sqrt(np.mean(a2)), "travel_peak": np.abs(s["travel"]).max(),
            "force_peak": np.abs(s["force"]).max(), "tire_load_min": s["contact_change"].min()}


def spectral_radius(v, ctrl):
    """Largest pole modulus of the exported law with the ZOH car v and the delay."""
    T = 1.0 / ctrl.rate_hz
    F, Gu, _, rows = _car(v, TYPICAL.actuator.bandwidth_hz)
    Cm = np.array([rows[i["name"]][0] for i in ctrl.inputs])
    Ad, Bd, _, _, _ = cont2discrete((F, Gu[:, None], Cm, np.zeros((len(Cm), 1))), T, "zoh")
    n, nc = 5, ctrl.A.shape[0]
    # state [x; xc; u_prev]: y = Cm x, u = C xc + D y applied one sample late
    M = np.zeros((n + nc + 1, n + nc + 1))
    M[:n, :n], M[:n, -1] = Ad, Bd[:, 0]
    M[n:n + nc, :n], M[n:n + nc, n:n + nc] = ctrl.B @ Cm, ctrl.A
    M[-1, :n], M[-1, n:n + nc] = (ctrl.D @ Cm)[0], ctrl.C[0]
    return float(np.max(np.abs(np.linalg.eigvals(M))))


@pytest.fixture(scope="module", params=sorted(STATED))
def shipped(request):
    df = load_design_file(os.path.join(DESIGNS, request.param))
    design, gains = df.design(), df.gains_object()
    return df, design, gains, export_controller(design, gains, TYPICAL), request.param


@pytest.fixture(scope="module")
def passive_ctrl(shipped):
    """The passive car through the same run: an exported law with zero output."""
    c = shipped[3]
    m = c.B.shape[1]
    return SimpleNamespace(A=np.zeros((1, 1)), B=np.zeros((1, m)), C=np.zeros((1, 1)), D=np.zeros((1, m)),
                           rate_hz=c.rate_hz, delay_samples=c.delay_samples, inputs=c.inputs)


def test_wk_filter_matches_the_standard_table():
    """The Wk written here against ISO 2631-1's tabulated weights (x1000, at the nominal
    third-octave frequencies); the table rounds to 3 digits (at most 0.27%, at 0.186), so 0.3%."""
    table = {1.0: 0.482, 2.0: 0.531, 4.0: 0.967, 8.0: 1.036, 16.0: 0.768, 31.5: 0.405, 63.0: 0.186}
    got = wk_gain(np.array(list(table)))
    assert np.allclose(got, list(table.values()), rtol=0.003)


@pytest.mark.slow
def test_shipped_design_against_its_stated_figures(shipped, passive_ctrl):
    """ISO C and the bump, independent run, to the digits docs/road-law.md states (0.5%: the
    statistical error of the seeded sensor noise in the 25 s average and the midpoint rule,
    measured below 0.3%), and the tool's sampled-loop stationary metrics to 2% (the midpoint
    rule on a 0.04 Hz grid against the tool's Gauss-Legendre nodes, and the noise sample)."""
    df, design, gains, ctrl, name = shipped
    stated, missed = STATED[name]
    car = df.vehicle
    mine, ref = iso_metrics(car, ctrl), iso_metrics(car, passive_ctrl)
    ratio = {"iso_wk": mine["acc_wk_rms"] / ref["acc_wk_rms"], "iso_tire": mine["tire_load_rms"] / ref["tire_load_rms"],
             "iso_travel": mine["susp_travel_rms"] / ref["susp_travel_rms"]}
    tool = stationary_metrics(ImplementedLoop(design, gains, TYPICAL), ISO8608(road_class="C", speed=20.0))
    for k in mine:
        assert mine[k] == pytest.approx(tool[k], rel=0.02)
    bump, bump_p = bump_metrics(car, ctrl), bump_metrics(car, passive_ctrl)
    ratio["bump_acc"] = bump["acc_rms"] / bump_p["acc_rms"]
    for k, v in stated.items():
        assert ratio[k] == pytest.approx(v, rel=0.005, abs=0.003), k
    assert bump["acc_rms"] == pytest.approx(ctrl.check["acc_rms"], rel=1e-3)
    assert bump["travel_peak"] <= GOAL["bump_travel"] and bump["force_peak"] <= GOAL["bump_force"]
    assert bump["tire_load_min"] > -(car.Mb + car.Mus) * G
    for k in stated:                                           # the goal's parts the design meets
        assert (ratio[k] > GOAL[k]) == (k in missed), k        # and those it does not (the docs say so)


def test_shipped_design_is_stable_on_typical_at_body_mass_pm_20(shipped):
    """Spectral radius of the exported law with the ZOH car, -20%, 0 and +20% body mass, against
    the tool's sampled loop with the same car (1e-6: the pole of a double root)."""
    df, design, gains, ctrl, _ = shipped
    for m in (0.8, 1.0, 1.2):
        car = replace(df.vehicle, Mb=df.vehicle.Mb * m)
        rho = spectral_radius(car, ctrl)
        assert rho < 1.0
        tool = ImplementedLoop(design, gains, TYPICAL, plant=car).spectral_radius()
        assert rho == pytest.approx(tool, abs=1e-6)
