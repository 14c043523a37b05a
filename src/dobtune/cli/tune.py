"""`dobtune tune`: tune one controller's gains, then compare it with the paper's under the same limits."""
from __future__ import annotations

import json
import math
import sys

from dobtune.cli.options import (EXIT_FAILED, EXIT_INFEASIBLE, EXIT_OK, EXIT_UNCONVERGED, _json_default,
                                 core_names, require_stationary_road, road_from_spec, sim_options)
from dobtune.cli.tables import comparison_table, tuning_summary
from dobtune.errors import InputError


def _progress(label):
    from dobtune.model.design import CONTROLLERS

    family = CONTROLLERS.get(label)
    # the last start: the published gains of the paper's laws, a baseline family's defaults
    last = "default gains" if family is not None and not family.recursion else "paper's gains"

    def report(k, n, r):
        obj = f"{r.objective:.5g}" if math.isfinite(r.objective) else "-"
        which = last if r.index == n - 1 else f"start {r.index + 1}"
        print(f"[{label}] {k}/{n} done ({which}): {r.status}, objective {obj}, "
              f"{r.iterations} iterations, {r.seconds:.1f} s", file=sys.stderr, flush=True)
    return report


def _fraction(text):
    """--mass-range: a number in [0, 1)."""
    import argparse
    try:
        v = float(text)
    except ValueError:
        v = None
    if v is None or not 0 <= v < 1:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1); found {text!r}")
    return v


def _parse_fix(items, names=None):
    from dobtune import GAIN_NAMES

    names = names or GAIN_NAMES
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in names:
            raise InputError(key="--fix", expected="NAME=VALUE with NAME one of " + ", ".join(names),
                             found=repr(item))
        try:
            v = float(value)
        except ValueError:
            raise InputError(key=f"--fix {name}", expected="a number", found=repr(value)) from None
        out[name] = v
    return tuple(out.items())


def _parse_bounds(items, family=None):
    from dobtune import GAIN_NAMES

    names = family.names if family is not None else GAIN_NAMES
    out = {}
    for item in items or []:
        name, sep, rng = item.partition("=")
        lo, sep2, hi = rng.partition(":")
        if not sep or not sep2 or name.strip() not in names:
            raise InputError(key="--bound", expected="NAME=LOW:HIGH with NAME one of " + ", ".join(names),
                             found=repr(item))
        try:
            out[name.strip()] = (float(lo), float(hi))
        except ValueError:
            raise InputError(key=f"--bound {name}", expected="two numbers LOW:HIGH", found=repr(rng)) from None
        lo_v, hi_v = out[name.strip()]
        log = family.parameter(name.strip()).log if family is not None else True
        if not (0 < lo_v < hi_v < math.inf if log else -math.inf < lo_v < hi_v < math.inf):
            raise InputError(key=f"--bound {name.strip()}",
                             expected="0 < LOW < HIGH < inf" if log else "LOW < HIGH, finite", found=repr(rng))
    return tuple(out.items())


def _parse_objective(items):
    """--objective TERM=WEIGHT (repeatable) -> weights; default acc_rms alone."""
    if not items:
        return (("acc_rms", 1.0),)
    out = {}
    for item in items:
        term, sep, value = item.partition("=")
        try:
            out[term.strip()] = float(value) if sep else 1.0
        except ValueError:
            raise InputError(key=f"--objective {term.strip()}", expected="a number", found=repr(value)) from None
    return tuple(out.items())


def theorem_imposed(args):
    """Whether the theorem's conditions are constraints: --theorem, else on without
    --implementation (they prove the ideal loop stable) and off with it (the sampled loop's
    stability is imposed directly; the conditions prove nothing about it)."""
    return bool(args.theorem or not (args.no_theorem or args.implementation))


def cmd_tune(args):
    from dobtune.model.design import CONTROLLERS
    from dobtune.model.road import Bump
    from dobtune.study.config import load_vehicle
    from dobtune.tune import (STATUS_INFEASIBLE, STATUS_OPTIMAL, STATUS_UNCONVERGED, Limits, SolverSettings,
                       TuningProblem, comparison)

    if args.theorem and args.no_theorem:
        raise InputError(key="--theorem", expected="either --theorem or --no-theorem", found="both")
    if getattr(args, "save_design", None):  # --save-design FILE: refused before any work
        from dobtune.study.designs import check_design_path
        check_design_path(args.save_design)
    family = CONTROLLERS[args.controller]
    if not family.recursion and args.coordinates is not None:
        raise InputError(f"{args.controller} is not derived in design coordinates", key="--coordinates",
                         expected="no --coordinates with --controller " + args.controller,
                         found=f"--coordinates {args.coordinates}")
    if not family.recursion and (args.no_theorem or args.theorem):
        flag = "--no-theorem" if args.no_theorem else "--theorem"
        raise InputError(f"{args.controller} has no theorem conditions", key=flag,
                         expected=f"{flag} with --controller dobc only", found=flag)
    require_stationary_road(args)
    coords = args.coordinates or family.default_coordinates(tuned=True)
    vehicle = load_vehicle(args.vehicle)
    road = road_from_spec(args.road) if args.road else Bump()
    with core_names():  # the problem names its fields (fix, bounds); say the options the user typed
        problem = TuningProblem(controller=args.controller, coordinates=coords, vehicle=vehicle, road=road,
                                options=sim_options(args), fixed=_parse_fix(args.fix, family.names),
                                bounds=_parse_bounds(args.bound, family),
                                limits=Limits(args.travel_limit, args.force_limit, args.tire_load_limit,
                                              tire_load_rms=args.tire_load_rms_limit,
                                              tire_contact=args.tire_contact, decay_rate=args.decay_rate,
                                              rest_at_end=args.rest_at_end),
                                weights=_parse_objective(args.objective), stationary=args.stationary,
                                theorem=theorem_imposed(args), gain_cap=args.gain_cap, levelling=args.levelling)
        settings = SolverSettings(starts=args.starts, seed=args.seed, jobs=args.jobs, max_iter=args.max_iter,
                                  constraints=args.constraints, max_seconds=args.max_seconds)
    if args.implementation:
        from dobtune.cli.tune_implemented import run_implemented
        return run_implemented(args, problem, settings)
    extra = [o for o in ("crossover_max", "delay_margin_min", "noise_force_rms_max") if getattr(args, o)]
    if extra:
        raise InputError(key="--" + extra[0].replace("_", "-"), expected="--implementation with it",
                         found="no --implementation")
    if not args.json:
        reqs = "".join(f", {k} {v}" for k, v in problem.limits.requirements().items())
        lev = f" (levelling {problem.levelling:g} s)" if problem.levelling is not None else ""
        print(f"tuning {problem.controller}{lev} in {coords} coordinates on '{vehicle.name}', "
              f"{road.describe()['type']} road{' (stationary objective)' if problem.stationary else ''}, "
              f"T = {problem.options.t_end:g} s; limits {problem.limits.travel:g} m, "
              f"{problem.limits.force:g} N{reqs}; {settings.starts} + 1 starts, seed {settings.seed}, "
              f"{settings.jobs} job(s)", file=sys.stderr, flush=True)
    from dobtune.tune import tune
    main = tune(problem, settings, progress=_progress(problem.controller))
    rows, tuned = comparison(problem, settings, progress=_progress("comparison"), tuned={problem.controller: main})
    from dobtune.cli.export import save_tuned_design
    save_tuned_design(args, problem, main.as_dict())
    if args.json:
        out = main.as_dict()
        out["requirements"] = main.requirements  # achieved values, imposed or not
        out["comparison"] = [r.as_dict() for r in rows]
        print(json.dumps(out, indent=2, default=_json_default))
    else:
        print(tuning_summary(main))
        print()
        print("comparison under the same limits:")
        print(comparison_table(rows, problem, args.columns, args.wide, args.digits))
    if main.status == STATUS_OPTIMAL:
        return EXIT_OK
    if main.status == STATUS_UNCONVERGED:
        return EXIT_UNCONVERGED
    return EXIT_INFEASIBLE if main.status == STATUS_INFEASIBLE else EXIT_FAILED
