"""Frequency response of a closed loop and exact stationary RMS values on ISO 8608 roads.

For this plant the closed loop (plant + observer + law, and the Wk filter) is linear
time-invariant, so from road height r to the outputs

    x' = A x + B r,   y = C x + D r,   H(s) = C (sI - A)^-1 B + D,

with A, B, C, D the CasADi Jacobians, at zero, of the right-hand side and the signal
expressions that :class:`~dobtune.sim.simulate.ClosedLoop` integrates (nothing typed again here).

Stationary random road: the road's one-sided displacement PSD in spatial frequency n (cycles/m)
is Gd(n); at speed v the temporal PSD is Gd(f/v)/v (m^2/Hz), and the variance of an output is
the integral of |H(j 2 pi f)|^2 Gd(f/v)/v over the road's band, f from n_min*v to n_max*v, the
band of the time-domain road of :class:`~dobtune.model.road.ISO8608` (so the two agree; its fade-in
only affects the start of a time-domain run). The integral is composite Gauss-Legendre in
log f. For waviness 2 and an unlimited band the road velocity is white (one-sided PSD
4 pi^2 Gd(n0) n0^2 v) and :func:`lyapunov_rms` gives the variance exactly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from dobtune.analysis.response import OUTPUTS, Transmissibility
from dobtune.errors import InputError
from dobtune.model.road import ISO8608_GD0, ISO8608_N0

#: the stationary metric of each output (the core's metric names)
METRIC_OF = {"acc": "acc_rms", "acc_wk": "acc_wk_rms", "travel": "susp_travel_rms",
             "tire_load": "tire_load_rms", "force": "force_rms"}
STATIONARY_METRICS = tuple(METRIC_OF[k] for k in OUTPUTS)
#: composite Gauss-Legendre in log f over the road band: panels x nodes per panel
PANELS, NODES = 96, 8


def default_frequencies():
    """0.1 to 100 Hz, 400 points log-spaced (and the figure's range)."""
    return np.geomspace(0.1, 100.0, 400)


def wheel_hop_hz(vehicle):
    """sqrt(Kt/Mus)/(2 pi), Hz: the passive car's invariant point (body acceleration Kt/Mb per m)."""
    return math.sqrt(vehicle.Kt / vehicle.Mus) / (2 * math.pi)


def _output_rows(loop):
    missing = [k for k in OUTPUTS if k not in loop.signal_names]
    if missing:
        raise ValueError(f"the closed loop has no signal {missing[0]!r} (build it with weighting='wk')")
    return [loop.signal_names.index(k) for k in OUTPUTS]


def linear_model_function(loop):
    """CasADi Function gains[8] -> (A, B, C, D) of the loop from road height to :data:`OUTPUTS`.

    The Jacobians of ``loop.rhs`` and ``loop.signals`` at x = 0, r = 0, as symbolic functions of
    the gains, so that anything built on them differentiates.
    """
    x = ca.SX.sym("x", loop.nx)
    r = ca.SX.sym("r")
    th = ca.SX.sym("gains", loop.design.n_gains)
    xdot = loop.rhs(x, th, r)[0]
    sig = loop.signals(x, th, r)[_output_rows(loop)]
    zero = ca.DM.zeros(loop.nx + 1)
    mats = [ca.substitute(ca.jacobian(e, v), ca.vertcat(x, r), zero)
            for e, v in ((xdot, x), (xdot, r), (sig, x), (sig, r))]
    return ca.Function("linear_model", [th], [ca.densify(m) for m in mats],
                       ["gains"], ["A", "B", "C", "D"])


@dataclass
class LinearModel:
    """x' = A x + B r, y = C x + D r for one design (y: :data:`OUTPUTS`, r in m)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @classmethod
    def of(cls, loop, gains):
        f = getattr(loop, "_linear_model", None)
        if f is None:
            f = loop._linear_model = linear_model_function(loop)
        A, B, C, D = (np.array(m, dtype=float) for m in f(loop.design.loop_vector(gains)))
        return cls(A, B, C, D)

    def response(self, f_hz):
        """H(j 2 pi f) [len(OUTPUTS), len(f)], complex, per metre of road height."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        n = self.A.shape[0]
        s = 2j * np.pi * f
        M = s[:, None, None] * np.eye(n)[None] - self.A[None]
        X = np.linalg.solve(M, np.broadcast_to(self.B.astype(complex), (f.size, n, 1)))[:, :, 0]
        return (X @ self.C.T).T + self.D


def transmissibility(evaluation, frequency_hz=None):
    """The :class:`Transmissibility` of a judged design (from :func:`judge`); None if refused."""
    if not evaluation.realizable:
        return None
    f = default_frequencies() if frequency_hz is None else np.asarray(frequency_hz, dtype=float)
    H = LinearModel.of(evaluation.loop, evaluation.gains).response(f)
    return Transmissibility(f, {k: np.abs(H[i]) for i, k in enumerate(OUTPUTS)}, evaluation.label,
                            evaluation.controller, describe(evaluation),
                            wheel_hop_hz(evaluation.loop.plant))


def judge(controller="dobc", gains=None, coordinates="physical", *, observer="nominal", vehicle=None,
          omega=None, road=None, plant=None, levelling=None):
    """A design judged without simulating it: an :class:`~dobtune.sim.evaluation.Evaluation` whose
    metrics are None and whose loop carries the Wk filter.

    The loop is built as `simulate` builds it (:func:`dobtune.sim.evaluation.build_loop`); the design
    is refused when its largest gain exceeds the cap or the loop is unstable (no stationary
    response exists), with the reason `simulate` gives.
    """
    from dobtune.model.design import FamilyGains, Gains
    from dobtune.sim.evaluation import Evaluation, build_loop
    from dobtune.sim.metrics import assess
    from dobtune.sim.simulate import SimOptions
    from dobtune.model.vehicle import Vehicle

    gains = gains or Gains()
    loop = build_loop(controller, coordinates, observer, vehicle or Vehicle(), road=road, omega=omega, plant=plant,
                      weighting="wk", parametrised=isinstance(gains, FamilyGains), levelling=levelling)
    a = assess(loop, gains, simulate=False)
    return Evaluation(controller, coordinates, observer, gains, loop.design.theorem_conditions(gains),
                      a, loop, SimOptions())


def describe(evaluation):
    """The design fields of `simulate --json` (controller, gains, ...), without metrics or check."""
    d = evaluation.as_dict()
    for k in ("metrics", "check"):
        d.pop(k, None)
    d["settings"].pop("simulation", None)  # nothing is integrated
    d["settings"].pop("integrator", None)
    return d


# ------------------------------------------------------------------------------------------------
# Stationary random road
# ------------------------------------------------------------------------------------------------

def _iso(road):
    if not (hasattr(road, "psd") and hasattr(road, "speed") and hasattr(road, "n_min")):
        raise InputError(key="road", expected="an iso8608 road for stationary metrics",
                         found=repr(road.describe().get("type")))
    return road


def band_hz(road):
    """(f_min, f_max), Hz: the road's spatial band n_min..n_max at its speed."""
    _iso(road)
    return road.n_min * road.speed, road.n_max * road.speed


def temporal_psd(road, f_hz):
    """One-sided road displacement PSD in time, Gd(f/v)/v, m^2/Hz."""
    _iso(road)
    return np.asarray(road.psd(np.asarray(f_hz, dtype=float) / road.speed), dtype=float) / road.speed


def quadrature(road, panels=PANELS, nodes=NODES):
    """(f nodes in Hz, weights in m^2): sum_i w_i |H(f_i)|^2 is the variance over the band."""
    f1, f2 = band_hz(road)
    edges = np.linspace(math.log(f1), math.log(f2), panels + 1)
    xg, wg = np.polynomial.legendre.leggauss(nodes)
    half = 0.5 * np.diff(edges)
    u = (0.5 * (edges[:-1] + edges[1:]))[:, None] + half[:, None] * xg[None]
    f = np.exp(u).ravel()
    w = (half[:, None] * wg[None]).ravel() * f * temporal_psd(road, f)  # df = f du
    return f, w


def _metrics(variances):
    return {METRIC_OF[k]: math.sqrt(max(float(v), 0.0)) for k, v in zip(OUTPUTS, variances)}


def stationary_rms(model, road, panels=PANELS, nodes=NODES):
    """Exact RMS values of :data:`STATIONARY_METRICS` (dict) on a stationary ISO 8608 road.

    ``model`` is a :class:`LinearModel`; the variance is the integral of |H|^2 times the road's
    temporal PSD over its band (see the module docstring), numpy.
    """
    f, w = quadrature(road, panels, nodes)
    H = model.response(f)
    return _metrics(np.abs(H) ** 2 @ w)


def stationary_metrics(evaluation, road, panels=PANELS, nodes=NODES):
    """:func:`stationary_rms` of a judged design; None when it is refused."""
    if not evaluation.realizable:
        return None
    return stationary_rms(LinearModel.of(evaluation.loop, evaluation.gains), road, panels, nodes)


def stationary_function(loop, road, panels=PANELS, nodes=NODES):
    """CasADi Function gains[8] -> RMS [len(OUTPUTS)] (:data:`STATIONARY_METRICS` order), the same
    quadrature as :func:`stationary_rms`, differentiable in the gains (a tuning objective).

    At each node the real form of (j w I - A) X = B is solved,
    [[-A, -w I], [w I, -A]] [Xr; Xi] = [B; 0], mapped over the nodes.
    """
    f, w = quadrature(road, panels, nodes)
    n = loop.nx
    A, B, C, D = (ca.MX.sym(k, *s) for k, s in
                  (("A", (n, n)), ("B", (n, 1)), ("C", (len(OUTPUTS), n)), ("D", (len(OUTPUTS), 1))))
    om = ca.MX.sym("omega")
    eye = ca.MX.eye(n)
    M = ca.vertcat(ca.horzcat(-A, -om * eye), ca.horzcat(om * eye, -A))
    X = ca.solve(M, ca.vertcat(B, ca.MX.zeros(n, 1)))
    hr, hi = ca.mtimes(C, X[:n]) + D, ca.mtimes(C, X[n:])
    node = ca.Function("node", [A, B, C, D, om], [hr ** 2 + hi ** 2])
    th = ca.MX.sym("gains", loop.design.n_gains)
    lm = getattr(loop, "_linear_model", None) or linear_model_function(loop)
    loop._linear_model = lm
    Am, Bm, Cm, Dm = lm(th)
    H2 = node.map(f.size)(Am, Bm, Cm, Dm, ca.DM(2 * np.pi * f).T)
    return ca.Function("stationary_rms", [th], [ca.sqrt(ca.mtimes(H2, ca.DM(w)))], ["gains"], ["rms"])


def lyapunov_rms(model, road):
    """Exact RMS values for waviness 2 over an unlimited band (not the road's band), numpy.

    The road velocity r' is then white with one-sided PSD G = 4 pi^2 Gd(n0) n0^2 v (intensity
    G/2). With x~ = x + A^-1 B r, x~' = A x~ + A^-1 B r' and y = C x~ + H(0) r; an output with
    H(0) != 0 follows the road's unbounded low-frequency wander (variance inf), otherwise
    var y = C P C' with A P + P A' + (A^-1 B)(G/2)(A^-1 B)' = 0.
    """
    _iso(road)
    if getattr(road, "waviness", 2.0) != 2.0:
        raise InputError(key="road.waviness", expected="2 for the Lyapunov form", found=repr(road.waviness))
    G = 4 * math.pi ** 2 * ISO8608_GD0[road.road_class] * ISO8608_N0 ** 2 * road.speed
    Bt = np.linalg.solve(model.A, model.B)
    n = model.A.shape[0]
    eye = np.eye(n)
    # A P + P A' = -Q as (I kron A + A kron I) vec(P) = -vec(Q) (column-major vec)
    Q = (Bt @ Bt.T) * (G / 2)
    P = np.linalg.solve(np.kron(eye, model.A) + np.kron(model.A, eye), -Q.ravel(order="F"))
    P = P.reshape((n, n), order="F")
    H0 = (model.D - model.C @ Bt).ravel()
    var = np.einsum("ij,jk,ik->i", model.C, P, model.C)
    # H(0) is a difference of large terms for the high-gain designs: judge it against the
    # output's own transmissibility over 0.1-100 Hz (a vanishing H(0) is ~1e-16 of that)
    scale = np.max(np.abs(model.response(default_frequencies())), axis=1)
    var = np.where(np.abs(H0) > 1e-8 * scale, np.inf, var)
    return _metrics(var)
