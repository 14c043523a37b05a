"""Never more lines in a panel than a reader tells apart, never a colour twice in a panel
(issue 22, item 5): the rule (dobtune.report.multiples) and the figures that follow it, read
back from the matplotlib Figure objects the report builds (its saving replaced by a recorder):
a benchmark-shaped result (every family, 3 sweep cases: more designs than a panel carries) and
a sweep of 8 cases overlaid (dobtune report --overlay)."""
from __future__ import annotations

import os

import pytest

from testkit import STUDIES_DIR
from dobtune.report import plots
from dobtune.report.benchmark import write_responses
from dobtune.report.figures import FigureSettings, figure_jobs
from dobtune.report.multiples import MOST_LINES, REFERENCE_STYLE, case_styles, groups, panel_styles
from dobtune.report.results import load_results

BLACK = (0.0, 0.0, 0.0, 1.0)


@pytest.fixture
def figures(monkeypatch):
    """The figures the report would save, recorded instead: [(stem, Figure)]."""
    out = []

    def record(fig, directory, stem, *args, **kwargs):
        out.append((stem, fig))
        return []

    monkeypatch.setattr(plots, "_save", record)
    return out


#: the greys of the lines that are no design's: limits, references (0 margin), the wheel hop
GREYS = {(0.35, 0.35, 0.35, 1.0), (0.5, 0.5, 0.5, 1.0)}


def _data_lines(ax):
    """(label, colour) of the designs' lines in ``ax`` (a sweep's constant designs are
    horizontal lines): not the grey limit, reference and wheel-hop lines, nor the red crosses
    of infeasible points."""
    from matplotlib.colors import to_rgba

    return [(ln.get_label(), to_rgba(ln.get_color())) for ln in ax.get_lines()
            if to_rgba(ln.get_color()) not in GREYS and ln.get_marker() != "x"]


def _passive(label):
    """The untuned passive car's legend entry (alone, or with its case: 'passive, ...')."""
    return label == "passive" or label.startswith("passive,")


def check_panels(fig, reference=None, without=()):
    """Every visible panel of ``fig`` draws at most MOST_LINES lines besides the reference,
    no colour twice; with ``reference`` (a test of the label), that line in black in every
    panel but those of the columns ``without``. Returns the visible axes."""
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert axes
    for ax in axes:
        lines = _data_lines(ax)
        others = [c for lab, c in lines if not (reference and reference(lab))]
        assert 0 < len(others) <= MOST_LINES, [lab for lab, _ in lines]
        assert len(set(others)) == len(others), lines  # no colour twice
        assert BLACK not in others, lines  # black is the reference's only
        if reference is not None and ax.get_subplotspec().colspan.start not in without:
            assert [c for lab, c in lines if reference(lab)] == [BLACK], lines
    return axes


def _shared(axes, which):
    group = axes[0].get_shared_x_axes() if which == "x" else axes[0].get_shared_y_axes()
    return all(group.joined(axes[0], ax) for ax in axes)


def test_the_rule_splits_past_six_and_keeps_colours_apart():
    """groups(): one group up to 6; a grouping whose groups all fit (and are not too many);
    else even runs in order. panel_styles(): colours kept when distinct, else one each."""
    assert [g.members for g in groups(6)] == [tuple(range(6))]
    fam = ["a"] * 4 + ["b"] * 4 + ["c"] * 3
    assert [(g.title, g.members) for g in groups(11, [("family", fam)])] == [
        ("a", (0, 1, 2, 3)), ("b", (4, 5, 6, 7)), ("c", (8, 9, 10))]
    many = [str(i) for i in range(11)]  # 11 groups of one: far more rows than 2 runs
    assert [g.members for g in groups(11, [("family", many)])] == [tuple(range(6)), tuple(range(6, 11))]
    assert [len(g.members) for g in groups(23)] == [6, 6, 6, 5]
    same = [{"color": "#332288", "linestyle": "-"}] * 3
    restyled = panel_styles(same, row=1)
    assert len({s["color"] for s in restyled}) == 3 and "black" not in {s["color"] for s in restyled}
    assert panel_styles(same[:1], taken={"#332288"})[0]["color"] != "#332288"
    with pytest.raises(ValueError):
        panel_styles([{"color": str(i)} for i in range(7)])
    looks = [(s["color"], str(s["linestyle"])) for s in case_styles(14)]
    assert len(set(looks)) == 14  # every case its own look in the figure


def test_benchmark_figures_are_small_multiples_with_passive_in_each(benchmark_shaped, figures, tmp_path):
    """The benchmark-shaped result (10 designs per case and road, 12 on each road's
    transmissibility): each responses, force, sweep and transmissibility figure is a
    grid of panels of at most 6 designs, no colour twice in a panel, the passive car in black
    in every panel, the axes shared (x by all, y by each column), every design drawn once per
    row's column."""
    results = load_results(benchmark_shaped)
    jobs = figure_jobs(results, str(tmp_path), ["responses", "force", "sweep"], FigureSettings.of(results.study))
    assert jobs
    for job in jobs:
        job()
    write_responses(results, str(tmp_path), formats=(), draw=True)
    stems = [s for s, _ in figures]
    assert {"response_bump", "response_iso-C", "responses_case0_bump", "force_case2_iso-C", "sweep_bump"} <= set(stems)
    for stem, fig in figures:
        # the passive car has no force: nothing on the transmissibility's log axes (column 5)
        axes = check_panels(fig, reference=_passive, without=(4,) if stem.startswith("response_") else ())
        rows = {ax.get_subplotspec().rowspan.start for ax in axes}
        assert len(rows) >= 2, stem  # more designs than a panel carries: several rows
        assert _shared(axes, "x"), stem
        for col in {ax.get_subplotspec().colspan.start for ax in axes}:
            assert _shared([ax for ax in axes if ax.get_subplotspec().colspan.start == col], "y"), stem
        # every design in one row only, and in every panel of its row
        for col in {ax.get_subplotspec().colspan.start for ax in axes}:
            labels = [lab for ax in axes if ax.get_subplotspec().colspan.start == col
                      for lab, _ in _data_lines(ax) if not _passive(lab)]
            if not stem.startswith("force") or col == 0:
                assert len(labels) == len(set(labels)), (stem, labels)


@pytest.fixture(scope="module")
def many_cases(tmp_path_factory):
    from dobtune.study import load_study
    from dobtune.study.runner import run_study

    root = tmp_path_factory.mktemp("many_cases")
    study = load_study(os.path.join(STUDIES_DIR, "sweep_many_cases.yaml"))
    return run_study(study, str(root / "results"), progress=False)["dir"]


def test_overlay_of_eight_cases_splits_each_design_into_runs(many_cases, figures, tmp_path):
    """--overlay on a sweep of 8 body masses: one figure per signal (the responses traces and
    the force), a panel per design and run of cases (4 + 4: at most 6 lines, no colour twice),
    every case of every design drawn once, named by its swept value, axes shared by all
    panels; the passive car (another car per case) is a design of its own."""
    results = load_results(many_cases)
    settings = FigureSettings.of(results.study, overlay=True)
    jobs = [j for j in figure_jobs(results, str(tmp_path), ["responses"], settings) if j.name == "plot_overlay"]
    assert [j.kwargs["stem"] for j in jobs] == [f"overlay_bump_{s}" for s in ("acc", "body", "travel", "wheel", "force")]
    for job in jobs:
        job()
    masses = [250.0, 270.0, 290.0, 310.0, 330.0, 350.0, 370.0, 390.0]
    for stem, fig in figures:
        axes = check_panels(fig)
        assert len(axes) == 3 * 2 and _shared(axes, "x") and _shared(axes, "y")
        titles = sorted(ax.get_title() for ax in axes)
        assert titles == sorted(f"{d} ({a}-{b} of 8 cases)" for d in ("passive", "skyhook", "lqr")
                                for a, b in ((1, 4), (5, 8)))
        for design in ("passive", "skyhook", "lqr"):
            labels = [lab for ax in axes if ax.get_title().startswith(design + " ") for lab, _ in _data_lines(ax)]
            assert sorted(labels) == sorted(f"body_mass {m:g} kg" for m in masses), (stem, design, labels)
        # one look per case in the whole figure (colour or line style), so one legend row names them
        looks = {}
        for ax in axes:
            for ln in ax.get_lines():
                if len(ln.get_xdata()) > 2:
                    looks.setdefault(ln.get_label(), set()).add((ln.get_color(), str(ln.get_linestyle())))
        assert all(len(v) == 1 for v in looks.values()) and len({next(iter(v)) for v in looks.values()}) == 8
        names = [t.get_text() for t in fig.legends[0].get_texts()]
        assert [n for n in names if not n.startswith("limit ")] == [f"body_mass {m:g} kg" for m in masses]


def test_overlay_is_off_by_default_and_no_overlay_without_a_sweep(many_cases, benchmark_shaped, tmp_path):
    results = load_results(many_cases)
    assert not [j for j in figure_jobs(results, str(tmp_path), ["responses"], FigureSettings.of(results.study))
                if j.name == "plot_overlay"]
    assert FigureSettings().overlay is False and REFERENCE_STYLE["color"] == "black"


def test_overlay_takes_part_in_what_the_report_records(many_cases, tmp_path, monkeypatch, capsys):
    """`dobtune report DIR --overlay` records each figure with the options that made it (overlay
    on); a plain report then removes the overlaid figures, forgets their records and redraws
    the others (made with other options); a second plain one draws nothing; --overlay again
    draws the overlaid figures again. Drawing is replaced by writing each job's files (this is
    about the record, not the pixels)."""
    import json
    import shutil

    from dobtune.cli import main
    from dobtune.report.outputs import FigureJob
    from dobtune.report.write import REPORT_RECORD

    folder = str(tmp_path / "s")
    shutil.copytree(many_cases, folder)
    drawn = []

    def write_files(job):
        paths = [os.path.join(folder, "report", name) for name in job.files]
        for p in paths:
            with open(p, "w") as fh:
                fh.write(job.kwargs["stem"])
        drawn.append(job.kwargs["stem"])
        return paths

    monkeypatch.setattr(FigureJob, "__call__", write_files)

    def report(*options):
        drawn.clear()
        assert main(["report", folder, "--formats", "png", *options]) == 0
        with open(os.path.join(folder, REPORT_RECORD)) as fh:
            record = json.load(fh)["outputs"]
        return sorted(drawn), record, sorted(os.listdir(os.path.join(folder, "report")))

    drawn1, record, files = report("--overlay")
    overlays = [f"overlay_bump_{s}" for s in ("acc", "body", "travel", "wheel", "force")]
    assert set(overlays) <= set(drawn1) and {f"{s}.png" for s in overlays} <= set(files)
    assert all(record[f"{s}.png"]["options"]["figures"]["overlay"] is True for s in overlays)
    drawn2, record, files = report()
    assert not any(f.startswith("overlay_") for f in files) and not any(k.startswith("overlay_") for k in record)
    assert drawn2 == sorted(set(drawn1) - set(overlays))  # the per-case figures: made with overlay off
    assert all(v["options"]["figures"]["overlay"] is False for k, v in record.items() if k.endswith(".png"))
    assert report()[0] == []  # complete for these options: nothing redrawn
    assert report("--overlay")[0] == drawn1
    capsys.readouterr()
