"""The implemented loop assembled: the plant and controller blocks closed through the sample
update (or, continuous, algebraically), its matrices, poles and transition over any interval.

:class:`ImplementedLoop` gathers the jobs: the assembly here, the margins
(:mod:`.margins`), the simulation on the bump (:mod:`.simulation`) and the noise analysis
(:mod:`.noise`), each a mixin of its own module.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla

from dobtune.model.road import Bump
from dobtune.analysis.implementation.blocks import PERF_SIGNALS, controller_block, plant_block
from dobtune.analysis.implementation.margins import LoopMargins
from dobtune.analysis.implementation.noise import LoopNoise
from dobtune.analysis.implementation.roadinput import RoadInput, knots_per_sample
from dobtune.analysis.implementation.wk import wk_noise_mean_square
from dobtune.analysis.implementation.simulation import LoopSimulation
from dobtune.analysis.implementation.spec import Implementation

#: a pole whose real part is above -MARGINAL 1/s (time constant of 11 days) does not count as
#: stable: such modes are marginal in exact arithmetic (e.g. the body height a loop on relative
#: sensors cannot observe) and rounding decides their sign
MARGINAL = 1e-6


def idle_modes(nonzero, fixed):
    """The modes of a loop matrix that move nothing: indices j with ``fixed[j]`` whose column has
    no nonzero off the diagonal among the remaining modes (no other mode reads them), found
    repeatedly (removing one can idle another). Each one's eigenvalue is its own diagonal entry
    and the others are the eigenvalues of the rest (the matrix is block triangular). The leaky
    integrator of y1 when the law does not use y1 is one: a pole at -leak_rad_s whatever the
    gains, which moves neither the car nor the law. ``nonzero``: boolean [n, n] of the
    (structurally) nonzero entries; ``fixed``: boolean [n], the candidates. Returns the sorted
    list of idle indices."""
    n = len(fixed)
    rest, idle, changed = set(range(n)), [], True
    while changed:
        changed = False
        for j in sorted(rest):
            if fixed[j] and not any(nonzero[i][j] for i in rest if i != j):
                rest.discard(j)
                idle.append(j)
                changed = True
    return sorted(idle)


def _bump_exosystem(road):
    """(rvec, Om, e_start): the bump r = rvec . e with e' = Om e, started at e_start; any other
    road leaves the exosystem idle (rvec = 0) and enters as an input (:mod:`.roadinput`)."""
    if not isinstance(road, Bump):
        return np.zeros(3), np.zeros((3, 3)), np.zeros(3)
    H, w = road.height, 2 * math.pi / road.duration
    rvec = np.array([0.5 * H, -0.5 * H, 0.0])
    Om = np.array([[0, 0, 0], [0, 0, -w], [0, w, 0.0]])
    return rvec, Om, np.array([1.0, 1.0, 0.0])


def _skeleton(n, nz, nw, D, ih, fi, MX):
    """The gain-free part of the sample update X+ = SX X + Sm m + Su u (X = [z; w; buf], the
    held command h at index ih of z, a delay line of D samples): the controller's matrices are
    placed by :meth:`ImplementedLoop.jump_parts`."""
    SX0 = np.eye(n)
    Su0 = np.zeros(n)
    SX0[ih, ih] = 0.0
    hsrc = np.zeros(n)  # h_new = hsrc X + hu u
    if D == 0:
        hu = 1.0
    else:
        hu = 0.0
        hsrc[nz + nw + D - 1] = 1.0
    SX0[ih] += hsrc
    Su0[ih] = hu
    if D:
        SX0[nz + nw:, nz + nw:] = 0.0
        Su0[nz + nw] = 1.0
        for k in range(1, D):
            SX0[nz + nw + k, nz + nw + k - 1] = 1.0
    SX0[nz:nz + nw, nz:nz + nw] = 0.0
    Pw = np.zeros((n, nw))
    Pw[nz:nz + nw, :] = np.eye(nw)
    return {"SX0": SX0, "Su0": Su0[:, None], "hsrc": hsrc[None, :], "hu": hu, "Pw": Pw, "MX": MX,
            "measured": fi}


class ImplementedLoop(LoopMargins, LoopSimulation, LoopNoise):
    """A design with its gains, run through an :class:`Implementation` on a road (the paper's bump).

    Parameters
    ----------
    design : Design
        The controller, derived for ``design.vehicle`` (the design car); any family.
    gains : Gains or FamilyGains
    implementation : Implementation
    road : Road, optional
        The road (default the paper's bump). A bump is the output of an exosystem in the flow;
        any other road enters as an input held linearly between knots (:mod:`.roadinput`).
    plant : Vehicle, optional
        The car the law runs on before the implementation's ``plant`` factors (default the
        design car): a robust tuning's actual car.

    Attributes
    ----------
    sampled : bool
        Whether the controller is sampled (``rate_hz`` set).
    T : float or None
        Sample period, s.
    skeleton : dict
        The gain-free part of the sample update (sampled), read by :meth:`jump_parts`.
    plant_matrices : PlantBlock
        The car and actuator's Jacobians (:func:`.blocks.plant_block`).
    """

    def __init__(self, design, gains, implementation=None, road=None, plant=None):
        self.design, self.gains = design, gains
        self.impl = impl = implementation or Implementation()
        self.road = road if road is not None else Bump()
        #: the road is an input (not the bump's exosystem): :meth:`road_input`
        self.road_is_input = not isinstance(self.road, Bump)
        self._road_inputs = {}
        self.plant = impl.car(design.vehicle if plant is None else plant)
        self.sampled = impl.rate_hz is not None
        self.T = 1.0 / impl.rate_hz if self.sampled else None
        self.msig = impl.measured_signals()
        self._flows = {}
        self._modal = None
        self._weights = {}
        self._quant = [(self.msig.index(q), step) for q, step in impl.sensors.quantization]
        self.plant_matrices = pb = plant_block(self.plant, impl.actuator, self.msig)
        self.nxc = pb.nxc
        cb = controller_block(design, impl.sensors, len(self.msig), self.T)
        #: gains -> (Aw, Bm, bo, Cw, Dw) of the continuous controller; (Ad, Bmd, bod) sampled
        self.controller, self.controller_sampled = cb.continuous, cb.sampled
        self.nw, self.np_ = cb.nw, cb.np_
        self.rvec, self.Om, self.e_start = _bump_exosystem(self.road)
        measured = impl.actuator.observer_force == "measured"
        self._fi = self.msig.index("force") if measured else None
        th = design.loop_vector(gains)
        if self.sampled:
            self._assemble_sampled(th)
        else:
            self._assemble_continuous(th)

    def _parts(self):
        nxc, P, M, Y = self.nxc, self.plant_matrices.P, self.plant_matrices.M, self.plant_matrices.Y
        return ((P[:, :nxc], P[:, nxc], P[:, nxc + 1]), (M[:, :nxc], M[:, nxc], M[:, nxc + 1]),
                (Y[:, :nxc], Y[:, nxc], Y[:, nxc + 1]))

    def _controller_numbers(self, th):
        nw, nm = self.nw, len(self.msig)
        Aw, Bm, bo, Cw, Dw = (np.array(v, dtype=float) for v in self.controller(th))
        return Aw.reshape(nw, nw), Bm.reshape(nw, nm), bo.reshape(nw), Cw.reshape(nw), Dw.reshape(nm)

    def _assemble_continuous(self, th):
        """X = [xc; e; w]; u = Cw w + Dw (Mx xc + Mu u + Mr r) solved for u."""
        (Ac, Bc, Ec), (Mx, Mu, Mr), (Yx, Yu, Yr) = self._parts()
        Aw, Bm, bo, Cw, Dw = self._controller_numbers(th)
        nxc, nw, nm, rvec, fi = self.nxc, self.nw, len(self.msig), self.rvec, self._fi
        den = 1.0 - Dw @ Mu
        n = nxc + 3 + nw
        ix, ie, iw = slice(0, nxc), slice(nxc, nxc + 3), slice(nxc + 3, n)
        Ux = np.zeros(n)
        Ux[ix] = Dw @ Mx / den
        Ux[ie] = (Dw @ Mr) * rvec / den
        Ux[iw] = Cw / den
        Mxx = np.zeros((nm, n))                           # m = Mxx X (u substituted)
        Mxx[:, ix], Mxx[:, ie] = Mx, np.outer(Mr, rvec)
        Mxx += np.outer(Mu, Ux)
        uobs = Mxx[fi] if fi is not None else Ux
        A = np.zeros((n, n))
        A[ix, ix], A[ix, ie] = Ac, np.outer(Ec, rvec)
        A[ix] += np.outer(Bc, Ux)
        A[ie, ie] = self.Om
        A[iw, iw] = Aw
        A[iw] += Bm @ Mxx + np.outer(bo, uobs)
        self.A_cl = A
        perf = np.zeros((len(PERF_SIGNALS), n))
        perf[:, ix], perf[:, ie] = Yx, np.outer(Yr, rvec)
        perf += np.outer(Yu, Ux)
        # a unit road as an input (the column the exosystem's rvec multiplies): flow and signals
        u_r = (Dw @ Mr) / den
        m_r = Mr + Mu * u_r
        A_r = np.zeros(n)
        A_r[ix], A_r[iw] = Ec + Bc * u_r, Bm @ m_r + bo * (m_r[fi] if fi is not None else u_r)
        self.road_columns = (A_r, Yr + Yu * u_r, None)
        self.n, self.ie, self.perf = n, ie, perf
        self.F, self.perf_flow = A, perf                    # the flow and its signals
        loop = [i for i in range(n) if not (nxc <= i < nxc + 3)]
        self.loop_index = loop
        # broken at the force command: v drives the plant (and the observer, when it is fed
        # the command); out comes the controller's u
        A0 = np.zeros((n, n))
        A0[ix, ix], A0[iw, iw] = Ac, Aw
        A0[iw, ix] = Bm @ Mx + (np.outer(bo, Mx[fi]) if fi is not None else 0.0)
        B0 = np.zeros(n)
        B0[ix] = Bc
        B0[iw] = Bm @ Mu + (bo * Mu[fi] if fi is not None else bo)
        C0 = np.zeros(n)
        C0[ix], C0[iw] = Dw @ Mx, Cw
        self.open_loop = (A0[np.ix_(loop, loop)], B0[loop], C0[loop], float(Dw @ Mu))

    def _assemble_sampled(self, th):
        """X = [z; w; buf], z = [xc; h; e] flows between samples, w and buf jump at them."""
        (Ac, Bc, Ec), (Mx, Mu, Mr), (Yx, Yu, Yr) = self._parts()
        nxc, nw, nm, rvec = self.nxc, self.nw, len(self.msig), self.rvec
        _, _, _, Cw, Dw = self._controller_numbers(th)
        D = self.impl.delay_samples
        nz = nxc + 4
        n = nz + nw + D
        ix, ih, ie = slice(0, nxc), nxc, slice(nxc + 1, nxc + 4)
        Ad, Bmd, bod = (np.array(v, dtype=float) for v in self.controller_sampled(th))
        Ad, Bmd, bod = Ad.reshape(nw, nw), Bmd.reshape(nw, nm), bod.reshape(nw)
        F = np.zeros((nz, nz))
        F[ix, ix], F[ix, ih], F[ix, ie] = Ac, Bc, np.outer(Ec, rvec)
        F[ie, ie] = self.Om
        self.F = F
        pf = np.zeros((len(PERF_SIGNALS), nz))
        pf[:, ix], pf[:, ih], pf[:, ie] = Yx, Yu, np.outer(Yr, rvec)
        self.perf_flow = pf
        self.perf = np.hstack([pf, np.zeros((len(PERF_SIGNALS), nw + D))])
        E_r = np.zeros(nz)
        E_r[ix] = Ec
        #: a unit road as an input: (its column of the flow, of the signals, of the measurements)
        self.road_columns = (E_r, Yr, Mr)
        MX = np.zeros((nm, n))                                # m at the sample (force: the held one)
        MX[:, ix], MX[:, ih], MX[:, ie] = Mx, Mu, np.outer(Mr, rvec)
        self.skeleton = _skeleton(n, nz, nw, D, ih, self._fi, MX)
        SX, Sm, Su, UX, Um = self.jump_parts(Ad, Bmd, bod[:, None], Cw[None, :], Dw[None, :])
        Su, UX, Um = Su.ravel(), UX.ravel(), Um.ravel()
        self.n, self.nz, self.ie, self.ih = n, nz, ie, ih
        self.MX, self.UX, self.Um, self.SX, self.Sm, self.Su = MX, UX, Um, SX, Sm, Su
        self.Phi = self.flow(self.T)
        # linear loop: X_{k+1} = Phi (SX + Sm MX + Su (UX + Um MX)) X
        U = UX + Um @ MX
        self.J = self.jump_matrix((SX, Sm, Su[:, None], UX[None, :], Um[None, :]))
        self.M_cl = self.Phi @ self.J
        loop = [i for i in range(n) if not (nxc + 1 <= i < nxc + 4)]
        self.loop_index = loop
        A0 = self.Phi @ (SX + Sm @ MX)
        B0 = self.Phi @ Su
        self.open_loop = (A0[np.ix_(loop, loop)], B0[loop], U[loop], 0.0)

    def jump_parts(self, Ad, Bmd, bod, Cw, Dw, mtimes=np.matmul):
        """The sample update X+ = SX X + Sm m + Su u, u = UX X + Um m, from the sampled
        controller's matrices (Ad [nw, nw], Bmd [nw, nm], bod [nw, 1], Cw [1, nw], Dw [1, nm]):
        (SX, Sm, Su [n, 1], UX [1, n], Um [1, nm]). Numbers or CasADi expressions alike
        (``mtimes``: the matrix product of either)."""
        sk = self.skeleton
        Pw = sk["Pw"]
        SX = sk["SX0"] + mtimes(mtimes(Pw, Ad), Pw.T)
        Sm = mtimes(Pw, Bmd)
        Su = sk["Su0"]
        fi = sk["measured"]
        if fi is not None:  # the observer is fed the measured force, a column of m
            e = np.zeros((1, Sm.shape[1]))
            e[0, fi] = 1.0
            Sm = Sm + mtimes(mtimes(Pw, bod), e)
        else:               # ... or the command it sends: the held one, or the new u
            SX = SX + mtimes(mtimes(Pw, bod), sk["hsrc"])
            Su = Su + mtimes(Pw, bod) * sk["hu"]
        return SX, Sm, Su, mtimes(Cw, Pw.T), Dw

    def jump_matrix(self, parts, mtimes=np.matmul):
        """J of the linear loop's update X+ = J X (before the flow), from :meth:`jump_parts`."""
        SX, Sm, Su, UX, Um = parts
        MX = self.skeleton["MX"]
        return SX + mtimes(Sm, MX) + mtimes(Su, UX + mtimes(Um, MX))

    def noise_mean_square(self, signal, samples=None):
        """:meth:`.noise.LoopNoise.noise_mean_square`; ``acc_wk`` (stationary) from the noise
        loop augmented with the Wk states (:func:`.wk.wk_noise_mean_square`)."""
        if signal == "acc_wk" and samples is None:
            return wk_noise_mean_square(self)
        return LoopNoise.noise_mean_square(self, signal, samples)

    def road_input(self, T):
        """The :class:`~.roadinput.RoadInput` of this loop's road over steps of T s (memoised):
        None for a bump (its exosystem is in the flow)."""
        if not self.road_is_input:
            return None
        key = round(T, 15)
        if key not in self._road_inputs:
            E, d, _ = self.road_columns
            self._road_inputs[key] = RoadInput(self.F, E, self.perf_flow, d, T, knots_per_sample(self.road, T))
        return self._road_inputs[key]

    def flow(self, tau):
        """The state transition over tau s without a jump (sampled: z flows, w and buf hold)."""
        key = round(tau, 15)
        if key in self._flows:
            return self._flows[key]
        self._flows[key] = P = self._flow_uncached(tau)
        return P

    def _flow_uncached(self, tau):
        if not self.sampled:
            return sla.expm(self.F * tau)
        P = np.eye(self.n)
        P[:self.nz, :self.nz] = sla.expm(self.F * tau)
        return P

    def loop_matrix(self):
        """The loop's transition matrix (sampled: per sample) or A_cl (continuous), road states removed."""
        M = self.M_cl if self.sampled else self.A_cl
        return M[np.ix_(self.loop_index, self.loop_index)]

    def spectral_radius(self):
        """Largest |eigenvalue| of the sampled loop's transition matrix (None: continuous)."""
        if not self.sampled:
            return None
        return float(np.max(np.abs(np.linalg.eigvals(self.loop_matrix()))))

    def max_real_pole(self):
        """Largest real part of the continuous loop's poles, 1/s (sampled: log(radius)/T)."""
        if self.sampled:
            return math.log(self.spectral_radius()) / self.T
        return float(np.max(np.linalg.eigvals(self.loop_matrix()).real))

    def stable(self):
        """Every pole's real part below -:data:`MARGINAL` 1/s (a sampled loop's: log|z|/T)."""
        return self.max_real_pole() < -MARGINAL

    def idle(self):
        """Indices (in :attr:`loop_index` order) of the sampled loop's stable idle modes
        (:func:`idle_modes`, with a nonzero diagonal inside the unit circle): fixed poles that
        move nothing, left out of the decay rate."""
        M = self.loop_matrix()
        d = np.abs(np.diag(M))
        return idle_modes(M != 0, (d > 0) & (d < 1))

    def moving_decay_rate(self):
        """The sampled loop's decay rate -max log|z|/T over its poles but the idle ones
        (:meth:`idle`), 1/s: what a decay-rate requirement through an implementation imposes."""
        M = self.loop_matrix()
        keep = [i for i in range(M.shape[0]) if i not in set(self.idle())]
        return -math.log(float(np.max(np.abs(np.linalg.eigvals(M[np.ix_(keep, keep)]))))) / self.T
