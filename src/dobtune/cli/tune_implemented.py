"""`dobtune tune --implementation NAME|FILE`: tune through the sampled loop of an implementation."""
from __future__ import annotations

import json
import sys

from dobtune.cli.options import (EXIT_FAILED, EXIT_INFEASIBLE, EXIT_OK, EXIT_UNCONVERGED, _json_default,
                                 core_names, load_implementation)
from dobtune.cli.tables import format_table as table
from dobtune.errors import InputError


def _fmt(v, spec=".4g"):
    return "-" if v is None else format(v, spec)


def _refuse_unsupported(args, problem):
    """What the sampled-loop tuning does not compute is refused (one line, exit 2), never silently
    ignored: the Wk-weighted objective term on the bump in the time domain (the comfort filter is
    carried beside the loop on a road that enters as an input only). Every road is taken: the bump as its exosystem, any
    other as an input held linearly between knots. --stationary on an iso8608 road takes every
    term (the stationary metrics of the sampled loop)."""
    from dobtune.cli.options import OPTION_NAMES
    from dobtune.model.road import Bump
    from dobtune.tune.sampled import INPUT_ROAD_SIGNALS, RMS_SIGNALS

    if problem.stationary:
        return  # the problem checked its roads are iso8608; every term is stationary
    bump = any(isinstance(sc.road, Bump) for sc in problem.scenario_list())
    known = RMS_SIGNALS if bump else INPUT_ROAD_SIGNALS
    if any(t not in known for t, w in problem.weights if w > 0):
        option = OPTION_NAMES["objective"]
        raise InputError(f"{option} is not computed by the tuning through an implementation on the bump in "
                         f"the time domain (its sampled loop gives the objective terms {', '.join(known)} there; "
                         "acc_wk_rms is taken on any other --road, and with --stationary, "
                         "docs/implementation.md)", key=option,
                         expected=f"{option} without --implementation, on another --road, or with --stationary",
                         found=f"{option} with --implementation on the bump")


def run_implemented(args, problem, settings):
    from dobtune.tune.results import STATUS_INFEASIBLE, STATUS_OPTIMAL, STATUS_UNCONVERGED
    from dobtune.tune.sampled import ImplementedTuning, tune_implemented
    from dataclasses import replace

    _refuse_unsupported(args, problem)
    impl = load_implementation(args.implementation)
    try:
        spec = ImplementedTuning(impl, mass_range=args.mass_range, crossover_max=args.crossover_max,
                                 delay_margin_min=args.delay_margin_min,
                                 noise_force_rms_max=args.noise_force_rms_max)
    except InputError as err:
        key = "--implementation" if err.key.startswith("implementation") else "--" + err.key.replace("_", "-")
        raise InputError(err.detail, key=key, expected=err.expected, found=err.found) from None
    problem = replace(problem, aggregate=args.aggregate)
    if not args.json:
        print(f"tuning {problem.controller} in {problem.coordinates} coordinates through implementation "
              f"'{impl.name}' ({impl.rate_hz:g} Hz, {impl.delay_samples} sample(s) of delay), body mass "
              f"x {', '.join(f'{f:g}' for f in spec.factors())} ({args.aggregate}); {settings.starts} + 1 "
              f"starts", file=sys.stderr, flush=True)
    from dobtune.cli.progress import tuning_progress as _progress
    with core_names():  # a refused levelling names --levelling
        out = tune_implemented(problem, settings, spec, progress=_progress(problem.controller)).as_dict()
    from dobtune.cli.export import save_tuned_design
    save_tuned_design(args, problem, out)
    if args.json:
        print(json.dumps(out, indent=2, default=_json_default))
    else:
        print(summary(out))
    if out["status"] == STATUS_OPTIMAL:
        return EXIT_OK
    if out["status"] == STATUS_UNCONVERGED:
        return EXIT_UNCONVERGED
    return EXIT_INFEASIBLE if out["status"] == STATUS_INFEASIBLE else EXIT_FAILED


def _gain_items(g):
    """(name, value) of the gains JSON: c1.., lambda1.., eps1.. of the recursion, else the family's own."""
    items = ([(f"c{i + 1}", c) for i, c in enumerate(g["c"] or [])]
             + [(f"lambda{i + 1}", c) for i, c in enumerate(g["lambda"] or [])]
             + [(f"eps{i + 1}", c) for i, c in enumerate(g["epsilon"] or [])])
    return items + [(k, v) for k, v in g.items() if k not in ("c", "lambda", "epsilon")]


def summary(out):
    """The text form of a tuning through an implementation."""
    g = out["gains"]
    lev = f", levelling {out['levelling']:g} s" if out.get("levelling") is not None else ""
    lines = [f"{out['controller']} ({out['coordinates']}{lev}) through '{out['implementation']}': {out['status']}: "
             f"{out['message']}",
             "gains: " + ", ".join(f"{k} = {_fmt(v)}" for k, v in _gain_items(g)),
             f"acc_rms on '{out['implementation']}' (design car): {_fmt(out['acc_rms'])} m/s^2; ideal loop "
             f"{_fmt(out['acc_rms_ideal'])}; passive {_fmt(out['acc_rms_passive'])}", ""]
    rows = [[r["name"], "yes" if r["stable"] else "NO", _fmt(r["spectral_radius"], ".6f"),
             _fmt((r["metrics"] or {}).get("acc_rms")), _fmt((r["metrics"] or {}).get("susp_travel_peak")),
             _fmt((r["metrics"] or {}).get("force_peak")), _fmt((r["margins"] or {}).get("crossover")),
             _fmt((r["margins"] or {}).get("phase_deg"), ".3g"), _fmt(r["noise_force_rms"])]
            for r in out["scenarios"]]
    lines.append(table(["car", "stable", "rho", "acc_rms", "susp_travel_peak", "force_peak", "crossover",
                        "PM deg", "noise F"], rows))
    lines.append(f"theorem's conditions: {'imposed (--theorem)' if out.get('theorem') else 'not imposed'}; "
                 f"{out['theorem_note']}")
    if out["status"] == "infeasible" and out.get("theorem"):
        lines.append("note: the theorem's conditions (lambda_j/omega > n_j*eps_j, imposed by --theorem) "
                     "tie small observer bandwidths to small eps_j, i.e. to large gains and a fast loop; the "
                     "README section 'Which designs can run on a car' measures how fast, against what the "
                     "implementation tolerates.")
    if out["ladder"]:
        lines.append("")
        lines.append(table(["rung", "stable", "rho", "acc_rms", "crossover"],
                           [[r["name"], "yes" if r["stable"] else "NO", _fmt(r["spectral_radius"], ".6f"),
                             _fmt((r["metrics"] or {}).get("acc_rms")), _fmt(r["crossover"])]
                            for r in out["ladder"]]))
    return "\n".join(lines)
