"""The physical limit and the transmissibility in study runs and reports (study/bounds.py,
report/benchmark.py), against independent references: `physical_bound` called directly for the
same car, road and limits; the bound's own lower-bound property against every tuned design; the
stored bound files (reused on a rerun, recomputed when a limit changes); `transmissibility` of
the stored gains, and the closed loop typed by hand from docs/design.md section 1
(references.HandLoop) as C (sI - A)^-1 B + D."""
from __future__ import annotations

import csv
import json
import os
import shutil

import numpy as np
import pytest

from dobtune import cli
from dobtune.analysis import frequency as fr
from dobtune.analysis.bound import BoundLimits, physical_bound
from dobtune.model.design import Gains
from dobtune.model.road import Bump
from dobtune.model.vehicle import Vehicle
from dobtune.report import write_report
from dobtune.study import load_study
from dobtune.study import bounds as study_bounds
from dobtune.study.runner import run_study
from report_checks import (PDFLATEX, check_compiles, check_csv, check_design_names, check_estimates, check_fits,
                           check_headers, check_same_rows, set_study)
from testkit import read_points, study_text

CAR = {"name": "paper", "body_mass": 290.0, "wheel_mass": 59.0, "spring_stiffness": 16812.0,
       "tire_stiffness": 190000.0, "damping": 1000.0}


def _run(tmp_path, extra="", name="s.yaml", out="results"):
    path = tmp_path / name
    path.write_text(study_text("bench_tiny", extra=extra))
    manifest = run_study(load_study(str(path)), str(tmp_path / out), progress=False)
    return manifest, write_report(manifest["dir"])


# figures take tens of seconds on a loaded machine: drawn in the slow test only
TABLES = "outputs: {tables: [csv, json], figures: []}\n"


def _rerun(run, tmp_path, extra):
    """The module's stored results copied and run again with ``extra`` in the study (the
    analysis block is not part of a point's hash: the points are reused)."""
    shutil.copytree(run[1]["dir"], tmp_path / "results" / "bench_tiny")
    return _run(tmp_path, extra)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("bench")
    manifest, paths = _run(root, "outputs: {tables: [csv, json, latex, markdown], figures: []}\n")
    return root, manifest, paths


def test_benchmark_tables_fit_load_agree_and_compile(run, tmp_path):
    """The bound and stationary tables and the requirement columns (a tire-load RMS limit) as
    every table: each tabular fits its width with no one-design part, every header is a label,
    every CSV loads into its JSON rows, the formats agree (a limits key's legend included),
    and (pdflatex installed) every .tex compiles without an overfull box or a font below 7 pt."""
    _, manifest, _ = run
    # the study's limits judge its fixed designs: a tire-load RMS limit added to the stored study
    # gives the requirement columns without tuning again
    folder = tmp_path / "bench_tiny"
    shutil.copytree(manifest["dir"], folder)
    set_study(str(folder), lambda doc: doc["limits"].update(tire_load_rms=500.0))
    paths = write_report(str(folder))
    reports = {"bench": str(folder)}
    names = {os.path.basename(p) for p in paths}
    assert {"bound.tex", "stationary.tex", "metrics.tex"} <= names
    assert {"tire_load_rms_limit", "tire_load_rms_margin"} <= set(_json_table(paths, "metrics")["columns"])
    check_fits(reports)
    assert check_headers(reports) > 40
    assert check_csv(reports) == 6  # decision, gains, metrics, comparison, bound, stationary
    check_same_rows(reports)
    if PDFLATEX is not None:
        (tmp_path / "tex").mkdir()
        check_compiles(reports, tmp_path / "tex")
        (tmp_path / "cells").mkdir()
        check_estimates(reports, tmp_path / "cells")


def test_every_response_csv_loads_plainly_into_its_json(run):
    """response_<scenario>.csv (the transmissibility data): no comment lines, csv.reader gives
    the sidecar's header and, per design of the JSON in its order, one row per frequency with
    the JSON's numbers exactly (full precision)."""
    _, manifest, paths = run
    stems = sorted(os.path.basename(p)[:-4] for p in paths if os.path.basename(p).startswith("response_")
                   and p.endswith(".csv"))
    assert stems == ["response_bump", "response_rough"]
    for stem in stems:
        folder = os.path.join(manifest["dir"], "report")
        with open(os.path.join(folder, f"{stem}.csv"), newline="", encoding="utf-8") as fh:
            text = fh.read()
        assert not any(ln.startswith("#") for ln in text.splitlines())
        header, *rows = list(csv.reader(text.splitlines()))
        with open(os.path.join(folder, f"{stem}.csv.json"), encoding="utf-8") as fh:
            assert json.load(fh)["header"] == header
        doc = _json_table(paths, stem)
        outputs = list(doc["designs"][0]["magnitude"])
        want = [[d["label"], d["point"] or "", f] + [d["magnitude"][k][i] for k in outputs]
                for d in doc["designs"] for i, f in enumerate(doc["frequency_hz"])]
        got = [r[:2] + [float(x) for x in r[2:]] for r in rows]
        assert len(header) == 3 + len(outputs) and got == want


def test_one_design_is_named_alike_in_every_table(run):
    _, manifest, _ = run
    sets, stored = check_design_names(manifest["dir"])
    designs = {x for x in sets["gains"] if not x[0][1]}
    assert sets["bound"] == {x for x in designs if stored[x[0][0]]["mode"] == "tuned"
                             and stored[x[0][0]]["scenario"] == "bump"} and sets["bound"]


@pytest.mark.slow
def test_response_figure_is_drawn(tmp_path):
    manifest, paths = _run(tmp_path, "analysis: {bound: false}\noutputs: {tables: [markdown], figures: [response]}")
    names = {os.path.basename(p) for p in paths}
    assert {"response_bump.png", "response_bump.pdf", "response_rough.png"} <= names
    assert not any(n.endswith((".json", ".csv")) for n in names)  # the data follow the table formats
    assert os.path.getsize(os.path.join(manifest["dir"], "report", "response_bump.png")) > 20_000


def _json_table(paths, stem):
    path = next(p for p in paths if os.path.basename(p) == f"{stem}.json")
    with open(path) as fh:
        return json.load(fh)


def test_bound_row_equals_physical_bound_called_directly(run):
    _, manifest, paths = run
    rows = _json_table(paths, "bound")["rows"]
    bound = [r for r in rows if r["controller"] == "bound"]
    assert len(bound) == 1  # one (scenario, limits): the iso8608 scenario has none by default
    ref, _ = physical_bound(Vehicle.from_mapping(CAR), Bump(height=0.05, start=0.2, duration=0.25),
                            BoundLimits(travel=0.08, force=2500.0, tire_contact=True), t_end=1.0, dt=0.01)
    b = bound[0]
    for key in ("acc_rms", "acc_rms_half_dt", "force_peak", "susp_travel_peak", "tire_load_rms"):
        assert b[key] == pytest.approx(ref[key], rel=1e-9), key
    assert b["bound_converged"] == ref["converged"]
    assert b["active"] == (", ".join(ref["active"]) or "none")
    assert b["scenario"] == "bump" and b["status"] == "optimal"
    assert [e["status"] for e in manifest["bounds"]] == ["optimal"]


def test_every_tuned_design_is_at_or_above_the_bound(run):
    root, manifest, paths = run
    rows = _json_table(paths, "bound")["rows"]
    bound = next(r for r in rows if r["controller"] == "bound")
    designs = [r for r in rows if r["controller"] != "bound"]
    stored = read_points(manifest["dir"])
    tuned_on_bump = [h for h, d in stored.items() if d["mode"] == "tuned" and d["scenario"] == "bump"]
    assert sorted(r["point"] for r in designs) == sorted(tuned_on_bump)
    floor = min(bound["acc_rms"], bound["acc_rms_half_dt"])  # the bound less its discretisation error
    for r in designs:
        metrics = stored[r["point"]]["result"]["metrics"]
        assert r["acc_rms"] == metrics["acc_rms"]
        assert r["force_peak"] == metrics["force_peak"] and r["tire_load_rms"] == metrics["tire_load_rms"]
        assert r["acc_rms"] >= floor
        assert r["ratio_to_bound"] == pytest.approx(r["acc_rms"] / bound["acc_rms"], rel=1e-12)
    readme = open(paths[-1]).read()
    assert "bound on rough" in readme and "bound.csv" in readme


def test_bound_is_reused_on_a_rerun_and_recomputed_when_a_limit_changes(run, tmp_path, monkeypatch):
    root, manifest, _ = run
    shutil.copytree(manifest["dir"], tmp_path / "results" / "bench_tiny")
    (tmp_path / "s.yaml").write_text(study_text("bench_tiny", extra=""))
    before = sorted(os.listdir(tmp_path / "results" / "bench_tiny" / "bounds"))
    calls = []
    real = study_bounds.compute_bound

    def counting(config, source):
        calls.append(config["limits"])
        return real(config, source)

    monkeypatch.setattr(study_bounds, "compute_bound", counting)
    again = run_study(load_study(str(tmp_path / "s.yaml")), str(tmp_path / "results"), progress=False)
    assert calls == []
    assert [e["hash"] for e in again["bounds"]] == [os.path.splitext(f)[0] for f in before]
    # the same study with another force limit (only its tuned bump point, to keep the test short)
    bump = {"name": "bump", "t_end": 1.0, "dt": 0.01,
            "road": {"type": "bump", "height": 0.05, "start": 0.2, "duration": 0.25}}
    tuned = {"name": "bs_tuned", "type": "backstepping", "coordinates": "physical", "tune": {}}
    changed = load_study(str(tmp_path / "s.yaml"), overrides=[("limits.force", 2000.0), ("scenarios", [bump]),
                                                              ("controllers", [tuned])])
    third = run_study(changed, str(tmp_path / "results"), progress=False)
    assert calls == [{"travel": 0.08, "force": 2000.0, "tire_load_rms": None, "tire_contact": True}]
    after = sorted(os.listdir(tmp_path / "results" / "bench_tiny" / "bounds"))
    assert len(after) == 2 and set(before) < set(after)
    assert third["bounds"][0]["hash"] != again["bounds"][0]["hash"]


def _hand_magnitude(hand_loop, car, evaluation, f, key):
    e = evaluation
    K = e.loop.design.gain_matrix(e.gains) if e.controller != "passive" else np.zeros(6)
    h = hand_loop(car, K, lam=e.gains.lam, observer=e.controller == "dobc")
    row, rc = h.outputs[key]
    return np.abs([row @ np.linalg.solve(2j * np.pi * fi * np.eye(h.n) - h.A, h.b) + rc for fi in f])


def test_response_data_is_the_transmissibility_of_the_stored_gains(run, hand_loop):
    _, manifest, paths = run
    stored = read_points(manifest["dir"])
    car = Vehicle.from_mapping(CAR)
    for scen in ("bump", "rough"):
        doc = _json_table(paths, f"response_{scen}")
        f = np.array(doc["frequency_hz"])
        assert doc["wheel_hop_hz"] == pytest.approx(np.sqrt(190000.0 / 59.0) / (2 * np.pi), rel=1e-12)
        designs = {d["point"]: d for d in doc["designs"]}
        expect = {h for h, d in stored.items() if d["scenario"] == scen and d["status"] in ("simulated", "optimal")}
        assert set(designs) == expect
        for h, d in designs.items():
            point = stored[h]
            e = _judge(point, car)
            ref = fr.transmissibility(e, f)
            for k in fr.OUTPUTS:
                np.testing.assert_allclose(d["magnitude"][k], ref.magnitude[k], rtol=1e-12, atol=0, err_msg=k)
            if point["controller_type"] != "skyhook":  # hand-typed: the paper's laws and passive
                hand = _hand_magnitude(hand_loop, car, e, f, "acc")
                np.testing.assert_allclose(d["magnitude"]["acc"], hand, rtol=1e-6)
            else:  # u = -c_sky xs': body acceleration typed from the two mass equations
                w = 2j * np.pi * f
                Mb, Mus, Ka, Ca, Kt, c = 290.0, 59.0, 16812.0, 1000.0, 190000.0, 2000.0
                # the force acts on the body and, reversed, on the wheel:
                # [Mb s^2 + (Ca + c) s + Ka, -(Ca s + Ka); -((Ca + c) s + Ka), Mus s^2 + Ca s + Ka + Kt] [xs; xw] = [0; Kt r]
                a11, a12 = Mb * w**2 + (Ca + c) * w + Ka, -(Ca * w + Ka)
                a21, a22 = -((Ca + c) * w + Ka), Mus * w**2 + Ca * w + Ka + Kt
                xs = -a12 * Kt / (a11 * a22 - a12 * a21)
                np.testing.assert_allclose(d["magnitude"]["acc"], np.abs(w**2 * xs), rtol=1e-6)
    # the CSV holds the same numbers
    path = next(p for p in paths if os.path.basename(p) == "response_bump.csv")
    with open(path) as fh:
        rows = list(csv.reader(ln for ln in fh if not ln.startswith("#")))
    doc = _json_table(paths, "response_bump")
    first = doc["designs"][0]
    body = [r for r in rows[1:] if r[1] == first["point"]]
    assert [float(r[3]) for r in body] == first["magnitude"]["acc"]


def test_switch_off_gives_no_bound_and_no_response_data(run, tmp_path):
    manifest, paths = _rerun(run, tmp_path, "analysis: {bound: false}\noutputs: {tables: [markdown], figures: []}")
    names = {os.path.basename(p) for p in paths}
    assert not any(n.startswith(("bound", "response_")) for n in names)
    assert "bounds" not in manifest
    # the earlier run's bound is still stored, but the report shows none
    assert os.listdir(os.path.join(manifest["dir"], "bounds"))


def test_random_road_bound_on_request_and_bad_switch(run, tmp_path, capsys):
    manifest, paths = _rerun(run, tmp_path, "analysis: {bound_random_roads: true}\n" + TABLES)
    rows = _json_table(paths, "bound")["rows"]
    assert sorted(r["scenario"] for r in rows if r["controller"] == "bound") == ["bump", "rough"]
    bad = tmp_path / "bad.yaml"
    bad.write_text(study_text("bench_tiny", extra="analysis: {bound: maybe}"))
    assert cli.main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "analysis.bound" in err and "maybe" in err


def test_stationary_table_is_the_psd_rms_of_the_stored_gains_on_the_random_road(run):
    """Every design (bump-tuned too) on the iso8608 road: frequency.stationary_rms of the stored
    gains (itself held against a 60 s simulation in test_frequency), passive first."""
    from dobtune.model.road import ISO8608

    _, manifest, paths = run
    rows = _json_table(paths, "stationary")["rows"]
    stored = read_points(manifest["dir"])
    car = Vehicle.from_mapping(CAR)
    road = ISO8608("C", 20.0, components=20)
    passive = fr.stationary_rms(fr.LinearModel.of(*_loop_gains(fr.judge("passive", vehicle=car))), road)
    assert rows[0]["controller"] == "passive (reference)" and rows[0]["road"] == "rough"
    for k, v in passive.items():
        assert rows[0][k] == pytest.approx(v, rel=1e-12)
    shown = {h for h, d in stored.items() if d["status"] in ("simulated", "optimal")}
    assert {r["point"] for r in rows[1:]} == shown  # the bump designs are on the random road too
    for r in rows[1:]:
        point = stored[r["point"]]
        e = _judge(point, car)
        ref = fr.stationary_rms(fr.LinearModel.of(*_loop_gains(e)), road)
        for k, v in ref.items():
            assert r[k] == pytest.approx(v, rel=1e-12), k
        assert r["acc_wk_vs_passive"] == pytest.approx(ref["acc_wk_rms"] / passive["acc_wk_rms"], rel=1e-12)


def _judge(point, car):
    """A stored design judged directly from its point file (no report code)."""
    kind = point["controller_type"]
    return fr.judge(kind, _gains(point["result"]["gains"], kind), point["result"]["coordinates"] or "physical",
                    vehicle=car)


def _loop_gains(e):
    return e.loop, e.gains


def _gains(g, controller=None):
    from dobtune.model.design import CONTROLLERS

    family = CONTROLLERS.get(controller)
    if family is not None and not family.recursion and any(k in g for k in family.names):
        return family.gains_from_mapping({k: g[k] for k in family.names if k in g})
    return Gains(tuple(g["c"]) if g["c"] else Gains().c,
                 tuple(g["lambda"]) if g.get("lambda") else Gains().lam,
                 tuple(float(x) for x in g["epsilon"]) if g.get("epsilon") else Gains().eps)


def test_a_tuned_passive_car_hashes_its_limits_and_solver(tmp_path):
    """passive is tunable (spring and damper): its tuned points depend on the limits, objective
    and solver like any tuned point (an untuned passive car still does not)."""
    path = tmp_path / "p.yaml"
    path.write_text(study_text("bench_tiny", extra=""))
    points = {}
    for rms in (None, 500.0):
        st = load_study(str(path), overrides=[("limits.tire_load_rms", rms),
                                              ("controllers", [{"name": "p", "type": "passive", "tune": {}},
                                                               {"name": "q", "type": "passive"}])])
        points[rms] = {p.controller["name"]: p for p in st.points() if p.scenario["name"] == "bump"}
    assert points[None]["p"].hash != points[500.0]["p"].hash
    assert points[500.0]["p"].config["limits"]["tire_load_rms"] == 500.0
    assert points[None]["q"].hash == points[500.0]["q"].hash
