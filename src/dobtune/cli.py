"""The `dobtune` command. Exit codes: 0 done, 2 bad input, 3 a design refused, 4 tuning infeasible."""
from __future__ import annotations

import argparse
import json
import math
import sys

from . import __version__
from .errors import DobtuneError, InputError

EXIT_OK, EXIT_INPUT, EXIT_REFUSED, EXIT_INFEASIBLE = 0, 2, 3, 4


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line, exit 2."""

    def error(self, message):
        raise InputError(f"{self.prog}: {message}")


def _numbers(text, n, option, allow_inf=False):
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != n:
        raise InputError(key=option, expected=f"{n} comma-separated numbers", found=repr(text))
    out = []
    for p in parts:
        try:
            v = float(p)
        except ValueError:
            raise InputError(key=option, expected="numbers" + (" or inf" if allow_inf else ""),
                             found=repr(p)) from None
        if math.isnan(v) or v <= 0 or (math.isinf(v) and not allow_inf):
            what = "positive numbers or inf" if allow_inf else "positive finite numbers"
            raise InputError(key=option, expected=what, found=repr(p))
        out.append(v)
    return tuple(out)


def _positive(option):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise InputError(key=option, expected="a number", found=repr(text)) from None
        if not math.isfinite(v) or v <= 0:
            raise InputError(key=option, expected="a positive number", found=repr(text))
        return v
    return conv


def _fmt(v):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def format_table(header, rows):
    """A plain text table: header is a list of column titles, rows lists of cells."""
    cells = [[str(h) for h in header]] + [[_fmt(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    lines = []
    for k, r in enumerate(cells):
        lines.append("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))))
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def simulation_table(evaluations):
    """One column per controller: metrics, then diagnostics; refusals listed below."""
    from .metrics import METRIC_NAMES, METRIC_UNITS

    header = ["metric"] + [e.label for e in evaluations]
    rows = []
    for k in METRIC_NAMES:
        rows.append([f"{k} [{METRIC_UNITS[k]}]"] +
                    [e.metrics[k] if e.metrics else "refused" for e in evaluations])
    rows.append(["theorem conditions"] + [e.theorem_conditions for e in evaluations])
    rows.append(["max |gain|"] + [e.assessment.diagnostics.max_abs_gain for e in evaluations])
    rows.append(["fastest pole [rad/s]"] + [e.assessment.diagnostics.fastest_pole for e in evaluations])
    rows.append(["slowest pole [rad/s]"] + [e.assessment.diagnostics.slowest_pole for e in evaluations])
    rows.append(["stable"] + [e.assessment.diagnostics.stable for e in evaluations])
    text = format_table(header, rows)
    notes = [f"{e.label} refused: {e.assessment.reason}" for e in evaluations if not e.realizable]
    return text + ("\n\n" + "\n".join(notes) if notes else "")


def _sim_options(args):
    from .simulate import SimOptions
    return SimOptions(t_end=args.t_end, dt=args.dt, reltol=args.reltol, abstol=args.abstol)


def cmd_simulate(args):
    from .config import load_vehicle
    from .design import CONTROLLERS, Gains
    from .evaluation import evaluate

    names = [n.strip() for n in args.controller.split(",") if n.strip()]
    if not names:
        raise InputError(key="--controller", expected=" | ".join(CONTROLLERS), found=repr(args.controller))
    for n in names:
        if n not in CONTROLLERS:
            raise InputError(key="--controller", expected=" | ".join(CONTROLLERS), found=repr(n))
    gains = Gains(_numbers(args.c, 4, "--c"), _numbers(args.lam, 2, "--lambda"),
                  _numbers(args.epsilon, 2, "--epsilon", allow_inf=True))
    vehicle = load_vehicle(args.vehicle)
    options = _sim_options(args)
    evals = [evaluate(n, gains, args.coordinates, args.observer, vehicle, options=options,
                      omega=args.omega) for n in names]
    if args.plot:
        from .plots import plot_evaluations
        paths = plot_evaluations(evals, args.plot)
        print(f"figures: {', '.join(paths)}", file=sys.stderr)
    if args.json:
        print(json.dumps([e.as_dict() for e in evals], indent=2))
    else:
        print(simulation_table(evals))
    return EXIT_OK if all(e.realizable for e in evals) else EXIT_REFUSED


def build_parser():
    p = _Parser(prog="dobtune", description="Tune disturbance-observer-based backstepping-like "
                "control of an active quarter-car suspension.")
    p.add_argument("--version", action="version", version=f"dobtune {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    s = sub.add_parser("simulate", help="simulate controllers on the paper's bump")
    s.add_argument("--controller", default="passive,backstepping,dobc",
                   help="passive | backstepping | dobc, comma-separated (default: all three)")
    s.add_argument("--c", default="40,40,40,40", help="c1..c4 in 1/s (default 40s)")
    s.add_argument("--lambda", dest="lam", default="200,200", help="lambda1,lambda2 in 1/s (default 200s)")
    s.add_argument("--epsilon", default="0.001,0.001", help="eps1,eps2; inf allowed (default 0.001s)")
    s.add_argument("--coordinates", default="physical", choices=["physical", "scaled"])
    s.add_argument("--omega", type=_positive("--omega"), default=None,
                   help="time scale of scaled coordinates, rad/s (default sqrt(Kt*Mb/(Mus*(Mb+Mus))))")
    s.add_argument("--observer", default="nominal", choices=["nominal", "printed"])
    s.add_argument("--t-end", type=_positive("--t-end"), default=3.0, help="horizon T, s (default 3)")
    s.add_argument("--dt", type=_positive("--dt"), default=1e-3, help="output grid step, s (default 1e-3)")
    s.add_argument("--reltol", type=_positive("--reltol"), default=1e-8, help="CVODES reltol (1e-8)")
    s.add_argument("--abstol", type=_positive("--abstol"), default=1e-10, help="CVODES abstol (1e-10)")
    s.add_argument("--vehicle", default=None, help="vehicle YAML file (default configs/vehicles/paper.yaml)")
    s.add_argument("--plot", default=None, metavar="DIR", help="write figures (PNG and PDF) to DIR")
    s.add_argument("--json", action="store_true", help="print a JSON array, one object per controller")
    s.set_defaults(func=cmd_simulate)
    return p


def main(argv=None):
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help(sys.stderr)
            return EXIT_INPUT
        return args.func(args)
    except DobtuneError as err:
        print(f"dobtune: error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("dobtune: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
