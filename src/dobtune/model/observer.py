"""Disturbance observers for the two road channels of eq. (5).

Channel j acts on state y_(2j): d1 through Kt on y2, d2 through g4r on y4.
"""
from __future__ import annotations

import casadi as ca

from dobtune.errors import InputError

OBSERVERS = ("nominal", "printed")
_ROWS = (1, 3)  # 0-based rows of y2 and y4


class Observer:
    """Nonlinear disturbance observer with internal state p (2 entries).

    Parameters
    ----------
    vehicle : Vehicle
        The car the observer is designed for (nominal parameters).
    kind : {'nominal', 'printed'}
        ``nominal``: the standard observer of docs/design.md 2.1, gain l_j = lambda_j/g_jr,
        d_hat_j = p_j + l_j*y_(2j), p_j' = -l_j*(f_(2j) + g_(2j)*u + g_jr*d_hat_j), so that
        d_hat_j' = lambda_j*(d_j - d_hat_j) (paper eq. 9).
        ``printed``: paper eq. (8) as printed, d_hat_j = lambda_j*(y_(2j) - p_j),
        p_j' = f_(2j) + g_(2j)*u + g_jr*d_hat_j. It gives d_hat_j' = lambda_j*g_jr*(d_j - d_hat_j);
        g_2r = g4r < 0, so the second estimate diverges. Kept only to show that.
    """

    def __init__(self, vehicle, kind="nominal"):
        if kind not in OBSERVERS:
            raise InputError(key="observer", expected=" | ".join(OBSERVERS), found=repr(kind))
        self.vehicle, self.kind = vehicle, kind
        A, B, E = vehicle.matrices()
        self._f = [A[r] for r in _ROWS]
        self._g = [float(B[r, 0]) for r in _ROWS]
        self._gr = [float(E[r, j]) for j, r in enumerate(_ROWS)]

    nx = 2

    def _known(self, j, y, u, dhat_j):
        f = sum(float(a) * y[i] for i, a in enumerate(self._f[j]) if a != 0)
        return f + self._g[j] * u + self._gr[j] * dhat_j

    def estimate(self, y, p, lam):
        """d_hat (2-vector) from plant state y, observer state p and gains lam = [lambda1, lambda2]."""
        out = []
        for j, r in enumerate(_ROWS):
            if self.kind == "nominal":
                out.append(p[j] + lam[j] / self._gr[j] * y[r])
            else:
                out.append(lam[j] * (y[r] - p[j]))
        return ca.vertcat(*out)

    def dynamics(self, y, p, u, lam):
        """p' as a CasADi expression."""
        dhat = self.estimate(y, p, lam)
        out = []
        for j in range(2):
            known = self._known(j, y, u, dhat[j])
            out.append(-lam[j] / self._gr[j] * known if self.kind == "nominal" else known)
        return ca.vertcat(*out)
