"""The comfort / road-holding front of a tire-load RMS sweep on a stationary ISO road
(report/front.py, report/frontplot.py; issue 21 item 3), against what the run stored, read here
straight from the point and bound files (no report code): the families' curves are the stored
stationary values of each tuned point, the black dashed curve the stored causal limits, the
passive point the passive car's stationary RMS computed here from a car typed by hand and the
ISO 8608 PSD integrated by scipy; the data (table ``front``) hold the same numbers and their
ratios; a point below the causal limit is named in a warning line (README, caption, stderr).

The study (tests/studies/front_small.yaml: two families, two limits, the ideal loop) runs once
for the module, in about 10 s."""
from __future__ import annotations

import csv
import json
import os
import shutil

import numpy as np
import pytest
from scipy import integrate

from dobtune import cli
from dobtune.report import load_results, write_report
from dobtune.report.figures import FigureSettings, figure_jobs
from dobtune.report.frontplot import front_figure
from report_checks import PDFLATEX, check_compiles
from testkit import read_json, read_points, run_study_file

CAR = {"body_mass": 290.0, "wheel_mass": 59.0, "spring_stiffness": 16812.0, "tire_stiffness": 190000.0,
       "damping": 1000.0}
GD0_C, N0 = 256e-6, 0.1   # ISO 8608 class C: Gd(n0) in m^3 at n0 = 0.1 cycles/m
LIMITS = (950.0, 1300.0)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("front")
    manifest = run_study_file(root, "front_small")
    return manifest["dir"]


def _bounds(directory):
    """{tire-load RMS limit: stored causal bound document}, read from bounds/ directly."""
    out = {}
    for name in os.listdir(os.path.join(directory, "bounds")):
        doc = read_json(os.path.join(directory, "bounds", name))
        if doc["config"].get("kind") == "causal":
            out[doc["config"]["limits"]["tire_load_rms"]] = doc
    return out


def _tuned(directory):
    """[(controller, limit, status, stored stationary values)] of the tuned points, by limit."""
    out = []
    for doc in read_points(directory).values():
        if doc["mode"] == "tuned":
            st = doc["derived"]["designs"]["tuned"]["stationary"]["iso-C"]
            out.append((doc["controller"], doc["overrides"]["limits.tire_load_rms"], doc["status"], st))
    return sorted(out, key=lambda t: (t[0], t[1]))


def _front_job(directory, tmp_path):
    results = load_results(directory)
    jobs = [j for j in figure_jobs(results, str(tmp_path), ["front"], FigureSettings.of(results.study))
            if j.name == "plot_front"]
    assert len(jobs) == 1 and jobs[0].kwargs["stem"] == "front_iso-C"
    return jobs[0]


def _passive_reference():
    """Stationary RMS of the passive car on ISO C at 20 m/s over the road's band (n 0.011 to
    2.83 cycles/m): the car typed from its equations of motion, |H(j 2 pi f)|^2 times the road's
    temporal PSD Gd(f/v)/v integrated by scipy's adaptive quadrature."""
    Mb, Mus, Ka, Kt, Ca = (CAR[k] for k in ("body_mass", "wheel_mass", "spring_stiffness", "tire_stiffness",
                                             "damping"))
    v = 20.0

    def h(f):
        s = 2j * np.pi * f
        # Mb s^2 xs = -(Ka + Ca s)(xs - xw); Mus s^2 xw = (Ka + Ca s)(xs - xw) - Kt (xw - r), r = 1
        M = np.array([[Mb * s ** 2 + Ka + Ca * s, -(Ka + Ca * s)],
                      [-(Ka + Ca * s), Mus * s ** 2 + Ka + Ca * s + Kt]])
        xs, xw = np.linalg.solve(M, np.array([0.0, Kt]))
        return {"susp_travel_rms": xs - xw, "tire_load_rms": Kt * (xw - 1.0)}

    def psd(f):
        return GD0_C * (f / v / N0) ** -2.0 / v

    edges = np.geomspace(0.011 * v, 2.83 * v, 41)
    out = {}
    for key in ("susp_travel_rms", "tire_load_rms"):
        var = sum(integrate.quad(lambda f: abs(h(f)[key]) ** 2 * psd(f), a, b, epsabs=0, epsrel=1e-11)[0]
                  for a, b in zip(edges[:-1], edges[1:]))
        out[key] = np.sqrt(var)
    return out


def _passive_wk():
    """The passive car's stationary Wk RMS by dobtune.analysis.frequency (LinearModel, the
    road's band; itself held against a long simulation in tests/analysis)."""
    from dobtune.analysis import frequency as fr
    from dobtune.model.road import ISO8608
    from dobtune.model.vehicle import Vehicle

    e = fr.judge("passive", vehicle=Vehicle.from_mapping(dict(CAR, name="paper")))
    return fr.stationary_rms(fr.LinearModel.of(e.loop, e.gains), ISO8608("C", 20.0, seed=2, components=10))["acc_wk_rms"]


def test_front_figure_draws_the_stored_points_causal_limits_and_the_passive_car(run, tmp_path):
    """Each family's curve passes through its points within their limits in sweep order (the
    stored stationary tire-load and Wk RMS, exactly), the infeasible ones are red crosses off the
    curve; the black dashed curve is the stored causal limit at each limit, the dotted one the
    stored full-preview floor; the passive point is the passive car's stationary RMS."""
    job = _front_job(run, tmp_path)
    fig, axes = front_figure(*job.args[:5], look=job.kwargs["look"])
    lines = {ln.get_gid(): ln for ln in axes.flat[0].get_lines()}
    tuned = _tuned(run)
    assert {c for c, *_ in tuned} == {"sky", "skygnd"} and len(tuned) == 4
    for family in ("sky", "skygnd"):
        mine = [t for t in tuned if t[0] == family]
        inside = [t for t in mine if t[2] in ("optimal", "unconverged")]
        outside = [t for t in mine if t[2] == "infeasible"]
        assert inside and outside  # the 950 N limit is below what either family reaches here
        xy = lines[f"family:{family}"].get_xydata()
        assert xy[:, 0] == pytest.approx([t[3]["tire_load_rms"] for t in inside], rel=1e-12)
        assert xy[:, 1] == pytest.approx([t[3]["acc_wk_rms"] for t in inside], rel=1e-12)
        crosses = lines[f"outside:{family}"]
        assert crosses.get_color() == "red" and crosses.get_linestyle() == "None"
        assert crosses.get_xydata()[:, 1] == pytest.approx([t[3]["acc_wk_rms"] for t in outside], rel=1e-12)
        assert lines[f"family:{family}"].get_color() != "black"
    bounds = _bounds(run)
    assert sorted(bounds) == list(LIMITS)
    causal, floor = lines["causal"], lines["floor"]
    assert causal.get_color() == "black" and causal.get_linestyle() == "--"
    assert list(causal.get_xdata()) == list(LIMITS)
    assert causal.get_ydata() == pytest.approx([bounds[lim]["result"]["acc_wk_rms"] for lim in LIMITS], rel=1e-12)
    assert floor.get_ydata() == pytest.approx([bounds[lim]["result"]["preview_band"]["acc_wk_rms"]
                                               for lim in LIMITS], rel=1e-12)
    ref = _passive_reference()
    passive = lines["passive"]
    assert passive.get_color() == "black"
    # the project's quadrature (Gauss nodes on the band) against scipy's adaptive one
    assert passive.get_xdata()[0] == pytest.approx(ref["tire_load_rms"], rel=1e-6)
    assert passive.get_ydata()[0] == pytest.approx(_passive_wk(), rel=1e-12)
    assert axes.flat[0].get_xlabel().endswith("[N]") and axes.flat[0].get_ylabel().endswith("[m/s$^2$]")
    assert not fig._suptitle or not job.kwargs["look"].annotate  # no title drawn on the figure


def test_front_table_holds_the_stored_values_and_their_ratios(run, tmp_path):
    """front.csv: the passive car (its stationary RMS, by hand and scipy), then every tuned point
    with its stored values, the stored causal limit and floor at its limit, and the ratios; its
    LaTeX form compiles within the page (the report's table machinery)."""
    write_report(run)
    if PDFLATEX:
        os.makedirs(tmp_path / "tex" / "report")
        shutil.copy(os.path.join(run, "report", "front.tex"), tmp_path / "tex" / "report")
        check_compiles({"front": str(tmp_path / "tex")}, tmp_path)
    with open(os.path.join(run, "report", "front.csv"), encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    ref = _passive_reference()
    passive = rows[0]
    assert passive["controller"] == "passive (reference)" and float(passive["ratio to passive"]) == 1.0
    assert float(passive["tire_load_rms [N]"]) == pytest.approx(ref["tire_load_rms"], rel=1e-6)
    assert float(passive["susp_travel_rms [m]"]) == pytest.approx(ref["susp_travel_rms"], rel=1e-6)
    wk_passive = float(passive["objective RMS [m/s^2]"])
    assert wk_passive == pytest.approx(_passive_wk(), rel=1e-12)
    bounds = _bounds(run)
    by = {(r["controller"], float(r["limits.tire_load_rms [N]"])): r for r in rows[1:]}
    assert len(by) == 4
    for family, limit, status, st in _tuned(run):
        r = by[(family, limit)]
        assert r["status"] == status
        assert float(r["tire_load_rms [N]"]) == pytest.approx(st["tire_load_rms"], rel=1e-12)
        assert float(r["objective RMS [m/s^2]"]) == pytest.approx(st["acc_wk_rms"], rel=1e-12)
        assert float(r["susp_travel_rms [m]"]) == pytest.approx(st["susp_travel_rms"], rel=1e-12)
        causal = bounds[limit]["result"]["acc_wk_rms"]
        assert float(r["causal limit (white road) [m/s^2]"]) == pytest.approx(causal, rel=1e-12)
        assert float(r["ratio to causal limit"]) == pytest.approx(st["acc_wk_rms"] / causal, rel=1e-12)
        assert float(r["ratio to passive"]) == pytest.approx(st["acc_wk_rms"] / wk_passive, rel=1e-12)
        within = st["tire_load_rms"] <= limit * (1 + 1e-6) and st["susp_travel_rms"] <= 0.013277 * (1 + 1e-6)
        assert r["within limits"] == ("true" if within and status != "infeasible" else "false")
        assert r["car"] == "ideal loop"
    caption = open(os.path.join(run, "report", "front_iso-C.txt"), encoding="utf-8").read()
    assert "Every tuned point compared (2: within its limits, travel RMS at most the passive car's) lies at or " \
           "above the causal limit" in caption
    assert "WARNING" not in open(os.path.join(run, "report", "README.md"), encoding="utf-8").read()


def test_a_point_below_the_causal_limit_is_named_in_a_warning(run, tmp_path, capsys):
    """The stored causal limit at 1300 N raised above the optimal point's Wk RMS: the README, the
    figure's caption (the figure redrawn: the bound files are among its inputs) and `dobtune
    report` on stderr name that point; the other limit's points are not named."""
    copy = tmp_path / "front_small"
    shutil.copytree(run, copy)
    assert cli.main(["report", str(copy)]) == 0
    bounds = _bounds(str(copy))
    optimal = [t for t in _tuned(str(copy)) if t[1] == 1300.0 and t[2] == "optimal"]
    assert optimal
    for name in os.listdir(copy / "bounds"):
        path = copy / "bounds" / name
        doc = read_json(str(path))
        if doc["config"]["limits"]["tire_load_rms"] == 1300.0:
            doc["result"]["acc_wk_rms"] = 1.05 * max(t[3]["acc_wk_rms"] for t in optimal)
            path.write_text(json.dumps(doc))
    assert bounds[950.0]["result"]["acc_wk_rms"] > 0
    capsys.readouterr()
    assert cli.main(["report", str(copy)]) == 0
    err = capsys.readouterr().err
    readme = (copy / "report" / "README.md").read_text()
    caption = (copy / "report" / "front_iso-C.txt").read_text()
    for family, *_ in optimal:
        line = f"{family} at tire-load RMS limit 1300 N"
        assert f"WARNING: front iso-C: {line}" in readme and "below the causal limit" in readme
        assert line in caption and "WARNING" in caption
        assert f"dobtune: warning: front iso-C: {line}" in err
    assert "limit 950 N" not in readme  # infeasible points are not judged against a limit they miss


def test_more_families_than_a_panel_carries_are_small_multiples_with_every_reference():
    """Seven families: two panels of at most six (report/multiples.py), each with the causal
    limit, the floor and the passive car in black, no colour twice in a panel and none black;
    each family drawn once, through its own points."""
    from dobtune.report.looks import Look, style_map

    names = [f"f{k}" for k in range(7)]
    styles = style_map(names)
    series = [{"label": n, "x": [1000.0 + k, 1200.0 + k], "y": [1.0 - 0.01 * k, 0.9 - 0.01 * k],
               "open": [False, k == 3], "within": [True, True], "style": styles[n]} for k, n in enumerate(names)]
    refs = [{"label": "causal limit (white road)", "gid": "causal", "x": [1000.0, 1200.0], "y": [0.95, 0.8]},
            {"label": "full-preview floor (road band)", "gid": "floor", "x": [1000.0, 1200.0], "y": [0.5, 0.4]}]
    passive = {"label": "passive", "x": 1012.0, "y": 1.13}
    fig, axes = front_figure(series, refs, passive, "x [N]", "y [m/s$^2$]", Look())
    shown = [ax for ax in axes.flat if ax.get_visible()]
    assert len(shown) == 2
    drawn = []
    for ax in shown:
        lines = {ln.get_gid(): ln for ln in ax.get_lines()}
        fams = [g for g in lines if g and g.startswith("family:")]
        assert 1 <= len(fams) <= 6
        colours = [lines[g].get_color() for g in fams]
        assert len(set(colours)) == len(colours) and "black" not in colours
        for gid in ("causal", "floor", "passive"):
            assert lines[gid].get_color() == "black"
        for g in fams:
            s = series[names.index(g.split(":", 1)[1])]
            assert list(lines[g].get_xdata()) == s["x"] and list(lines[g].get_ydata()) == s["y"]
        drawn += fams
    assert sorted(drawn) == sorted(f"family:{n}" for n in names)


@pytest.mark.slow
def test_a_point_tuned_through_an_implementation_shows_the_design_cars_values(tmp_path):
    """Through `typical` (robust over body mass -20/0/+20%; one family, one limit, five IPOPT
    iterations: about a minute): the front's point is the stationary values the verification
    stored for the design car (body mass 290 kg), the table's worst_* the largest over the three
    cars, and the causal limit the stored one."""
    text = open(os.path.join(os.path.dirname(__file__), "..", "studies", "front_small.yaml"),
                encoding="utf-8").read()
    text = (text.replace("name: front_small", "name: front_impl")
            .replace("  - {name: skygnd, type: skyhook-groundhook, tune: {}}\n", "")
            .replace("limits.tire_load_rms: [950.0, 1300.0]", "limits.tire_load_rms: [1300.0]")
            .replace("solver: {starts: 0, max_iter: 20}", "solver: {starts: 0, max_iter: 5}\nimplementation: typical"))
    directory = run_study_file(tmp_path, "front_impl", text=text)["dir"]
    point = next(d for d in read_points(directory).values() if d["mode"] == "tuned")
    cars = point["result"]["scenarios"]
    assert len(cars) == 3 and all(c.get("stationary") for c in cars)
    design = next(c for c in cars if c["body_mass"] == CAR["body_mass"])["stationary"]
    job = _front_job(directory, tmp_path)
    _, axes = front_figure(*job.args[:5], look=job.kwargs["look"])
    lines = {ln.get_gid(): ln for ln in axes.flat[0].get_lines()}
    drawn = lines.get("family:sky") or lines["outside:sky"]
    assert drawn.get_xdata()[0] == pytest.approx(design["tire_load_rms"], rel=1e-12)
    assert drawn.get_ydata()[0] == pytest.approx(design["acc_wk_rms"], rel=1e-12)
    write_report(directory)
    with open(os.path.join(directory, "report", "front.csv"), encoding="utf-8") as fh:
        row = list(csv.DictReader(fh))[1]
    assert float(row["worst tire-load RMS [N]"]) == pytest.approx(max(c["stationary"]["tire_load_rms"] for c in cars),
                                                                  rel=1e-12)
    assert float(row["worst objective RMS [m/s^2]"]) == pytest.approx(max(c["stationary"]["acc_wk_rms"] for c in cars),
                                                                      rel=1e-12)
    assert row["car"].startswith("typical, design car (body mass 290 kg")
    causal = _bounds(directory)[1300.0]["result"]["acc_wk_rms"]
    assert float(row["causal limit (white road) [m/s^2]"]) == pytest.approx(causal, rel=1e-12)


def test_a_point_with_more_travel_than_the_causal_limit_holds_is_not_compared(run, tmp_path):
    """The causal limit holds the travel RMS at the passive car's: with the stored limit's travel
    set below the points' own travel (and its value above them), no point is judged against it,
    no warning is written, and the caption names the points left out of the check."""
    copy = tmp_path / "front_small"
    shutil.copytree(run, copy)
    inside = [t for t in _tuned(str(copy)) if t[1] == 1300.0 and t[2] in ("optimal", "unconverged")]
    for name in os.listdir(copy / "bounds"):
        path = copy / "bounds" / name
        doc = read_json(str(path))
        if doc["config"]["limits"]["tire_load_rms"] == 1300.0:
            doc["result"]["acc_wk_rms"] = 2.0 * max(t[3]["acc_wk_rms"] for t in inside)
            doc["result"]["limits"]["travel_rms"] = 0.5 * min(t[3]["susp_travel_rms"] for t in inside)
            path.write_text(json.dumps(doc))
    write_report(str(copy))
    caption = (copy / "report" / "front_iso-C.txt").read_text()
    assert "WARNING" not in caption and "WARNING" not in (copy / "report" / "README.md").read_text()
    assert "Not compared (travel RMS above the passive car's" in caption
    for family, *_ in inside:
        assert f"{family} at 1300 N" in caption.split("Not compared", 1)[1]
