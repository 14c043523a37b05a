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


class ConstrainedNLP(QuadraticNLP):
    """min |w|^2 subject to w[0] >= 1, each round solved exactly in its box: the constrained
    minimiser (1, 0) when the box reaches w[0] = 1, else the least violating point of the box
    (its upper face in w[0]), with violation 1 - w[0]."""

    def solve_start(self, theta, deadline=None, box=None):
        self.boxes.append(box)
        w = np.clip(np.zeros(self.target.size), box[0], box[1])
        w[0] = min(max(1.0, box[0][0]), box[1][0])
        viol = max(0.0, 1.0 - w[0])
        return StartResult(status="Solve_Succeeded" if viol == 0 else "Infeasible_Problem_Detected",
                           objective=float(np.sum(w ** 2)), iterations=3, seconds=0.0, violation=viol,
                           gains=list(w), start=list(theta))


def _infeasible_start(theta, violation):
    return StartResult(status="start kept (infeasible)", objective=float(np.sum(np.square(theta))), iterations=0,
                       seconds=0.0, violation=violation, gains=list(theta), start=list(theta))


def test_an_infeasible_start_is_ranked_by_violation_until_feasible():
    # from w = (-1.5, 0.5), violation 2.5: the first box (half-width 1) reaches w0 = -0.5, less
    # violating (1.5) and on its face, so the next box is twice as wide and reaches the
    # constrained minimiser (1, 0) inside it
    nlp = ConstrainedNLP([0.0, 0.0])
    theta0 = np.array([-1.5, 0.5])
    res = SampledTranscription.trust_region(None, nlp, theta0, None, start=_infeasible_start(theta0, 2.5))
    np.testing.assert_allclose(res.gains, [1.0, 0.0], rtol=0, atol=1e-12)
    assert res.feasible and res.converged and len(nlp.boxes) == 2
    np.testing.assert_allclose([float(hi[0] - lo[0]) / 2 for lo, hi in nlp.boxes], [1.0, 2.0], rtol=0, atol=1e-12)


def test_an_infeasible_start_is_kept_when_no_round_lowers_its_violation():
    class Worse(ConstrainedNLP):
        def solve_start(self, theta, deadline=None, box=None):
            res = super().solve_start(theta, deadline, box)
            res.violation = 10.0  # every round ends more violating than the start
            return res
    nlp = Worse([0.0, 0.0])
    theta0 = np.array([-1.5, 0.5])
    start = _infeasible_start(theta0, 2.5)
    res = SampledTranscription.trust_region(None, nlp, theta0, None, start=start)
    assert res is start and res.gains == [-1.5, 0.5]
    # the box halves after every round that does not improve, down to TRUST_RADIUS_MIN
    assert len(nlp.boxes) == 6
