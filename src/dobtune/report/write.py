"""The report's entry point: :func:`write_report` (tables, figures, README, stale files), reading
the stored results and never simulating or tuning anything."""
from __future__ import annotations

import contextlib
import hashlib
import json
import os

from dobtune.report.pool import MAX_FIGURE_JOBS, figure_jobs, figure_pool  # noqa: F401  (MAX_FIGURE_JOBS: API)
from dobtune.report.benchmark import write_benchmark
from dobtune.report.figures import FigureSettings
from dobtune.report.results import REPORT_DIR, _STALE, load_results
from dobtune.report.tables import report_tables, write_tables
from dobtune.study import FIGURES, TABLE_FORMATS
from dobtune.study.runner import atomic_write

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
             ("sweep_", "objective and constraint margins against the swept keys"),
             ("pareto_", "acc_rms against peak suspension travel, non-dominated designs marked"),
             ("bound_", "each tuned design beside the physical limit under the same limits"),
             ("stationary_", "every design's exact stationary RMS values on the study's random roads"),
             ("response_", "transmissibility from road height of every design on the scenario's car"),

             ("tradeoff_", "comfort against suspension travel and tire load, every design labelled")]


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


#: the figure inputs' record, in the study folder (beside report/, never listed in it)
FIGURE_CACHE = ".report-figures.json"
#: the modules whose code draws the figures: a change to any of them redraws every figure
_FIGURE_CODE = ("figures", "plots", "rows", "results")


def _figure_key(results, kinds, figure_settings=None):
    """A digest of everything the figures are drawn from: the figure kinds and settings, the
    bytes of every point file, the drawing code and the versions of dobtune and Matplotlib."""
    from importlib import metadata

    import dobtune

    h = hashlib.sha256()
    # the figure settings as drawn (the study's report.figures with the command line's choices on
    # top, defaults filled in): how they were spelled does not matter
    drawn = (repr(figure_settings) if figure_settings is not None
             else (results.study.get("report") or {}).get("figures"))
    settings = {"kinds": list(kinds), "figures": drawn,
                "dobtune": dobtune.__version__, "matplotlib": metadata.version("matplotlib")}
    h.update(json.dumps(settings, sort_keys=True, default=str).encode())
    h.update(json.dumps([{k: e.get(k) for k in ("hash", "file", "case", "scenario", "controller", "label")}
                         for e in results.manifest.get("points") or []], default=str).encode())
    files = [os.path.join(results.directory, str(e.get("file") or f"points/{e.get('hash')}.json"))
             for e in results.manifest.get("points") or []]
    here = os.path.dirname(os.path.abspath(__file__))
    files += [os.path.join(here, f"{m}.py") for m in _FIGURE_CODE]  # read, not imported (matplotlib)
    for path in dict.fromkeys(files):
        try:
            with open(path, "rb") as fh:
                h.update(hashlib.sha256(fh.read()).digest())
        except OSError:
            h.update(b"missing " + path.encode())
    return h.hexdigest()


def _kept_figures(results, folder, kinds, figure_settings=None):
    """(paths, key): the figures the report folder already holds drawn from the same inputs
    (:func:`_figure_key`), or None for paths when they must be drawn."""
    key = _figure_key(results, kinds, figure_settings)
    try:
        with open(os.path.join(results.directory, FIGURE_CACHE), encoding="utf-8") as fh:
            old = json.load(fh)
        kept = [os.path.join(folder, n) for n in old["files"]]
        if old.get("key") == key and all(os.path.isfile(p) for p in kept):
            return kept, key
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return None, key


def _figures(results, folder, kinds, figure_settings=None, pool=None, key=None):
    """Start the figures of the report (:func:`dobtune.report.figures.write_figures`, and the
    robust bars when the study has robust points) and return the function that waits for their
    paths and records them with their inputs' ``key`` (:func:`_kept_figures`). The time
    histories are drawn in ``pool`` (:func:`dobtune.report.pool.figure_pool`) while the
    caller writes the tables."""
    from dobtune.report.figures import _robust_figure, write_figures
    from dobtune.report.rows import robust_rows

    key = key or _figure_key(results, kinds, figure_settings)
    rrows = robust_rows(results)
    extra = []
    if rrows:
        _robust_figure(results, rrows, folder, extra)
    if pool is None:
        drawn = write_figures(results, folder, kinds, figure_settings, extra=extra)
        pending = lambda: drawn  # noqa: E731
    else:
        pending = write_figures(results, folder, kinds, figure_settings, pool=pool, extra=extra)

    def done():
        paths = pending()
        atomic_write(os.path.join(results.directory, FIGURE_CACHE),
                     json.dumps({"key": key, "files": [os.path.basename(p) for p in paths]}) + "\n")
        return paths

    return done


def _figure_count(results, kinds):
    """How many figures a report draws at most (each time history per case and scenario, each
    sweep, Pareto and trade-off figure per scenario, the robust bars): more drawing processes
    than these would have nothing to draw."""
    cases = {(p.case, s) for p in results.points for s in _point_scenarios(p)}
    per_case = len([k for k in kinds if k in ("responses", "force", "disturbance")])
    per_scenario = len([k for k in kinds if k in ("sweep", "pareto", "tradeoff")])
    robust = any(p.mode == "robust" for p in results.points)
    return per_case * len(cases) + per_scenario * len({s for _, s in cases}) + robust


def _point_scenarios(point):
    evaluations = getattr(point.record, "scenario_evaluations", None) or []
    return [e.get("name") for e in evaluations] or [point.scenario]


def write_report(directory, progress=None, results=None, settings=None, figures=None, jobs=None, pool=None):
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
    jobs : int, optional
        Processes drawing the figures (:func:`dobtune.report.pool.draw`); default
        :func:`figure_jobs` (the idle cores, at most :data:`MAX_FIGURE_JOBS`).
    pool : dobtune.report.pool.FigurePool, optional
        Started by the caller (e.g. before it read the results): the figures are drawn there,
        and ``jobs`` is not used. Closed here when the figures are kept, else left to the
        caller to close.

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
    during = getattr(progress, "during", None)
    kept, key = _kept_figures(results, folder, figures, figure_settings) if results.points else ([], None)
    if kept is not None and pool is not None:
        pool.close()  # started early by the caller, not needed: stopped now rather than at its end
        pool = None
    # the figures are drawn (in forked processes where there are idle cores: they start at once,
    # importing matplotlib) while the tables are written here; kept figures need no processes
    workers = 1 if kept is not None or pool is not None else min(figure_jobs(jobs), _figure_count(results, figures))
    with (contextlib.nullcontext(pool) if pool is not None else figure_pool(workers)) as pool, \
            (during("writing tables and figures") if during else contextlib.nullcontext()):
        pending = (lambda: kept) if kept is not None else _figures(results, folder, figures, figure_settings,
                                                                   pool, key)
        paths = write_tables(results, folder, formats, tables=chosen) if results.points else []
        progress("writing figures", 1, 2)
        bench, notes = write_benchmark(results, folder, formats, figures) if results.points else ([], [])
        paths += pending() + bench
    progress("writing figures", 2, 2)
    _remove_stale(folder, paths)
    return paths + [write_readme(results, folder, paths, _skipped(results, formats, figures, paths) + notes)]
