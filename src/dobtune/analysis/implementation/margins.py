"""The loop broken at the force input: its transfer L(e^{j w T}) (or L(j w)), the crossover
and the gain, phase and delay margins (python-control's conventions)."""
from __future__ import annotations

import math

import numpy as np


def _refine(f, a, b):
    """A root of f on [a, b] (sign change assumed) by bisection with secant steps."""
    from scipy.optimize import brentq
    try:
        return brentq(f, a, b, xtol=1e-12, rtol=1e-12)
    except ValueError:
        return 0.5 * (a + b)


class LoopMargins:
    """Margins of an :class:`~dobtune.analysis.implementation.ImplementedLoop` (a mixin: reads
    its ``open_loop``, ``sampled`` and ``T``)."""

    def loop_transfer(self, omega):
        """L(j omega) = -(transfer from the force command back to the controller's command):
        the loop broken at the force, closed by L/(1 + L) in unity negative feedback."""
        A, B, C, Dv = self.open_loop
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        s = np.exp(1j * omega * self.T) if self.sampled else 1j * omega
        if self._modal is None:
            lam, V = np.linalg.eig(A)
            # modal form when well conditioned (O(n) per frequency), else plain solves
            self._modal = (lam, C @ V, np.linalg.solve(V, B)) if np.linalg.cond(V) < 1e8 else False
        if self._modal:
            lam, cv, vb = self._modal
            out = (cv * vb / (s[:, None] - lam[None])).sum(axis=1) + Dv
        else:
            n = A.shape[0]
            R = s[:, None, None] * np.eye(n)[None] - A[None]
            out = np.linalg.solve(R, np.broadcast_to(B, (s.size, n))[:, :, None])[:, :, 0] @ C + Dv
        return -out

    def margins(self):
        """Loop crossover and margins at the force input, python-control's conventions.

        Returns a dict: ``crossover`` (largest gain-crossover frequency, rad/s), ``gain_margin``
        (factor, the phase-crossover margin closest to 1 in log), ``phase_margin`` (deg, the
        crossover margin smallest in magnitude), ``delay_margin`` (s, smallest PM/omega over the
        crossovers; 0 when a phase margin is negative), and the lists they come from.
        """
        hi = math.pi / self.T if self.sampled else 1e6
        w = np.logspace(-2, math.log10(hi), 4000)
        if self.sampled:
            w[-1] = hi * (1 - 1e-9)
        L = self.loop_transfer(w)
        mag = np.abs(L)

        def brackets(g):
            """(grid index, log w below, log w above) of each sign change of g on the grid."""
            return [(k, math.log(w[k]), math.log(w[k + 1]))
                    for k in np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]]

        wgc, pms = [], []
        for k, a, b in brackets(np.log(np.maximum(mag, 1e-300))):
            x = _refine(lambda lw: math.log(abs(self.loop_transfer(math.exp(lw))[0])), a, b)
            wk = math.exp(x)
            pm = (math.degrees(np.angle(self.loop_transfer(wk)[0])) + 180.0 + 180.0) % 360.0 - 180.0
            wgc.append(wk)
            pms.append(pm)
        wpc, gms = [], []
        # phase crossovers: phase = -180 (mod 360) <=> Im(L) = 0 with Re(L) < 0
        for k, a, b in brackets(L.imag):
            if L.real[k] >= 0 and L.real[k + 1] >= 0:
                continue
            x = _refine(lambda lw: float(self.loop_transfer(math.exp(lw))[0].imag), a, b)
            Lk = self.loop_transfer(math.exp(x))[0]
            if Lk.real < 0:
                wpc.append(math.exp(x))
                gms.append(1.0 / abs(Lk))
        res = {"crossover": max(wgc) if wgc else None, "gain_crossovers": wgc, "phase_margins": pms,
               "phase_crossovers": wpc, "gain_margins": gms}
        res["phase_margin"] = pms[int(np.argmin(np.abs(pms)))] if pms else None
        res["gain_margin"] = gms[int(np.argmin(np.abs(np.log(gms))))] if gms else None
        dms = [math.radians(pm) / wk for pm, wk in zip(pms, wgc)]
        res["delay_margin"] = (max(0.0, min(dms)) if dms else None)
        return res

