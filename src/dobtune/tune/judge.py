"""Whether a tuning's problem answers a question: one-line notes beside its result.

Three findings make a result's ranking mean little, each with the fix a user types:

- the problem's limit is zero: the law that cancels the suspension force holds the body still
  while the wheel rides the road undamped on the tire (docs/design.md, DESIGN section 8), and
  it meets every limit of the problem, so the preview bound (analysis.bound) tends to zero and
  any family that can approach that law does too;
- free gains end on a bound of their search box: the optimum lies beyond it;
- no limit is active at the tuned design: the limits do not shape it.

Imports the base, model and sim layers and the other tune modules.
"""
from __future__ import annotations

import math

import numpy as np

#: a limit counts as active at the tuned design when its value comes within this fraction of it
ACTIVE_RTOL = 1e-3
#: the constraint-table entries that are physical limits or requirements (not the gain cap or
#: the theorem's conditions); robust tunings name them ``name[scenario]``
LIMIT_ENTRIES = ("susp_travel_peak", "force_peak", "tire_load_peak", "tire_load_rms", "tire_load_min",
                 "decay_rate", "end_state", "susp_travel_rms")


def holding_still(vehicle, road, t_end, dt=None):
    """The metrics of the law u = -Ka*(xs - xw) - Ca*(xs' - xw') on ``road``: the body stays at
    rest and the wheel is an undamped oscillator on the tire, Mus*xw'' = -Kt*(xw - r).

    Exact for a piecewise-linear road between the samples (scipy's first-order hold on a grid
    of at most 1e-4 s and a twentieth of the road's shortest feature).

    Returns
    -------
    dict
        ``susp_travel_peak`` (m), ``force_peak`` (N), ``tire_load_peak`` (N, |Kt*(xw - r)|) and
        ``tire_load_rms`` (N, sampled mean over [0, T]) and ``susp_travel_rms`` (m, likewise).
    """
    from scipy.signal import lsim

    feature = road.shortest_feature
    dt = dt or min(1e-4, feature / 20 if math.isfinite(feature) else 1e-4)
    t = np.linspace(0.0, t_end, int(math.ceil(t_end / dt)) + 1)
    r = road(t)
    w2 = vehicle.Kt / vehicle.Mus
    A, B = np.array([[0.0, 1.0], [-w2, 0.0]]), np.array([[0.0], [w2]])
    C, D = np.eye(2), np.zeros((2, 1))
    _, y, _ = lsim((A, B, C, D), r, t, interp=True)
    xw, vw = y[:, 0], y[:, 1]
    tire = vehicle.Kt * (xw - r)
    return {"susp_travel_peak": float(np.max(np.abs(xw))),
            "force_peak": float(np.max(np.abs(vehicle.Ka * xw + vehicle.Ca * vw))),
            "tire_load_peak": float(np.max(np.abs(tire))),
            "tire_load_rms": float(math.sqrt(np.mean(tire ** 2))),
            "susp_travel_rms": float(math.sqrt(np.mean(xw ** 2)))}


def zero_limit(problem):
    """The holding-still metrics (the worst over the problem's scenarios) when that law meets
    every limit of ``problem``, so the problem's limit is zero; None when some limit excludes it
    (a decay rate or rest at the end always do: its wheel never settles) or the objective is not
    the body acceleration alone."""
    lim = problem.limits
    if lim.decay_rate is not None or lim.rest_at_end is not None or problem.any_stationary:
        return None
    if {t for t, w in problem.weights if w > 0} - {"acc_rms", "acc_wk_rms"}:
        return None  # force or travel in the objective: holding still is not free
    worst = {}
    for sc in problem.scenario_list():
        m = holding_still(sc.vehicle, sc.road, problem.options.t_end)
        static = sc.vehicle.static_load
        ok = (m["susp_travel_peak"] <= lim.travel and m["force_peak"] <= lim.force
              and (not (lim.tire_load or lim.tire_contact) or m["tire_load_peak"] <= static)
              and (lim.tire_load_rms is None or m["tire_load_rms"] <= lim.tire_load_rms)
              and (lim.travel_rms is None or m["susp_travel_rms"] <= lim.travel_rms))
        if not ok:
            return None
        worst = {k: max(v, worst.get(k, 0.0)) for k, v in m.items()}
    return worst


def _zero_note(m, passive_tire_rms):
    return (f"this problem's limit is zero: holding the body still (the wheel rides the road undamped: "
            f"travel {m['susp_travel_peak']:.3g} m, force {m['force_peak']:.4g} N, tire-load RMS "
            f"{m['tire_load_rms']:.4g} N) meets every limit, so the preview bound is unconverged toward "
            f"zero and the result ranks nothing; add a requirement: --decay-rate 3 or "
            f"--tire-load-rms-limit {passive_tire_rms:.4g}, the passive car's (in a study: "
            f"limits.decay_rate, limits.tire_load_rms).")


def _bounds_note(flags, problem):
    names = " ".join(flags)
    sides = " and ".join(sorted(set(flags.values())))
    example = next(iter(flags))
    lo, hi = problem.bound(example)
    wider = f"{lo / 10:g}:{hi:g}" if flags[example] == "lower" else f"{lo:g}:{hi * 10:g}"
    more = f" (and so on for {' '.join(list(flags)[1:])})" if len(flags) > 1 else ""
    return (f"{names} end on the {sides} bound of their search box: the optimum lies beyond it; widen "
            f"it with --bound {example}={wider}{more} (in a study: tune.bounds).")


def active_limits(constraints):
    """The names of the limits and requirements of a constraint table that are active (within
    :data:`ACTIVE_RTOL` of their limit, or broken)."""
    out = []
    for name, c in (constraints or {}).items():
        if name.split("[")[0] not in LIMIT_ENTRIES or c.get("value") is None or not c.get("limit"):
            continue
        v, lim = c["value"], c["limit"]
        if c.get("sense") == ">":
            active = v <= lim + ACTIVE_RTOL * abs(lim)
        else:
            active = v >= lim - ACTIVE_RTOL * abs(lim)
        if active:
            out.append(name)
    return out


def problem_notes(result, passive_tire_rms=None):
    """One-line notes on what a tuning's result can say (empty: nothing to add): the problem's
    limit is zero (:func:`zero_limit`), gains on their search box's bounds, no active limit.

    ``passive_tire_rms`` (N): the passive car's, for the suggested limit (computed if None).
    """
    if result.metrics is None or result.status not in ("optimal", "unconverged"):
        return []
    pb, notes = result.problem, []
    m = zero_limit(pb)
    if m is not None:
        if passive_tire_rms is None:
            from dobtune.sim.evaluation import evaluate

            sc = pb.scenario_list()[0]
            passive_tire_rms = evaluate("passive", vehicle=pb.vehicle, plant=sc.vehicle, road=sc.road,
                                        options=pb.options).metrics["tire_load_rms"]
        notes.append(_zero_note(m, passive_tire_rms))
    flags = result.at_bounds
    if flags:
        notes.append(_bounds_note(flags, pb))
    if not active_limits(result.constraints):
        notes.append("no limit is active at the tuned design: the limits do not shape it (the objective "
                     "alone decides); tighten a limit (--travel-limit, --force-limit) or add a requirement.")
    return notes
