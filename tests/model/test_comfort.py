"""ISO 2631-1 Wk frequency weighting: the filter, and the weighted RMS of the closed loop.

References typed here from ISO 2631-1:1997:

* Table 3, Wk at the one-third-octave band centres (rounded to 3 digits in the standard). The
  table's centre frequencies are nominal; the exact centres are 10^(k/10) Hz (band number k),
  e.g. 3.98 Hz for '4' and 6.31 Hz for '6.3', and those are used;
* Annex A, Wk = H_h * H_l * H_t * H_s with
  H_h = 1/(1 + sqrt(2)*w1/s + (w1/s)^2),  f1 = 0.4 Hz  (high pass)
  H_l = 1/(1 + sqrt(2)*s/w2 + (s/w2)^2),  f2 = 100 Hz  (low pass)
  H_t = (1 + s/w3)/(1 + s/(Q4*w4) + (s/w4)^2),  f3 = f4 = 12.5 Hz, Q4 = 0.63
  H_s = (1 + s/(Q5*w5) + (s/w5)^2)/(1 + s/(Q6*w6) + (s/w6)^2) * (w5/w6)^2,
        f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91,  w_i = 2*pi*f_i.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from dobtune.model.comfort import wk_filter, wk_magnitude
from dobtune.model.design import Design, Gains
from dobtune.errors import InputError
from dobtune.sim.metrics import compute_metrics
from dobtune.model.road import SineSweep
from dobtune.sim.simulate import ClosedLoop, SimOptions

#: ISO 2631-1 Table 3, Wk by band number k (exact centre 10^(k/10) Hz): nominal Hz, value
WK_TABLE = {-3: (0.5, 0.418), 0: (1.0, 0.482), 3: (2.0, 0.531), 6: (4.0, 0.967), 7: (5.0, 1.039),
            8: (6.3, 1.054), 9: (8.0, 1.036), 10: (10.0, 0.988), 12: (16.0, 0.768),
            15: (31.5, 0.405), 18: (63.0, 0.186)}


def wk_standard(f):
    """Wk(j*2*pi*f) as the product of the four transfer functions of ISO 2631-1 Annex A."""
    s = 2j * np.pi * np.asarray(f, dtype=float)
    w1, w2, w3, w4, w5, w6 = (2 * np.pi * x for x in (0.4, 100.0, 12.5, 12.5, 2.37, 3.35))
    q4, q5, q6 = 0.63, 0.91, 0.91
    hh = 1.0 / (1.0 + math.sqrt(2) * w1 / s + (w1 / s) ** 2)
    hl = 1.0 / (1.0 + math.sqrt(2) * s / w2 + (s / w2) ** 2)
    ht = (1.0 + s / w3) / (1.0 + s / (q4 * w4) + (s / w4) ** 2)
    hs = (1.0 + s / (q5 * w5) + (s / w5) ** 2) / (1.0 + s / (q6 * w6) + (s / w6) ** 2) * (w5 / w6) ** 2
    return hh * hl * ht * hs


@pytest.mark.parametrize("k", list(WK_TABLE), ids=[f"{v[0]}Hz" for v in WK_TABLE.values()])
def test_wk_magnitude_matches_iso_2631_table(k):
    f = 10 ** (k / 10)
    assert float(wk_magnitude(f)[0]) == pytest.approx(WK_TABLE[k][1], rel=0.02)


def test_state_space_realization_is_the_product_of_the_standard_transfer_functions():
    A, B, C, D = (np.asarray(m, dtype=float) for m in wk_filter())
    assert A.shape == (8, 8) and B.shape == (8, 1) and C.shape == (1, 8) and D.shape == (1, 1)
    assert np.all(np.linalg.eigvals(A).real < 0)
    f = np.logspace(-2, 3, 301)
    ss = np.array([(C @ np.linalg.solve(2j * np.pi * fi * np.eye(8) - A, B) + D)[0, 0] for fi in f])
    ref = wk_standard(f)
    np.testing.assert_allclose(ss, ref, rtol=1e-10, atol=0)
    np.testing.assert_allclose(wk_magnitude(f), np.abs(ref), rtol=1e-10, atol=0)


def _rms_whole_periods(t, y, f, t_from, t_to):
    """RMS of y over the largest whole number of periods 1/f inside [t_from, t_to] ending at
    t_to, from uniform samples (endpoint excluded, so a sinusoid's RMS is exact)."""
    n = math.floor((t_to - t_from) * f + 1e-9)
    a = t_to - n / f
    sel = (t >= a - 1e-12) & (t < t_to - 1e-12)
    return math.sqrt(np.mean(y[sel] ** 2)), sel.sum()


@pytest.mark.parametrize("k", [0, 9], ids=["1Hz", "8Hz"])
def test_weighted_rms_of_a_sine_through_the_filter(k):
    """a = A*sin(2*pi*f*t) through the Wk state space from rest, 40 s, solved exactly in time: the
    sine comes from the exosystem e = [sin, cos], e' = [[0, w], [-w, 0]] e, so z = [x; e] obeys
    z' = M z and is stepped by expm(M*dt). The RMS of the output over the last whole periods of
    [20, 40] s (transient decayed: the slowest pole, the 0.4 Hz high pass, decays as
    exp(-1.78 t)) is A*|Wk(f)|/sqrt(2), |Wk| from Table 3 (2 %)."""
    f = 10 ** (k / 10)
    amp = 1.7
    A, B, C, D = (np.asarray(m, dtype=float) for m in wk_filter())
    w = 2 * np.pi * f
    M = np.zeros((10, 10))
    M[:8, :8] = A
    M[:8, 8] = amp * B[:, 0]
    M[8, 9], M[9, 8] = w, -w
    dt = 1.0 / (200 * f)
    step = expm(M * dt)
    t = np.arange(0.0, 40.0, dt)
    Z = np.empty((10, t.size))
    z = np.zeros(10)
    z[9] = 1.0  # e(0) = [sin 0, cos 0]
    for i in range(t.size):
        Z[:, i] = z
        z = step @ z
    y = C[0] @ Z[:8] + D[0, 0] * amp * Z[8]
    np.testing.assert_allclose(Z[8], np.sin(w * t), atol=1e-8)  # the exosystem is the input
    rms, n = _rms_whole_periods(t, y, f, 20.0, 40.0)
    assert n >= 200 * 19
    assert rms == pytest.approx(amp * WK_TABLE[k][1] / math.sqrt(2), rel=0.02)


@pytest.fixture(scope="module")
def passive_wk(paper_car):
    return Design(paper_car, "passive")


@pytest.mark.parametrize("k", [0, 9], ids=["1Hz", "8Hz"])
def test_closed_loop_acc_wk_is_the_weighted_acceleration(passive_wk, k):
    """The passive car on a constant-frequency 'sweep' (f_start = f_end = f, 1 s ramps) reaches a
    steady sinusoid; over whole periods of [8, 14] s, RMS(acc_wk) = |Wk(f)| * RMS(acc) with |Wk|
    from Table 3 (2 %). acc_wk_rms (a quadrature over [0, T]) is the RMS of the acc_wk signal."""
    f = 10 ** (k / 10)
    road = SineSweep(amplitude=0.005, f_start=f, f_end=f, start=0.0, duration=16.0, ramp=1.0 / 16.0)
    loop = ClosedLoop(passive_wk, road=road, weighting="wk")
    opts = SimOptions(t_end=15.0, dt=1e-3, reltol=1e-10, abstol=1e-12)
    traj = loop.simulate(Gains(), opts)
    t, acc, acc_wk = traj.time, traj.signals["acc"], traj.signals["acc_wk"]
    r_acc, n = _rms_whole_periods(t, acc, f, 8.0, 14.0)
    r_wk, _ = _rms_whole_periods(t, acc_wk, f, 8.0, 14.0)
    assert n > 5000 and r_acc > 0.05
    assert r_wk / r_acc == pytest.approx(WK_TABLE[k][1], rel=0.02)
    m = compute_metrics(traj)
    # trapezoid of acc_wk^2 on the 1 ms grid (error O(dt^2 * (2 pi f)^2) ~ 3e-4 at 8 Hz)
    trap = math.sqrt(np.sum(0.5 * (acc_wk[1:] ** 2 + acc_wk[:-1] ** 2) * np.diff(t)) / opts.t_end)
    assert m["acc_wk_rms"] == pytest.approx(trap, rel=1e-3)


def test_weighting_is_optional_and_validated(passive_wk):
    loop = ClosedLoop(passive_wk, road=SineSweep(duration=1.0))
    traj = loop.simulate(Gains(), SimOptions(t_end=1.0, dt=0.01))
    assert "acc_wk" not in traj.signals and "acc_wk_rms" not in compute_metrics(traj)
    assert loop.nx == 4
    assert ClosedLoop(passive_wk, weighting="wk").nx == 4 + 8
    with pytest.raises(InputError):
        ClosedLoop(passive_wk, weighting="wb")
