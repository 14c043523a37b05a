"""The report's entry point: :func:`write_report` (tables, figures, README, stale files), reading
the stored results and never simulating or tuning anything."""
from __future__ import annotations

import contextlib
import dataclasses
import json
import os

from dobtune.report.benchmark import write_benchmark, write_table
from dobtune.report.figures import FigureSettings, figure_jobs
from dobtune.report.front import FRONT_COLUMNS, front_warnings, table_rows
from dobtune.report.outputs import Record, digest, draw
from dobtune.report.results import REPORT_DIR, _STALE, load_results
from dobtune.report.tables import report_tables, write_tables
from dobtune.study import FIGURES, TABLE_FORMATS
from dobtune._files import atomic_write

# README and entry point
# ---------------------------------------------------------------------------------------------

_DESCRIBE = [("gains.csv_", "provenance, columns and units of gains.csv"),
             ("metrics.csv_", "provenance, columns and units of metrics.csv"),
             ("comparison.csv_", "provenance, columns and units of comparison.csv"),
             ("robust.csv_", "provenance, columns and units of robust.csv"),
             ("gains_", "gains, source, status, theorem conditions and max |gain| of every design"),
             ("metrics_", "the eight metrics and the travel/force margins of every design"),
             ("comparison_", "each tuned design beside the published gains of the same controller"),
             ("responses_", "body acceleration, body, suspension and wheel travel (paper Fig. 2)"),
             ("disturbance_", "observer estimation errors d - d_hat (paper Fig. 3)"),
             ("force_", "actuator force (paper Fig. 4)"),
             ("overlay_", "every case of the sweep overlaid, one figure per signal: a panel per design, a line per case"),
             ("sweep_", "objective and constraint margins against the swept keys"),
             ("pareto_", "acc_rms against peak suspension travel, non-dominated designs marked"),
             ("bound_", "each tuned design beside the physical limit under the same limits"),
             ("stationary_", "every design's exact stationary RMS values on the study's random roads"),
             ("response_", "transmissibility from road height of every design on the scenario's car"),

             ("tradeoff_", "comfort against suspension travel and tire load, every design labelled"),
             ("front.csv_", "provenance, columns and units of front.csv"),
             ("front_", "the comfort / road-holding front: objective against tire-load RMS beside the causal "
                        "limit and the passive car (figures front_<scenario>), its data (table front)")]


def _describe(name):
    return next((d for prefix, d in _DESCRIBE if name.startswith(prefix)), "").replace("|", "\\|")


def _file_lines(paths):
    """README table rows: one per file stem, its formats as links."""
    stems = {}
    for p in paths:
        stem, ext = os.path.splitext(os.path.basename(p))
        stems.setdefault(stem, []).append(ext[1:])
    return [f"| {stem} | " + " ".join(f"[{e}]({stem}.{e})" for e in exts) + f" | {_describe(stem + '_')} |"
            for stem, exts in stems.items()]


def write_readme(results, folder, paths, skipped):
    """A short README.md listing the report's files."""
    counts = {}
    for p in results.points:
        counts[p.status] = counts.get(p.status, 0) + 1
    lines = [f"# Report: {results.provenance['study']}", "",
             f"From {results.provenance_text()}, git commit {results.provenance['git_commit']}; "
             f"run {results.provenance['run_status']}, finished {results.provenance['run_finished']}.",
             f"Read from {len(results.points)} stored points ("
             + ", ".join(f"{n} {s}" for s, n in counts.items()) + "); nothing was re-simulated.", ""]
    if results.missing:
        lines += ["Not in this report (no stored result):", ""] + [f"- {m}" for m in results.missing] + [""]
    warnings = front_warnings(results) if results.points else []
    if warnings:  # a tuned point below the causal limit: a wrong bound or metric (dobtune.report.front)
        lines += ["Warnings:", ""] + [f"- WARNING: front {w}" for w in warnings] + [""]
    notes = [f"- {p.spec.label}: {n}" for p in results.points for n in (p.record.result or {}).get("notes") or []]
    if notes:  # the tuned points' problems judged by themselves (dobtune.tune.judge), each with its fix
        lines += ["Notes on what the tuned results can say:", ""] + notes + [""]
    lines += ["CSV files hold the table only (header line, then rows: `pandas.read_csv(path)`); "
              "their provenance is beside them in `NAME.csv.json`.",
              "LaTeX tables need `\\usepackage{booktabs}`; wide tables are split or transposed, never shrunk.", "",
              "| file | formats | contents |", "| --- | --- | --- |"]
    lines += _file_lines(paths)
    if skipped:
        lines += ["", "Skipped: " + "; ".join(skipped) + "."]
    path = os.path.join(folder, "README.md")
    atomic_write(path, "\n".join(lines) + "\n")
    return path


def _remove_stale(folder, keep):
    """Delete report files of an earlier report that this one did not write."""
    keep = {os.path.abspath(p) for p in keep}
    for name in os.listdir(folder):
        path = os.path.abspath(os.path.join(folder, name))
        if _STALE.match(name) and path not in keep and os.path.isfile(path):
            os.unlink(path)


def _skipped(results, tables, figures, paths):
    names = {os.path.basename(p).split("_")[0].split(".")[0] for p in paths}
    out = []
    if tables and "comparison" not in names:
        out.append("comparison table (the study tunes nothing)")
    for kind, why in (("sweep", "the study has no sweep"),
                      ("pareto", "the study does not sweep only limits.travel / limits.force, "
                                 "or no tuned design met its limits"),
                      ("disturbance", "no observer-based design was drawable")):
        if kind in figures and kind not in names:
            out.append(f"{kind} figure ({why})")
    return out


def _listed(outputs, key, default):
    value = outputs.get(key)
    return list(default) if value is None else list(value)


#: the record of the report's outputs written complete (:class:`dobtune.report.outputs.Record`),
#: in the study folder (beside report/, never listed in it)
REPORT_RECORD = ".report-complete.json"
#: the record of an earlier dobtune (the figures' inputs only), removed when found
_OLD_RECORD = ".report-figures.json"
#: the modules whose code draws the figures: a change to any of them redraws every figure
_FIGURE_CODE = ("figures", "sweeps", "plots", "layout", "labels", "looks", "outputs", "rows", "results",
                "multiples", "multiplot", "front", "frontplot")


def _inputs(results):
    """What every output is made from: the versions of dobtune and Matplotlib, the manifest's
    points and the bytes of every point file and of the drawing code (read, not imported)."""
    from importlib import metadata

    import dobtune

    points = results.manifest.get("points") or []
    files = [os.path.join(results.directory, str(e.get("file") or f"points/{e.get('hash')}.json")) for e in points]
    here = os.path.dirname(os.path.abspath(__file__))
    files += [os.path.join(here, f"{m}.py") for m in _FIGURE_CODE]
    # the stored bounds (the front's causal limits): a bound computed again redraws the figures
    files += [os.path.join(results.directory, str(e.get("file"))) for e in results.manifest.get("bounds") or []
              if isinstance(e, dict) and e.get("file")]
    return digest({"dobtune": dobtune.__version__, "matplotlib": metadata.version("matplotlib")},
                  [{k: e.get(k) for k in ("hash", "file", "case", "scenario", "controller", "label")} for e in points],
                  files=list(dict.fromkeys(files)))


def _options(inputs, **options):
    """(key, options): the digest of ``options`` and ``inputs`` (:func:`_inputs`), and the
    options as JSON keeps them (dataclasses as dicts)."""
    doc = {k: dataclasses.asdict(v) if dataclasses.is_dataclass(v) else v for k, v in options.items()}
    doc = json.loads(json.dumps(doc, sort_keys=True, default=str))
    return digest(doc, inputs), doc


def _draw_figures(folder, record, jobs, key, options, workers, during=None):
    """Draw the figure ``jobs`` not recorded complete with ``key``, each recorded (with
    ``options``) as it is written; returns every figure's paths in job order, the kept ones too."""
    todo = [j for j in jobs if not record.complete(folder, j.files, key)]
    drawn = {}

    def done(job, paths):
        drawn[id(job)] = paths
        record.add(paths, key, options)

    if todo:
        with during("writing figures") if during else contextlib.nullcontext():
            draw(todo, workers, done)
    return [p for j in jobs for p in drawn.get(id(j), [os.path.join(folder, n) for n in j.files])]


def write_report(directory, progress=None, results=None, settings=None, figures=None, jobs=1):
    """Write the tables, figures and README of a study's stored results.

    Reads only ``manifest.json``, ``study.resolved.yaml`` and ``points/*.json``; nothing is
    simulated or tuned. Missing or unreadable point files are left out and listed in the
    README (``results.unreadable`` names their files).

    Parameters
    ----------
    directory : str
        ``<results root>/<study>``.
    progress : ReportProgress, optional
        Told before each stage (reading, tables, figures).
    results : StoredResults, optional
        Already read by :func:`load_results` (else read here).
    settings : dobtune.report.tables.TableSettings, optional
        Columns, designs and digits of the tables (default: the study's ``report.tables``).
    figures : dict, optional
        ``report.figures`` keys over the study's (None values: the study's).
    jobs : int
        Processes drawing the figures (:func:`dobtune.report.outputs.draw`; default 1: this one).

    Returns
    -------
    list of str
        The written paths (README.md last).
    """
    progress = progress or (lambda stage, done, total: None)
    results = results if results is not None else load_results(directory, progress)
    folder = os.path.join(directory, REPORT_DIR)
    os.makedirs(folder, exist_ok=True)
    outputs = results.study.get("outputs") or {}
    formats = [t for t in _listed(outputs, "tables", TABLE_FORMATS) if t in TABLE_FORMATS]
    figure_settings = FigureSettings.of(results.study, **(figures or {}))
    figures = [f for f in _listed(outputs, "figures", FIGURES) if f in FIGURES]
    progress("writing tables", 0, 2)
    chosen = report_tables(results, settings) if results.points else []  # a bad column: before any file
    inputs = _inputs(results)
    record = Record(os.path.join(directory, REPORT_RECORD))
    fig_jobs = figure_jobs(results, folder, figures, figure_settings) if results.points else []
    fig_key, fig_options = _options(inputs, kinds=list(figures), figures=figure_settings)
    # every record but those of the figures kept goes before any file is written: what is
    # rewritten is recorded again once it is written, never while it is
    record.keep_only([n for j in fig_jobs if record.complete(folder, j.files, fig_key) for n in j.files])
    with contextlib.suppress(OSError):
        os.unlink(os.path.join(directory, _OLD_RECORD))
    paths = write_tables(results, folder, formats, tables=chosen) if results.points else []
    record.add(paths, *_options(inputs, tables=settings, formats=formats))
    progress("writing figures", 1, 2)
    notes = []
    if results.points:
        bench, notes = write_benchmark(results, folder, formats, figures)
        bench += write_table(results, folder, formats, "front", table_rows(results), FRONT_COLUMNS)
        record.add(bench, *_options(inputs, formats=formats, kinds=list(figures)))
        paths += _draw_figures(folder, record, fig_jobs, fig_key, fig_options, jobs,
                               getattr(progress, "during", None)) + bench
    progress("writing figures", 2, 2)
    _remove_stale(folder, paths)
    record.keep_only([os.path.basename(p) for p in paths])
    readme = write_readme(results, folder, paths, _skipped(results, formats, figures, paths) + notes)
    record.add([readme], *_options(inputs, tables=settings, formats=formats, kinds=list(figures),
                                   figures=figure_settings))
    return paths + [readme]
