"""`dobtune simulate`: controllers on a road, in time (CVODES) or stationary (from the road's PSD)."""
from __future__ import annotations

import json
import sys

from dobtune.cli.options import (EXIT_FAILED, EXIT_OK, EXIT_REFUSED, ROAD_HELP, VEHICLE_HELP, _designs,
                                 design_options, _json_default, _writable_folder, add_design_file,
                                 add_sim_options, core_names, levelling_for, load_implementation,
                                 require_stationary_road, road_from_spec, sim_options)
from dobtune.cli.tables import format_table, implemented_table, simulation_table
from dobtune.errors import InputError


#: the designs simulate and response run by default: the car and the paper's two laws
EVERY = ",".join(("passive", "backstepping", "dobc"))


def add_designs_options(parser):
    """--controller (a comma-separated list), the gain and coordinate options and --observer:
    the designs simulate and response run, exactly alike in both."""
    from dobtune.model.design import CONTROLLERS
    from dobtune.model.observer import OBSERVERS

    parser.add_argument("--controller", default=EVERY,
                        help=" | ".join(CONTROLLERS) + ", comma-separated (default: " + EVERY + ")")
    design_options(parser)
    parser.add_argument("--observer", default=OBSERVERS[0], choices=list(OBSERVERS))


def add_simulate_parser(s):
    """The options of `dobtune simulate` on its parser ``s``."""
    add_designs_options(s)
    add_sim_options(s)
    s.add_argument("--vehicle", default=None, help=VEHICLE_HELP)
    s.add_argument("--plot", default=None, metavar="DIR", help="write figures (PNG and PDF) to DIR")
    s.add_argument("--json", action="store_true", help="print a JSON array, one object per controller")
    s.add_argument("--implementation", default=None, metavar="NAME|FILE",
                   help="also run each design through an implementation: ideal, typical or a YAML file")
    s.add_argument("--road", default=None, metavar="SPEC", help=ROAD_HELP)
    s.add_argument("--stationary", action="store_true",
                   help="exact stationary RMS values on the --road (iso8608) from its PSD; no integration")
    s.set_defaults(func=cmd_simulate)
    add_design_file(s)  # --design FILE in place of the design options (docs/export.md)


def cmd_simulate(args):
    from dobtune.sim.evaluation import evaluate

    names, gains, vehicle = _designs(args)
    road = None
    if args.road is not None:
        road = road_from_spec(args.road)
    if args.stationary:
        return _stationary(args, names, gains, vehicle, road)
    options = sim_options(args)
    implementation = load_implementation(args.implementation) if args.implementation else None
    if args.plot:
        _writable_folder("--plot", args.plot)
    evals = [evaluate(n, gains[n], args.coordinates, observer=args.observer, vehicle=vehicle, road=road, options=options,
                      omega=args.omega, levelling=levelling_for(n, args.levelling)) for n in names]
    implemented = None
    if implementation is not None:
        from dobtune.analysis.implementation import assess
        implemented = [assess(e.loop.design, e.gains, implementation, options, road=road) if e.realizable else None
                       for e in evals]
    if args.plot:
        from dobtune.report.plots import plot_evaluations
        paths = plot_evaluations(evals, args.plot)
        print(f"figures: {', '.join(paths)}", file=sys.stderr)
    if args.json:
        out = [e.as_dict() for e in evals]
        for d, r in zip(out, implemented or ()):
            d["implementation"] = r.as_dict() if r else None
        print(json.dumps(out, indent=2, default=_json_default))
    else:
        print(simulation_table(evals))
        if implemented is not None:
            print(f"\non implementation '{implementation.name}':")
            print(implemented_table(evals, implemented))
    return evaluations_exit(evals)


def evaluations_exit(evals):
    """The exit code of simulated designs: 5 when any is unverified (its independent check
    disagreed; the line naming the tolerance to tighten goes to stderr), else 3 when any is
    refused, else 0."""
    bad = [e for e in evals if e.status == "unverified"]
    for e in bad:
        print(f"dobtune: {e.label} {e.assessment.reason}", file=sys.stderr)
    if bad:
        return EXIT_FAILED
    return EXIT_OK if all(e.realizable for e in evals) else EXIT_REFUSED


def _implemented_stationary(evaluation, impl, road):
    """The stationary metrics of the design's sampled loop through ``impl`` on the road's PSD, the
    sensor noise included (None when the loop is unstable there or the design is refused)."""
    from dobtune.analysis.implementation import ImplementedLoop, stationary_metrics

    if not evaluation.realizable:
        return {"implementation": impl.name, "stable": False, "metrics": None}
    loop = ImplementedLoop(evaluation.loop.design, evaluation.gains, impl)
    return {"implementation": impl.name, "stable": loop.stable(),
            "metrics": stationary_metrics(loop, road) if impl.rate_hz else None}


def _stationary(args, names, gains, vehicle, road):
    """`simulate --stationary`: exact RMS values on a stationary ISO 8608 road, no integration."""
    from dobtune.analysis.frequency import STATIONARY_METRICS, band_hz, describe, judge, stationary_metrics

    require_stationary_road(args)
    if args.plot:
        raise InputError(key="--plot", expected="no --plot with --stationary (see dobtune response)",
                         found=repr(args.plot))
    evals = [judge(n, gains[n], args.coordinates, observer=args.observer, vehicle=vehicle, omega=args.omega, road=road,
                   levelling=levelling_for(n, args.levelling)) for n in names]
    with core_names():
        f1, f2 = band_hz(road)
    impl = load_implementation(args.implementation) if args.implementation else None
    out = []
    for e in evals:
        d = describe(e)
        d["metrics"] = stationary_metrics(e, road)
        d["settings"]["stationary"] = {"method": "integral of |H|^2 times the road PSD over its band",
                                       "band_hz": [f1, f2]}
        if impl is not None:
            d["implementation"] = _implemented_stationary(e, impl, road)
        out.append(d)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        header = ["metric"] + [e.label for e in evals]
        rows = [[k] + [d["metrics"][k] if d["metrics"] else "refused" for d in out]
                for k in STATIONARY_METRICS]
        rows.append(["stable"] + [e.assessment.diagnostics.stable for e in evals])
        if impl is not None:
            header += [f"{e.label} @ {impl.name}" for e in evals]
            for row, k in zip(rows, STATIONARY_METRICS):
                row += [d["implementation"]["metrics"][k] if d["implementation"]["metrics"] else "unstable"
                        for d in out]
            rows[-1] += [d["implementation"]["stable"] for d in out]
        notes = [f"{e.label} refused: {e.assessment.reason}" for e in evals if not e.realizable]
        print(f"stationary RMS on {road.describe()['road_class']} at {road.speed:g} m/s, "
              f"band {f1:.4g}-{f2:.4g} Hz (SI units)")
        print(format_table(header, rows) + ("\n\n" + "\n".join(notes) if notes else ""))
    return EXIT_OK if all(e.realizable for e in evals) else EXIT_REFUSED
