"""The report's figures, read back from their axes.

A small bump study (a fixed observer-based design, the refused published dobc, a tuned
backstepping law, a grid over two travel and two force limits) and the shipped robust study
reduced to seconds are run once through the real runner; the figures are then drawn from the
stored points with the figure saver wrapped, so that every figure's axes are read back after
layout. References: the point files read as plain JSON (limits, trajectories, metrics), the
study files (swept values, the bump's start), display coordinates of the drawn artists (legend
against data points, label boxes against each other) and the PDF bytes (embedded fonts).
"""
from __future__ import annotations

import glob
import json
import os
import re
import shutil

import matplotlib
import numpy as np
import pytest
import yaml
from matplotlib.backends.backend_agg import FigureCanvasAgg

from dobtune.report import plots
from dobtune.report.figures import SETTLE_FRACTION, FigureSettings
from dobtune.report.results import load_results
from dobtune.report.figures import write_figures
from dobtune.study import load_study
from dobtune.study.runner import run_study
from testkit import SHIPPED_STUDIES_DIR, read_manifest, read_points, run_study_file

ROBUST = os.path.join(SHIPPED_STUDIES_DIR, "robust_iso_roads.yaml")
BUMP_START, T_END, DT = 0.5, 2.5, 0.01

SMALL = f"""
name: small
vehicle: {{name: paper, body_mass: 290.0, wheel_mass: 59.0, spring_stiffness: 16812.0,
          tire_stiffness: 190000.0, damping: 1000.0}}
scenarios:
  - name: bump
    road: {{type: bump, height: 0.05, start: {BUMP_START}, duration: 0.25}}
    t_end: {T_END}
    dt: {DT}
controllers:
  - name: dobc-scaled
    type: dobc
    coordinates: scaled
    gains: {{c: [40, 40, 40, 40], lambda: [200, 200], epsilon: [1.0, 1.0]}}
  - name: dobc-paper
    type: dobc
    coordinates: physical
    gains: {{c: [40, 40, 40, 40], lambda: [200, 200], epsilon: [0.001, 0.001]}}
  - name: bs-tuned
    type: backstepping
    coordinates: physical
    tune: {{}}
limits: {{travel: 0.08, force: 2500}}
solver: {{starts: 0, max_iter: 3}}
sweep:
  grid:
    limits.travel: [0.07, 0.09]
    limits.force: [2000, 3000]
"""
KINDS = ("responses", "force", "disturbance", "sweep", "tradeoff")


def _describe(fig):
    """What a figure shows, after layout: per visible axes its lines (data and display points),
    limits, ticks and label boxes; the figure legend's box and texts; the note lines."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    r = canvas.get_renderer()
    axes = []
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        lines = []
        for ln in ax.get_lines():
            x = np.asarray(ln.get_xdata(), float)
            y = np.asarray(ln.get_ydata(), float)
            ok = np.isfinite(x) & np.isfinite(y)
            pts = ln.get_transform().transform(np.column_stack([x[ok], y[ok]])) if ok.any() else np.zeros((0, 2))
            at = ax.transData.transform(np.column_stack([x[ok], y[ok]])) if ok.any() else np.zeros((0, 2))
            lines.append({"label": ln.get_label(), "x": x, "y": y, "display": pts, "at": at, "color": ln.get_color(),
                          "linestyle": ln.get_linestyle(), "marker": ln.get_marker(),
                          "markersize": ln.get_markersize(),
                          "horizontal": ln.get_transform() is not ax.transData and len(y) == 2 and y[0] == y[1]})
        ticklabels = [t.get_window_extent(r) for t in ax.get_xticklabels() + ax.get_yticklabels()
                      if t.get_visible() and t.get_text()]
        axes.append({"ylabel": ax.get_ylabel(), "xlabel": ax.get_xlabel(), "xlim": ax.get_xlim(),
                     "xticks": list(ax.get_xticks()), "lines": lines,
                     "labels": [(t.get_text(), t.get_window_extent(r)) for t in ax.texts],
                     # where each label points: its xy in display coordinates
                     "pointing": [_xy_display(ax, t) for t in ax.texts],
                     "box": ax.get_window_extent(r), "tight": ax.get_tightbbox(r),
                     "ylabel_box": ax.yaxis.label.get_window_extent(r) if ax.get_ylabel() else None,
                     "ticklabels": ticklabels})
    legends = [(lg.get_window_extent(r), [t.get_text() for t in lg.get_texts()]) for lg in fig.legends]
    notes = [(t.get_text(), t.get_window_extent(r)) for t in fig.texts if t.get_gid() == plots.NOTE_GID]
    return {"axes": axes, "legends": legends, "texts": [t.get_text() for t in fig.texts], "notes": notes,
            "size": (fig.bbox.width, fig.bbox.height), "dpi": fig.dpi,
            "title": fig._suptitle.get_text() if fig._suptitle else ""}


def _xy_display(ax, ann):
    """The point an annotation labels, display coordinates (its ``xy`` through its ``xycoords``)."""
    coords = getattr(ann, "xycoords", None)
    if coords is None:
        return None
    transform = ax.transData if coords == "data" else coords
    return tuple(transform.transform(ann.xy))


class Drawn(dict):
    """{stem: what the figure shows} for every figure written while :meth:`patch` is active."""

    def patch(self, monkeypatch):
        real = plots._save

        def save(fig, directory, stem, note=None, look=None, remark=None, **kw):
            # described when the saver is done with it (note lines added, layout final)
            paths = real(fig, directory, stem, note, look, remark, **kw)
            self[stem] = _describe(fig)
            return paths

        monkeypatch.setattr(plots, "_save", save)
        return self


@pytest.fixture
def drawn(monkeypatch):
    return Drawn().patch(monkeypatch)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    return run_study_file(tmp_path_factory.mktemp("figs"), "small", SMALL)["dir"]


def _draw(directory, drawn, tmp_path, kinds=KINDS, **settings):
    """The figures drawn with their titles and notes in them (``annotate``, unless told), so
    that their layout can be read back."""
    results = load_results(directory)
    settings.setdefault("annotate", True)
    st = FigureSettings.of(results.study, formats=["png"], **settings)
    paths = write_figures(results, str(tmp_path / "report"), kinds, st)
    return paths, dict(drawn)


@pytest.fixture(scope="module")
def figs(small, tmp_path_factory):
    """Every figure of the small study, drawn once with the defaults (PNG only), annotated."""
    with pytest.MonkeyPatch.context() as mp:
        drawn = Drawn().patch(mp)
        return _draw(small, drawn, tmp_path_factory.mktemp("figs-report"))[1]


def _panel(info, startswith):
    (ax,) = [a for a in info["axes"] if a["ylabel"].startswith(startswith)]
    return ax


def _case_of(directory, case):
    """(overrides, point documents) of one sweep case, from the manifest and point files."""
    points = read_points(directory)
    entries = [e for e in read_manifest(directory)["points"] if e["case"] == case]
    return entries[0]["overrides"], [points[e["hash"]] for e in entries]


# --------------------------------------------------------------------------------------------
# Time histories
# --------------------------------------------------------------------------------------------

def test_limit_lines_at_the_limits_the_points_ran_under(small, figs):
    n_cases = len({e["case"] for e in read_manifest(small)["points"]})
    assert n_cases == 4
    for case in range(n_cases):
        _, docs = _case_of(small, case)
        limits = {(d["config"]["limits"]["travel"], d["config"]["limits"]["force"]) for d in docs}
        ((travel, force),) = limits
        for stem, panel, value in ((f"responses_case{case}_bump", "susp. travel", travel),
                                   (f"force_case{case}_bump", "control force", force)):
            ax = _panel(figs[stem], panel)
            levels = sorted(ln["y"][0] for ln in ax["lines"] if ln["horizontal"] and ln["label"].startswith("limit"))
            assert levels == pytest.approx([-value, value], rel=0, abs=0), (stem, levels)
        # no limit line on panels without a limit
        assert not any(ln["label"].startswith("limit") for ln in _panel(figs[f"responses_case{case}_bump"],
                                                                         "body acc.")["lines"])


def test_auto_window_follows_the_bump_and_the_settling(small, figs):
    _, docs = _case_of(small, 0)
    drawn_docs = [d for d in docs if d["trajectory"] is not None]
    assert len(drawn_docs) == 2  # dobc-scaled and the tuned design; the published dobc is refused
    info = figs["responses_case0_bump"]
    t0, t1 = info["axes"][0]["xlim"]
    assert all(a["xlim"] == (t0, t1) for a in info["axes"])
    for d in drawn_docs:
        t = np.array(d["trajectory"]["time"])
        road = np.array(d["trajectory"]["road"])
        # before the window the road has not moved; the window opens at most a margin before the bump
        assert np.all(road[t <= t0] == road[0])
        assert BUMP_START - 0.1 * (T_END - BUMP_START) - DT <= t0 <= BUMP_START
        # after the window every drawn response stays within the settling band of its final value
        for key in ("acc", "body", "travel", "wheel", "force"):
            y = np.array(d["trajectory"]["signals"][key])
            dev = np.abs(y - y[-1])
            assert np.all(dev[t > t1] <= SETTLE_FRACTION * dev.max()), key
    assert t1 < T_END  # the bump response settles well inside the horizon
    # the window is the span of the data drawn (plus at most one sample each side)
    for ln in _panel(info, "body acc.")["lines"]:
        if not ln["horizontal"]:
            assert ln["x"][0] >= t0 - DT - 1e-12 and ln["x"][-1] <= t1 + DT + 1e-12


def test_explicit_window_is_the_time_axis(small, drawn, tmp_path):
    _, figs = _draw(small, drawn, tmp_path, kinds=("force",), window=[0.45, 1.25])
    for stem, info in figs.items():
        assert [a["xlim"] for a in info["axes"]] == [(0.45, 1.25)], stem


def test_legends_are_off_the_data(small, figs):
    assert {s.split("_")[0] for s in figs} == set(KINDS)
    for stem, info in figs.items():
        assert len(info["legends"]) == 1
        box = info["legends"][0][0]
        for ax in info["axes"]:
            for ln in ax["lines"]:
                pts = ln["display"]
                inside = ((pts[:, 0] >= box.x0) & (pts[:, 0] <= box.x1) &
                          (pts[:, 1] >= box.y0) & (pts[:, 1] <= box.y1))
                assert not inside.any(), (stem, ln["label"])


def test_designs_named_once_and_styled_alike_in_every_figure(small, figs):
    look = {}
    for stem, info in figs.items():
        for ax in info["axes"]:
            for ln in ax["lines"]:
                lab = ln["label"]
                if lab.startswith(("_", "limit")):
                    continue
                # the design's name, less a tuning status and the other swept key's values
                name = lab if lab.startswith("backstepping,") else re.sub(r"( \(.*\))?(, limits\..*)?$", "", lab)
                look.setdefault(name, set()).add(ln["color"])
    assert "dobc-scaled" in look and "bs-tuned" in look
    assert not any("(tuned)" in n for n in look)
    assert all(len(colors) == 1 for colors in look.values()), look
    assert len({next(iter(c)) for c in look.values()}) == len(look)  # one colour per design


def test_estimation_errors_in_the_disturbance_figure(small, figs):
    _, docs = _case_of(small, 0)
    (dobc,) = [d for d in docs if d["controller"] == "dobc-scaled"]
    info = figs["disturbance_case0_bump"]
    for j in (1, 2):
        ax = _panel(info, f"$d_{j} - ")
        (ln,) = [x for x in ax["lines"] if x["label"] == "dobc-scaled"]
        tr = dobc["trajectory"]
        t = np.array(tr["time"])
        expected = np.array(tr["road"]) - np.array(tr["signals"][f"dhat{j}"])
        assert np.allclose(ln["y"], expected[np.isin(t, ln["x"])], rtol=0, atol=1e-12)
    # the refused published design is named under the figure
    assert any("dobc-paper: refused" in t for t in info["texts"])


def test_pdf_fonts_are_embedded_truetype_and_rc_is_local(small, tmp_path):
    before = dict(matplotlib.rcParams)
    results = load_results(small)
    paths = write_figures(results, str(tmp_path / "report"), ("force",),
                          FigureSettings.of(results.study, formats=["pdf"]))
    figures = [p for p in paths if not p.endswith(".txt")]  # each with its caption file
    assert figures and all(p.endswith(".pdf") for p in figures)
    for p in figures:
        data = open(p, "rb").read()
        assert b"/FontFile2" in data and b"/Type3" not in data and b"/FontFile3" not in data, p
    assert dict(matplotlib.rcParams) == before


def test_one_column_width(small, tmp_path):
    import matplotlib.image as mpimg

    results = load_results(small)
    paths = write_figures(results, str(tmp_path / "report"), ("responses",),
                          FigureSettings.of(results.study, formats=["png"], size="one"))
    img = mpimg.imread(paths[0])
    # 3.5 in at 300 dpi, give or take the tight bounding box (labels and padding)
    assert abs(img.shape[1] / 300 - 3.5) < 0.25, img.shape


# --------------------------------------------------------------------------------------------
# Sweep and trade-off
# --------------------------------------------------------------------------------------------

def test_sweep_ticks_at_the_swept_values_and_one_line_per_changed_design(small, figs):
    swept = yaml.safe_load(SMALL)["sweep"]["grid"]["limits.travel"]
    info = figs["sweep_bump"]
    points = read_points(small)
    fixed = [p for p in points.values() if p["controller"] == "dobc-scaled"]
    acc = {p["result"]["metrics"]["acc_rms"] for p in fixed}
    assert len(acc) == 1  # the limits do not change a fixed design
    for ax in info["axes"]:
        assert ax["xticks"] == pytest.approx(swept)
    ax = _panel(info, "body acc.")
    mine = [ln for ln in ax["lines"] if ln["label"].startswith("dobc-scaled")]
    assert len(mine) == 1 and mine[0]["horizontal"] and mine[0]["y"][0] == acc.pop()
    # the tuned law: one line per force limit (the force limit changes it), none horizontal
    tuned = [ln for ln in ax["lines"] if ln["label"].startswith("bs-tuned") and len(ln["x"]) > 1]
    assert len(tuned) == 2 and all(not ln["horizontal"] for ln in tuned)
    assert all(list(ln["x"]) == swept for ln in tuned)
    assert not any(ln["label"].startswith("dobc-paper") for ln in ax["lines"])
    assert any("dobc-paper" in t and "refused" in t for t in info["texts"])


def test_tradeoff_places_and_labels_every_design(small, figs):
    info = figs["tradeoff_bump"]
    points = read_points(small)
    ok = [p for p in points.values() if p["status"] != "refused" and p["result"]["metrics"]]
    expected = {(p["result"]["metrics"]["susp_travel_peak"], p["result"]["metrics"]["acc_rms"]) for p in ok}
    travel = next(a for a in info["axes"] if "travel" in a["xlabel"])
    drawn_pts = {(ln["x"][0], ln["y"][0]) for ln in travel["lines"] if len(ln["x"]) == 1}
    assert expected <= drawn_pts
    for ax in info["axes"]:
        boxes = [b for _, b in ax["labels"]]
        assert len(boxes) == len([ln for ln in ax["lines"] if len(ln["x"]) == 1])
        for i, a in enumerate(boxes):
            for b in boxes[i + 1:]:
                assert not a.overlaps(b), (a, b)
    # the fixed design is one point for every case, labelled by its name
    assert "dobc-scaled" in [t for t, _ in travel["labels"]]


# --------------------------------------------------------------------------------------------
# Layout, read back from the renderer's boxes (window extents after layout)
# --------------------------------------------------------------------------------------------

def test_ylabels_stay_off_the_neighbouring_panels(figs):
    # reference: the window extents of each y label against the frames, tick labels and y
    # labels of every other panel of its figure (the sweep's three panels in a row included)
    assert any(len(info["axes"]) >= 3 for stem, info in figs.items() if stem.startswith("sweep"))
    for stem, info in figs.items():
        width, height = info["size"]
        for i, a in enumerate(info["axes"]):
            if a["ylabel_box"] is None:
                continue
            lab = a["ylabel_box"]
            assert lab.x0 >= 0 and lab.y0 >= 0 and lab.y1 <= height, (stem, a["ylabel"], lab)
            assert not lab.overlaps(a["box"]), (stem, a["ylabel"])
            for j, b in enumerate(info["axes"]):
                if i == j:
                    continue
                others = [b["box"]] + b["ticklabels"] + ([b["ylabel_box"]] if b["ylabel_box"] is not None else [])
                assert not any(lab.overlaps(o) for o in others), (stem, a["ylabel"], b["ylabel"])
            # nor the legend row or the note
            assert not any(lab.overlaps(box) for box, _ in info["legends"]), stem
            assert not any(lab.overlaps(box) for _, box in info["notes"]), stem


def test_note_lines_clear_of_the_legend_and_the_panels(figs):
    # reference: the window extents of the note, the legend and every panel's decorations
    noted = [stem for stem, info in figs.items() if info["notes"]]
    assert {s.split("_")[0] for s in noted} >= {"responses", "sweep", "tradeoff"}, noted
    for stem in noted:
        info = figs[stem]
        width, height = info["size"]
        (legend, _), = info["legends"]
        for text, box in info["notes"]:
            assert not box.overlaps(legend), (stem, text)
            assert box.y1 <= legend.y0, stem  # under the legend row
            assert not any(box.overlaps(a["tight"]) for a in info["axes"]), stem
            assert box.x0 >= 0 and box.x1 <= width and box.y0 >= 0, (stem, box, width)  # not cut off
        # the legend row under the panels, inside the figure
        assert all(legend.y1 <= a["tight"].y0 for a in info["axes"]), stem
        assert legend.x0 >= 0 and legend.x1 <= width, stem


def _markers(ax):
    return [ln for ln in ax["lines"] if len(ln["x"]) == 1 and ln["marker"] not in ("None", "", None)]


def _check_visible_and_labelled(info):
    """Every trade-off marker at least a marker's width from every other (none hidden), each
    pointed at by exactly one label; returns the labels' texts per panel."""
    px = info["dpi"] / 72.0
    texts = []
    for ax in info["axes"]:
        marks = _markers(ax)
        centres = [m["display"][0] for m in marks]
        for i, a in enumerate(centres):
            for k, b in enumerate(centres[i + 1:]):
                size = max(marks[i]["markersize"], marks[i + 1 + k]["markersize"]) * px
                assert np.hypot(*(a - b)) >= size - 0.5, (marks[i]["label"], a, b)
        pointing = [np.asarray(p) for p in ax["pointing"]]
        assert len(pointing) == len(marks)
        mine = []
        for c in centres:
            hits = [j for j, p in enumerate(pointing) if np.hypot(*(p - c)) < 0.5]
            assert len(hits) == 1, (c, pointing)
            mine.append(ax["labels"][hits[0]][0])
        assert all(mine)
        texts.append(mine)
    return texts


def test_tradeoff_every_design_visible_and_labelled(small, figs):
    # reference: the point files (one marker per design and distinct result), the display
    # positions of the drawn markers and the points their labels point at
    info = figs["tradeoff_bump"]
    points = read_points(small)
    ok = {(p["controller"], p["result"]["metrics"]["susp_travel_peak"], p["result"]["metrics"]["acc_rms"])
          for p in points.values() if p["status"] != "refused" and p["result"]["metrics"]}
    texts = _check_visible_and_labelled(info)
    assert all(len(t) >= len(ok) for t in texts) and len({len(t) for t in texts}) == 1
    # a design refused in every case is named once in the note, not once a case
    cases = {e["case"] for e in read_manifest(small)["points"]}
    by_name = {}
    for e in read_manifest(small)["points"]:
        by_name.setdefault(e["controller"], set()).add((e["case"], points[e["hash"]]["status"]))
    refused = [n for n, st in by_name.items() if {s for _, s in st} == {"refused"} and {c for c, _ in st} == cases]
    assert refused == ["dobc-paper"]
    note = " ".join(t for t, _ in info["notes"]).replace("\n", " ")
    assert note.count("dobc-paper: refused") == 1 and "dobc-paper: refused (every case)" in note


def test_coinciding_tradeoff_designs_are_drawn_apart_and_each_labelled(drawn, tmp_path):
    # three designs at exactly the same values, two more a hair apart: reference, the display
    # positions read back (each marker a marker's width from the others, its label on it) and
    # the values given (every marker within a few points of its own value)
    styles = plots.style_map(["a", "b", "c", "d", "e", "f"])
    same = {"x": {"travel": 0.05, "tire": 300.0}, "y": 0.6}
    pts = [dict(same, label=k, design=k, style=styles[k]) for k in "abc"]
    pts += [{"label": "d", "design": "d", "style": styles["d"], "x": {"travel": 0.0500001, "tire": 300.0},
             "y": 0.6000001},
            {"label": "e", "design": "e", "style": styles["e"], "x": {"travel": 0.08, "tire": 100.0}, "y": 1.2},
            {"label": "f", "design": "f", "style": styles["f"], "x": {"travel": 0.03, "tire": 500.0}, "y": 0.3}]
    with matplotlib.rc_context():
        plots.plot_tradeoff(pts, [("travel", "travel [m]"), ("tire", "tire load [N]")], "acc [m/s$^2$]",
                            str(tmp_path), title="t", look=plots.Look(formats=("png",), annotate=True))
    info = drawn["tradeoff"]
    texts = _check_visible_and_labelled(info)
    assert all(sorted(t) == list("abcdef") for t in texts)
    px = info["dpi"] / 72.0
    for ax in info["axes"]:
        for m in _markers(ax):
            # the marker is near the point it stands for (a ring of a few points round it)
            key = "travel" if "travel" in ax["xlabel"] else "tire"
            p = next(q for q in pts if q["style"]["color"] == m["color"])
            assert m["x"][0] == p["x"][key] and m["y"][0] == p["y"]
            assert np.hypot(*(m["display"][0] - m["at"][0])) <= 12 * px  # drawn within 12 pt of it
    assert any("side by side" in t for t, _ in info["notes"])


def test_side_by_side_puts_coinciding_points_apart():
    # closed forms: two points at one place go to +-apart/2 along x; three to the corners of an
    # equilateral triangle of side apart; a distant point stays
    sh = plots.side_by_side([(10.0, 10.0), (10.0, 10.0), (100.0, 0.0)], apart=6.0)
    assert sh[0] == pytest.approx((3.0, 0.0)) and sh[1] == pytest.approx((-3.0, 0.0)) and sh[2] == (0.0, 0.0)
    three = plots.side_by_side([(0.0, 0.0)] * 3, apart=6.0)
    d = [np.hypot(three[i][0] - three[j][0], three[i][1] - three[j][1]) for i, j in ((0, 1), (1, 2), (0, 2))]
    assert d == pytest.approx([6.0] * 3)
    assert np.mean([s[0] for s in three]) == pytest.approx(0.0, abs=1e-12)
    # near, not equal: still apart by at least `apart`, and the cluster's centre kept
    pts = [(0.0, 0.0), (1.0, 0.5), (2.0, 0.0), (40.0, 40.0)]
    sh = plots.side_by_side(pts, apart=6.0)
    moved = [(x + dx, y + dy) for (x, y), (dx, dy) in zip(pts, sh)]
    for i in range(3):
        for j in range(i + 1, 3):
            assert np.hypot(moved[i][0] - moved[j][0], moved[i][1] - moved[j][1]) >= 6.0 - 1e-9
    assert np.mean([m[0] for m in moved[:3]]) == pytest.approx(1.0)
    assert sh[3] == (0.0, 0.0)


# --------------------------------------------------------------------------------------------
# Every design on every scenario: the robust study
# --------------------------------------------------------------------------------------------

def _reduced_robust():
    with open(ROBUST, encoding="utf-8") as fh:
        names = [sc["name"] for sc in yaml.safe_load(fh)["scenarios"]]
    over = [("solver.starts", 0), ("solver.max_iter", 1), ("limits.force", 1.0e4)]
    for n in names:
        over += [(f"scenarios.{n}.t_end", 1.0), (f"scenarios.{n}.dt", 0.01),
                 (f"scenarios.{n}.road.components", 10)]
    return names, over


@pytest.fixture(scope="module")
def robust(tmp_path_factory):
    names, over = _reduced_robust()
    man = run_study(load_study(ROBUST, overrides=over), str(tmp_path_factory.mktemp("robust")), progress=False)
    return man["dir"], names


def test_every_design_on_every_scenario_of_the_robust_study(robust, drawn, tmp_path):
    directory, names = robust
    _, figs = _draw(directory, drawn, tmp_path, kinds=("responses",))
    with open(ROBUST, encoding="utf-8") as fh:
        controllers = [c["name"] for c in yaml.safe_load(fh)["controllers"]]
    points = read_points(directory)
    robust_pts = [p for p in points.values() if p.get("scenario_evaluations")]
    assert sorted(p["controller"] for p in robust_pts) == sorted(controllers[1:])
    for scen in names:
        info = figs[f"responses_case0_{scen}"]
        ax = _panel(info, "body acc.")
        labels = [ln["label"] for ln in ax["lines"]]
        for c in controllers:
            assert sum(lab.split(" (")[0] == c for lab in labels) == 1, (scen, c, labels)
        # each robust design's line is its stored trajectory on this scenario
        for p in robust_pts:
            (e,) = [e for e in p["scenario_evaluations"] if e["name"] == scen]
            (ln,) = [ln for ln in ax["lines"] if ln["label"].split(" (")[0] == p["controller"]]
            t = np.array(e["trajectory"]["time"])
            y = np.array(e["trajectory"]["signals"]["acc"])
            assert np.array_equal(ln["y"], y[np.isin(t, ln["x"])])
    # on its own tuning scenario the stored evaluation is the tuner's verified design, to 1e-6
    for p in robust_pts:
        (e,) = [e for e in p["scenario_evaluations"] if e["name"] == p["scenario"]]
        a = np.array(e["trajectory"]["signals"]["acc"])
        b = np.array(p["trajectory"]["signals"]["acc"])
        assert np.allclose(a, b, rtol=1e-6, atol=1e-9 * np.abs(b).max())


def test_robust_figure_names_a_design_it_cannot_draw(robust, drawn, tmp_path):
    """Results stored before the scenario trajectories existed: the robust designs are drawn on
    their tuning scenario and named, with the reason, on the others."""
    directory, names = robust
    old = tmp_path / "old"
    shutil.copytree(directory, old)
    nominal = None
    for f in glob.glob(str(old / "points" / "*.json")):
        with open(f, encoding="utf-8") as fh:
            doc = json.load(fh)
        for e in doc.get("scenario_evaluations") or []:
            del e["trajectory"]
        if doc["controller"] == "dobc-nominal":
            nominal = doc["scenario"]
        with open(f, "w", encoding="utf-8") as fh:
            json.dump(doc, fh)
    _, figs = _draw(str(old), drawn, tmp_path, kinds=("responses",))
    other = next(n for n in names if n != nominal)
    def names(info):
        return [ln["label"].split(" (")[0] for ln in _panel(info, "body acc.")["lines"]]

    assert "dobc-nominal" in names(figs[f"responses_case0_{nominal}"])
    info = figs[f"responses_case0_{other}"]
    assert "dobc-nominal" not in names(info)
    note = "\n".join(info["texts"])
    assert re.search(r"dobc-nominal( \(\w+\))?: no trajectory stored for this scenario", note), note


# --------------------------------------------------------------------------------------------
# dobtune report options
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("argv, option", [(["--window", "1.0,0.5"], "--window"),
                                          (["--formats", "png,gif"], "--formats"),
                                          (["--figure-size", "three"], "--figure-size")])


def test_report_figure_options_refuse_bad_values_in_one_line(small, capfd, argv, option):
    from dobtune.cli import main

    code = main(["report", small] + argv)
    out, err = capfd.readouterr()
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert err.startswith("dobtune: error:") and option in err


def test_report_figure_options_override_the_study(small, tmp_path, capfd):
    from dobtune.cli import main

    d = tmp_path / "small"
    shutil.copytree(small, d)
    path = d / "study.resolved.yaml"
    study = yaml.safe_load(path.read_text())
    study["outputs"] = {"tables": [], "figures": ["force"]}
    path.write_text(yaml.safe_dump(study))
    assert main(["report", str(d), "--formats", "svg", "--figure-size", "one", "--window", "0.4,1.2"]) == 0
    names = sorted(os.listdir(d / "report"))
    assert [n for n in names if n.startswith("force_")] == [f"force_case{k}_bump.{ext}" for k in range(4)
                                                            for ext in ("svg", "txt")]  # each with its caption
    svg = (d / "report" / "force_case0_bump.svg").read_text()
    width = float(re.search(r'<svg[^>]* width="([0-9.]+)pt"', svg).group(1)) / 72
    assert abs(width - 3.5) < 0.3, width  # one column, give or take the tight bounding box


def test_figures_for_a_manuscript_have_no_title_or_note_and_a_caption_file(small, drawn, tmp_path):
    # reference: the same figures drawn annotated (their titles and notes, read back from the
    # figure) against the default: nothing of them in the figure, all of them in the caption
    # file, and the RMS window [0, T] with the study's T (read from the study file) there
    paths, plain = _draw(small, drawn, tmp_path / "plain", annotate=False)
    drawn.clear()
    _, annotated = _draw(small, drawn, tmp_path / "annotated", annotate=True)
    t_end = yaml.safe_load(SMALL)["scenarios"][0]["t_end"]
    assert set(plain) == set(annotated)
    for stem, info in plain.items():
        assert info["title"] == "" and info["notes"] == [], stem
        with open(os.path.join(tmp_path / "plain" / "report", stem + ".txt"), encoding="utf-8") as fh:
            caption = fh.read()
        title = annotated[stem]["title"].replace("\n", " ")
        assert title and caption.startswith(title), (stem, caption)
        for text, _ in annotated[stem]["notes"]:
            assert " ".join(text.split()) in " ".join(caption.split()), (stem, text, caption)
        if stem.startswith(("sweep", "tradeoff", "pareto")):
            assert f"[0, T] of its scenario, T = {t_end:g} s" in caption, caption
    assert all(os.path.isfile(p) for p in paths) and any(p.endswith(".txt") for p in paths)
