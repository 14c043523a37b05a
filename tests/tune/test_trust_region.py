"""The trust region of tuning through an implementation (SampledTranscription.trust_region) on a
problem whose every round has a closed-form answer: a separable convex quadratic, whose minimiser
in a box is the unconstrained minimiser clipped to the box (exact)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from dobtune.tune.results import StartResult
from dobtune.tune.sampled import TRUST_RADIUS, TRUST_RADIUS_MAX, TRUST_ROUNDS, SampledTranscription


class QuadraticNLP:
    """min |w - target|^2 in the box [-20, 20]^n; w = theta (the decision variables are the gains).
    Each round is solved exactly: the target clipped to the round's box. Rounds are recorded."""

    def __init__(self, target):
        self.target = np.asarray(target, dtype=float)
        n = self.target.size
        self.lbx, self.ubx, self.index = np.full(n, -20.0), np.full(n, 20.0), np.arange(n)
        self.settings = SimpleNamespace(max_iter=1000)
        self.boxes = []

    def to_w(self, values):
        return np.asarray(values, dtype=float)

    def solve_start(self, theta, deadline=None, box=None):
        self.boxes.append(box)
        w = np.clip(self.target, box[0], box[1])
        return StartResult(status="Solve_Succeeded", objective=float(np.sum((w - self.target) ** 2)), iterations=3,
                           seconds=0.0, violation=0.0, gains=list(w), start=list(theta))


def test_a_far_optimum_is_reached_by_expanding_boxes():
    # 8.5 units away along one coordinate: boxes of half-width 1, 2, 2, 2, 2 (doubled after each
    # round that improves on its face, up to TRUST_RADIUS_MAX) reach it in the 5th round (ends at 1,
    # 3, 5, 7, then 8.5 inside its box); boxes that never grew would take 9 rounds
    assert (TRUST_RADIUS, TRUST_RADIUS_MAX, TRUST_ROUNDS) == (1.0, 2.0, 12)
    nlp = QuadraticNLP([8.5, 0.3])
    res = SampledTranscription.trust_region(None, nlp, np.zeros(2), None)
    np.testing.assert_allclose(res.gains, [8.5, 0.3], rtol=0, atol=1e-12)
    assert res.objective <= 1e-24 and res.status == "Solve_Succeeded"
    widths = [float(hi[0] - lo[0]) / 2 for lo, hi in nlp.boxes]
    np.testing.assert_allclose(widths, [1.0, 2.0, 2.0, 2.0, 2.0], rtol=0, atol=1e-12)
    assert res.iterations == 3 * len(nlp.boxes)


def test_an_optimum_inside_the_first_box_takes_one_round():
    nlp = QuadraticNLP([0.2, -0.4])
    res = SampledTranscription.trust_region(None, nlp, np.zeros(2), None)
    np.testing.assert_allclose(res.gains, [0.2, -0.4], rtol=0, atol=1e-12)
    assert len(nlp.boxes) == 1
