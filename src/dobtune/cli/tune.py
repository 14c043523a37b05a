"""`dobtune tune`: tune one controller's gains, then compare it with the paper's under the same limits."""
from __future__ import annotations

import json
import math
import os
import sys
import textwrap
import time
from dataclasses import replace

from dobtune.cli.options import (EXIT_FAILED, EXIT_INFEASIBLE, EXIT_OK, EXIT_UNCONVERGED, LEVELLING_HELP,
                                 ROAD_HELP, VEHICLE_HELP, count, _json_default, parse_levelling, positive,
                                 add_sim_options, core_names, from_field, require_stationary_road,
                                 road_from_spec, sim_options, terminal_table_options)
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


def add_tune_parser(t):
    """The options of `dobtune tune` on its parser ``t``: defaults, choices and help of those that
    set a core setting from its dataclass field (:func:`~dobtune.cli.options.from_field`)."""
    from dobtune.model.design import COORDINATES, TUNABLE
    from dobtune.tune import OBJECTIVE_TERMS, SolverSettings, TuningProblem

    t.add_argument("--controller", **from_field(TuningProblem, "controller", choices=list(TUNABLE)))
    t.add_argument("--coordinates", default=None, choices=sorted(COORDINATES, reverse=True),
                   help="default: scaled for dobc, physical for backstepping (the recursion's laws only)")
    _requirement_options(t)
    t.add_argument("--objective", action="append", metavar="TERM=WEIGHT",
                   help="objective term and weight (repeatable; default acc_rms=1): " + " | ".join(OBJECTIVE_TERMS))
    t.add_argument("--stationary-road", action="append", metavar="SPEC",
                   help="with --implementation: also a scenario on this iso8608 road judged by its stationary "
                        "metrics, beside the --road one (repeatable; docs/implementation.md, mixed scenarios)")
    t.add_argument("--stationary-objective", action="append", metavar="TERM=WEIGHT",
                   help="the objective on the --stationary-road scenarios (repeatable; default: --objective's)")
    t.add_argument("--starts", **from_field(SolverSettings, "starts", "space-filling starts ({default})",
                                            type=count("--starts", 0)))
    t.add_argument("--seed", **from_field(SolverSettings, "seed", type=count("--seed", 0)))
    t.add_argument("--fix", action="append", metavar="NAME=VALUE", help="hold a gain at a value")
    t.add_argument("--bound", action="append", metavar="NAME=LOW:HIGH", help="bounds of a gain")
    t.add_argument("--no-theorem", action="store_true",
                   help="do not impose lambda_j > n_j*eps_j (the default with --implementation)")
    t.add_argument("--theorem", action="store_true",
                   help="impose the theorem's conditions lambda_j > n_j*eps_j: the default without "
                        "--implementation; with it they are off unless this is given, because they prove "
                        "stability of the ideal continuous loop only, while --implementation imposes the "
                        "sampled loop's stability directly (certificate rows, verified by its eigenvalues)")
    t.add_argument("--levelling", type=parse_levelling, default=None, metavar="TAU", help=LEVELLING_HELP)
    t.add_argument("--gain-cap", **from_field(TuningProblem, "gain_cap", "largest |feedback gain| allowed ({default:g})",
                                              type=positive("--gain-cap")))
    t.add_argument("--constraints", **from_field(SolverSettings, "constraints", choices=["aggregate", "pointwise"]))
    t.add_argument("--max-iter", **from_field(SolverSettings, "max_iter", "IPOPT iterations per start ({default})",
                                              type=count("--max-iter", 1)))
    t.add_argument("--jobs", type=count("--jobs", 1), default=min(2, os.cpu_count() or 1),
                   help="parallel processes for the starts (default: min(2, cores))")
    t.add_argument("--max-seconds", metavar="S", **from_field(
        SolverSettings, "max_seconds", "time budget of the whole command, shared by every tuning it "
        "runs (the comparison's too): no start begins after it, IPOPT stops at it; the paper's or the "
        "family's default start always runs first, so the result is never worse than it",
        type=positive("--max-seconds")))
    _implementation_options(t)
    add_sim_options(t)
    t.add_argument("--vehicle", default=None, help=VEHICLE_HELP)
    t.add_argument("--json", action="store_true")
    terminal_table_options(t)
    t.add_argument("--save-design", default=None, metavar="FILE",
                   help="write the tuned design to FILE (YAML, or JSON for a .json name), for --design FILE")
    t.set_defaults(func=cmd_tune)


def _requirement_options(t):
    """tune's limits and requirements, and the road they hold on."""
    from dobtune.tune import REST_TOLERANCE, Limits

    t.add_argument("--travel-limit", **from_field(Limits, "travel", "m ({default:g})",
                                                  type=positive("--travel-limit")))
    t.add_argument("--force-limit", **from_field(Limits, "force", "N ({default:g})",
                                                 type=positive("--force-limit")))
    t.add_argument("--tire-load-limit", action="store_true",
                   help="also keep |dynamic tire load| <= static load (Mb+Mus)*g")
    t.add_argument("--tire-load-rms-limit", metavar="N", type=positive("--tire-load-rms-limit"), default=None,
                   help="requirement: dynamic tire-load RMS <= N on every scenario (default none)")
    t.add_argument("--travel-rms-limit", metavar="M", type=positive("--travel-rms-limit"), default=None,
                   help="requirement: suspension-travel RMS <= M (m) on every scenario, the stationary RMS "
                        "with --stationary (as bound --causal's; default none)")
    t.add_argument("--tire-contact", action="store_true",
                   help="requirement: the tire never lifts off: Kt*(xw - r) <= (Mb+Mus)*g at every grid point "
                        "(the contact force (Mb+Mus)*g - Kt*(xw - r) stays >= 0)")
    t.add_argument("--decay-rate", metavar="SIGMA", type=positive("--decay-rate"), default=None,
                   help="requirement: every closed-loop pole has real part <= -SIGMA, 1/s (default none)")
    t.add_argument("--rest-at-end", metavar="TOL", nargs="?", const=REST_TOLERANCE, default=None,
                   type=positive("--rest-at-end"),
                   help="requirement: at T, (xs - r, xw - r, xs', xw') each within TOL of the passive car's "
                        f"peak (TOL default {REST_TOLERANCE:g})")
    t.add_argument("--road", default=None, metavar="SPEC", help=ROAD_HELP)
    t.add_argument("--stationary", action="store_true",
                   help="objective and tire-load RMS limit from the exact stationary RMS on the --road (iso8608)")


def _implementation_options(t):
    """tune through an implementation: the robust, sampled-loop tuning's options."""
    t.add_argument("--implementation", default=None, metavar="NAME|FILE",
                   help="tune through an implementation (sampled loop inside the NLP): typical or a YAML file")
    t.add_argument("--mass-range", type=_fraction, default=0.2, metavar="R",
                   help="with --implementation: robust over body mass (1-R, 1, 1+R) x the design car's (0.2)")
    t.add_argument("--aggregate", choices=["mean", "max"], default="mean",
                   help="with --implementation: objective over the cars, mean or worst case (mean)")
    t.add_argument("--crossover-max", type=positive("--crossover-max"), default=None, metavar="RAD_S",
                   help="with --implementation: loop crossover at the force input at most RAD_S")
    t.add_argument("--delay-margin-min", type=positive("--delay-margin-min"), default=None, metavar="S",
                   help="with --implementation: delay margin at the force input at least S")
    t.add_argument("--noise-force-rms-max", type=positive("--noise-force-rms-max"), default=None, metavar="N",
                   help="with --implementation: noise-driven force RMS at most N")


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
    from dobtune.tune.nlp import check_normalisers

    for sc in problem.scenario_list():
        ev = evaluate("passive", vehicle=problem.vehicle, plant=sc.vehicle, road=sc.road, options=problem.options)
        if ev.status == "unverified":
            print(f"dobtune: the passive car (the objective's scale) is {ev.assessment.reason}", file=sys.stderr)
            return False
        if ev.realizable and not problem.is_stationary(sc):  # refused before the banner, as every input
            with core_names():
                check_normalisers(ev.metrics, problem.weights_at(sc), sc, problem.options.t_end)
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
