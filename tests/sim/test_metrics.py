"""Metrics and the realizability verdict (metrics.py, evaluation.py).

References: docs/design.md 2.6 (the paper's dobc gains compound to c_hat = 9.025e12, ~7e38, ~4e116 and
closed-loop gains above 1e160), the hand closed form of the second auxiliary gain, and the exact
LTI response / spectrum of a computable scaled design.
"""
from __future__ import annotations

import re

import numpy as np
import pytest

from dobtune.model.design import Gains
from dobtune.sim.evaluation import evaluate
from dobtune.sim.metrics import METRIC_NAMES

_NUMBER = re.compile(r"[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")


@pytest.fixture(scope="module")
def paper_dobc_physical():
    return evaluate("dobc", Gains(), "physical")


def test_paper_dobc_physical_refused(paper_dobc_physical):
    ev = paper_dobc_physical
    a = ev.assessment
    assert ev.realizable is False and a.realizable is False
    assert ev.metrics is None and a.metrics is None
    gmax = a.diagnostics.max_abs_gain
    assert gmax > 1e160  # docs/design.md 2.6
    reason = a.reason
    assert isinstance(reason, str) and reason.count("\n") == 0
    # the reason states the gain magnitude (to the 3 digits a reader needs) ...
    numbers = [float(s) for s in _NUMBER.findall(reason)]
    assert any(abs(x - gmax) <= 5e-3 * gmax for x in numbers), reason
    # ... and points to the scaled coordinates
    assert "scaled" in reason
    # no poles are claimed for a loop whose matrix is rounding noise
    assert a.diagnostics.stable is None


def test_paper_dobc_physical_aux_gains(paper_car, paper_dobc_physical):
    """c_hat(z2) = Kt^2/(4*0.001) = 9.025e12 exactly; c_hat(M) = (gamma2*Kt + Kt*lambda1)^2/(4 eps1)
    with gamma2 = c1 + c2 + c_hat(z2) (~7e38, docs/design.md 2.6); c_hat(P) ~ 4e116 (docs/design.md 2.6)."""
    d = paper_dobc_physical.loop.design
    aux = np.array(d.aux(Gains().vector())).ravel()
    Kt = paper_car.Kt
    assert aux[0] == pytest.approx(Kt**2 / (4 * 0.001), rel=1e-13)
    assert aux[0] == pytest.approx(9.025e12, rel=1e-13)
    gamma2 = 40.0 + 40.0 + Kt**2 / (4 * 0.001)
    assert aux[1] == pytest.approx((gamma2 * Kt + Kt * 200.0) ** 2 / (4 * 0.001), rel=1e-12)
    assert 6.5e38 <= aux[1] < 7.5e38  # "about 7e38"
    assert 3.5e116 <= aux[2] < 4.5e116  # "about 4e116"


def test_computable_scaled_design_passes_check(paper_car, hand_loop, exact_response, ref_metrics,
                                               az_matrix):
    gains = Gains((40.0,) * 4, (200.0, 200.0), (1.0, 1.0))
    ev = evaluate("dobc", gains, "scaled")
    a = ev.assessment
    assert ev.realizable is True and a.reason is None
    assert a.check["max_relative_difference"] < 1e-5
    assert ev.theorem_conditions is True  # 200/51.73 = 3.87 > 3*1 and > 1
    # diagnostics against the spectral reference eig(A_z)*omega U {-lambda1, -lambda2}
    d = ev.loop.design
    w = d.coordinates.omega
    ch = np.array(d.aux(gains.vector())).ravel()
    ref_poles = np.concatenate([np.linalg.eigvals(az_matrix(gains.c, ch, w)) * w, [-200.0, -200.0]])
    diag = a.diagnostics
    assert diag.stable is True
    assert diag.fastest_pole == pytest.approx(np.abs(ref_poles.real).max(), rel=1e-8)
    assert diag.slowest_pole == pytest.approx(np.abs(ref_poles.real).min(), rel=1e-8)
    K = d.gain_matrix(gains)
    assert diag.max_abs_gain == pytest.approx(np.abs(K).max(), rel=1e-15)
    assert diag.max_abs_gain < 1e12
    # metrics against the exact LTI response (default tolerances reltol 1e-8: 1e-6 relative)
    hl = hand_loop(paper_car, K, gains.lam, observer=True)
    _, sig, integ = exact_response(hl, 0.05, 0.5, 0.25, np.linspace(0.0, 3.0, 3001), nodes=16)
    ref = ref_metrics(sig, integ, 3.0)
    assert set(ev.metrics) == set(METRIC_NAMES)
    for k in METRIC_NAMES:
        assert ev.metrics[k] == pytest.approx(ref[k], rel=1e-6), k


def test_passive_metrics_exact(passive_reference):
    ev = evaluate("passive")
    assert ev.realizable is True
    assert ev.theorem_conditions is None
    assert ev.assessment.check["max_relative_difference"] < 1e-5
    for k in METRIC_NAMES:
        if passive_reference[k] == 0.0:
            assert ev.metrics[k] == 0.0
        else:
            assert ev.metrics[k] == pytest.approx(passive_reference[k], rel=1e-6), k


def test_unstable_design_refused(paper_car):
    """Printed observer: unstable, so refused, with the diverging pole +lambda2*Kt/Mus named."""
    gains = Gains((40.0,) * 4, (200.0, 200.0), (1.0, 1.0))
    ev = evaluate("dobc", gains, "scaled", observer="printed")
    assert ev.realizable is False and ev.metrics is None
    assert ev.assessment.diagnostics.stable is False
    pole = 200.0 * paper_car.Kt / paper_car.Mus
    numbers = [float(s) for s in _NUMBER.findall(ev.assessment.reason)]
    assert any(abs(x - pole) <= 1e-3 * pole for x in numbers), ev.assessment.reason
