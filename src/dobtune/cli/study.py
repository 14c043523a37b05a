"""`dobtune validate`, `run`, `report` and `schema`: study files, their runs and their reports."""
from __future__ import annotations

import json
import os
import sys
import textwrap

from dobtune.cli.options import (EXIT_FAILED, EXIT_INCOMPLETE, EXIT_OK, count, figure_options,
                                 _folders_or_nothing, size_options, _writable_folder, core_names,
                                 figure_overrides)
from dobtune.errors import InputError


_SET_HELP = "override a value (e.g. solver.starts=2)"


def add_validate_parser(v):
    """The options of `dobtune validate` on its parser ``v``."""
    v.add_argument("file")
    v.add_argument("--set", action="append", metavar="KEY=VALUE", help=_SET_HELP)
    size_options(v)
    v.set_defaults(func=cmd_validate)


def add_run_parser(r):
    """The options of `dobtune run` on its parser ``r``."""
    r.add_argument("file")
    r.add_argument("--out", default="results", help="results root (default results/)")
    r.add_argument("--jobs", type=count("--jobs", 1), default=1, help="local worker processes (1)")
    r.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address, e.g. tcp://127.0.0.1:8786 (needs dobtune[dask])")
    r.add_argument("--force", action="store_true", help="recompute points already finished")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help=_SET_HELP)
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.add_argument("--implementation", default=None, metavar="NAME|FILE",
                   help="run every design through this implementation (typical, ideal or a YAML file; "
                        "replaces the study's implementation: block); tuned points tune through it")
    size_options(r)
    r.set_defaults(func=cmd_run)


def add_report_parser(rp):
    """The options of `dobtune report` on its parser ``rp``: nothing here imports CasADi (the report
    only reads stored results)."""
    rp.add_argument("dir")
    rp.add_argument("--columns", action="append", metavar="decision|all|TABLE=COLUMN,...",
                    help="the columns of a table (decision, gains, metrics, comparison, robust), in order, "
                    "e.g. metrics=controller,source,acc_rms, or a preset for every table: decision (status, "
                    "the objective, vs passive, the limited quantities with their margins) or all (repeatable; "
                    "default: the study's report.tables.columns, else all; decision.* holds the decision "
                    "columns always)")
    rp.add_argument("--digits", type=count("--digits", 1), default=None,
                    help="significant digits in Markdown and LaTeX, no exponent from 1e-3 to 1e6 "
                    "(default: report.tables.digits, 4)")
    rp.add_argument("--designs", default=None, metavar="NAME,...",
                    help="only the rows of these controllers (default: report.tables.designs, else all)")
    figure_options(rp)
    rp.add_argument("--jobs", type=count("--jobs", 1), default=1,
                    help="processes drawing the figures (default 1: this process)")
    rp.set_defaults(func=cmd_report)


def add_schema_parser(sc):
    """`dobtune schema` has no options."""
    sc.set_defaults(func=cmd_schema)


def _load(args):
    from dobtune.study import load_study

    impl = getattr(args, "implementation", None)
    if impl is not None:
        from dobtune.cli.options import load_implementation
        impl = load_implementation(impl)
    return load_study(args.file, [_override(x) for x in args.set or []], max_points=args.max_points,
                      max_samples=args.max_samples, implementation=impl)


def predicted_work(study):
    """'N tuning(s) (S IPOPT starts), M simulation(s)': what running ``study`` will compute.

    A fixed point is one simulation; a tuned point is one tuning of ``solver.starts`` + 1
    starts (the paper's gains), one more with ``tune.initial``, then one simulation of the
    paper's gains, and for a robust
    point the tuned design and the passive car on every scenario (the simulations inside a
    tuning, its verification and the passive normalisation, are not counted).
    """
    pts = study.points()
    tuned = [p for p in pts if p.tuned]
    starts = sum(p.doc["solver"]["starts"] + 1 + bool((p.controller.get("tune") or {}).get("initial"))
                 for p in tuned)
    sims = sum(1 for p in pts if not p.tuned)
    sims += sum(1 + 2 * len(p.evaluated_on or ()) for p in tuned)
    return f"{len(tuned)} tuning(s) ({starts} IPOPT starts), {sims} simulation(s)"


def cmd_validate(args):
    study = _load(args)
    pts = study.points()
    tuned = sum(p.tuned for p in pts)
    print(f"{args.file}: valid study '{study.name}': {len(pts)} point(s) "
          f"({tuned} tuned, {len(pts) - tuned} simulated); running it computes {predicted_work(study)}")
    return EXIT_OK


def _override(text):
    from dobtune.study import parse_override
    return parse_override(text)


def cmd_run(args):
    from dobtune.study.runner import mark_interrupted, results_dir, run_study

    study = _load(args)
    out = results_dir(args.out, study.name)  # refuse a name that escapes the root before writing
    _folders_or_nothing("--out", [args.out, out, os.path.join(out, "points"), os.path.join(out, "report")])
    scheduler, own = args.scheduler, False
    if scheduler is not None:
        from dobtune.study.runner import dask_client as _dask_client
        with core_names():
            scheduler, own = _dask_client(scheduler)  # a bad address is refused before any output
    try:
        _writable_folder("--out", args.out)
        print(f"running '{study.name}': {len(study.points())} point(s) -> "
              f"{os.path.join(args.out, study.name)}", file=sys.stderr, flush=True)
        manifest = run_study(study, args.out, jobs=args.jobs, scheduler=scheduler, force=args.force,
                             progress=not args.quiet)
    finally:
        if own:
            scheduler.close()
    try:
        complete = _report(manifest["dir"])
    except KeyboardInterrupt:  # the points are stored; the report is not: the run is not complete
        mark_interrupted(manifest["dir"], manifest)
        raise
    bad = [p for p in manifest["points"] if p["status"] in ("failed", "error", "unverified")]
    _say_points(manifest)
    return EXIT_FAILED if bad else EXIT_OK if complete else EXIT_INCOMPLETE


def _say_points(manifest):
    """To stderr, wrapped at 100 columns: one line per unverified fixed point (its reason names
    the tolerance to tighten) and per point that raised (its error), then each note of the tuned points (the problem judged by itself,
    :mod:`dobtune.tune.judge`) once, with the points it applies to."""
    notes = {}
    for p in manifest["points"]:
        if p["status"] not in ("unverified", "error", "optimal", "unconverged"):
            continue
        try:
            with open(os.path.join(manifest["dir"], "points", f"{p['hash']}.json"), encoding="utf-8") as fh:
                doc = json.load(fh)
            lines = ([doc["result"]["reason"]] if p["status"] == "unverified" else [f"error: {doc['error']}"]
                     if p["status"] == "error" else doc["result"].get("notes") or [])
        except (OSError, ValueError, KeyError, TypeError):
            lines = ["(its point file is unreadable)"]
        if p["status"] in ("unverified", "error"):
            for line in lines:
                _say(f"dobtune: point '{p['label']}' {line}")
            continue
        for line in lines:
            notes.setdefault(line, []).append(p["label"])
    for line, labels in notes.items():
        _say(f"dobtune: note ({', '.join(labels)}): {line}")


def _say(text):
    print(textwrap.fill(text, 100, subsequent_indent="  ", break_on_hyphens=False), file=sys.stderr)


def _table_options(args, results):
    """The report's table settings: the study's ``report.tables`` with ``--columns``,
    ``--digits`` and ``--designs`` on top (each checked, one line per mistake)."""
    from dobtune.report import TableSettings
    from dobtune.report.shape import PRESETS
    from dobtune.study.nodes import REPORT_TABLE_NAMES

    settings = TableSettings.from_study(results.study, os.path.join(results.directory, "study.resolved.yaml"))
    columns = {}
    for text in getattr(args, "columns", None) or []:
        if text.strip() in PRESETS:  # a preset for every table (a TABLE=... given later wins)
            columns.update({t: [text.strip()] for t in REPORT_TABLE_NAMES})
            continue
        table, eq, names = text.partition("=")
        cols = [c.strip() for c in names.split(",") if c.strip()]
        if not eq or table.strip() not in REPORT_TABLE_NAMES or not cols:
            raise InputError(key="--columns", expected="decision, all, or TABLE=COLUMN,... with TABLE one of "
                             + ", ".join(REPORT_TABLE_NAMES), found=repr(text))
        columns[table.strip()] = cols
    designs = None
    if getattr(args, "designs", None) is not None:
        designs = [d.strip() for d in args.designs.split(",") if d.strip()]
        known = [c.get("name") for c in results.study.get("controllers") or []]
        bad = [d for d in designs if d not in known]
        if bad or not designs:
            raise InputError(key="--designs", expected="controller names of the study (" + ", ".join(known) + ")",
                             found=repr(bad[0] if bad else args.designs))
    return settings.override(columns=columns, digits=getattr(args, "digits", None), designs=designs,
                             source="--columns")


def _report(directory, args=None):
    """Write the report of ``directory``; every missing or unreadable point file is named on
    stderr (one line each). True when every point of the manifest was read. ``figures``:
    report.figures keys over the study's (:func:`dobtune.cli.options.figure_overrides`)."""
    from dobtune.report import FiguresFailed, ReportProgress, load_results, write_report

    progress = ReportProgress(sys.stderr)
    results = load_results(directory, progress)
    settings = _table_options(args, results)  # a bad option: before any file is written
    for problem in results.unreadable:
        print(f"dobtune: warning: {problem}", file=sys.stderr)
    try:
        paths = write_report(directory, progress, results, settings,
                             figures=figure_overrides(args) if args is not None else None,
                             jobs=getattr(args, "jobs", None) or 1)
    except FiguresFailed as err:
        print(f"dobtune: error: the report is incomplete: {err} (the tables are written; "
              f"`dobtune report {directory}` draws them again)", file=sys.stderr)
        return False
    print(f"report: {os.path.join(directory, 'report')} ({len(paths)} files)")
    from dobtune.report.front import front_warnings

    for warning in front_warnings(results):  # a tuned point below the causal limit (docs/causal.md)
        print(f"dobtune: warning: front {warning}", file=sys.stderr)
    if results.unreadable:
        print(f"dobtune: error: the report is incomplete: {len(results.unreadable)} of "
              f"{len(results.manifest['points'])} point file(s) missing or unreadable", file=sys.stderr)
    return not results.unreadable


def _not_results(path):
    """The one line for a ``dobtune report DIR`` whose DIR holds no manifest.json: what DIR is
    (missing, a file, a study's report/ or points/ folder, a results root holding studies) and
    the command to type instead."""
    manifest = "manifest.json"
    if not os.path.exists(path):
        found = "nothing: the folder is missing"
    elif not os.path.isdir(path):
        found = f"a file (a study file runs with: dobtune run {path})" if path.endswith((".yaml", ".yml")) else "a file"
    else:
        parent = os.path.dirname(os.path.abspath(path))
        inside = sorted(d for d in os.listdir(path) if os.path.isfile(os.path.join(path, d, manifest)))
        if os.path.isfile(os.path.join(parent, manifest)):
            found = (f"the {os.path.basename(os.path.abspath(path))}/ folder of a study's results "
                     f"(type: dobtune report {parent})")
        elif inside:
            shown = ", ".join(inside[:6]) + (", ..." if len(inside) > 6 else "")
            found = (f"a results root holding {len(inside)} stud{'y' if len(inside) == 1 else 'ies'}: {shown} "
                     f"(type: dobtune report {os.path.join(path, inside[0])})")
        else:
            found = (f"no {manifest} (dobtune run STUDY.yaml --out {path} writes a study's results to "
                     f"{os.path.join(path, '<study name>')})")
    return InputError(source=path, expected=f"a study results folder (with {manifest})", found=found)


def cmd_report(args):
    if not os.path.isdir(args.dir) or not os.path.exists(os.path.join(args.dir, "manifest.json")):
        raise _not_results(args.dir)
    _writable_folder("DIR", os.path.join(args.dir, "report"))
    return EXIT_OK if _report(args.dir, args) else EXIT_INCOMPLETE


def cmd_schema(args):
    from dobtune.study import json_schema

    print(json.dumps(json_schema(), indent=2))
    return EXIT_OK
