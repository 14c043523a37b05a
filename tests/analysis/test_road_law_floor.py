"""Where the proposed law's loop-crossover floor comes from (docs/road-law.md, "Where the floor
comes from").

References (closed forms, independent of the code):
* with every c_i equal to c and eps = inf, the recursion's error chain in design time is
  -c/omega*I + J, J the 4-path's skew matrix (1 above the diagonal, -1 below), so its poles in
  physical time are exactly -c +- 2j*omega*cos(k*pi/5), k = 1, 2 (the path graph's spectrum);
  they are poles of the loop (block triangular, docs/design.md section 8);
* as c -> 0 those poles reach the imaginary axis, where L(j w) = -1: the loop crosses unity at
  2*cos(pi/5)*omega with a phase margin that vanishes. The distance of both from their limits is
  O(c/omega) (measured 3e-5 and 0.01 deg at c = 1e-3 1/s); the tolerances, 1e-4 and 0.05 deg,
  leave a factor of 4-5.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from dobtune.analysis.implementation import Implementation, ImplementedLoop
from dobtune.model.design import Design, FamilyGains
from dobtune.sim.simulate import ClosedLoop

C = 1e-3   # 1/s: every c_i


def _design(car, omega):
    gains = FamilyGains("dobc-reference", dict(
        c1=C, c2=C, c3=C, c4=C, lambda1=20.0, lambda2=20.0, eps1=math.inf, eps2=math.inf,
        k_ref=car.Ka, c_ref=car.Ca, c_sky_ref=1.0, c_gnd_ref=1.0))
    return Design(car, "dobc-reference", "scaled", omega=omega), gains


@pytest.mark.parametrize("omega", [None, 40.0], ids=["car", "40"])
def test_error_chain_poles_are_the_path_graphs(paper_car, omega):
    d, g = _design(paper_car, omega)
    w = d.coordinates.omega
    poles = np.linalg.eigvals(ClosedLoop(d).closed_loop_matrix(g))
    for k in (1, 2):
        for sign in (1, -1):
            expect = -C + sign * 2j * w * math.cos(k * math.pi / 5)
            assert np.min(np.abs(poles - expect)) < 1e-7 * abs(expect)


@pytest.mark.parametrize("omega", [None, 40.0], ids=["car", "40"])
def test_loop_crossover_floor_is_golden_ratio_times_omega(paper_car, omega):
    d, g = _design(paper_car, omega)
    w = d.coordinates.omega
    m = ImplementedLoop(d, g, Implementation()).margins()
    floor = 2 * math.cos(math.pi / 5) * w
    i = int(np.argmin([abs(x - floor) for x in m["gain_crossovers"]]))
    assert m["gain_crossovers"][i] == pytest.approx(floor, rel=1e-4)
    assert abs(m["phase_margins"][i]) < 0.05


def test_high_frequency_loop_gain_is_the_trace(paper_car):
    """|L(j w)|*w -> |K B| = |sum (c_i + c_hat_i) - Ca (1/Mb + 1/Mus)|: one input, so K B is the
    change of the closed loop's trace (the observer's and the reference car's poles appear on both
    sides). The gains of road_law_reference.yaml (dobc-reference); at w = 1e5 rad/s the next term, O(1/w^2), is below 1e-5
    of it (1e-5 measured at 1e4 rad/s), so 1e-4."""
    from dobtune.study.designs import load_design_file
    import os
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    df = load_design_file(os.path.join(root, "configs", "designs", "road_law_reference.yaml"))
    d, g = df.design(), df.gains_object()
    v = d.vector(g)
    chat = np.array(d.aux(v)).ravel() * d.coordinates.omega
    expect = v[:4].sum() + chat.sum() - paper_car.Ca * (1 / paper_car.Mb + 1 / paper_car.Mus)
    w = 1e5
    got = abs(ImplementedLoop(d, g, Implementation()).loop_transfer(w)[0]) * w
    assert got == pytest.approx(abs(expect), rel=1e-4)
