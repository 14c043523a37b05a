"""`dobtune export`: the discrete-time controller of a design as it runs on the car (docs/export.md)."""
from __future__ import annotations

import json
import os
import sys

from dobtune.cli.options import (EXIT_FAILED, EXIT_OK, EXIT_REFUSED, _designs, design_options, _json_default,
                                 add_design_file, core_names, load_implementation)
from dobtune.errors import InputError

FORMATS = ("json", "mat")


def add_export_parser(e):
    """The options of `dobtune export` on its parser ``e``."""
    from dobtune.model.design import CONTROLLERS

    e.add_argument("--controller", default="dobc", choices=list(CONTROLLERS))
    design_options(e)
    e.add_argument("--vehicle", default=None, help="vehicle YAML file (default configs/vehicles/paper.yaml)")
    e.add_argument("--implementation", required=True, metavar="NAME|FILE",
                   help="the implementation it runs on (a sampled one: typical or a YAML file)")
    e.add_argument("--format", default="json", choices=list(FORMATS),
                   help="json (dobtune-controller/1) or mat (scipy.io.savemat, for ss(A, B, C, D, Ts))")
    e.add_argument("--out", default=None, metavar="FILE", help="write here (default: JSON to standard output)")
    add_design_file(e)
    e.set_defaults(func=cmd_export)


def cmd_export(args):
    from dobtune.analysis.export import ExportRefused, export_controller
    from dobtune.model.design import Design, FamilyGains
    from dobtune.model.designfile import DesignFile

    if args.format == "mat" and not args.out:
        raise InputError(key="--out", expected="a file for --format mat (binary)", found="none")
    if args.out and os.path.isdir(args.out):
        raise InputError(key="--out", expected="a file", found=f"{args.out!r} (a folder)")
    names, gains, vehicle = _designs(args)
    gains = gains[names[0]]
    impl = load_implementation(args.implementation)
    with core_names():
        df = getattr(args, "design_file", None)
        if df is None:
            design = Design(vehicle, names[0], args.coordinates, args.omega,
                            parametrised=isinstance(gains, FamilyGains), levelling=args.levelling)
            df = DesignFile.from_design(design, gains)
        else:
            design = df.design()
        try:
            ctrl = export_controller(design, gains, impl, df.to_dict())
        except InputError as err:
            if err.key and err.key.startswith("implementation"):
                raise InputError(err.detail, key="--implementation", expected=err.expected,
                                 found=err.found) from None
            raise
        except ExportRefused as err:
            print(f"dobtune: {err}", file=sys.stderr)
            return EXIT_FAILED if err.mismatch else EXIT_REFUSED
    if args.format == "mat":
        _write_mat(args.out, ctrl.mat_dict())
    else:
        text = json.dumps(ctrl.as_dict(), indent=2, default=_json_default) + "\n"
        if args.out:
            _write_text(args.out, text)
        else:
            sys.stdout.write(text)
    if args.out:
        c = ctrl.check
        print(f"{args.out}: {ctrl.A.shape[0]} states, inputs {', '.join(i['name'] for i in ctrl.inputs)}, "
              f"{ctrl.rate_hz:g} Hz, {ctrl.delay_samples} sample(s) of delay; check acc_rms {c['acc_rms']:.6g} "
              f"(implementation model {c['implementation_model']['acc_rms']:.6g})", file=sys.stderr)
    return EXIT_OK


def _write_text(path, text):
    from dobtune.study.runner import atomic_write

    atomic_write(path, text)


def _write_mat(path, data):
    """savemat into a temporary file beside ``path``, renamed onto it once whole: never a
    half-written file."""
    import contextlib

    import scipy.io

    from dobtune._files import temporary_beside

    fd, tmp = temporary_beside(path)
    done = False
    try:
        with os.fdopen(fd, "wb") as fh:
            scipy.io.savemat(fh, data)
        os.replace(tmp, path)
        done = True
    finally:
        if not done:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def save_tuned_design(args, problem, result):
    """``tune --save-design FILE``: the tuned design written as a design file (nothing without
    the option; a note on standard error when the tuning produced no design)."""
    path = getattr(args, "save_design", None)
    if not path:
        return None
    from dobtune.study.designs import save_design_file, tuned_design

    df = tuned_design(problem, result, {"made_by": "dobtune tune"})
    if df is None:
        print(f"dobtune: no design to save in {path} (the tuning produced none)", file=sys.stderr)
        return None
    save_design_file(path, df)
    print(f"design: {path}", file=sys.stderr)
    return path
