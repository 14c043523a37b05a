"""The causal limit on a stationary random road: the least RMS any causal linear controller reaches.

On an ISO 8608 road of waviness 2 the road velocity w = r' is white, with one-sided PSD
G = 4 pi^2 Gd(n0) n0^2 v (two-sided intensity W = G/2, m^2/s). In the coordinates relative to
the road, z = [xs - r, xs', xw - r, xw'], the quarter car is

    z' = A z + B u + E w,   E = [-1, 0, -1, 0]',

with A, B those of the LQR design model (:func:`dobtune.model.baselines.lqr_problem`: the road
enters only through the positions, so the relative coordinates turn the random walk r, an
uncontrollable mode at s = 0 that would make the Riccati equation ill-posed, into a white input).
Body acceleration acc = a z + b u (b = 1/Mb), travel z1 - z3, tire load Kt z3. For the
Wk-weighted objective the Wk filter (:func:`dobtune.model.comfort.wk_filter`) driven by acc is
appended; its states are the controller's own (it filters the acceleration it causes).

For weights rho = (rho1, rho2) >= 0 the H2 problem

    min E[obj^2 + rho1 travel^2 + rho2 tire_load^2]

over causal controllers with the full state (z, and the Wk states) is the LQR with
Q = sum c_i' c_i, N = sum c_i' d_i, R = sum d_i^2 (the cross term N is the u inside acc, handled
exactly). The white road velocity never enters a weighted output directly, so full-state
feedback is optimal among all causal controllers, including those with observers or road
estimates.

For ``acc_wk_rms`` the weighted acceleration has no direct force term (R = 0): the problem is
singular, and with a tire-load limit its infimum is reached only with force without bound at
frequencies the Wk filter ignores (the optimum falls slowly as the force grows). The cost is then
acc_wk^2 + eps acc^2 with eps = :data:`WK_REGULARISATION`, and the statement is exact: every
causal controller within the limits has acc_wk_rms^2 + eps acc_rms^2 >= ``objective_value``^2
(``acc_wk_rms`` itself is that of the optimal loop, a real controller). For a design with an
acc RMS of a few m/s^2 the term eps acc_rms^2 moves the bound on its acc_wk_rms by 1e-4 or less.

The RMS-limited problem min E[obj^2] s.t. E[travel^2] <= T^2, E[tire^2] <= N^2 is convex in
the joint covariance, so its value is that of the dual: max over rho >= 0 of
J(rho) - rho1 T^2 - rho2 N^2, concave with gradient (travel^2 - T^2, tire^2 - N^2). Along rho1
(rho2 fixed) travel^2 is non-increasing, and along the path where the travel limit holds the
tire load is non-increasing in rho2: two nested one-dimensional root searches in log rho find
the weights (an inactive limit gets rho = 0).

The limits and the H2 figures are over the unlimited band (exact for white w). The same closed
loop on the road's own band n_min..n_max is evaluated by
:func:`dobtune.analysis.frequency.stationary_rms` (the band-limited figures a study reports).
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from dobtune.errors import DobtuneError, InputError
from dobtune.model.road import ISO8608, ISO8608_GD0, ISO8608_N0
from dobtune.model.vehicle import Vehicle

#: the objectives (the stationary metric minimised)
CAUSAL_OBJECTIVES = ("acc_rms", "acc_wk_rms")
#: weight of the unweighted acc^2 added to the acc_wk objective (its problem is singular alone)
WK_REGULARISATION = 1e-4
#: an active RMS limit is met to this relative accuracy (checked after the search)
LIMIT_RTOL = 1e-7
#: the dimensionless weights (rho in units of the passive car's acc^2 / limit^2) searched over
#: [WEIGHT_MIN, WEIGHT_MAX]; a tire-load limit not met at WEIGHT_MAX is infeasible
WEIGHT_MIN, WEIGHT_MAX = 1e-6, 1e5
#: names of the full state the gain acts on (u = -K x): absolute body and wheel positions and
#: velocities, the road height, and (for acc_wk_rms) the Wk filter's states
PLANT_STATES = ("xs", "xs_dot", "xw", "xw_dot", "r")
PLANT_UNITS = ("N/m", "N s/m", "N/m", "N s/m", "N/m")
#: output rows of :class:`H2Plant`, the order of :data:`dobtune.analysis.frequency.OUTPUTS`
OUTPUT_ROWS = ("acc", "acc_wk", "travel", "tire_load", "force")


class CausalInfeasible(DobtuneError, RuntimeError):
    """No causal controller meets the RMS limits."""


@dataclass(frozen=True)
class CausalLimits:
    """RMS limits of the causal problem, over the unlimited band (white road velocity): the
    suspension-travel RMS ``travel_rms`` (m; None: the passive car's) and the dynamic tire-load
    RMS ``tire_load_rms`` (N; None: no limit)."""

    travel_rms: float | None = None
    tire_load_rms: float | None = None

    def __post_init__(self):
        for k in ("travel_rms", "tire_load_rms"):
            v = getattr(self, k)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v <= 0:
                raise InputError(key=f"{k}_limit", expected="a positive number", found=repr(v))


def road_intensity(road):
    """Two-sided intensity W of the white road velocity of an ISO 8608 road, m^2/s (G/2)."""
    if not isinstance(road, ISO8608):
        found = road.describe().get("type") if hasattr(road, "describe") else type(road).__name__
        raise InputError(key="road", expected="an iso8608 road (stationary, waviness 2)", found=repr(found))
    return 2 * math.pi ** 2 * ISO8608_GD0[road.road_class] * ISO8608_N0 ** 2 * road.speed


@dataclass
class H2Plant:
    """The quarter car in road-relative coordinates and the Wk filter driven by its acceleration.

    x' = A x + B u + E w (x: z then the Wk states), outputs y = C x + D u in the order of
    :data:`OUTPUT_ROWS` (the force row is u itself: C = 0, D = 1).
    """

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    C: np.ndarray
    D: np.ndarray
    W: float
    objective: str
    vehicle: Vehicle
    regularisation: float = 0.0

    @property
    def n_wk(self):
        return self.A.shape[0] - 4

    def row(self, name):
        i = OUTPUT_ROWS.index(name)
        return self.C[i:i + 1], self.D[i:i + 1]


def h2_plant(vehicle, road, objective="acc_wk_rms", regularisation=WK_REGULARISATION):
    """The :class:`H2Plant` of ``vehicle`` on the ISO 8608 ``road`` for ``objective``.

    The Wk filter is always appended (so acc_wk_rms is reported for either objective); for
    ``acc_rms`` its states are never fed back. ``regularisation`` is the weight of acc^2 in the
    ``acc_wk_rms`` cost (ignored for ``acc_rms``).
    """
    from dobtune.model.baselines import lqr_problem
    from dobtune.model.comfort import wk_filter

    if objective not in CAUSAL_OBJECTIVES:
        raise InputError(key="objective", expected=" | ".join(CAUSAL_OBJECTIVES), found=repr(objective))
    W = road_intensity(road)
    A, B = lqr_problem(vehicle)[:2]
    Aw, Bw, Cw, _ = wk_filter()  # its D is 0: acc_wk has no direct force term
    m = Aw.shape[0]
    acc, b = A[1:2], B[1:2]
    Af = np.block([[A, np.zeros((4, m))], [Bw @ acc, Aw]])
    Bf = np.vstack([B, Bw @ b])
    Ef = np.vstack([[[-1.0], [0.0], [-1.0], [0.0]], np.zeros((m, 1))])
    z = np.zeros((1, m))
    C = np.vstack([np.hstack([acc, z]), np.hstack([np.zeros((1, 4)), Cw]),
                   np.hstack([[[1.0, 0.0, -1.0, 0.0]], z]), np.hstack([[[0.0, 0.0, vehicle.Kt, 0.0]], z]),
                   np.zeros((1, 4 + m))])
    D = np.array([[b[0, 0]], [0.0], [0.0], [0.0], [1.0]])
    eps = 0.0 if objective == "acc_rms" else regularisation
    if objective == "acc_wk_rms" and not (isinstance(eps, numbers.Real) and math.isfinite(eps) and eps > 0):
        raise InputError(key="regularisation", expected="a positive weight for acc_wk_rms", found=repr(regularisation))
    return H2Plant(Af, Bf, Ef, C, D, W, objective, vehicle, eps)


def cost_terms(plant, rho):
    """[(output, weight)] of the H2 cost for weights rho = (rho1, rho2)."""
    if plant.objective == "acc_rms":
        terms = [("acc", 1.0)]
    else:
        terms = [("acc_wk", 1.0), ("acc", plant.regularisation)]
    return terms + [("travel", float(rho[0])), ("tire_load", float(rho[1]))]


def riccati(A, B, Q, N, R):
    """The stabilising solution S of A'S + SA - (SB + N) R^-1 (SB + N)' + Q = 0.

    The stable invariant subspace of the Hamiltonian [[A0, -B R^-1 B'], [-Q0, -A0']],
    A0 = A - B R^-1 N', Q0 = Q - N R^-1 N' (ordered real Schur form), then one Kleinman (Newton)
    step, a Lyapunov solve that brings the residual to rounding level. scipy's
    solve_continuous_are solves the same equation through a QZ of the extended pencil, some 50
    times slower here (the tests use it as the independent reference). Raises
    ``numpy.linalg.LinAlgError`` when the Hamiltonian has eigenvalues on the imaginary axis (no
    stabilising solution: e.g. a zero travel weight, with which the body floats at no cost).
    """
    from scipy.linalg import schur, solve_continuous_lyapunov

    n = A.shape[0]
    Ri = np.linalg.inv(R)
    A0, Q0 = A - B @ Ri @ N.T, Q - N @ Ri @ N.T
    H = np.block([[A0, -B @ Ri @ B.T], [-Q0, -A0.T]])
    eig = np.linalg.eigvals(H)
    if np.min(np.abs(eig.real)) <= 1e-9 * np.max(np.abs(eig)):
        raise np.linalg.LinAlgError("the Hamiltonian has eigenvalues on the imaginary axis")
    T, Z, sdim = schur(H, sort="lhp")
    if sdim != n:
        raise np.linalg.LinAlgError("the Hamiltonian has no n-dimensional stable subspace")
    S = np.linalg.solve(Z[:n, :n].T, Z[n:, :n].T)
    K = np.linalg.solve(R, B.T @ (S + S.T) / 2 + N.T)
    S = solve_continuous_lyapunov((A - B @ K).T, -(Q - N @ K - K.T @ N.T + K.T @ R @ K))
    return (S + S.T) / 2


def lqr_gain(plant, rho):
    """K (1 x n, u = -K x) of the H2 problem with weights rho, and the Riccati solution S.

    For ``acc_rms`` the LQR is solved on the car's 4 states alone (the Wk states cost nothing
    there and a gain must not use them): their gains are zero. Raises
    ``numpy.linalg.LinAlgError`` when no stabilising solution exists.
    """
    n = 4 if plant.objective == "acc_rms" else plant.A.shape[0]
    Q = np.zeros((n, n))
    N = np.zeros((n, 1))
    R = np.zeros((1, 1))
    for name, w in cost_terms(plant, rho):
        c, d = plant.row(name)
        c = c[:, :n]
        Q += w * c.T @ c
        N += w * c.T @ d
        R += w * d.T @ d
    A, B = plant.A[:n, :n], plant.B[:n]
    S = riccati(A, B, Q, N, R)
    K = np.zeros((1, plant.A.shape[0]))
    K[:, :n] = np.linalg.solve(R, B.T @ S + N.T)
    if np.max(np.linalg.eigvals(A - B @ K[:, :n]).real) >= 0:
        raise np.linalg.LinAlgError("the Riccati solution is not stabilising")
    return K, S


def closed_loop(plant, K):
    """(Acl, Ccl): x' = Acl x + E w, y = Ccl x (rows :data:`OUTPUT_ROWS`) under u = -K x."""
    return plant.A - plant.B @ K, plant.C - plant.D @ K


def h2_rms(plant, K):
    """RMS of :data:`OUTPUT_ROWS` under u = -K x for the white road velocity (unlimited band).

    var y_i = Ccl_i P Ccl_i' with Acl P + P Acl' + E W E' = 0 (scipy).
    """
    from scipy.linalg import solve_continuous_lyapunov

    Acl, Ccl = closed_loop(plant, K)
    P = solve_continuous_lyapunov(Acl, -plant.W * (plant.E @ plant.E.T))
    var = np.einsum("ij,jk,ik->i", Ccl, P, Ccl)
    return dict(zip(OUTPUT_ROWS, np.sqrt(np.maximum(var, 0.0))))


def road_model(plant, gain):
    """The car under u = -K x as a :class:`~dobtune.analysis.frequency.LinearModel` from road height.

    ``gain`` is K on the full state [xs, xs', xw, xw', r, wk1...] (the ``K`` of
    :func:`full_state_gain`; any full-state law, e.g. a ``statefb`` design with 0 on r and on
    the filter). In absolute coordinates x = z + s r, s = [1, 0, 1, 0, 0...]; the road enters
    the wheel as -A s r (only the tire's Kt/Mus remains), the tire load as -Kt r.
    """
    from dobtune.analysis.frequency import LinearModel

    k = np.asarray(gain, dtype=float).ravel()
    Kx = np.concatenate([k[:4], k[5:]])[None, :]
    kr = k[4]
    s = np.zeros((plant.A.shape[0], 1))
    s[[0, 2], 0] = 1.0
    return LinearModel(plant.A - plant.B @ Kx, -plant.A @ s - plant.B * kr,
                       plant.C - plant.D @ Kx, -plant.C @ s - plant.D * kr)


def full_state_gain(plant, K):
    """``{"law", "states", "units", "K"}``: K on [xs, xs', xw, xw', r, wk1...] (u = -K x).

    The gains on xs - r and xw - r become gains on xs, xw and minus their sum on r.
    """
    k = [float(v) for v in K[0]]
    states = list(PLANT_STATES) + [f"wk{i + 1}" for i in range(plant.n_wk)]
    values = k[:4] + [-(k[0] + k[2])] + k[4:]
    units = list(PLANT_UNITS) + ["N per filter unit"] * plant.n_wk
    return {"law": "u = -sum(K[i] * x[i])", "states": states, "units": units, "K": values}


@dataclass
class CausalResult:
    """The causal limit: the optimal loop's figures on both bands, its weights and gain."""

    objective: str
    rms: dict            # OUTPUT_ROWS -> RMS over the unlimited band (white road velocity)
    band_rms: dict       # the metric names -> RMS on the road's band (frequency.stationary_rms)
    passive: dict        # the passive car's unlimited-band RMS (OUTPUT_ROWS)
    weights: dict
    limits: dict
    active: list
    road: dict
    gain: dict
    vehicle: str = ""
    extra: dict = field(default_factory=dict)

    def as_dict(self):
        """The `dobtune bound --causal --json` object (a contract: extend, never rename)."""
        from dobtune.analysis.frequency import METRIC_OF

        out = {"status": "ok", "kind": "causal", "objective": self.objective}
        out.update({METRIC_OF[k]: float(v) for k, v in self.rms.items()})
        out.update({"band": dict(self.band_rms), "passive": {METRIC_OF[k]: float(v) for k, v in self.passive.items()},
                    "weights": dict(self.weights), "limits": dict(self.limits), "active": list(self.active),
                    "road": dict(self.road), "vehicle": self.vehicle, "gain": dict(self.gain)})
        out.update(self.extra)
        return out


class _Search:
    """An optimum at dimensionless weights (w1, w2), rho_i = w_i * obj_p^2 / scale_i^2 (the
    passive car's objective, travel and tire-load RMS), memoised: ``solve(rho)`` returns
    (payload, rms by :data:`OUTPUT_ROWS`) or raises ``numpy.linalg.LinAlgError``."""

    def __init__(self, solve, objective, passive):
        self.solve = solve
        obj = passive["acc" if objective == "acc_rms" else "acc_wk"] ** 2
        self.scale = (obj / passive["travel"] ** 2, obj / passive["tire_load"] ** 2)
        self.memo = {}

    def rho(self, w):
        return (w[0] * self.scale[0], w[1] * self.scale[1])

    def __call__(self, w1, w2):
        """(payload, rms) at the weights, or None where the problem has no solution."""
        key = (float(w1), float(w2))
        if key not in self.memo:
            try:
                self.memo[key] = self.solve(self.rho(key))
            except np.linalg.LinAlgError:
                self.memo[key] = None
        return self.memo[key]


def h2_solver(plant):
    """rho -> (K, rms): the H2 loop and its white-road RMS (for :class:`_Search`)."""
    def solve(rho):
        K, _ = lqr_gain(plant, rho)
        return K, h2_rms(plant, K)
    return solve


def _bracketed(fun, a, b, fa, fb, xtol=1e-13):
    """The root of a monotone ``fun`` in [a, b] (fa, fb of opposite signs): the Illinois variant
    of regula falsi (superlinear, never leaves the bracket; scipy.optimize costs seconds to import)."""
    side = 0
    for _ in range(200):
        # an infinite end (no stabilising solution there, or an RMS without bound): bisect
        c = (a * fb - b * fa) / (fb - fa) if math.isfinite(fa) and math.isfinite(fb) else (a + b) / 2
        fc = fun(c)
        if fc == 0 or abs(b - a) < xtol * max(1.0, abs(c)):
            return c
        if (fc > 0) == (fa > 0):
            a, fa = c, fc
            if side == -1:
                fb /= 2
            side = -1
        else:
            b, fb = c, fc
            if side == 1:
                fa /= 2
            side = 1
    return c


def _root(fun, zero=True, guess=None, lo=None, hi=None):
    """The weight w in [lo, hi] where fun(w) (non-increasing, log of RMS over its limit) is 0:
    ``(w, "active")``; ``(0.0, "inactive")`` when fun <= 0 already at w = 0 (only tried when
    ``zero``: w = 0 is ill-posed for the travel); ``(hi, "unmet")`` when fun > 0 still at hi.
    With a ``guess`` the bracket [guess/10, guess*10] is tried first (the inner search moves
    little between outer steps)."""
    lo, hi = lo or WEIGHT_MIN, hi or WEIGHT_MAX
    if zero and fun(0.0) <= 0:
        return 0.0, "inactive"
    a, b = (max(lo, guess / 10), min(hi, guess * 10)) if guess else (lo, hi)
    fa, fb = fun(a), fun(b)
    if (fa <= 0 and a > lo) or (fb > 0 and b < hi):  # the guess missed: the whole range
        a, b = lo, hi
        fa, fb = fun(a), fun(b)
    if fa <= 0:  # the root lies below lo: far below any weight that matters
        return lo, "active"
    if fb > 0:
        return hi, "unmet"
    # in log w, where the RMS is smooth and the bracket spans decades
    t = _bracketed(lambda t: fun(math.exp(t)), math.log(a), math.log(b), fa, fb)
    return math.exp(t), "active"


def _log_ratio(point, name, limit):
    v = math.inf if point is None else point[1][name]
    return math.log(v / limit) if v > 0 else -math.inf


def _solve_weights(search, travel, tire, travel_zero=False, who="causal controller"):
    """(w1, w2, point) meeting the limits; raises :class:`CausalInfeasible`.

    ``travel_zero``: try a zero travel weight (ill-posed for the H2 loop, fine for the preview
    optimum, which needs no stabilising solution)."""
    last = {}

    def inner(w2):
        # rho1 = 0 is not tried for the H2 loop: with no travel weight the body floats (acc = 0,
        # the Hamiltonian has eigenvalues on the imaginary axis): its travel limit is always active
        w1, state = _root(lambda w1: _log_ratio(search(w1, w2), "travel", travel), zero=travel_zero,
                          guess=last.get("w1"))
        if state == "unmet":
            got = search(w1, w2)
            least = f" (the least reached: {got[1]['travel']:.4g} m)" if got else ""
            raise CausalInfeasible(f"the travel RMS limit {travel:g} m is below what any {who} reaches within "
                                   f"the weights searched{least}")
        last["w1"] = w1
        return w1

    if tire is None:
        w2 = 0.0
    else:
        hi = WEIGHT_MAX
        while hi > WEIGHT_MIN:  # a tire weight so heavy that the travel limit cannot hold: lower it
            try:
                inner(hi)
                break
            except CausalInfeasible:
                last.clear()
                hi /= 10
        w2, state = _root(lambda w2: _log_ratio(search(inner(w2), w2), "tire_load", tire), hi=hi)
        if state == "unmet":
            least = search(inner(w2), w2)[1]["tire_load"]
            raise CausalInfeasible(
                f"the tire-load RMS limit {tire:g} N is below what any {who} reaches with the "
                f"travel RMS at most {travel:g} m (the least found: {least:.6g} N)")
    w1 = inner(w2)
    point = search(w1, w2)
    for w, name, limit in ((w1, "travel", travel), (w2, "tire_load", tire)):
        if w > WEIGHT_MIN and abs(point[1][name] / limit - 1) > LIMIT_RTOL:  # a search that went wrong
            raise DobtuneError(f"the weight search left the {name} RMS at {point[1][name]:.8g}, not its limit {limit:g}")
    return w1, w2, point


def preview_solver(plant, road):
    """rho -> (None, rms on the road's band) of the best linear controller with full preview.

    With the whole road known, u(f) = L(f) r(f) is free at every frequency of a stationary road:
    the cost sum_k c_k |G_rk + G_uk L|^2 is minimised pointwise by
    L = -sum c_k conj(G_uk) G_rk / sum c_k |G_uk|^2 (G: the passive car from road height and from
    force to the outputs), and the RMS are the road-band quadrature of
    :func:`dobtune.analysis.frequency.quadrature`. No causality, so no Riccati equation and no
    regularisation (sum c_k |G_uk|^2 > 0 on the band): a floor under every controller's band
    figures, whatever it measures or knows.
    """
    from dobtune.analysis.frequency import LinearModel, quadrature

    f, q = quadrature(road)
    Gr = road_model(plant, np.zeros(plant.A.shape[0] + 1)).response(f)
    Gu = LinearModel(plant.A, plant.B, plant.C, plant.D).response(f)
    rows = {name: i for i, name in enumerate(OUTPUT_ROWS)}

    def solve(rho):
        c = np.zeros(len(OUTPUT_ROWS))
        c[rows["acc" if plant.objective == "acc_rms" else "acc_wk"]] = 1.0
        c[rows["travel"]], c[rows["tire_load"]] = rho
        L = -(c @ (np.conj(Gu) * Gr)) / (c @ np.abs(Gu) ** 2)
        var = np.abs(Gr + Gu * L) ** 2 @ q
        return None, dict(zip(OUTPUT_ROWS, np.sqrt(var)))
    return solve


def preview_band_limit(plant, road, limits):
    """The full-preview floor on the road's band under ``limits`` on band figures (a dict).

    The same dual search as the causal limit over :func:`preview_solver`; the travel limit
    defaults to the passive car's band travel RMS. Raises :class:`CausalInfeasible`.
    """
    from dobtune.analysis.frequency import METRIC_OF, stationary_rms

    solve = preview_solver(plant, road)
    band = stationary_rms(road_model(plant, np.zeros(plant.A.shape[0] + 1)), road)
    passive = {k: band[METRIC_OF[k]] for k in OUTPUT_ROWS}
    travel = limits.travel_rms if limits.travel_rms is not None else passive["travel"]
    search = _Search(solve, plant.objective, passive)
    w1, w2, (_, rms) = _solve_weights(search, travel, limits.tire_load_rms, travel_zero=True,
                                      who="controller (even with full preview)")
    rho = search.rho((w1, w2))
    out = {"status": "ok", **{METRIC_OF[k]: float(v) for k, v in rms.items()}}
    out.update(weights={"travel": rho[0], "tire_load": rho[1]},
               active=[n for n, w in (("travel_rms", w1), ("tire_load_rms", w2)) if w > 0],
               limits={"travel_rms": travel, "tire_load_rms": limits.tire_load_rms})
    return out


def causal_limit(vehicle=None, road=None, limits=None, objective="acc_wk_rms", regularisation=WK_REGULARISATION):
    """The causal limit (see the module docstring) as a :class:`CausalResult`.

    Parameters
    ----------
    vehicle : Vehicle, optional
        The car (default: the paper's).
    road : ISO8608, optional
        The stationary road (default class C at 20 m/s); any other road type is an InputError.
    limits : CausalLimits, optional
        RMS limits over the unlimited band; the travel limit defaults to the passive car's.
    objective : {'acc_rms', 'acc_wk_rms'}
    regularisation : float
        The weight eps of acc^2 in the ``acc_wk_rms`` cost.

    Raises
    ------
    CausalInfeasible
        When no causal controller meets the limits.
    """
    from dobtune.analysis.frequency import stationary_rms

    vehicle = vehicle or Vehicle()
    road = ISO8608() if road is None else road
    limits = limits or CausalLimits()
    plant = h2_plant(vehicle, road, objective, regularisation)
    passive = h2_rms(plant, np.zeros((1, plant.A.shape[0])))
    travel = limits.travel_rms if limits.travel_rms is not None else float(passive["travel"])
    search = _Search(h2_solver(plant), objective, passive)
    w1, w2, (K, rms) = _solve_weights(search, travel, limits.tire_load_rms)
    rho = search.rho((w1, w2))
    terms = dict(cost_terms(plant, rho))
    active = [n for n, w in (("travel_rms", w1), ("tire_load_rms", w2)) if w > 0]
    gain = full_state_gain(plant, K)
    try:
        preview = preview_band_limit(plant, road, limits)
    except CausalInfeasible as err:  # the limits bind the band figures differently: say so, keep the limit
        preview = {"status": "infeasible", "reason": str(err)}
    return CausalResult(
        objective, rms, stationary_rms(road_model(plant, gain["K"]), road), passive,
        weights={k: float(terms.get(k, 0.0)) for k in ("acc", "acc_wk", "travel", "tire_load")},
        limits={"travel_rms": travel, "tire_load_rms": limits.tire_load_rms,
                "travel_rms_from": "given" if limits.travel_rms is not None else "passive"},
        active=active, road=road.describe(), gain=gain, vehicle=vehicle.name,
        extra={"objective_value": math.sqrt(sum(w * rms[k] ** 2 for k, w in cost_terms(plant, (0, 0)))),
               "regularisation": plant.regularisation, "preview_band": preview,
               "band_hz": [road.n_min * road.speed, road.n_max * road.speed],
               "road_velocity_intensity": plant.W})
