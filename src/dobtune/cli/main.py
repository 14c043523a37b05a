"""The `dobtune` parser and entry point: one subcommand per job, each run by a ``cmd_*`` function."""
from __future__ import annotations

import inspect
import os
import sys

from dobtune import __version__
from dobtune.cli.analysis import cmd_assess, cmd_bound, cmd_response
from dobtune.cli.options import (EXIT_INPUT, LEVELLING_HELP, _count, _design_options, _figure_options, _levelling,
                                 _Parser, _positive, _size_options, terminal_table_options, add_sim_options,
                                 from_field, VEHICLE_HELP)
from dobtune.cli.simulate import cmd_simulate
from dobtune.cli.study import cmd_report, cmd_run, cmd_schema, cmd_validate
from dobtune.cli.tune import _fraction, cmd_tune
from dobtune.errors import DobtuneError


def build_parser():
    """The `dobtune` argument parser; defaults, choices and help of the options that set a core
    setting come from its dataclass field (:func:`~dobtune.cli.options.from_field`)."""
    from dobtune.analysis.bound import BoundLimits, physical_bound
    from dobtune.model.design import CONTROLLERS, COORDINATES, TUNABLE
    from dobtune.model.observer import OBSERVERS
    from dobtune.tune import OBJECTIVE_TERMS, REST_TOLERANCE, Limits, SolverSettings, TuningProblem

    p = _Parser(prog="dobtune", description="Tune disturbance-observer-based backstepping-like "
                "control of an active quarter-car suspension.")
    p.add_argument("--version", action="version", version=f"dobtune {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    every = ",".join(("passive", "backstepping", "dobc"))  # the default: the car and the paper's two laws
    s = sub.add_parser("simulate", help="simulate controllers on the paper's bump")
    s.add_argument("--controller", default=every,
                   help=" | ".join(CONTROLLERS) + ", comma-separated (default: " + every + ")")
    _design_options(s)
    s.add_argument("--observer", default=OBSERVERS[0], choices=list(OBSERVERS))
    add_sim_options(s)
    s.add_argument("--vehicle", default=None, help=VEHICLE_HELP)
    s.add_argument("--plot", default=None, metavar="DIR", help="write figures (PNG and PDF) to DIR")
    s.add_argument("--json", action="store_true", help="print a JSON array, one object per controller")
    s.add_argument("--implementation", default=None, metavar="NAME|FILE",
                   help="also run each design through an implementation: ideal, typical or a YAML file")
    s.add_argument("--road", default=None, metavar="SPEC",
                   help="road TYPE,KEY=VALUE,... with the study format's keys, e.g. iso8608,road_class=C,speed=20 "
                        "(default: the paper's bump)")
    s.add_argument("--stationary", action="store_true",
                   help="exact stationary RMS values on the --road (iso8608) from its PSD; no integration")
    s.set_defaults(func=cmd_simulate)

    a = sub.add_parser("assess", help="run one design through the implementation ladder")
    a.add_argument("--controller", default="dobc", choices=list(CONTROLLERS))
    _design_options(a)
    add_sim_options(a, tolerances=False)
    a.add_argument("--vehicle", default=None, help=VEHICLE_HELP)
    a.add_argument("--json", action="store_true", help="print a JSON array, one object per rung")
    a.set_defaults(func=cmd_assess)

    fq = sub.add_parser("response", help="transmissibility from road height to the outputs")
    fq.add_argument("--controller", default=every,
                    help=" | ".join(CONTROLLERS) + ", comma-separated (default: " + every + ")")
    for action in s._actions:  # the design options exactly as simulate has them
        if action.dest in ("c", "lam", "epsilon", "gain", "coordinates", "omega", "levelling", "observer",
                           "vehicle"):
            fq._add_action(action)
    fq.add_argument("--freq", default=None, metavar="F1,F2,...",
                    help="frequencies in Hz (default: 400 log-spaced from 0.1 to 100)")
    fq.add_argument("--plot", default=None, metavar="DIR", help="write the figure (PNG and PDF) to DIR")
    fq.add_argument("--json", action="store_true", help="print a JSON array, one object per controller")
    fq.set_defaults(func=cmd_response)

    t = sub.add_parser("tune", help="tune the gains (IPOPT through CVODES sensitivities)")
    t.add_argument("--controller", **from_field(TuningProblem, "controller", choices=list(TUNABLE)))
    t.add_argument("--coordinates", default=None, choices=sorted(COORDINATES, reverse=True),
                   help="default: scaled for dobc, physical for backstepping (the recursion's laws only)")
    t.add_argument("--travel-limit", **from_field(Limits, "travel", "m ({default:g})",
                                                  type=_positive("--travel-limit")))
    t.add_argument("--force-limit", **from_field(Limits, "force", "N ({default:g})",
                                                 type=_positive("--force-limit")))
    t.add_argument("--tire-load-limit", action="store_true",
                   help="also keep |dynamic tire load| <= static load (Mb+Mus)*g")
    t.add_argument("--tire-load-rms-limit", metavar="N", type=_positive("--tire-load-rms-limit"), default=None,
                   help="requirement: dynamic tire-load RMS <= N on every scenario (default none)")
    t.add_argument("--travel-rms-limit", metavar="M", type=_positive("--travel-rms-limit"), default=None,
                   help="requirement: suspension-travel RMS <= M (m) on every scenario, the stationary RMS "
                        "with --stationary (as bound --causal's; default none)")
    t.add_argument("--tire-contact", action="store_true",
                   help="requirement: dynamic tire load >= -(Mb+Mus)*g at every grid point (the tire never lifts off)")
    t.add_argument("--decay-rate", metavar="SIGMA", type=_positive("--decay-rate"), default=None,
                   help="requirement: every closed-loop pole has real part <= -SIGMA, 1/s (default none)")
    t.add_argument("--rest-at-end", metavar="TOL", nargs="?", const=REST_TOLERANCE, default=None,
                   type=_positive("--rest-at-end"),
                   help="requirement: at T, (xs - r, xw - r, xs', xw') each within TOL of the passive car's "
                        f"peak (TOL default {REST_TOLERANCE:g})")
    t.add_argument("--road", default=None, metavar="SPEC",
                   help="road TYPE,KEY=VALUE,... with the study format's keys, e.g. iso8608,road_class=C,speed=20 "
                        "(default: the paper's bump)")
    t.add_argument("--stationary", action="store_true",
                   help="objective and tire-load RMS limit from the exact stationary RMS on the --road (iso8608)")
    t.add_argument("--objective", action="append", metavar="TERM=WEIGHT",
                   help="objective term and weight (repeatable; default acc_rms=1): " + " | ".join(OBJECTIVE_TERMS))
    t.add_argument("--stationary-road", action="append", metavar="SPEC",
                   help="with --implementation: also a scenario on this iso8608 road judged by its stationary "
                        "metrics, beside the --road one (repeatable; docs/implementation.md, mixed scenarios)")
    t.add_argument("--stationary-objective", action="append", metavar="TERM=WEIGHT",
                   help="the objective on the --stationary-road scenarios (repeatable; default: --objective's)")
    t.add_argument("--starts", **from_field(SolverSettings, "starts", "space-filling starts ({default})",
                                            type=_count("--starts", 0)))
    t.add_argument("--seed", **from_field(SolverSettings, "seed", type=_count("--seed", 0)))
    t.add_argument("--fix", action="append", metavar="NAME=VALUE", help="hold a gain at a value")
    t.add_argument("--bound", action="append", metavar="NAME=LOW:HIGH", help="bounds of a gain")
    t.add_argument("--no-theorem", action="store_true",
                   help="do not impose lambda_j > n_j*eps_j (the default with --implementation)")
    t.add_argument("--theorem", action="store_true",
                   help="impose the theorem's conditions lambda_j > n_j*eps_j: the default without "
                        "--implementation; with it they are off unless this is given, because they prove "
                        "stability of the ideal continuous loop only, while --implementation imposes the "
                        "sampled loop's stability directly (certificate rows, verified by its eigenvalues)")
    t.add_argument("--levelling", type=_levelling, default=None, metavar="TAU", help=LEVELLING_HELP)
    t.add_argument("--gain-cap", **from_field(TuningProblem, "gain_cap", "largest |feedback gain| allowed ({default:g})",
                                              type=_positive("--gain-cap")))
    t.add_argument("--constraints", **from_field(SolverSettings, "constraints", choices=["aggregate", "pointwise"]))
    t.add_argument("--max-iter", **from_field(SolverSettings, "max_iter", "IPOPT iterations per start ({default})",
                                              type=_count("--max-iter", 1)))
    t.add_argument("--jobs", type=_count("--jobs", 1), default=min(2, os.cpu_count() or 1),
                   help="parallel processes for the starts (default: min(2, cores))")
    t.add_argument("--max-seconds", metavar="S", **from_field(
        SolverSettings, "max_seconds", "time budget of the whole command, shared by every tuning it "
        "runs (the comparison's too): no start begins after it, IPOPT stops at it; the paper's or the "
        "family's default start always runs first, so the result is never worse than it",
        type=_positive("--max-seconds")))
    t.add_argument("--implementation", default=None, metavar="NAME|FILE",
                   help="tune through an implementation (sampled loop inside the NLP): typical or a YAML file")
    t.add_argument("--mass-range", type=_fraction, default=0.2, metavar="R",
                   help="with --implementation: robust over body mass (1-R, 1, 1+R) x the design car's (0.2)")
    t.add_argument("--aggregate", choices=["mean", "max"], default="mean",
                   help="with --implementation: objective over the cars, mean or worst case (mean)")
    t.add_argument("--crossover-max", type=_positive("--crossover-max"), default=None, metavar="RAD_S",
                   help="with --implementation: loop crossover at the force input at most RAD_S")
    t.add_argument("--delay-margin-min", type=_positive("--delay-margin-min"), default=None, metavar="S",
                   help="with --implementation: delay margin at the force input at least S")
    t.add_argument("--noise-force-rms-max", type=_positive("--noise-force-rms-max"), default=None, metavar="N",
                   help="with --implementation: noise-driven force RMS at most N")
    add_sim_options(t)
    t.add_argument("--vehicle", default=None, help=VEHICLE_HELP)
    t.add_argument("--json", action="store_true")
    terminal_table_options(t)
    t.set_defaults(func=cmd_tune)

    bound = inspect.signature(physical_bound).parameters
    b = sub.add_parser("bound", help="the physical limit: least acc RMS any force achieves (full preview)")
    b.add_argument("--road", default=None, metavar="SPEC",
                   help="TYPE[,KEY=VALUE...] as a study's road, e.g. iso8608,road_class=C,speed=20 "
                   "(default: the paper's bump)")
    b.add_argument("--travel-limit", **from_field(BoundLimits, "travel", "m ({default:g})",
                                                  type=_positive("--travel-limit")))
    b.add_argument("--force-limit", **from_field(BoundLimits, "force", "N ({default:g})",
                                                 type=_positive("--force-limit")))
    b.add_argument("--tire-load-rms-limit", **from_field(BoundLimits, "tire_load_rms",
                                                         "dynamic tire-load RMS limit, N (default none)",
                                                         type=_positive("--tire-load-rms-limit")))
    b.add_argument("--tire-contact", action="store_true",
                   help="keep the dynamic tire load above minus the static load (Mb+Mus)*g")
    b.add_argument("--causal", action="store_true",
                   help="instead: the least stationary RMS any causal linear controller reaches on an iso8608 "
                        "--road (H2, docs/causal.md)")
    b.add_argument("--travel-rms-limit", type=_positive("--travel-rms-limit"), default=None, metavar="M",
                   help="with --causal: suspension-travel RMS limit, m (default: the passive car's)")
    b.add_argument("--objective", default=None, choices=["acc_rms", "acc_wk_rms"],
                   help="with --causal: the RMS minimised (default acc_wk_rms)")
    b.add_argument("--dt", type=_positive("--dt"), default=bound["dt"].default,
                   help=f"knot spacing, s ({bound['dt'].default:g})")
    b.add_argument("--t-end", type=_positive("--t-end"), default=bound["t_end"].default,
                   help=f"horizon T, s ({bound['t_end'].default:g})")
    b.add_argument("--vehicle", default=None, help=VEHICLE_HELP)
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_bound)

    v = sub.add_parser("validate", help="check a study file (every error at once)")
    v.add_argument("file")
    v.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a value (e.g. solver.starts=2)")
    _size_options(v)
    v.set_defaults(func=cmd_validate)

    r = sub.add_parser("run", help="run a study file and write its report")
    r.add_argument("file")
    r.add_argument("--out", default="results", help="results root (default results/)")
    r.add_argument("--jobs", type=_count("--jobs", 1), default=1, help="local worker processes (1)")
    r.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address, e.g. tcp://127.0.0.1:8786 (needs dobtune[dask])")
    r.add_argument("--force", action="store_true", help="recompute points already finished")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a value (e.g. solver.starts=2)")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.add_argument("--implementation", default=None, metavar="NAME|FILE",
                   help="run every design through this implementation (typical, ideal or a YAML file; "
                        "replaces the study's implementation: block); tuned points tune through it")
    _size_options(r)
    r.set_defaults(func=cmd_run)

    rp = sub.add_parser("report", help="tables and figures from a study's stored results")
    rp.add_argument("dir")
    rp.add_argument("--columns", action="append", metavar="decision|all|TABLE=COLUMN,...",
                    help="the columns of a table (decision, gains, metrics, comparison, robust), in order, "
                    "e.g. metrics=controller,source,acc_rms, or a preset for every table: decision (status, "
                    "the objective, vs passive, the limited quantities with their margins) or all (repeatable; "
                    "default: the study's report.tables.columns, else all; decision.* holds the decision "
                    "columns always)")
    rp.add_argument("--digits", type=_count("--digits", 1), default=None,
                    help="significant digits in Markdown and LaTeX, no exponent from 1e-3 to 1e6 "
                    "(default: report.tables.digits, 4)")
    rp.add_argument("--designs", default=None, metavar="NAME,...",
                    help="only the rows of these controllers (default: report.tables.designs, else all)")
    _figure_options(rp)
    rp.add_argument("--jobs", type=_count("--jobs", 1), default=1,
                    help="processes drawing the figures (default 1: this process)")
    rp.set_defaults(func=cmd_report)

    sc = sub.add_parser("schema", help="print the study format as JSON Schema")
    sc.set_defaults(func=cmd_schema)
    from dobtune.cli.export import add_export_parser
    from dobtune.cli.options import add_design_file
    for parser in (s, a, fq):  # --design FILE in place of the design options (docs/export.md)
        add_design_file(parser)
    t.add_argument("--save-design", default=None, metavar="FILE",
                   help="write the tuned design to FILE (YAML, or JSON for a .json name), for --design FILE")
    add_export_parser(sub)
    return p


def _select_backend():
    """matplotlib draws to files (Agg) unless MPLBACKEND chooses: the one place the backend is
    chosen (the environment, so worker processes draw the same way), and matplotlib is not
    imported until a command draws."""
    os.environ.setdefault("MPLBACKEND", "Agg")


def main(argv=None):
    """Run one `dobtune` command; returns its exit code (see :mod:`dobtune.cli`)."""
    from dobtune import interrupt

    _select_backend()
    try:
        with interrupt.handling():
            parser = build_parser()
            args = parser.parse_args(argv)
            if not getattr(args, "func", None):
                parser.print_help(sys.stderr)
                return EXIT_INPUT
            return args.func(args)
    except DobtuneError as err:
        print(f"dobtune: error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt as err:  # SIGINT or SIGTERM (interrupt.Interrupted): nothing half-done kept
        print(f"dobtune: interrupted by {interrupt.signal_name(err)}", file=sys.stderr, flush=True)
        return interrupt.exit_code(err)
    except BrokenPipeError:  # e.g. `dobtune simulate --json | head`
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0


def run(argv=None):
    """The `dobtune` program (the console script and ``python -m dobtune``): :func:`main`, then
    standard output and error flushed. Callers in a longer-lived process (tests, notebooks)
    call :func:`main`."""
    code = main(argv)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    return code


if __name__ == "__main__":
    sys.exit(run())
