"""The `dobtune` parser and entry point: one subcommand per job, each run by a ``cmd_*`` function
beside the ``add_*_parser`` function that gives it its options."""
from __future__ import annotations

import os
import sys

from dobtune import __version__
from dobtune.cli.analysis import add_assess_parser, add_bound_parser, add_response_parser
from dobtune.cli.export import add_export_parser
from dobtune.cli.options import EXIT_INPUT, Parser
from dobtune.cli.simulate import add_simulate_parser
from dobtune.cli.study import add_report_parser, add_run_parser, add_schema_parser, add_validate_parser
from dobtune.cli.tune import add_tune_parser
from dobtune.errors import DobtuneError

#: every subcommand, in the order `dobtune --help` lists them: (name, help, the function that
#: gives its parser its options and its ``func``)
COMMANDS = (
    ("simulate", "simulate controllers on the paper's bump", add_simulate_parser),
    ("assess", "run one design through the implementation ladder", add_assess_parser),
    ("response", "transmissibility from road height to the outputs", add_response_parser),
    ("tune", "tune the gains (IPOPT through CVODES sensitivities)", add_tune_parser),
    ("bound", "the physical limit: least acc RMS any force achieves (full preview)", add_bound_parser),
    ("validate", "check a study file (every error at once)", add_validate_parser),
    ("run", "run a study file and write its report", add_run_parser),
    ("report", "tables and figures from a study's stored results", add_report_parser),
    ("schema", "print the study format as JSON Schema", add_schema_parser),
    ("export", "write the discrete-time controller a design runs on a car (JSON or MAT)", add_export_parser),
)


def build_parser(command=None):
    """The `dobtune` argument parser; defaults, choices and help of the options that set a core
    setting come from its dataclass field (:func:`~dobtune.cli.options.from_field`).

    Parameters
    ----------
    command : str, optional
        Give only this subcommand its options (the others are listed, with their help, but
        empty): what :func:`main` parses with, so that a command imports only what its own
        options need (`dobtune report` imports no CasADi). Default: every subcommand.
    """
    p = Parser(prog="dobtune", description="Tune disturbance-observer-based backstepping-like "
                "control of an active quarter-car suspension.")
    p.add_argument("--version", action="version", version=f"dobtune {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=Parser)
    for name, summary, add_options in COMMANDS:
        parser = sub.add_parser(name, help=summary)
        if command is None or name == command:
            add_options(parser)
    return p


def _command(argv):
    """The subcommand ``argv`` names: its first word that is not an option (the top-level parser
    has only the flags --help and --version, so that word is the subcommand), or None."""
    return next((word for word in argv if not word.startswith("-")), None)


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
            argv = sys.argv[1:] if argv is None else list(argv)
            parser = build_parser(_command(argv) or "")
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
