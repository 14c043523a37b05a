"""Roads: ISO 8608 random profiles, the smoothed step, the sine sweep and CSV table roads.

Independent references used here, all typed in this file:

* ISO 8608 displacement PSD Gd(n) = Gd(n0)*(n/n0)^-2, n0 = 0.1 cycles/m, Gd(n0) of class A
  16e-6 m^3 and four times more per class (B 64e-6, C 256e-6, ... H 262144e-6);
* the quintic smoothstep's value at the middle of the rise (exactly 1/2) and its C2 joins;
* a linear chirp's instantaneous frequency f_start + (f_end - f_start)*tau/duration: between two
  consecutive zero crossings the phase advances by pi, and for a linear frequency the average
  over the half period equals the frequency at its midpoint, so 1/(2*dt) is exact there;
* a smooth function (sine) sampled into CSV files;
* an exact passive quarter car (references.HandLoop, typed from docs/design.md section 1) integrated by
  scipy for the smoothed step.
"""
from __future__ import annotations

import hashlib
import math
import subprocess
import sys
import textwrap

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import welch

from dobtune.model.design import Design, Gains
from dobtune.errors import InputError
from dobtune.sim.metrics import compute_metrics
from dobtune.model.road import ISO8608, Bump, SineSweep, SmoothStep, TableRoad, read_road_csv
from dobtune.sim.simulate import ClosedLoop, SimOptions

#: ISO 8608 Gd(n0), m^3, typed from the standard (class A, then x4 per class)
GD0 = {"A": 16e-6, "B": 64e-6, "C": 256e-6, "D": 1024e-6, "E": 4096e-6, "F": 16384e-6,
       "G": 65536e-6, "H": 262144e-6}
N0 = 0.1  # cycles/m


def _one_sided_derivatives(f, t0, h, side, npts=7, deg=4):
    """(r, r', r'') at t0 from a degree-``deg`` least-squares polynomial through ``npts`` samples
    on one side of t0 only (left: t0 - k*h, k = 1..npts; right: t0 + k*h, k = 0..npts-1).

    Samples on one side never touch the other piece, so a jump of r, r' or r'' at t0 shows up as
    a difference between the left and the right estimates.
    """
    k = np.arange(1, npts + 1) if side == "left" else np.arange(0, npts)
    s = -k * h if side == "left" else k * h
    y = np.asarray(f(t0 + s), dtype=float)
    c = np.polyfit(s, y, deg)  # highest power first
    return c[-1], c[-2], 2.0 * c[-3]


def _assert_c2_at(road, t0, scale, h=2e-4, rtol=1e-4):
    """r, r' and r'' agree from both sides of t0 to rtol times (r, r', r'') ``scale``."""
    left = _one_sided_derivatives(road, t0, h, "left")
    right = _one_sided_derivatives(road, t0, h, "right")
    for k, (a, b, sc) in enumerate(zip(left, right, scale)):
        assert abs(a - b) <= rtol * sc, (f"derivative {k} jumps at t = {t0}: left {a!r}, right {b!r} "
                                         f"(allowed {rtol * sc:.3g})")
    return left, right


# ---------------------------------------------------------------------------------------------
# ISO 8608
# ---------------------------------------------------------------------------------------------

_SUBPROCESS = textwrap.dedent("""
    import hashlib, sys
    import numpy as np
    from dobtune.model.road import ISO8608
    road = ISO8608(road_class="C", speed=20.0, seed=7, components=200)
    t = np.linspace(0.0, 5.0, 5001)
    n, a, ph = road.spectrum()
    for arr in (road(t), n, a, ph):
        sys.stdout.write(hashlib.sha256(np.ascontiguousarray(arr, dtype=float).tobytes()).hexdigest() + "\\n")
""")


def _digests(road, t):
    n, a, ph = road.spectrum()
    return [hashlib.sha256(np.ascontiguousarray(arr, dtype=float).tobytes()).hexdigest()
            for arr in (road(t), n, a, ph)]


def test_iso8608_same_seed_is_bit_identical_in_a_fresh_process(tmp_path):
    """r(t) on a grid and (n_i, a_i, phi_i) are bit-for-bit the same in another interpreter
    (no shared cache, another working directory) for the same parameters and seed."""
    t = np.linspace(0.0, 5.0, 5001)
    here = _digests(ISO8608(road_class="C", speed=20.0, seed=7, components=200), t)
    again = _digests(ISO8608(road_class="C", speed=20.0, seed=7, components=200), t)
    out = subprocess.run([sys.executable, "-c", _SUBPROCESS], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120, check=True)
    there = out.stdout.split()
    assert here == again
    assert here == there


def test_iso8608_different_seeds_differ_only_in_phase():
    t = np.linspace(0.0, 5.0, 2001)
    r0, r1 = ISO8608(seed=0), ISO8608(seed=1)
    n0, a0, p0 = r0.spectrum()
    n1, a1, p1 = r1.spectrum()
    np.testing.assert_array_equal(n0, n1)
    np.testing.assert_array_equal(a0, a1)
    assert np.all(p0 != p1)
    z0, z1 = r0(t), r1(t)
    # two independent profiles: their difference is of the size of the profiles themselves
    assert np.std(z0 - z1) > 0.5 * np.std(z0)


@pytest.mark.parametrize("road_class", ["B", "C"])
def test_iso8608_psd_matches_the_standard_per_octave(road_class):
    """Welch estimate of the one-sided PSD of ISO8608.profile(x), integrated over the 8 octaves
    [0.011*2^k, 0.011*2^(k+1)] (all inside [n_min, n_max] = [0.011, 2.83] cycles/m), against the
    integral of Gd(n0)*(n/n0)^-2 over the same octave: within 10 % per octave.

    Welch settings: spacing dx = 0.125 m (Nyquist 4 cycles/m > n_max), 2^18 samples (32.8 km),
    Hann window, segments of 2^17 samples (16.4 km, resolution 6.1e-5 cycles/m, about 5 bins
    between neighbouring sinusoids at the low end so that their windowed spectra do not
    overlap), 50 % overlap, no detrending, density scaling; the band power is the sum of the
    PSD bins with lo <= n < hi times the bin width.
    """
    road = ISO8608(road_class=road_class, speed=20.0, seed=3)
    dx, N = 0.125, 2**18
    x = np.arange(N) * dx
    z = np.concatenate([road.profile(x[i:i + 16384]) for i in range(0, N, 16384)])
    f, P = welch(z, fs=1.0 / dx, window="hann", nperseg=2**17, noverlap=2**16, detrend=False,
                 scaling="density", return_onesided=True)
    df = f[1] - f[0]
    gd0 = GD0[road_class]
    ratios = []
    for k in range(8):
        lo, hi = 0.011 * 2**k, 0.011 * 2 ** (k + 1)
        est = P[(f >= lo) & (f < hi)].sum() * df
        ref = gd0 * N0**2 * (1.0 / lo - 1.0 / hi)  # integral of Gd(n0)*(n/n0)^-2 over [lo, hi]
        ratios.append(est / ref)
    assert hi <= road.n_max
    assert np.all(np.abs(np.array(ratios) - 1.0) <= 0.10), ratios


def test_iso8608_time_profile_is_the_distance_profile_at_speed():
    """After the fade-in r(t) = z(v*t): the simulated road is the profile whose PSD is checked."""
    road = ISO8608(road_class="C", speed=15.0, seed=4, fade=0.5)
    t = np.linspace(0.5, 6.0, 3001)
    z = road.profile(road.speed * t)
    np.testing.assert_allclose(road(t), z, rtol=0, atol=1e-9 * np.max(np.abs(z)) + 1e-13)


def test_iso8608_fade_in_starts_at_zero_and_is_c2_at_its_breakpoint():
    road = ISO8608(road_class="C", speed=20.0, seed=5, fade=0.5)
    assert road.breakpoints == (0.5,)
    assert abs(float(road(0.0))) <= 1e-15
    # scales of r, r', r'' of the profile around t = fade (from the sinusoids themselves)
    n, a, _ = road.spectrum()
    w = 2 * np.pi * n * road.speed
    scale = (np.sqrt(0.5 * np.sum(a**2)), np.sqrt(0.5 * np.sum((a * w) ** 2)),
             np.sqrt(0.5 * np.sum((a * w**2) ** 2)))
    left, right = _assert_c2_at(road, 0.5, scale, h=1e-4, rtol=1e-3)
    # the estimator resolves what a C1-only fade would break: r''(fade) of the profile is not
    # small, so a fade that stopped at r'' continuity would be seen
    assert abs(right[2]) > 1e-2 * scale[2]
    # the car starts at rest on a level road: r' and r'' also vanish at t = 0
    d0 = _one_sided_derivatives(road, 0.0, 1e-4, "right")
    assert abs(d0[1]) <= 1e-3 * scale[1] and abs(d0[2]) <= 1e-2 * scale[2]


# ---------------------------------------------------------------------------------------------
# Smoothed step
# ---------------------------------------------------------------------------------------------

def test_smooth_step_reaches_its_height_and_is_c2():
    h, start, rise = 0.04, 0.3, 0.05
    road = SmoothStep(height=h, start=start, rise=rise)
    assert road.breakpoints == (start, start + rise)
    assert np.all(road(np.linspace(0.0, start, 50)) == 0.0)
    np.testing.assert_allclose(road(np.linspace(start + rise, 3.0, 50)), h, rtol=0, atol=1e-15)
    assert float(road(start + rise / 2)) == pytest.approx(h / 2, abs=1e-15)  # quintic: S(1/2) = 1/2
    inside = road(np.linspace(start, start + rise, 501))
    assert np.all(np.diff(inside) >= 0)
    # r' of the quintic peaks at 15/8*h/rise, r'' at 10/sqrt(3)*h/rise^2
    scale = (h, 15 / 8 * h / rise, 10 / math.sqrt(3) * h / rise**2)
    for bp in road.breakpoints:
        _assert_c2_at(road, bp, scale, h=2e-4, rtol=1e-4)


# ---------------------------------------------------------------------------------------------
# Sine sweep
# ---------------------------------------------------------------------------------------------

def test_sine_sweep_is_zero_outside_and_follows_its_linear_frequency():
    A, f0, f1, start, D = 0.01, 0.5, 20.0, 1.0, 10.0
    road = SineSweep(amplitude=A, f_start=f0, f_end=f1, start=start, duration=D, ramp=0.1)
    before = road(np.linspace(0.0, start, 200))
    after = road(np.linspace(start + D, start + D + 2.0, 200))
    assert np.all(before == 0.0) and np.all(after == 0.0)
    t = np.linspace(start, start + D, 1_000_001)  # 1e-5 s
    r = road(t)
    s = np.sign(r)
    i = np.nonzero(s[:-1] * s[1:] < 0)[0]
    tz = t[i] - r[i] * (t[i + 1] - t[i]) / (r[i + 1] - r[i])  # linear refinement
    # total phase is f0*D + (f1 - f0)*D/2 = 102.5 cycles -> 205 half periods, 204 interior crossings
    assert len(tz) == 204
    mid = 0.5 * (tz[1:] + tz[:-1])
    f_meas = 1.0 / (2.0 * np.diff(tz))
    f_ref = f0 + (f1 - f0) * (mid - start) / D
    np.testing.assert_allclose(f_meas, f_ref, rtol=1e-4)
    # the crossings span the sweep: the first half period is within 1.5 Hz of f_start (the
    # frequency rises 1.95 Hz/s), the last within 0.1 Hz of f_end
    assert f_meas[0] < f0 + 1.5 and f_meas[-1] > f1 - 0.1
    # full amplitude between the ramps
    middle = (t > start + 0.1 * D + 0.5) & (t < start + 0.9 * D - 0.5)
    assert np.max(np.abs(r[middle])) == pytest.approx(A, rel=1e-3)


@pytest.mark.parametrize("ramp", [0.1, 0.25, 0.5])
def test_sine_sweep_is_c2_at_every_breakpoint(ramp):
    """The amplitude ramps are C2 joins to zero at the start and end of the sweep and C2 joins
    to the full chirp (ramp = 0.5: one ramp up, one down, meeting in the middle)."""
    A, f0, f1, start, D = 0.01, 0.5, 5.0, 0.5, 4.0
    road = SineSweep(amplitude=A, f_start=f0, f_end=f1, start=start, duration=D, ramp=ramp)
    wmax = 2 * math.pi * f1
    tr = ramp * D
    scale = (A, A * (wmax + 2 / tr), A * (wmax + 2 / tr) ** 2)
    expected = sorted({start, start + tr, start + D - tr, start + D})
    assert list(road.breakpoints) == pytest.approx(expected)
    for bp in road.breakpoints:
        _assert_c2_at(road, bp, scale, h=1e-4, rtol=1e-4)


# ---------------------------------------------------------------------------------------------
# CSV table roads
# ---------------------------------------------------------------------------------------------

def _write(path, header, xs, zs):
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(header + "\n")
        for x, z in zip(xs, zs):
            fh.write(f"{x:.17g},{z:.17g}\n")
    return str(path)


#: interpolation tolerance for a 0.01 m, 1 Hz sine sampled at 200 points over 2 s (h = 0.01 s):
#: 1e-8 m = 1e-6 of the amplitude. A C2 cubic interpolant's error is O(h^4 * max|z''''|),
#: about 2e-12 m here in the interior; the margin covers the spline's end conditions.
CSV_ATOL = 1e-8


def test_csv_time_column_interpolates_a_smooth_function(tmp_path):
    t = np.linspace(0.0, 2.0, 200)
    z = 0.01 * np.sin(2 * np.pi * t)
    road = read_road_csv(_write(tmp_path / "road.csv", "time_s,height_m", t, z))
    assert isinstance(road, TableRoad)
    assert road.breakpoints == (0.0, 2.0)
    tt = np.linspace(0.0, 2.0, 4001)
    np.testing.assert_allclose(road(tt), 0.01 * np.sin(2 * np.pi * tt), rtol=0, atol=CSV_ATOL)
    # held at the first and last value outside the table
    np.testing.assert_allclose(road(np.array([2.5, 4.0])), z[-1], rtol=0, atol=1e-15)


def test_csv_distance_column_uses_the_speed(tmp_path):
    speed = 10.0
    x = np.linspace(0.0, 20.0, 200)  # m
    z = 0.01 * np.sin(2 * np.pi * x / 10.0)  # one cycle per 10 m = 1 Hz at 10 m/s
    road = read_road_csv(_write(tmp_path / "road.csv", "distance_m,height_m", x, z), speed=speed)
    assert road.breakpoints == pytest.approx((0.0, 2.0))
    tt = np.linspace(0.0, 2.0, 4001)
    np.testing.assert_allclose(road(tt), 0.01 * np.sin(2 * np.pi * tt), rtol=0, atol=CSV_ATOL)


def _csv(tmp_path, lines):
    p = tmp_path / "bad.csv"
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return str(p)


OK_ROWS = ["0,0", "1,0.01", "2,0.02", "3,0.0", "4,0.0"]


@pytest.mark.parametrize("lines, speed, key, words", [
    (["time_s,height_m", "0,0", "1,0", "1,0", "2,0", "3,0"], None, "row 4", "increasing"),
    (["time_s,height_m", "0,0", "1,0", "2,0", "1.5,0", "3,0"], None, "row 5", "increasing"),
    (["time_s,height_m", "0,0", "1,0", "2,nan", "3,0", "4,0"], None, "row 4", "finite"),
    (["time_s,height_m", "0,0", "inf,0", "2,0", "3,0", "4,0"], None, "row 3", "finite"),
    (["time_s,height_m", "0,0", "1,0", "2,abc", "3,0", "4,0"], None, "row 4", "numbers"),
    (["time_s,height_m", "0,0", "1,0", "2,0,5", "3,0", "4,0"], None, "row 4", "2 columns"),
    (["time,height", *OK_ROWS], None, "header", "time_s,height_m"),
    (["time_ms,height_m", *OK_ROWS], None, "header", "time_s,height_m"),
    (["time_s,height_mm", *OK_ROWS], None, "header", "time_s,height_m"),
    (["height_m,time_s", *OK_ROWS], None, "header", "time_s,height_m"),
    (["distance_m,height_m", *OK_ROWS], None, "speed", "speed"),
    (["distance_m,height_m", *OK_ROWS], -5.0, "speed", "speed"),
    (["time_s,height_m", "0,0", "1,0", "2,0"], None, None, "at least 4"),
    (["time_s,height_m"], None, None, "at least 4"),
], ids=["repeated-time", "decreasing-time", "nan", "inf", "text", "three-columns", "no-units",
        "wrong-time-unit", "wrong-height-unit", "swapped-columns", "distance-without-speed",
        "negative-speed", "three-rows", "header-only"])
def test_csv_errors_name_the_row(tmp_path, lines, speed, key, words):
    """Each bad file is an InputError (the CLI's exit-2 error) naming the file, the row (file
    line, header = 1) or key, and what was expected."""
    path = _csv(tmp_path, lines)
    with pytest.raises(InputError) as exc:
        read_road_csv(path, speed=speed)
    err = exc.value
    assert err.source == path
    if key is not None:
        assert err.key == key
    assert words in str(err)


@pytest.mark.parametrize("lines, key", [
    (["time_s,height_m", "0,0", "1,0", "", "2,nan", "3,0"], "row 5"),
    (["time_s,height_m", "0,0", "", "1,0", "0.5,0", "3,0", "4,0"], "row 5"),
], ids=["nan-after-blank-line", "decreasing-after-blank-line"])
def test_csv_error_rows_are_file_lines_after_blank_lines(tmp_path, lines, key):
    """The reader skips blank lines; the row it reports must still be the file's line."""
    with pytest.raises(InputError) as exc:
        read_road_csv(_csv(tmp_path, lines))
    assert exc.value.key == key


def test_csv_error_messages_show_the_numbers_as_written(tmp_path):
    """'found 1.0 after 2.0', not numpy reprs such as 'np.float64(1.0)'."""
    with pytest.raises(InputError) as exc:
        read_road_csv(_csv(tmp_path, ["time_s,height_m", "0,0", "2,0", "1,0", "3,0", "4,0"]))
    assert "np." not in str(exc.value) and "1" in str(exc.value.found) and "2" in str(exc.value.found)


# ---------------------------------------------------------------------------------------------
# Breakpoints and piecewise integration
# ---------------------------------------------------------------------------------------------

def _table_road():
    t = np.linspace(0.2, 1.8, 40)
    return TableRoad(tuple(t), tuple(0.01 * np.sin(2 * np.pi * t)), "inline")


ROADS = {
    "bump": Bump(),
    "iso8608": ISO8608(components=30),
    "step": SmoothStep(start=0.52, rise=0.03),
    "sweep": SineSweep(f_start=1.0, f_end=3.0, start=0.2, duration=1.5, ramp=0.2),
    "table": _table_road(),
}


@pytest.mark.parametrize("name", list(ROADS))
def test_intervals_cover_the_horizon_and_each_piece_is_the_road(name):
    road = ROADS[name]
    T = 2.0
    iv = road.intervals(0.0, T)
    assert iv[0][1] == 0.0 and iv[-1][2] == T
    for (_, _, b), (_, a, _) in zip(iv[:-1], iv[1:]):
        assert a == b
    edges = {a for _, a, _ in iv} | {b for _, _, b in iv}
    assert {bp for bp in road.breakpoints if 0.0 < bp < T} <= edges
    ts = ca.SX.sym("t")
    for i, a, b in iv:
        assert a < b
        piece = ca.Function("piece", [ts], [road.piece(i, ts)])
        tt = np.linspace(a, b, 13)[1:-1]
        vals = np.array([float(piece(x)) for x in tt])
        np.testing.assert_allclose(vals, road(tt), rtol=0, atol=1e-15)


def _passive_step_reference(hand_loop, car, road, T):
    """acc RMS of the hand-typed passive car (x' = A x + b r) on the step, by scipy DOP853 over
    the three smooth pieces, with the integral of acc^2 as an extra state."""
    loop = hand_loop(car, np.zeros(6))
    row, _ = loop.outputs["acc"]
    h, s, rise = road.height, road.start, road.rise

    def r(t):
        if t < s:
            return 0.0
        if t >= s + rise:
            return h
        u = (t - s) / rise
        return h * u**3 * (10 - 15 * u + 6 * u**2)

    def rhs(t, z):
        x = z[:-1]
        return np.append(loop.A @ x + loop.b * r(t), (row @ x) ** 2)

    z = np.zeros(loop.n + 1)
    for a, b in ((0.0, s), (s, s + rise), (s + rise, T)):
        sol = solve_ivp(rhs, (a, b), z, method="DOP853", rtol=1e-12, atol=1e-15)
        z = sol.y[:, -1]
    return math.sqrt(z[-1] / T)


def test_step_between_coarse_grid_points_is_not_stepped_over(paper_car, hand_loop):
    """The step rises inside (0.5, 0.75) s, between two points of a 0.25 s output grid. The
    simulator integrates piece by piece, so acc RMS (a quadrature) is the same as on a 1 ms grid
    to 1e-6 and agrees with the hand-typed car integrated by scipy to 1e-6."""
    road = SmoothStep(height=0.05, start=0.52, rise=0.03)
    loop = ClosedLoop(Design(paper_car, "passive"), road=road)
    coarse = SimOptions(t_end=2.0, dt=0.25, reltol=1e-10, abstol=1e-12)
    fine = SimOptions(t_end=2.0, dt=1e-3, reltol=1e-10, abstol=1e-12)
    grid = coarse.grid()
    assert not np.any((grid >= road.start) & (grid <= road.start + road.rise))
    traj = loop.simulate(Gains(), coarse)
    assert traj.stats["pieces"] == len(road.intervals(0.0, 2.0)) == 3  # one integration per piece
    m_coarse = compute_metrics(traj)
    m_fine = compute_metrics(loop.simulate(Gains(), fine))
    ref = _passive_step_reference(hand_loop, paper_car, road, 2.0)
    assert m_coarse["acc_rms"] > 0.1  # the step is seen (m/s^2)
    assert m_coarse["acc_rms"] == pytest.approx(m_fine["acc_rms"], rel=1e-6)
    assert m_coarse["acc_rms"] == pytest.approx(ref, rel=1e-6)


# ---------------------------------------------------------------------------------------------
# No road feature is stepped over (issue 9, part 0)
# ---------------------------------------------------------------------------------------------

#: the issue's road: flat until 1.0 s, then a 2 cm (1 - cos) bump to 1.3 s; T = 3 s
FLAT_BUMP = Bump(height=0.02, start=1.0, duration=0.3)


def _write_table(tmp_path, times, name="flat_bump.csv"):
    """A CSV sampling FLAT_BUMP at ``times``; heights from the closed form typed here."""
    t = np.asarray(times, dtype=float)
    h, s, d = FLAT_BUMP.height, FLAT_BUMP.start, FLAT_BUMP.duration
    z = np.where((t >= s) & (t < s + d), 0.5 * h * (1 - np.cos(2 * np.pi * (t - s) / d)), 0.0)
    path = tmp_path / name
    path.write_text("time_s,height_m\n" + "".join(f"{a:.17g},{b:.17g}\n" for a, b in zip(t, z)))
    return str(path)


def _assert_same_metrics(m, ref, rtol, scale):
    """Every metric within rtol, relative to the metric or (for zero ones) to ``scale``[unit]."""
    for k, v in ref.items():
        assert abs(m[k] - v) <= rtol * max(abs(v), scale.get(k, 0.0)), (k, m[k], v)


FLAT_BUMP_SCALES = {"force_peak": 1.0, "force_rms": 1.0}  # N: zero for the passive car


@pytest.mark.parametrize("spacing", ["uniform", "mixed"])
def test_flat_then_bump_csv_road_gives_the_analytic_roads_metrics(tmp_path, paper_car, exact_response,
                                                                  ref_metrics, hand_loop, spacing):
    """The flat-then-bump CSV road gives the same metrics as the equivalent analytic road, to 1e-3.

    The table samples the bump every 1 ms ('uniform', 3001 rows over [0, 3] s), or every 1 ms
    only over [0.9, 1.4] s with 0.1 s rows on the flat stretches ('mixed': three integrator
    pieces). Its C2 spline interpolant differs from the (1 - cos) bump by ~1e-9 m. References:
    the analytic Bump through the same code, and the exact response of the hand-typed passive
    car (expm of the exosystem-augmented loop, conftest). Before the fix the table gave
    acc_rms = 0 (CVODES stepped from rest across the bump in one step)."""
    from dobtune.sim.evaluation import evaluate

    if spacing == "uniform":
        times = np.linspace(0.0, 3.0, 3001)
    else:
        times = np.concatenate([np.linspace(0.0, 0.9, 10)[:-1], np.linspace(0.9, 1.4, 501),
                                np.linspace(1.4, 3.0, 17)[1:]])
    road = read_road_csv(_write_table(tmp_path, times))
    if spacing == "mixed":
        assert road.breakpoints == pytest.approx((0.0, 0.9, 1.4, 3.0))
        assert [road.max_step(i) for i in range(5)] == pytest.approx([math.inf, 0.1, 1e-3, 0.1, math.inf])
    options = SimOptions(t_end=3.0)
    table = evaluate("passive", vehicle=paper_car, road=road, options=options)
    analytic = evaluate("passive", vehicle=paper_car, road=FLAT_BUMP, options=options)
    assert table.realizable and analytic.realizable
    assert table.metrics["acc_rms"] > 0.3  # m/s^2: the bump is seen
    _assert_same_metrics(table.metrics, analytic.metrics, 1e-3, FLAT_BUMP_SCALES)
    _, sig, integ = exact_response(hand_loop(paper_car, np.zeros(6)), FLAT_BUMP.height, FLAT_BUMP.start,
                                   FLAT_BUMP.duration, options.grid(), nodes=16)
    _assert_same_metrics(table.metrics, ref_metrics(sig, integ, 3.0), 1e-3, FLAT_BUMP_SCALES)


def test_verification_run_does_not_share_a_stepped_over_feature(tmp_path, paper_car):
    """A table road with the old blind spot (no step bound) gives zero response from rest; the
    verification run bounds its step by half the knot spacing on every piece, sees the bump,
    and the design is refused instead of being reported as verified."""
    from dobtune.sim.metrics import assess

    class Blind(TableRoad):
        def max_step(self, i):
            return math.inf

    good = read_road_csv(_write_table(tmp_path, np.linspace(0.0, 3.0, 3001)))
    blind = Blind(good.times, good.heights, good.source, good.sha256)
    assert blind.shortest_feature == pytest.approx(1e-3)  # from the knots, not from max_step
    loop = ClosedLoop(Design(paper_car, "passive"), road=blind)
    traj = loop.simulate(Gains(), SimOptions(t_end=3.0))
    assert compute_metrics(traj)["acc_rms"] < 1e-6  # stepped over: the blind spot itself
    a = assess(loop, Gains(), SimOptions(t_end=3.0))
    assert not a.realizable and "tightened" in a.reason
    assert a.check["max_step"] == pytest.approx(5e-4)


@pytest.mark.parametrize("name", list(ROADS))
def test_every_road_bounds_the_step_where_it_varies(name):
    """On every piece where r is not constant the step bound resolves r: r sampled every bound
    and linearly interpolated stays within a quarter of r's range on the piece of r itself
    (sampled 200x finer), so no feature fits between two steps. Constant pieces (r the same at
    64 points inside) may be unbounded."""
    road = ROADS[name]
    for i, a, b in road.intervals(0.0, 3.0):
        if np.ptp(road(np.linspace(a, b, 66)[1:-1])) == 0.0:
            continue
        h = road.max_step(i)
        assert math.isfinite(h) and h > 0, (name, i, h)
        coarse = np.append(np.arange(a, b, h), b)
        fine = np.linspace(a, b, 200 * coarse.size)
        r = road(fine)
        err = np.max(np.abs(np.interp(fine, coarse, road(coarse)) - r))
        assert err <= 0.25 * np.ptp(r), (name, i, h, err, np.ptp(r))
