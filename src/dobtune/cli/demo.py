"""`make demo`: the paper's experiment (studies/paper_reproduction.yaml) and the same tuning under
the benchmark's requirements (studies/paper_requirements.yaml), then one summary that answers
"how much better than passive, and how far from the physical limit", at most 100 columns wide."""
import os
import sys
import textwrap

from dobtune.cli import main as cli_main
from dobtune.cli.tables import format_table

STUDIES = (("paper limits", os.path.join("studies", "paper_reproduction.yaml")),
           ("+ requirements", os.path.join("studies", "paper_requirements.yaml")))
#: the terminal width the demo's output keeps to
WIDTH = 100
#: a bound counts as zero when it falls by more than half from dt to dt/2 (it tends to zero)
TOWARD_ZERO = 0.5


def _ratio(a, b):
    if not isinstance(a, (int, float)) or not isinstance(b, (int, float)) or b <= 0:
        return None
    return a / b


def _bounds(results):
    """{point hash: the stored bound document of its limits} of a study's tuned points."""
    from dobtune.report.benchmark import bound_groups

    return {p.hash: doc for doc, points in bound_groups(results).values() for p in points}


def _bound_cell(doc):
    """(bound value or text, whether it can be a reference)."""
    res = (doc or {}).get("result") or {}
    value, half = res.get("acc_rms"), res.get("acc_rms_half_dt")
    if not isinstance(value, (int, float)):
        return (doc or {}).get("status") or "-", False
    if not res.get("converged") and isinstance(half, (int, float)) and half < TOWARD_ZERO * value:
        return "-> 0", False  # unconverged toward zero: the problem's limit is zero
    return value, bool(res.get("converged"))


def summary_rows(problem, results):
    """The summary's rows of one study's stored results: problem, design, status, acc_rms, its
    ratio to the passive car's, the physical limit under the same limits and the ratio to it."""
    points = results.points
    metrics = {p.hash: ((p.record.result or {}).get("metrics") if p.status in
                        ("simulated", "optimal", "unconverged") else None) for p in points}
    passive = next((metrics[p.hash]["acc_rms"] for p in points
                    if p.spec.controller_type == "passive" and metrics[p.hash]), None)
    bounds, rows = _bounds(results), []
    for p in points:
        acc = (metrics[p.hash] or {}).get("acc_rms")
        bound, usable = _bound_cell(bounds.get(p.hash)) if p.hash in bounds else ("", False)
        rows.append([problem, p.spec.controller, p.status, acc, _ratio(acc, passive), bound,
                     _ratio(acc, bound) if usable else None])
    return rows


def summary(folders):
    """The demo's summary of ``folders`` [(problem label, results folder)]: the table and the notes."""
    from dobtune.report.results import load_results

    rows, notes = [], {}
    for problem, folder in folders:
        results = load_results(folder)
        rows += summary_rows(problem, results)
        for p in results.points:
            for note in (p.record.result or {}).get("notes") or []:
                notes.setdefault(note, []).append(f"{p.spec.controller} ({problem})")
    header = ["problem", "design", "status", "acc_rms [m/s^2]", "x passive", "limit [m/s^2]", "x limit"]
    lines = ["how much better than passive, and how far from the physical limit (full-preview bound",
             "under the same limits; '-> 0': it tends to zero, so no design can be judged against it):",
             "", format_table(header, rows)]
    for note, who in notes.items():
        lines.append("")
        lines += textwrap.wrap(f"note ({', '.join(who)}): {note}", WIDTH, subsequent_indent="  ",
                               break_on_hyphens=False)
    return "\n".join(lines)


def main(argv=None, studies=STUDIES, out="results"):
    """Run ``studies`` [(problem label, study file)] into ``out`` and print the summary; the exit
    code is the first failing run's (0 when all ran)."""
    args = list(argv if argv is not None else sys.argv[1:])
    folders, code = [], 0
    for problem, path in studies:
        c = cli_main(["run", path, "--out", out, *args])
        code = code or c
        name = os.path.splitext(os.path.basename(path))[0]
        folders.append((problem, os.path.join(out, _study_name(path) or name)))
    if all(os.path.exists(os.path.join(f, "manifest.json")) for _, f in folders):
        print()
        print(summary(folders))
        print()
        print("full reports (tables in CSV, Markdown, LaTeX, JSON; figures in PNG and PDF):")
        for _, folder in folders:
            print(f"  {os.path.join(folder, 'report')}{os.sep}")
    return code


def _study_name(path):
    """The ``name`` of a study file (its results folder), or None when it cannot be read."""
    try:
        from dobtune.study import load_study
        return load_study(path).name
    except Exception:  # noqa: BLE001 - the run has said what is wrong with it
        return None


if __name__ == "__main__":
    sys.exit(main())
