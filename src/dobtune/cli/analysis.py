"""`dobtune assess`, `response` and `bound`: the implementation ladder, transmissibility and the
physical limit of one car."""
from __future__ import annotations

import json
import math
import sys

from dobtune.cli.options import (EXIT_INFEASIBLE, EXIT_OK, EXIT_REFUSED, VEHICLE_HELP, _designs,
                                 design_options, _gains, _json_default, positive, _writable_folder,
                                 add_design_file, add_sim_options, check_grid, core_names, from_field,
                                 levelling_for, road_from_spec, sim_options)
from dobtune.cli.simulate import add_designs_options, evaluations_exit
from dobtune.cli.tables import RUNG_HEADER, _fmt, _rung_cells, format_table
from dobtune.errors import InputError


def add_assess_parser(a):
    """The options of `dobtune assess` on its parser ``a``."""
    from dobtune.model.design import CONTROLLERS

    a.add_argument("--controller", default="dobc", choices=list(CONTROLLERS))
    design_options(a)
    add_sim_options(a, tolerances=False)
    a.add_argument("--vehicle", default=None, help=VEHICLE_HELP)
    a.add_argument("--json", action="store_true", help="print a JSON array, one object per rung")
    a.set_defaults(func=cmd_assess)
    add_design_file(a)


def add_response_parser(fq):
    """The options of `dobtune response` on its parser ``fq``: the designs as simulate has them."""
    add_designs_options(fq)
    fq.add_argument("--vehicle", default=None, help=VEHICLE_HELP)
    fq.add_argument("--freq", default=None, metavar="F1,F2,...",
                    help="frequencies in Hz (default: 400 log-spaced from 0.1 to 100)")
    fq.add_argument("--plot", default=None, metavar="DIR", help="write the figure (PNG and PDF) to DIR")
    fq.add_argument("--json", action="store_true", help="print a JSON array, one object per controller")
    fq.set_defaults(func=cmd_response)
    add_design_file(fq)


def add_bound_parser(b):
    """The options of `dobtune bound` on its parser ``b``: limits from :class:`BoundLimits`, the
    grid from :func:`physical_bound`'s own defaults."""
    import inspect

    from dobtune.analysis.bound import BoundLimits, physical_bound

    grid = inspect.signature(physical_bound).parameters
    b.add_argument("--road", default=None, metavar="SPEC",
                   help="TYPE[,KEY=VALUE...] as a study's road, e.g. iso8608,road_class=C,speed=20 "
                   "(default: the paper's bump)")
    b.add_argument("--travel-limit", **from_field(BoundLimits, "travel", "m ({default:g})",
                                                  type=positive("--travel-limit")))
    b.add_argument("--force-limit", **from_field(BoundLimits, "force", "N ({default:g})",
                                                 type=positive("--force-limit")))
    b.add_argument("--tire-load-rms-limit", **from_field(BoundLimits, "tire_load_rms",
                                                         "dynamic tire-load RMS limit, N (default none)",
                                                         type=positive("--tire-load-rms-limit")))
    b.add_argument("--tire-contact", action="store_true",
                   help="keep the tire on the road: Kt*(xw - r) <= the static load (Mb+Mus)*g at the knots")
    b.add_argument("--causal", action="store_true",
                   help="instead: the least stationary RMS any causal linear controller reaches on an iso8608 "
                        "--road (H2, docs/causal.md)")
    b.add_argument("--travel-rms-limit", type=positive("--travel-rms-limit"), default=None, metavar="M",
                   help="with --causal: suspension-travel RMS limit, m (default: the passive car's)")
    b.add_argument("--objective", default=None, choices=["acc_rms", "acc_wk_rms"],
                   help="with --causal: the RMS minimised (default acc_wk_rms)")
    b.add_argument("--dt", type=positive("--dt"), default=grid["dt"].default,
                   help=f"knot spacing, s ({grid['dt'].default:g})")
    b.add_argument("--t-end", type=positive("--t-end"), default=grid["t_end"].default,
                   help=f"horizon T, s ({grid['t_end'].default:g})")
    b.add_argument("--vehicle", default=None, help=VEHICLE_HELP)
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_bound)


def cmd_assess(args):
    from dobtune.study.config import load_vehicle
    from dobtune.sim.evaluation import evaluate
    from dobtune.analysis.implementation import assess_ladder

    if args.design:  # --design FILE: the file's family, gains, coordinates and car
        _, by_name, vehicle = _designs(args)
        gains = by_name[args.controller]
    else:
        gains = _gains(args, [args.controller])[args.controller]
        vehicle = load_vehicle(args.vehicle)
    options = sim_options(args)
    with core_names():
        ev = evaluate(args.controller, gains, args.coordinates, observer="nominal", vehicle=vehicle, options=options,
                      omega=args.omega, levelling=args.levelling)
    if not ev.realizable:
        if ev.status != "unverified":  # evaluations_exit says why an unverified one stops
            print(f"dobtune: {ev.label} refused: {ev.assessment.reason}", file=sys.stderr)
        if args.json:
            print("[]")
        return evaluations_exit([ev])
    rungs = assess_ladder(ev.loop.design, gains, options)
    if args.json:
        print(json.dumps([r.as_dict() for r in rungs], indent=2, default=_json_default))
    else:
        print(f"{ev.label} on '{vehicle.name}', paper bump, T = {options.t_end:g} s")
        print(format_table(["rung"] + RUNG_HEADER, [[r.name] + _rung_cells(r) for r in rungs]))
    return EXIT_OK


def _frequencies(text):
    if text is None:
        return None
    parts = [p.strip() for p in str(text).split(",") if p.strip()]
    out = []
    for p in parts:
        try:
            v = float(p)
        except ValueError:
            v = math.nan
        if not math.isfinite(v) or v <= 0:
            raise InputError(key="--freq", expected="positive frequencies in Hz, comma-separated", found=repr(p))
        out.append(v)
    if not out:
        raise InputError(key="--freq", expected="positive frequencies in Hz, comma-separated", found=repr(text))
    return out


def cmd_response(args):
    from dobtune.analysis.frequency import judge, transmissibility

    names, gains, vehicle = _designs(args)
    freq = _frequencies(args.freq)
    if args.plot:
        _writable_folder("--plot", args.plot)
    evals = [judge(n, gains[n], args.coordinates, observer=args.observer, vehicle=vehicle, omega=args.omega,
                   levelling=levelling_for(n, args.levelling)) for n in names]
    results = [transmissibility(e, freq) for e in evals]
    if args.plot:
        from dobtune.report.plots import plot_transmissibility
        good = [r for r in results if r is not None]
        passive = None
        if good and not any(r.controller == "passive" for r in good):
            passive = transmissibility(judge("passive", None, vehicle=vehicle), freq)
        paths = plot_transmissibility(good, args.plot, reference=passive) if good else []
        print(f"figures: {', '.join(paths)}", file=sys.stderr)
    if args.json:
        out = []
        for e, r in zip(evals, results):
            if r is not None:
                out.append(r.as_dict())
            else:
                from dobtune.analysis.frequency import describe
                out.append(dict(describe(e), frequency_hz=None, magnitude=None))
        print(json.dumps(out, indent=2))
    else:
        for e, r in zip(evals, results):
            if r is None:
                print(f"{e.label} refused: {e.assessment.reason}")
                continue
            print(f"{r.label}: |H| per metre of road height (wheel hop {r.wheel_hop_hz:.3g} Hz)")
            header = ["f [Hz]", *r.magnitude]
            step = max(1, len(r.frequency_hz) // 25) if freq is None else 1
            rows = [[f, *(r.magnitude[k][i] for k in r.magnitude)]
                    for i, f in enumerate(r.frequency_hz) if i % step == 0]
            print(format_table(header, rows))
    return EXIT_OK if all(e.realizable for e in evals) else EXIT_REFUSED


def cmd_bound(args):
    from dobtune.analysis.bound import BoundInfeasible, BoundLimits, physical_bound
    from dobtune.cli.causal import check_causal_options, cmd_bound_causal
    from dobtune.study.config import load_vehicle

    check_causal_options(args)
    if args.causal:
        return cmd_bound_causal(args)
    road = road_from_spec(args.road) if args.road else None
    vehicle = load_vehicle(args.vehicle)
    with core_names():
        limits = BoundLimits(args.travel_limit, args.force_limit, args.tire_load_rms_limit, args.tire_contact)
    if args.dt > args.t_end / 2:
        raise InputError(key="--dt", expected=f"at most half of --t-end ({args.t_end / 2:g} s)", found=repr(args.dt))
    check_grid(args.t_end, args.dt / 2)  # the bound also solves on the halved grid
    try:
        out, _ = physical_bound(vehicle, road, limits, t_end=args.t_end, dt=args.dt)
    except BoundInfeasible as err:
        print(f"dobtune: {err}", file=sys.stderr)
        if args.json:  # scripts still get an object: no bound exists under these limits
            print(json.dumps({"status": "infeasible", "reason": str(err), "acc_rms": None, "dt": args.dt,
                              "t_end": args.t_end, "converged": None, "active": None,
                              "limits": {"travel": limits.travel, "force": limits.force,
                                         "tire_load_rms": limits.tire_load_rms,
                                         "tire_contact": limits.tire_contact}}, indent=2,
                             default=_json_default))
        return EXIT_INFEASIBLE
    if args.json:
        print(json.dumps(out, indent=2, default=_json_default))
        return EXIT_OK
    p = out["passive"]
    rows = [["acc_rms [m/s^2]", out["acc_rms"], p["acc_rms"]],
            ["acc_rms at dt/2 [m/s^2]", out["acc_rms_half_dt"], "-"],
            ["susp_travel_peak [m]", out["susp_travel_peak"], p["susp_travel_peak"]],
            ["force_peak [N]", out["force_peak"], 0.0],
            ["tire_load_rms [N]", out["tire_load_rms"], p["tire_load_rms"]],
            ["tire_load_min [N]", out["tire_load_min"], p["tire_load_min"]]]
    print(f"physical limit (full preview) on the {out['road']['type']} road, T = {out['t_end']:g} s, "
          f"dt = {out['dt']:g} s")
    print(format_table(["", "bound", "passive"], rows))
    print(f"converged (dt vs dt/2 within 1%): {_fmt(out['converged'])}; "
          f"active limits: {', '.join(out['active']) or 'none'}")
    return EXIT_OK
