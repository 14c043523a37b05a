"""The `dobtune` command: argparse, text tables and exit codes over the library's layers.

May import: every layer (base, model, sim, analysis, tune, study, report); nothing imports it.

Exit codes: 0 done, 2 bad input (tolerances looser than 1e-5 too), 3 a design refused
(simulate), 4 no feasible design (tune), 5 unverified: a result differs from the independent
re-simulation at fixed tight tolerances by more than 1e-5, a tuned design failed its
verification (tune, assess, simulate) or a point failed or is unverified (run), 6 the best design
found is verified but no start converged to it (tune: unconverged), 7 the report is incomplete:
point files missing or unreadable, or a process drawing its figures (``report --jobs N``)
ended before it returned them (report, run), 130 interrupted (SIGINT, Ctrl-C), 143 stopped by
SIGTERM.

Modules: :mod:`~dobtune.cli.main` (the table of subcommands and the entry point),
:mod:`~dobtune.cli.options` (exit codes, converters, shared option groups, the core-field ->
option table), :mod:`~dobtune.cli.tables` (text tables) and one module per command group
(:mod:`~dobtune.cli.simulate`, :mod:`~dobtune.cli.analysis`, :mod:`~dobtune.cli.tune`,
:mod:`~dobtune.cli.study`, :mod:`~dobtune.cli.export`), each with the ``add_*_parser`` function
that gives a subcommand its options beside the ``cmd_*`` function that runs it.
"""
from __future__ import annotations

import sys

from dobtune.cli.main import build_parser, main, run
from dobtune.cli.options import (EXIT_FAILED, EXIT_INCOMPLETE, EXIT_INFEASIBLE, EXIT_INPUT, EXIT_OK,
                                 EXIT_REFUSED, EXIT_UNCONVERGED, OPTION_NAMES, load_implementation,
                                 parse_road_spec, road_from_spec)
from dobtune.cli.study import predicted_work
from dobtune.cli.tables import (comparison_table, format_table, implemented_table, simulation_table,
                                tuning_summary)

__all__ = ["main", "run", "build_parser", "parse_road_spec", "road_from_spec", "load_implementation",
           "predicted_work", "format_table", "simulation_table", "implemented_table", "comparison_table",
           "tuning_summary", "OPTION_NAMES", "EXIT_OK", "EXIT_INPUT", "EXIT_REFUSED", "EXIT_INFEASIBLE",
           "EXIT_FAILED", "EXIT_UNCONVERGED", "EXIT_INCOMPLETE"]

if __name__ == "__main__":
    sys.exit(run())
