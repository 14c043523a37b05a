"""Metrics over [0, T] and the numerical-realizability verdict of docs/design.md section 5."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from dobtune.errors import SimulationError



@dataclass(frozen=True)
class Metric:
    """One metric of a trajectory: its name, SI unit, LaTeX label (None: the escaped name) and
    what it measures; ``always``: computed for every trajectory (else only with its weighting)."""

    name: str
    unit: str
    latex: str | None
    doc: str
    always: bool = True


#: the metric registry: adding a metric is one line here and one line in :func:`compute_metrics`
METRICS = {m.name: m for m in (
    Metric("acc_rms", "m/s^2", "$\\ddot x_s$ RMS", "body acceleration RMS"),
    Metric("acc_peak", "m/s^2", "$|\\ddot x_s|_{\\max}$", "largest |body acceleration| on the grid"),
    Metric("body_travel_peak", "m", "$|x_s|_{\\max}$", "largest |body displacement| on the grid"),
    Metric("susp_travel_peak", "m", "$|x_s - x_w|_{\\max}$", "largest |suspension travel| on the grid"),
    Metric("wheel_travel_peak", "m", "$|x_w|_{\\max}$", "largest |wheel displacement| on the grid"),
    Metric("force_peak", "N", "$|u|_{\\max}$", "largest |actuator force| on the grid"),
    Metric("force_rms", "N", "$u$ RMS", "actuator force RMS"),
    Metric("tire_load_rms", "N", "tire load RMS", "dynamic tire load RMS"),
    Metric("acc_wk_rms", "m/s^2", "$a_\\mathrm{w}$ RMS", "ISO 2631-1 Wk-weighted body acceleration RMS", always=False),
)}
#: the metrics every trajectory has, in table order
METRIC_NAMES = tuple(n for n, m in METRICS.items() if m.always)
METRIC_UNITS = {n: m.unit for n, m in METRICS.items()}
#: LaTeX labels of the metrics that have one
METRIC_LATEX = {n: m.latex for n, m in METRICS.items() if m.latex is not None}

#: default cap on the largest absolute feedback gain of u(y, d_hat). Above it the rounding of
#: u = K @ [y; d_hat] in double precision is no longer small against the integrator tolerance:
#: the published car's scaled dobc law agrees with a 100x tighter re-simulation to 1e-7 at a
#: largest gain of 1e14, to 5e-5 at 1e18 and not at all at 4e22.
GAIN_CAP = 1e12
#: relative agreement required between the result and the independent check, a freshly built
#: integrator at fixed tight tolerances (:data:`dobtune.sim.evaluation.CHECK_RELTOL`); fixed: it
#: does not grow with the user's tolerances
AGREEMENT_RTOL = 1e-5


def tuned_source(status):
    """What a table's 'source' column calls the result of a tuning with ``status``: only an
    optimal one is a tuned design (``least-violating``: the best infeasible design found;
    ``unconverged``: verified and within the limits, but no start converged to it;
    ``unverified``: verification failed)."""
    return {"optimal": "tuned", "unconverged": "unconverged", "infeasible": "least-violating",
            "failed": "unverified"}.get(status, "not tuned")


def at_bounds_text(flags):
    """One table cell for :func:`dobtune.tune.at_bounds`: 'c1 c2 lower; lambda2 upper', or '-' when none."""
    if not flags:
        return "-"
    parts = []
    for side in ("lower", "upper"):
        names = [n for n, s in flags.items() if s == side]
        if names:
            parts.append(" ".join(names) + " " + side)
    return "; ".join(parts)


def rms(integral, t_end):
    """sqrt(integral of x^2 over [0, T] / T)."""
    return math.sqrt(max(float(integral), 0.0) / t_end)


def compute_metrics(traj):
    """The :data:`METRIC_NAMES` of a :class:`~dobtune.sim.simulate.Trajectory`: RMS from quadratures,
    peaks as the largest absolute value on the output grid."""
    T = traj.options.t_end
    s, q = traj.signals, traj.integrals
    peak = lambda a: float(np.max(np.abs(a)))  # noqa: E731
    out = {
        "acc_rms": rms(q["acc"], T),
        "acc_peak": peak(s["acc"]),
        "body_travel_peak": peak(s["body"]),
        "susp_travel_peak": peak(s["travel"]),
        "wheel_travel_peak": peak(s["wheel"]),
        "force_peak": peak(s["force"]),
        "force_rms": rms(q["force"], T),
        "tire_load_rms": rms(q["tire_load"], T),
    }
    if "acc_wk" in q:
        out["acc_wk_rms"] = rms(q["acc_wk"], T)  # ISO 2631-1 Wk-weighted body acceleration
    return out


@dataclass
class Diagnostics:
    """Numbers that tell whether a design can be computed faithfully.

    Attributes
    ----------
    max_abs_gain : float
        Largest |K_i| of u = K @ [y; d_hat] (SI units of each state).
    fastest_pole, slowest_pole : float or None
        Largest and smallest |Re(pole)| of the closed loop, rad/s (None when not finite).
    stable : bool or None
        All poles in the open left half-plane; None when the gains are too large for the poles
        to be computed in double precision (above the gain cap).
    poles : list of complex
    """

    max_abs_gain: float
    fastest_pole: float | None
    slowest_pole: float | None
    stable: bool | None
    poles: list = field(default_factory=list)

    def as_dict(self):
        f = lambda v: v if v is not None and math.isfinite(v) else None  # noqa: E731
        return {"max_abs_gain": f(self.max_abs_gain), "fastest_pole": f(self.fastest_pole),
                "slowest_pole": f(self.slowest_pole),
                "stable": None if self.stable is None else bool(self.stable)}


def diagnose(loop, gains, gain_cap=GAIN_CAP):
    """Largest gain and closed-loop poles (from the CasADi Jacobian of the LTI loop).

    Above ``gain_cap`` the Jacobian's entries are so large that rounding swamps every pole a
    user cares about, so no poles are reported and stability is None (not known), not False.
    """
    K = loop.design.gain_matrix(gains)
    gmax = float(np.max(np.abs(K))) if K.size else 0.0
    if not math.isfinite(gmax):
        gmax = math.inf
    A = loop.closed_loop_matrix(gains)
    if gmax > gain_cap or not np.all(np.isfinite(A)):
        return Diagnostics(gmax, None, None, None, [])
    with np.errstate(all="ignore"):
        ev = np.linalg.eigvals(A)
    re = np.abs(ev.real)
    stable = bool(np.all(ev.real < 0))
    return Diagnostics(gmax, float(re.max()), float(re.min()), stable, [complex(e) for e in ev])


@dataclass
class Assessment:
    """A design judged: realizable or not (and why), its diagnostics and, if realizable, metrics."""

    realizable: bool
    reason: str | None
    diagnostics: Diagnostics
    metrics: dict | None
    trajectory: object = None
    check: dict | None = None
    #: whether the independent check agreed (None: not simulated, or refused before it)
    verified: bool | None = None


def _agree(a, b, rtol):
    worst = 0.0
    for k in a:
        scale = max(abs(a[k]), abs(b[k]), 1e-12)
        worst = max(worst, abs(a[k] - b[k]) / scale)
    return worst <= rtol, worst


def assess(loop, gains, options=None, *, gain_cap=GAIN_CAP, rtol=AGREEMENT_RTOL, simulate=True,
           check_options=None):
    """Judge a design and, when it can be computed faithfully, simulate it.

    With ``simulate`` False only the gain cap and stability are judged (no metrics): what a
    frequency-domain analysis needs.

    A design is refused (``realizable = False``, no metrics) when its largest feedback gain
    exceeds ``gain_cap``, when the closed loop is unstable, when CVODES fails, or when a freshly
    built integrator at 100x tighter tolerances, its step bounded on every road piece by half the
    road's shortest feature, disagrees with the result by more than ``rtol`` (``check_options``:
    that integrator's settings, fixed by :func:`dobtune.sim.evaluation.evaluate`; None: 100x
    tighter than ``options``). ``verified`` then says whether the check agreed.
    """
    from dobtune.sim.simulate import SimOptions

    options = options or SimOptions()
    diag = diagnose(loop, gains, gain_cap)
    if not math.isfinite(diag.max_abs_gain) or diag.max_abs_gain > gain_cap:
        d = loop.design
        hint = ("derive it in scaled coordinates (--coordinates scaled) with eps of about 0.1 to 10 "
                "for a computable design" if d.coordinates.kind == "physical"
                else "larger eps or smaller lambda give smaller gains")
        reason = (f"the {d.controller} law's largest feedback gain is {diag.max_abs_gain:.3g}, beyond the "
                  f"{gain_cap:.0e} that double precision can integrate faithfully; {hint}.")
        return Assessment(False, reason, diag, None)
    if not diag.stable:
        worst = max((e.real for e in diag.poles), default=math.nan)
        reason = f"the closed loop is unstable (a pole at {worst:+.4g} rad/s), so it has no finite metrics."
        if loop.observer is not None and loop.observer.kind == "printed":
            reason = ("the closed loop is unstable: the printed observer (8) gives "
                      "d_hat2' = lambda2*g4r*(d2 - d_hat2) with g4r < 0, so the estimate diverges "
                      f"(a pole at {worst:+.4g} rad/s).")
        return Assessment(False, reason, diag, None)
    if not simulate:
        return Assessment(True, None, diag, None)
    try:
        traj = loop.simulate(gains, options)
        # the check must not share the run's blind spots: besides 100x tighter tolerances its
        # step is bounded on every piece (flat ones too) by half the road's shortest feature
        tight = check_options or options.tighter()
        check = loop.simulate(gains, tight, fresh=True, max_step=loop.road.shortest_feature / 2)
    except SimulationError as err:
        return Assessment(False, f"the integrator could not compute this design: {err}.", diag, None)
    m, m2 = compute_metrics(traj), compute_metrics(check)
    ok, worst = _agree(m, m2, rtol)
    info = {"reltol": tight.reltol, "abstol": tight.abstol,
            "max_step": loop.road.shortest_feature / 2 if math.isfinite(loop.road.shortest_feature) else None,
            "max_relative_difference": worst, "rtol": rtol, "threshold": rtol, "metrics": m2}
    if not ok:
        reason = (f"CVODES results change by {worst:.1e} (relative) when the tolerances are tightened "
                  f"to reltol {tight.reltol:g}, abstol {tight.abstol:g}, more than {rtol:.0e}: the "
                  "integrator's tolerance or rounding, not the design, decides the numbers (tighten "
                  "reltol/abstol, or lower the design's gains).")
        return Assessment(False, reason, diag, None, None, info, verified=False)
    return Assessment(True, None, diag, m, traj, info, verified=True)
