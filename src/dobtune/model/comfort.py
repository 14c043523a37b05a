"""ISO 2631-1 frequency weighting Wk (vertical whole-body vibration) as a linear filter.

Wk = H_h * H_l * H_t * H_s (ISO 2631-1:1997, Annex A), with
band limiting  H_h = s^2/(s^2 + sqrt(2)*w1*s + w1^2)              f1 = 0.4 Hz
               H_l = 1/(1 + sqrt(2)*s/w2 + (s/w2)^2)              f2 = 100 Hz
a-v transition H_t = (1 + s/w3)/(1 + s/(Q4*w4) + (s/w4)^2)        f3 = f4 = 12.5 Hz, Q4 = 0.63
upward step    H_s = (1 + s/(Q5*w5) + (s/w5)^2)/(1 + s/(Q6*w6) + (s/w6)^2) * (w5/w6)^2
                                                                  f5 = 2.37 Hz, Q5 = 0.91,
                                                                  f6 = 3.35 Hz, Q6 = 0.91
The filter is appended to the closed loop as 8 states, so the weighted RMS (`acc_wk_rms`)
comes from a quadrature and differentiates like every other metric.
"""
from __future__ import annotations

import math

import numpy as np

WK = {"f1": 0.4, "f2": 100.0, "f3": 12.5, "f4": 12.5, "Q4": 0.63,
      "f5": 2.37, "Q5": 0.91, "f6": 3.35, "Q6": 0.91}


def _section(num, den):
    """(A, B, C, D) of (num[0] s^2 + num[1] s + num[2]) / (s^2 + den[1] s + den[2]), den[0] = 1."""
    b0, b1, b2 = num
    _, a1, a2 = den
    A = np.array([[0.0, 1.0], [-a2, -a1]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[b2 - a2 * b0, b1 - a1 * b0]])
    D = np.array([[b0]])
    return A, B, C, D


def _series(first, second):
    """State-space of ``second`` driven by ``first`` (u -> first -> second -> y)."""
    A1, B1, C1, D1 = first
    A2, B2, C2, D2 = second
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.block([[A1, np.zeros((n1, n2))], [B2 @ C1, A2]])
    B = np.vstack([B1, B2 @ D1])
    C = np.hstack([D2 @ C1, C2])
    D = D2 @ D1
    return A, B, C, D


def wk_filter(p=None):
    """(A, B, C, D) of the Wk weighting, input body acceleration, output weighted acceleration."""
    p = dict(WK, **(p or {}))
    w = {k: 2 * math.pi * p[f"f{k}"] for k in range(1, 7)}
    r2 = math.sqrt(2.0)
    hh = _section((1.0, 0.0, 0.0), (1.0, r2 * w[1], w[1] ** 2))
    hl = _section((0.0, 0.0, w[2] ** 2), (1.0, r2 * w[2], w[2] ** 2))
    # H_t: (1 + s/w3)/(1 + s/(Q4 w4) + s^2/w4^2), multiplied through by w4^2
    ht = _section((0.0, w[4] ** 2 / w[3], w[4] ** 2), (1.0, w[4] / p["Q4"], w[4] ** 2))
    # H_s: numerator and denominator multiplied by w5^2 and w6^2; the gain (w5/w6)^2 cancels
    hs = _section((1.0, w[5] / p["Q5"], w[5] ** 2), (1.0, w[6] / p["Q6"], w[6] ** 2))
    sys = hh
    for nxt in (ht, hs, hl):
        sys = _series(sys, nxt)
    return sys


def wk_magnitude(f, p=None):
    """|Wk(j*2*pi*f)| of the state-space filter, numpy (f in Hz)."""
    A, B, C, D = wk_filter(p)
    out = []
    for fi in np.atleast_1d(np.asarray(f, dtype=float)):
        s = 2j * math.pi * fi
        out.append(abs((C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D)[0, 0]))
    return np.array(out)
