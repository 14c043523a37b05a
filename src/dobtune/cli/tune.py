"""`dobtune tune`: tune one controller's gains, then compare it with the paper's under the same limits."""
from __future__ import annotations

import json
import math
import sys
import textwrap
import time
from dataclasses import replace

from dobtune.cli.options import (EXIT_FAILED, EXIT_INFEASIBLE, EXIT_OK, EXIT_UNCONVERGED, _json_default,
                                 core_names, require_stationary_road, road_from_spec, sim_options)
from dobtune.cli.progress import tuning_progress as _progress
from dobtune.cli.tables import comparison_table, tuning_summary
from dobtune.errors import InputError

#: the terminal width tune's notes are wrapped to (as its tables)
NOTE_WIDTH = 100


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


def _mixed_scenarios(args, vehicle, road):
    """``--stationary-road SPEC`` (repeatable): the scenarios of a mixed problem, the --road one
    (named by its type) then one per SPEC judged stationary ('stationary', 'stationary2', ...)
    with the ``--stationary-objective`` (default: the problem's); () without the option."""
    from dobtune.tune import Scenario

    specs = args.stationary_road or []
    if args.stationary_objective and not specs:
        raise InputError(key="--stationary-objective", expected="--stationary-road beside it",
                         found="no --stationary-road")
    if not specs:
        return ()
    if not args.implementation:
        raise InputError("mixed stationary and time-domain scenarios are tuned through an implementation "
                         "from the command line (the ideal loop takes them in a study: scenarios[].stationary)",
                         key="--stationary-road", expected="--implementation with it", found="no --implementation")
    weights = _parse_objective(args.stationary_objective) if args.stationary_objective else ()
    out = [Scenario(road.describe()["type"], vehicle, road)]
    for i, spec in enumerate(specs):
        r = road_from_spec(spec, "--stationary-road")
        if r.describe().get("type") != "iso8608":
            raise InputError(key="--stationary-road", expected="an iso8608 road (iso8608,road_class=C,speed=20)",
                             found=repr(spec))
        out.append(Scenario("stationary" + (str(i + 1) if len(specs) > 1 else ""), vehicle, r, stationary=True,
                            weights=weights))
    return tuple(out)


class Budget:
    """``--max-seconds``: the time budget of the whole command, shared by its tunings (None: none)."""

    def __init__(self, seconds, clock=time.monotonic):
        self.clock = clock
        self.deadline = None if seconds is None else clock() + seconds

    def share(self, settings, tunings):
        """``settings`` with ``max_seconds`` the equal share of what is left of the budget among
        the ``tunings`` still to run (time one leaves unused goes to the next); at least 1 ms, so
        a spent budget still runs each tuning's default start, stopped at once."""
        if self.deadline is None:
            return settings
        return replace(settings, max_seconds=max((self.deadline - self.clock()) / tunings, 1e-3))


def _passive_verified(problem):
    """Whether the passive car, which normalises the objective, passes the independent check at
    the problem's tolerances on every scenario (one line naming the tolerance to tighten if not:
    a tuning at those tolerances cannot be verified either)."""
    from dobtune.sim.evaluation import evaluate

    for sc in problem.scenario_list():
        ev = evaluate("passive", vehicle=problem.vehicle, plant=sc.vehicle, road=sc.road, options=problem.options)
        if ev.status == "unverified":
            print(f"dobtune: the passive car (the objective's scale) is {ev.assessment.reason}", file=sys.stderr)
            return False
    return True


def cmd_tune(args):
    from dobtune.model.design import CONTROLLERS
    from dobtune.model.road import Bump
    from dobtune.study.config import load_vehicle
    from dobtune.tune import (STATUS_INFEASIBLE, STATUS_OPTIMAL, STATUS_UNCONVERGED, Limits, SolverSettings,
                       TuningProblem, comparison)

    budget = Budget(args.max_seconds)  # the whole command's: it starts now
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
                                              tire_load_rms=args.tire_load_rms_limit, travel_rms=args.travel_rms_limit,
                                              tire_contact=args.tire_contact, decay_rate=args.decay_rate,
                                              rest_at_end=args.rest_at_end),
                                weights=_parse_objective(args.objective), stationary=args.stationary,
                                scenarios=_mixed_scenarios(args, vehicle, road),
                                theorem=theorem_imposed(args), gain_cap=args.gain_cap, levelling=args.levelling)
        settings = SolverSettings(starts=args.starts, seed=args.seed, jobs=args.jobs, max_iter=args.max_iter,
                                  constraints=args.constraints, max_seconds=args.max_seconds)
    if not _passive_verified(problem):
        return EXIT_FAILED
    if args.implementation:
        from dobtune.cli.tune_implemented import run_implemented
        return run_implemented(args, problem, budget.share(settings, 1))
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
    # the recursion's comparison tunes the other law too: the budget is shared between both
    main = tune(problem, budget.share(settings, 2 if family.recursion else 1), progress=_progress(problem.controller))
    rows, tuned = comparison(problem, budget.share(settings, 1), progress=_progress("comparison"),
                             tuned={problem.controller: main})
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
        for note in main.notes:  # what the result can say: the problem judged by itself
            print(textwrap.fill(f"note: {note}", NOTE_WIDTH, subsequent_indent="  ", break_on_hyphens=False))
    if main.status == STATUS_OPTIMAL:
        return EXIT_OK
    if main.status == STATUS_UNCONVERGED:
        return EXIT_UNCONVERGED
    return EXIT_INFEASIBLE if main.status == STATUS_INFEASIBLE else EXIT_FAILED
