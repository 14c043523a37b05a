"""The report's entry point: :func:`write_report` (tables, figures, README, stale files), reading
the stored results and never simulating or tuning anything."""
from __future__ import annotations

import os

from dobtune.report.figures import FigureSettings, write_figures
from dobtune.report.results import REPORT_DIR, _STALE, load_results
from dobtune.report.tables import write_tables
from dobtune.study import FIGURES, TABLE_FORMATS
from dobtune.study.runner import atomic_write

# README and entry point
# ---------------------------------------------------------------------------------------------

_DESCRIBE = [("gains_", "gains, source, status, theorem conditions and max |gain| of every design"),
             ("metrics_", "the eight metrics and the travel/force margins of every design"),
             ("comparison_", "each tuned design beside the published gains of the same controller"),
             ("responses_", "body acceleration, body, suspension and wheel travel (paper Fig. 2)"),
             ("disturbance_", "observer estimation errors d - d_hat (paper Fig. 3)"),
             ("force_", "actuator force (paper Fig. 4)"),
             ("sweep_", "objective and constraint margins against the swept keys"),
             ("pareto_", "acc_rms against peak suspension travel, non-dominated designs marked"),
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
    lines += ["CSV files start with '#' provenance lines (pandas: `read_csv(path, comment='#')`).",
              "LaTeX tables need `\\usepackage{booktabs}` and `\\usepackage{graphicx}`.", "",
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


def write_report(directory, progress=None, results=None, figures=None):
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
    figures : dict, optional
        ``report.figures`` keys over the study's (None values: the study's).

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
    tables = [t for t in _listed(outputs, "tables", TABLE_FORMATS) if t in TABLE_FORMATS]
    settings = FigureSettings.of(results.study, **(figures or {}))
    figures = [f for f in _listed(outputs, "figures", FIGURES) if f in FIGURES]
    progress("writing tables", 0, 2)
    paths = write_tables(results, folder, tables) if results.points else []
    progress("writing figures", 1, 2)
    paths += write_figures(results, folder, figures, settings) if results.points else []
    progress("writing figures", 2, 2)
    _remove_stale(folder, paths)
    return paths + [write_readme(results, folder, paths, _skipped(results, tables, figures, paths))]
