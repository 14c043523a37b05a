"""The suspension-travel RMS requirement (``Limits.travel_rms``, ``tune --travel-rms-limit``):
its NLP row on the ideal loop and through an implementation against independent computations.

References: for the ideal loop, the car driven by a white road velocity (waviness 2, an
unlimited band) by the continuous Lyapunov equation (scipy.linalg.solve_continuous_lyapunov);
through `typical`, the sampled loop's periodic steady state on every harmonic node of the road,
solved in numpy complex arithmetic with the signal integrated over the sample by Simpson's rule
on sub-step matrix exponentials (not the tool's modal closed forms), plus the sensor noise by
scipy.linalg.solve_discrete_lyapunov on the loop matrices.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla

from dobtune.analysis.frequency import quadrature
from dobtune.analysis.frequency import LinearModel, judge
from dobtune.analysis.implementation import PERF_SIGNALS, PRESETS, ImplementedLoop
from dobtune.analysis.response import OUTPUTS
from dobtune.model.design import Gains
from dobtune.model.road import ISO8608, ISO8608_GD0, ISO8608_N0, Bump
from dobtune.sim.simulate import ClosedLoop
from dobtune.tune import Limits, SolverSettings, TuningProblem
from dobtune.tune.nlp import TuningNLP
from dobtune.tune.sampled import ImplementedTuning

ROAD = ISO8608(road_class="C", speed=20.0)
#: a design that runs through `typical` (the default dobc tuning through it, rounded)
SOFT = Gains((0.5, 0.5, 34.09, 177.8), (13.66, 1.0), (1000.0, 16.12))
LIMIT = 0.02


def _row(nlp, name, gains):
    """The value of the row group ``name`` of the NLP at ``gains`` (a full family vector)."""
    w = nlp.to_w(np.asarray(gains, dtype=float)[nlp.index])
    _, g = nlp.evaluate_fg(w)
    g = np.asarray(g, dtype=float).ravel()
    rows = [(s, n) for grp, s, n in nlp.groups if grp == name]
    assert len(rows) == 1, nlp.groups
    s, n = rows[0]
    return g[s:s + n]


def _simpson_gram(Fa, c, T, steps=64):
    """int_0^T expm(Fa s)^H c^H c expm(Fa s) ds by Simpson's rule on ``steps`` sub-steps."""
    E = sla.expm(Fa * T / steps)
    wts = np.full(steps + 1, 2.0)
    wts[1::2], wts[0], wts[-1] = 4.0, 1.0, 1.0
    row, W = c.astype(complex), 0.0
    for k in range(steps + 1):
        W = W + wts[k] * np.outer(row.conj(), row)
        row = row @ E
    return W * (T / steps) / 3


def _sampled_travel_ms(L):
    """The road's and the noise's stationary mean square of the travel of the numpy sampled loop
    ``L`` (see the module docstring), m^2."""
    nxc, nz = L.nxc, L.nxc + 1
    P, Y, M = L.plant_matrices.P, L.plant_matrices.Y, L.plant_matrices.M
    idx = L.loop_index
    n = len(idx)
    J = L.J[np.ix_(idx, idx)]
    Gn = (L.Sm + np.outer(L.Su, L.Um))[idx]
    jr = Gn @ M[:, nxc + 1]
    F0 = np.zeros((nz, nz))
    F0[:nxc, :nxc], F0[:nxc, nxc] = P[:, :nxc], P[:, nxc]
    E0 = np.zeros(nz)
    E0[:nxc] = P[:, nxc + 1]
    i = PERF_SIGNALS.index("travel")
    c, cr = Y[i, :nz], Y[i, nxc + 1]
    T = L.T
    f, w = quadrature(ROAD)
    road = 0.0
    for om, wt in zip(2 * np.pi * f, w):
        Fa = np.zeros((nz + 1, nz + 1), dtype=complex)
        Fa[:nz, :nz], Fa[:nz, nz], Fa[nz, nz] = F0, E0, 1j * om
        G = sla.expm(Fa * T)
        Phi = np.eye(n, dtype=complex)
        Phi[:nz, :nz] = G[:nz, :nz]
        g = np.zeros(n, dtype=complex)
        g[:nz] = G[:nz, nz]
        Xb = np.linalg.solve(np.exp(1j * om * T) * np.eye(n) - Phi @ J, Phi @ jr + g)
        v = np.append((J @ Xb + jr)[:nz], 1.0)
        road += wt * (v.conj() @ _simpson_gram(Fa, np.append(c, cr), T) @ v).real / T
    a, b = L.noise_filters()
    nm = a.size
    Phi = np.eye(n)
    Phi[:nz, :nz] = sla.expm(F0 * T)
    A = np.block([[Phi @ J, Phi @ Gn], [np.zeros((nm, n)), np.diag(a)]])
    Q = np.zeros((n + nm, n + nm))
    Q[n:, n:] = np.diag(b ** 2)
    Pc = sla.solve_discrete_lyapunov(A, Q)
    C = np.hstack([J, Gn])[:nz]
    W = _simpson_gram(F0.astype(complex), c, T).real
    noise = float(np.sum((C.T @ W @ C) * Pc)) / T
    return road, noise


def test_travel_rms_row_through_typical_against_an_independent_lifting():
    """The NLP's travel-RMS row (stationary, through `typical`, noise on) at a design that runs
    there, times the limit, equals the independent lifted solution and discrete Lyapunov noise.
    Simpson on 64 sub-steps of the smooth flow is exact to ~1e-10 relative; the solves are
    well conditioned (spectral radius below 0.99): 1e-6."""
    pb = TuningProblem(controller="dobc", road=ROAD, stationary=True, theorem=False,
                       weights=(("acc_wk_rms", 1.0),), limits=Limits(travel_rms=LIMIT))
    nlp = ImplementedTuning(PRESETS["typical"], mass_range=0.0)(pb, SolverSettings(starts=0))
    vec = np.array(nlp.design.loop_vector(SOFT), dtype=float)
    got = float(_row(nlp, "susp_travel_rms", vec)[0]) * LIMIT
    L = ImplementedLoop(nlp.design, SOFT, PRESETS["typical"], Bump())
    assert L.stable()
    road, noise = _sampled_travel_ms(L)
    assert noise > 1e-3 * road  # the noise part is exercised
    ref = math.sqrt(road + noise)
    assert abs(got - ref) <= 1e-6 * ref


def test_travel_rms_row_on_the_ideal_loop_against_lyapunov():
    """The ideal loop's stationary travel-RMS row on a road of waviness 2 whose band is wide
    (1e-4 to 50 cycles/m) against the unlimited band's Lyapunov solution: the band's ends leave
    out a fraction ~n/n_corner of the travel's variance at each end (the travel vanishes at
    zero frequency and rolls off above wheel hop), measured below 0.3% here: 1%."""
    road = ISO8608(road_class="C", speed=20.0, n_min=1e-4, n_max=50.0)
    pb = TuningProblem(controller="skyhook-groundhook", road=road, stationary=True,
                       weights=(("acc_wk_rms", 1.0),), limits=Limits(travel_rms=LIMIT))
    nlp = TuningNLP(pb, SolverSettings(starts=0))
    base = pb.base_vector()
    got = float(_row(nlp, "susp_travel_rms", base)[0]) * LIMIT
    e = judge("skyhook-groundhook", pb.family.gains_from_vector(base), pb.coordinates)
    m = LinearModel.of(ClosedLoop(e.loop.design, road=road, weighting="wk"), e.gains)
    # road velocity white with one-sided PSD G = 4 pi^2 Gd(n0) n0^2 v: state x~ = x + A^-1 B r
    G = 4 * math.pi ** 2 * ISO8608_GD0["C"] * ISO8608_N0 ** 2 * 20.0
    Bt = np.linalg.solve(m.A, m.B)
    Pc = sla.solve_continuous_lyapunov(m.A, -(Bt @ Bt.T) * (G / 2))
    k = list(OUTPUTS).index("travel")
    ref = math.sqrt(float(m.C[k] @ Pc @ m.C[k]))
    assert abs(got - ref) <= 1e-2 * ref


def test_study_and_cli_take_the_travel_rms_limit(tmp_path, capsys):
    """`limits.travel_rms` of a study reaches the tuned point's problem (and its hash); the CLI's
    `--travel-rms-limit` refuses a non-positive value in one line (exit 2)."""
    from dobtune.cli import main
    from dobtune.study import load_study

    body = ("name: trms\nscenarios:\n  - name: rough\n    road: {type: iso8608, road_class: C, speed: 20.0}\n"
            "controllers:\n  - {name: sky, type: skyhook, tune: {}}\n"
            "limits: {stationary: true, travel_rms: 0.012}\n")
    path = tmp_path / "trms.yaml"
    path.write_text(body)
    pt = load_study(str(path)).points()[0]
    assert pt.objects["problem"].limits.travel_rms == 0.012
    path.write_text(body.replace("travel_rms: 0.012", "travel_rms: 0.013"))
    assert load_study(str(path)).points()[0].hash != pt.hash
    assert main(["tune", "--travel-rms-limit", "0", "--controller", "skyhook"]) == 2
    assert "--travel-rms-limit" in capsys.readouterr().err
