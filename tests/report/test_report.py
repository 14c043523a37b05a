"""The report layer: tables and figures from stored results only.

A tiny study (passive, a computable scaled dobc, the refused published dobc, a tuned
backstepping law, over two travel limits) is run once through the real runner; the tests then
read the point files independently and hold the report's tables against them, check the LaTeX
and Markdown structure by parsing it, and check that writing the report simulates nothing.
Edge cases (infeasible/failed tunings, infinite eps, missing points, no sweep, output
selection) are made by editing copies of the stored results.
"""
from __future__ import annotations

import csv
import glob
import json
import os
import re
import shutil

import numpy as np
import pytest
import yaml

from dobtune.report import write_report
from dobtune.study.runner import run_study
from dobtune.study import load_study
from testkit import STUDIES_DIR, at_bounds, run_study_file, subprocess_env

METRICS = ("acc_rms", "acc_peak", "body_travel_peak", "susp_travel_peak", "wheel_travel_peak",
           "force_peak", "force_rms", "tire_load_rms")
GAINS = ("c1", "c2", "c3", "c4", "lambda1", "lambda2", "eps1", "eps2")


# --------------------------------------------------------------------------------------------
# Fixtures
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """A real run of the tiny study and its report: (study folder, written paths)."""
    manifest = run_study_file(tmp_path_factory.mktemp("report"), "tiny")
    return manifest["dir"], write_report(manifest["dir"])


@pytest.fixture
def copy(results, tmp_path):
    """A private copy of the stored results (the report folder removed)."""
    dst = tmp_path / "tiny"
    shutil.copytree(results[0], dst)
    shutil.rmtree(dst / "report")
    return str(dst)


def stored_points(directory):
    """Point documents by hash, read straight from the files (independent of report.py)."""
    out = {}
    for f in glob.glob(os.path.join(directory, "points", "*.json")):
        with open(f) as fh:
            doc = json.load(fh)
        out[doc["hash"]] = doc
    return out


def source_block(point, source):
    """The result block a table row of ``source`` must come from."""
    return point["paper"] if source == "paper" else point["result"]


def shown(point, source):
    """Whether metrics may be shown for this row (refused and failed designs: never)."""
    if source == "paper":
        return bool(point["paper"]["realizable"])
    if source == "fixed":
        return point["status"] == "simulated"
    return point["status"] in ("optimal", "unconverged", "infeasible")


def read_csv(path):
    """A report CSV read plainly (it has no comment lines: provenance is in NAME.csv.json)."""
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def read_json(path):
    with open(path) as fh:
        return json.load(fh)


def column(header, key):
    """The CSV column of ``key`` (headers carry units: 'acc_rms [m/s^2]')."""
    hits = [h for h in header if h == key or h.startswith(key + " [")]
    assert len(hits) == 1, (key, header)
    return hits[0]


# --------------------------------------------------------------------------------------------
# Structure checkers (LaTeX booktabs, Markdown pipe tables)
# --------------------------------------------------------------------------------------------

def _unescaped(ch, text):
    return re.findall(r"(?<!\\)" + re.escape(ch), text)


def check_booktabs(text):
    """Assert ``text`` is booktabs tables (one float per part of a split or transposed table);
    return (number of distinct columns over the parts, body rows of the first part)."""
    code = "\n".join(ln for ln in text.splitlines() if not ln.lstrip().startswith("%"))
    floats = re.findall(r"\\begin\{(table\*?)\}(.*?)\\end\{\1\}", code, re.S)
    assert floats, "no table float"
    marks = ["% transposed" in m for m in re.findall(r"\\begin\{table\*?\}(.*?)\\end\{table", text, re.S)]
    assert len(marks) == len(floats)
    heads, first = set(), None
    for (_, inner), transposed in zip(floats, marks):
        for part in ("\\caption{", "\\label{"):
            assert part in inner, part
        assert "\\resizebox" not in inner and "\\scalebox" not in inner  # never shrunk
        m = re.search(r"\\begin\{tabular\}\{([lrc]+)\}(.*?)\\end\{tabular\}", inner, re.S)
        assert m, "no tabular with a plain l/r/c column spec"
        ncol, body = len(m.group(1)), m.group(2)
        for rule in ("\\toprule", "\\midrule", "\\bottomrule"):
            assert body.count(rule) == 1, rule
        i_top, i_mid, i_bot = (body.index(r) for r in ("\\toprule", "\\midrule", "\\bottomrule"))
        assert i_top < i_mid < i_bot
        rows = [ln.strip() for ln in body[i_top + len("\\toprule"):i_bot].splitlines()
                if ln.strip() and ln.strip() != "\\midrule"]
        assert len(rows) >= 2  # header and at least one row
        for r in rows:
            assert r.endswith("\\\\"), r
            assert len(_unescaped("&", r)) == ncol - 1, r
        # the columns of the table: the header cells, or the first cells of a transposed one's rows
        heads |= ({r.split("&")[0].strip() for r in rows[1:]} if transposed
                  else {c.strip() for c in re.split(r"(?<!\\)&", rows[0][:-2])})
        first = rows[1:] if first is None else first
    depth = 0
    for k, ch in enumerate(code):
        if k and code[k - 1] == "\\":
            continue
        depth += ch == "{"
        depth -= ch == "}"
        assert depth >= 0
    assert depth == 0, "unbalanced braces"
    assert len(_unescaped("$", code)) % 2 == 0, "unbalanced math"
    outside = re.sub(r"(?<!\\)\$.*?(?<!\\)\$", "", code, flags=re.S)
    assert not _unescaped("_", outside), "unescaped _ outside math"
    # a '%' ending a line (after '{' or '}') only suppresses the line break
    no_eol = re.sub(r"%$", "", outside, flags=re.M)
    assert not _unescaped("%", no_eol) and not _unescaped("#", no_eol), "unescaped % or #"
    return len(heads), first


def md_cells(line):
    return [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]


def check_markdown(text):
    """Assert ``text`` holds one GitHub pipe table; return (header cells, separator, rows)."""
    lines = [ln for ln in text.splitlines() if ln.startswith("|")]
    assert len(lines) >= 3
    header, sep, body = md_cells(lines[0]), md_cells(lines[1]), [md_cells(ln) for ln in lines[2:]]
    assert len(sep) == len(header)
    assert all(re.fullmatch(r":?-{3,}:?", s) for s in sep), sep
    for row in body:
        assert len(row) == len(header), row
    block = text.splitlines()
    first = block.index(lines[0])
    assert block[first:first + len(lines)] == lines, "table lines not contiguous"
    return header, sep, body


# --------------------------------------------------------------------------------------------
# Tests on the real run
# --------------------------------------------------------------------------------------------

def test_report_lists_every_table_and_figure(results):
    d, paths = results
    rep = os.path.join(d, "report")
    assert paths[-1] == os.path.join(rep, "README.md")
    names = {os.path.basename(p) for p in paths}
    for t in ("gains", "metrics", "comparison"):
        for ext in ("csv", "md", "tex", "json"):
            assert f"{t}.{ext}" in names
    for stem in ("responses_case0_bump", "responses_case1_bump", "force_case0_bump",
                 "disturbance_case1_bump", "sweep_bump"):
        assert {f"{stem}.png", f"{stem}.pdf"} <= names
    assert all(os.path.isfile(p) for p in paths)
    assert not [f for f in os.listdir(rep) if f.startswith(".tmp")]
    readme = open(paths[-1]).read()
    for n in names - {"README.md"}:
        assert n in readme


def test_latex_tables_are_valid_booktabs(results):
    d, _ = results
    for name in ("gains", "metrics", "comparison"):
        text = open(os.path.join(d, "report", f"{name}.tex")).read()
        ncol, rows = check_booktabs(text)
        assert ncol > 10
        assert "tiny" in text and "dobtune" in text  # provenance in the caption
        assert "\\_" in text  # 'bs_tuned' escaped
        assert len(rows) >= 2


def test_latex_escapes_and_formats_numbers():
    from dobtune.report import latex_escape, latex_number

    assert latex_escape("a_b %&#${}") == "a\\_b \\%\\&\\#\\$\\{\\}"
    assert latex_number(2.2720077) == "2.272"
    assert latex_number(3.2731e166) == "$3.273\\times10^{166}$"
    assert latex_number(-0.0710104) == "$-0.07101$"


def test_markdown_tables_render(results):
    d, _ = results
    for name in ("gains", "metrics", "comparison"):
        text = open(os.path.join(d, "report", f"{name}.md")).read()
        header, sep, body = check_markdown(text)
        assert "tiny" in text.split("|")[0]  # provenance above the table
        if name != "gains":  # the RMS window [0, T] is in the header
            k = next(i for i, h in enumerate(header) if h.startswith("acc_rms [0, "))
            assert sep[k].endswith(":")  # number columns right-aligned
        assert header.index("status") < len(header)


def test_csv_matches_point_files(results):
    d, _ = results
    points = stored_points(d)
    rows = read_csv(os.path.join(d, "report", "metrics.csv"))
    header = list(rows[0])
    sources = set()
    for row in rows:
        p = points[row["point"]]
        sources.add(row["source"])
        block = source_block(p, row["source"])
        if shown(p, row["source"]):
            for m in METRICS:
                assert float(row[column(header, m)]) == block["metrics"][m]
            lim = p["config"]["limits"]
            assert float(row["travel_margin"]) == pytest.approx(
                (lim["travel"] - block["metrics"]["susp_travel_peak"]) / lim["travel"], rel=1e-14)
        else:
            assert all(row[column(header, m)] == "" for m in METRICS)
    # the infeasible tuned point is labelled for what it is, never 'tuned'
    assert sources == {"fixed", "paper", "tuned", "least-violating"}
    for row in rows:
        if row["source"] in ("tuned", "least-violating"):
            status = points[row["point"]]["status"]
            assert (row["source"] == "tuned") == (status == "optimal"), (row["source"], status)
    # a design refused alike in every sweep case is one row (issue 22: refused rows once)
    folded = sum(p["status"] == "refused" for p in points.values()) - 1
    assert len(rows) == sum(1 + (p["mode"] == "tuned") for p in points.values()) - folded
    gains = read_csv(os.path.join(d, "report", "gains.csv"))
    for row in gains:
        block = source_block(points[row["point"]], row["source"])
        flat = (block["gains"]["c"] or [None] * 4) + (block["gains"]["lambda"] or [None] * 2) \
            + (block["gains"]["epsilon"] or [None] * 2)
        for g, v in zip(GAINS, flat):
            cell = row[column(list(row), g)]
            assert (cell == "") if v is None else (float(cell) == float(v))


def test_json_matches_point_files(results):
    d, _ = results
    points = stored_points(d)
    with open(os.path.join(d, "manifest.json")) as fh:
        manifest = json.load(fh)
    for name in ("gains", "metrics", "comparison"):
        doc = read_json(os.path.join(d, "report", f"{name}.json"))
        for k in ("study", "study_hash", "dobtune", "casadi"):
            assert doc[k] == manifest[k]
        if name != "gains":
            assert doc["units"]["acc_rms"] == "m/s^2"
        for row in doc["rows"]:
            p = points[row["point"]]
            block = source_block(p, row["source"])
            assert row["controller"] == p["controller"] and row["scenario"] == p["scenario"]
            assert row["limits.travel"] == p["overrides"]["limits.travel"] or (
                row["limits.travel"] == "all" and p["status"] == "refused")  # shown once for every case
            if name != "gains":
                for m in METRICS:
                    want = block["metrics"][m] if shown(p, row["source"]) else None
                    assert row[m] == want
            if name != "metrics":
                assert row["c1"] == (block["gains"]["c"] or [None])[0]
    comp = read_json(os.path.join(d, "report", "comparison.json"))["rows"]
    tuned = [p for p in points.values() if p["mode"] == "tuned"]
    assert len(comp) == 2 * len(tuned)
    for paper, tuned_row in zip(comp[::2], comp[1::2]):
        status = points[tuned_row["point"]]["status"]
        want = {"optimal": "tuned", "unconverged": "unconverged", "infeasible": "least-violating",
                "failed": "unverified"}[status]
        assert (paper["source"], tuned_row["source"]) == ("paper", want)
        assert paper["point"] == tuned_row["point"] and paper["type"] == tuned_row["type"]


def test_refused_rows_have_no_metrics_and_carry_the_reason(results):
    d, _ = results
    points = stored_points(d)
    refused = [p for p in points.values() if p["status"] == "refused"]
    assert refused and all(p["controller"] == "dobc-paper" for p in refused)
    reason = refused[0]["result"]["reason"]
    assert reason
    for row in read_csv(os.path.join(d, "report", "metrics.csv")):
        if row["controller"] == "dobc-paper":
            assert row["status"] == "refused" and row["reason"].startswith(reason)
            assert all(row[column(list(row), m)] == "" for m in METRICS)
    for row in read_json(os.path.join(d, "report", "metrics.json"))["rows"]:
        if row["controller"] == "dobc-paper":
            assert row["reason"].startswith(reason) and all(row[m] is None for m in METRICS)
    md = open(os.path.join(d, "report", "metrics.md")).read()
    header, _, body = check_markdown(md)
    k = next(i for i, h in enumerate(header) if h.startswith("acc_rms [0, "))
    for row in body:
        if row[header.index("controller")] == "dobc-paper":
            assert row[k] == "refused" and row[header.index("status")].startswith("refused (")
    assert reason in md.split("Notes:")[1]
    tex = open(os.path.join(d, "report", "metrics.tex")).read()
    assert "refused\\textsuperscript{" in tex
    assert "beyond the 1e+12" in tex.split("\\end{tabular}")[1]


def test_figures_are_png_and_pdf_and_not_blank(results):
    import matplotlib.image as mpimg

    d, paths = results
    pngs = [p for p in paths if p.endswith(".png")]
    assert pngs
    for png in pngs:
        pdf = png[:-4] + ".pdf"
        assert pdf in paths
        with open(pdf, "rb") as fh:
            assert fh.read(5) == b"%PDF-"
        img = mpimg.imread(png)
        assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200
        rgba = np.ascontiguousarray((img * 255).astype(np.uint8).reshape(-1, img.shape[2]))
        colours = np.unique(rgba.view(f"V{rgba.shape[1]}"))
        assert len(colours) > 10, png


def test_pareto_only_for_limit_sweeps_with_tuned_designs(results):
    d, paths = results
    points = stored_points(d)
    optimal = any(p["mode"] == "tuned" and p["status"] == "optimal" for p in points.values())
    assert any(os.path.basename(p) == "pareto_bump.png" for p in paths) == optimal


REQUIREMENTS_STUDY = os.path.join(STUDIES_DIR, "requirements_small.yaml")


@pytest.fixture(scope="module")
def req_results(tmp_path_factory):
    """A real run of tests/studies/requirements_small.yaml (every requirement, a random road,
    the transmissibility figure), without its report: the study folder."""
    root = tmp_path_factory.mktemp("requirements")
    return run_study(load_study(REQUIREMENTS_STUDY), str(root / "results"), progress=False)["dir"]


@pytest.fixture
def req_copy(req_results, tmp_path):
    dst = tmp_path / "requirements_small"
    shutil.copytree(req_results, dst)
    return str(dst)


#: everything that simulates, tunes, builds a closed loop or judges a design (what the report did
#: before issue 19: re-simulations, eigenvalues, stationary metrics, transmissibility)
_COMPUTES = (("dobtune.sim.simulate", "ClosedLoop.simulate"), ("dobtune.sim.simulate", "ClosedLoop.symbolic"),
             ("dobtune.sim.evaluation", "evaluate"), ("dobtune.sim.evaluation", "build_loop"),
             ("dobtune.tune", "tune"), ("dobtune.tune.solve", "tune"), ("dobtune.analysis.frequency", "judge"),
             ("dobtune.analysis.frequency", "transmissibility"), ("dobtune.analysis.frequency", "stationary_metrics"),
             ("dobtune.analysis.frequency", "stationary_rms"), ("dobtune.tune.requirements", "decay_rate"),
             ("dobtune.analysis.bound", "physical_bound"))


def test_write_report_does_not_simulate(req_copy, monkeypatch):
    """A study with every requirement and the response figure: its report reads what the run
    stored; anything that would evaluate a design raises."""
    import importlib

    def boom(*args, **kwargs):
        raise AssertionError("the report must not simulate, tune or judge a design")

    for module, name in _COMPUTES:
        owner = importlib.import_module(module)
        if "." in name:
            owner, name = getattr(owner, name.split(".")[0]), name.split(".")[1]
        monkeypatch.setattr(owner, name, boom)
    paths = write_report(req_copy)
    names = {os.path.basename(p) for p in paths}
    assert {"metrics.csv", "stationary.csv", "response_bump.png", "response_rough.csv"} <= names
    # every requirement has its cells on the shown fixed and tuned rows
    rows = read_json(os.path.join(req_copy, "report", "metrics.json"))["rows"]
    shown = [r for r in rows if r["status"] in ("simulated", "optimal", "infeasible")]
    assert shown and all(r[k] is not None for r in shown for k in
                         ("decay_rate", "tire_load_min", "end_state_margin", "tire_load_rms_margin")), shown


def test_report_command_imports_no_casadi(req_copy):
    """The whole report of that study (tables, the stationary table, the transmissibility data and
    figure) as `python -m dobtune report DIR` writes it in a new process, with options that
    convert values (--formats, --columns, --digits): the parser, its options' defaults and
    :func:`write_report` import no CasADi module (read from ``-X importtime``, which names
    every module imported)."""
    import subprocess
    import sys

    env = subprocess_env()
    out = subprocess.run([sys.executable, "-X", "importtime", "-m", "dobtune", "report", req_copy,
                          "--formats", "png", "--columns", "decision", "--digits", "3"],
                         capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    imported = [line.rsplit("|", 1)[-1].strip() for line in out.stderr.splitlines()
                if line.startswith("import time:")]
    assert "dobtune.report" in imported and "dobtune.cli.main" in imported  # the scan reads the real imports
    assert [m for m in imported if m.split(".")[0] == "casadi"] == []
    assert os.path.exists(os.path.join(req_copy, "report", "metrics.csv"))


def test_stored_points_read_back_into_their_types(req_results):
    """Every point file of the requirements study is PointResult.to_dict() of what from_dict
    reads (key order included), with its designs, trajectories and derived block typed."""
    from dobtune.analysis.response import OUTPUTS, Transmissibility
    from dobtune.sim.trajectory import Trajectory
    from dobtune.study.records import Derived, PointResult, StoredDesign

    docs = stored_points(req_results)
    assert len(docs) == 8
    for doc in docs.values():
        rec = PointResult.from_dict(doc)
        assert list(rec.to_dict().items()) == list(doc.items())
        assert isinstance(rec.result, StoredDesign) and isinstance(rec.derived, Derived)
        if rec.status in ("simulated", "optimal"):
            assert isinstance(rec.trajectory, Trajectory) and rec.trajectory.time[0] == 0.0
            role = "fixed" if rec.mode == "fixed" else "tuned"
            tr = rec.derived.design(role).transmissibility
            assert isinstance(tr, Transmissibility) and set(tr.magnitude) == set(OUTPUTS)
            assert tr.frequency_hz.shape == tr.magnitude["acc"].shape == (400,)
            # the stationary values on the study's one random road, and the passive car's there
            assert set(rec.derived.design(role).stationary) == {"rough"}
            assert rec.derived.reference.stationary["rough"]["acc_rms"] > 0


def _quarter_car(c_sky):
    """State matrix of the study's car, x = (xs, xs', xw, xw'), skyhook force u = -c_sky*xs' on the
    body and its reaction on the wheel (c_sky = 0: the passive car), and the road's input column."""
    Mb, Mus, Ka, Kt, Ca = 290.0, 59.0, 16812.0, 190000.0, 1000.0
    A = np.array([[0, 1, 0, 0], [-Ka / Mb, -(Ca + c_sky) / Mb, Ka / Mb, Ca / Mb], [0, 0, 0, 1],
                  [Ka / Mus, (Ca + c_sky) / Mus, -(Ka + Kt) / Mus, -Ca / Mus]])
    return A, np.array([0, 0, 0, Kt / Mus]), Kt


def _bump_run(c_sky, h=0.05, start=0.2, duration=0.25, t_end=1.5, dt=0.01):
    """(xs - r, xw - r, xs', xw') on the output grid by scipy (DOP853, 1e-12), piecewise over the
    bump's corners, and the dynamic tire load Kt*(xw - r)."""
    from scipy.integrate import solve_ivp

    A, B, Kt = _quarter_car(c_sky)

    def road(t):
        return 0.5 * h * (1 - np.cos(2 * np.pi * (t - start) / duration)) if start <= t < start + duration else 0.0

    grid = np.linspace(0.0, t_end, int(round(t_end / dt)) + 1)
    x, pieces = np.zeros(4), []
    for a, b in zip((0.0, start, start + duration), (start, start + duration, t_end)):
        sol = solve_ivp(lambda t, x: A @ x + B * road(t), (a, b), x, method="DOP853", rtol=1e-12, atol=1e-14,
                        dense_output=True)
        pieces.append((a, b, sol.sol))
        x = sol.y[:, -1]
    X = np.array([next(f for a, b, f in pieces if a <= t <= b)(t) for t in grid]).T
    r = np.array([road(t) for t in grid])
    comp = np.vstack([X[0] - r, X[2] - r, X[1], X[3]])
    return comp, Kt * comp[1]


def test_stored_requirement_values_of_fixed_designs_by_hand(req_results):
    """What the run stored for the fixed passive and skyhook designs on the bump, against
    independent references: the decay rate against numpy eigenvalues of the car typed here
    (rel 1e-9: both are eigenvalues of the same 4x4 matrix), the least contact-force change
    Kt*(r - xw) against scipy's
    solve_ivp on the output grid (rel 1e-6: the stored trajectory keeps 7 digits), and the end
    state (the run re-simulates a fixed design for rest at the end) against the same solutions
    at T over the passive car's peaks (rel 1e-6: CVODES ran at reltol 1e-8, abstol 1e-10; it
    agrees to about 1e-8)."""
    passive, _ = _bump_run(0.0)
    scale = np.max(np.abs(passive), axis=1)
    docs = {(d["controller"], d["scenario"]): d for d in stored_points(req_results).values()}
    for name, c_sky in (("passive", 0.0), ("sky", 2000.0)):
        values = docs[(name, "bump")]["derived"]["designs"]["fixed"]["requirements"]
        comp, tire_load = _bump_run(c_sky)
        A, _, _ = _quarter_car(c_sky)
        assert values["decay_rate"] == pytest.approx(-np.max(np.linalg.eigvals(A).real), rel=1e-9)
        # the least contact-force change Kt*(r - xw) = -Kt*(xw - r) (the tire lifts off below -static)
        assert values["tire_load_min"] == pytest.approx((-tire_load).min(), rel=1e-6)
        assert values["end_state"] == pytest.approx(np.max(np.abs(comp[:, -1]) / scale), rel=1e-6)
        assert values["static_load"] == pytest.approx((290.0 + 59.0) * 9.80665, rel=1e-12)


def test_gain_units_without_casadi_are_the_registry_units():
    """The report's gain units come from the families' parameter declarations
    (dobtune.model.parameters, no CasADi): the same unit as every registry entry declares."""
    from dobtune.model.design import CONTROLLERS
    from dobtune.model.parameters import parameter_unit

    declared = {(p.name, p.unit) for f in CONTROLLERS.values() for p in f.parameters}
    assert len(declared) >= 17 and all(parameter_unit(name) == unit for name, unit in declared)
    assert parameter_unit("no_such_gain") is None


def test_results_of_an_older_dobtune_are_refused_in_one_line(req_copy, capfd):
    """Point files without the derived block (written before the run stored it): the report
    refuses them, exit 2 and one line naming the file, and writes nothing."""
    from dobtune import cli

    for f in glob.glob(os.path.join(req_copy, "points", "*.json")):
        with open(f) as fh:
            doc = json.load(fh)
        doc.pop("derived", None)
        with open(f, "w") as fh:
            json.dump(doc, fh)
    assert cli.run(["report", req_copy]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "made by an older dobtune: run it again" in err[0] and "points" in err[0], err
    assert not glob.glob(os.path.join(req_copy, "report", "*.csv"))


def test_rerun_keeps_the_derived_blocks_and_a_new_context_renews_them(req_copy, monkeypatch):
    """A second run computes no derived block (same context); a study whose random road changes
    renews each block (and no point is simulated or tuned again)."""
    from dobtune.study import runner

    calls = []
    real = runner.derive_points
    monkeypatch.setattr(runner, "derive_points", lambda *a, **k: calls.append(real(*a, **k)) or calls[-1])
    root = os.path.dirname(req_copy)
    run_study(load_study(REQUIREMENTS_STUDY), root, progress=False)
    with open(REQUIREMENTS_STUDY) as fh:
        text = fh.read().replace("components: 20}", "components: 20, seed: 3}")
    other = os.path.join(root, "other.yaml")
    with open(other, "w") as fh:
        fh.write(text)
    before = {os.path.basename(f): json.load(open(f))["seconds"] for f in glob.glob(os.path.join(req_copy, "points", "*.json"))}
    run_study(load_study(other), root, progress=False)
    assert calls[0] == 0
    after = {os.path.basename(f): json.load(open(f)) for f in glob.glob(os.path.join(req_copy, "points", "*.json"))}
    kept = [n for n in before if n in after]
    # the points on the bump keep their files (their hash does not see the other road) ...
    assert kept and all(after[n]["seconds"] == before[n] for n in kept)
    # ... and each gets a block whose stationary values are those of the new road
    assert calls[1] >= len(kept)


# --------------------------------------------------------------------------------------------
# Edge cases, by editing copies of the stored results
# --------------------------------------------------------------------------------------------

def _set_outputs(directory, tables, figures):
    path = os.path.join(directory, "study.resolved.yaml")
    with open(path) as fh:
        study = yaml.safe_load(fh)
    study["outputs"] = {"tables": tables, "figures": figures}
    with open(path, "w") as fh:
        yaml.safe_dump(study, fh)


def _edit_point(directory, predicate, edit):
    for f in glob.glob(os.path.join(directory, "points", "*.json")):
        with open(f) as fh:
            doc = json.load(fh)
        if predicate(doc):
            edit(doc)
            with open(f, "w") as fh:
                json.dump(doc, fh)
            return doc
    raise AssertionError("no point matched")


def test_infeasible_failed_and_infinite_eps(copy):
    def infeasible(doc):
        doc["status"] = doc["result"]["status"] = "infeasible"
        doc["result"]["message"] = "no start found a design within the limits"

    def failed(doc):
        doc["status"] = doc["result"]["status"] = "failed"
        doc["result"]["message"] = "the best design does not pass the realizability check"
        doc["result"]["metrics"] = None
        doc["trajectory"] = None

    def eps_inf(doc):
        doc["result"]["gains"]["epsilon"] = ["inf", "inf"]
        doc["result"]["metrics"]["acc_wk_rms"] = 0.125  # a metric beyond the standard eight

    a = _edit_point(copy, lambda p: p["mode"] == "tuned" and p["case"] == 0, infeasible)
    b = _edit_point(copy, lambda p: p["mode"] == "tuned" and p["case"] == 1, failed)
    _edit_point(copy, lambda p: p["controller"] == "dobc-scaled" and p["case"] == 0, eps_inf)
    _set_outputs(copy, ["csv", "markdown", "latex", "json"], ["sweep", "force"])
    paths = write_report(copy)
    assert any(p.endswith("sweep_bump.png") for p in paths)
    rows = {(r["point"], r["source"]): r for r in read_json(os.path.join(copy, "report", "metrics.json"))["rows"]}
    # neither is a tuned design, and the source column says so
    ra, rb = rows[(a["hash"], "least-violating")], rows[(b["hash"], "unverified")]
    assert (a["hash"], "tuned") not in rows and (b["hash"], "tuned") not in rows
    assert ra["status"] == "infeasible" and ra["acc_rms"] == a["result"]["metrics"]["acc_rms"]
    assert ra["reason"].startswith("no start found")
    assert rb["status"] == "failed" and rb["acc_rms"] is None and "realizability" in rb["reason"]
    scaled_row = [r for r in rows.values() if r["controller"] == "dobc-scaled" and r["case"] == 0][0]
    assert scaled_row["acc_wk_rms"] == 0.125
    assert all(r["acc_wk_rms"] is None for r in rows.values() if r is not scaled_row)
    gains = read_csv(os.path.join(copy, "report", "gains.csv"))
    scaled = [g for g in gains if g["controller"] == "dobc-scaled" and g["case"] == "0"][0]
    assert scaled["eps1"] == "inf" and scaled["eps2"] == "inf"
    passive = [g for g in gains if g["controller"] == "passive"][0]
    assert passive["c1 [1/s]"] == "" and passive["eps1"] == ""
    md = open(os.path.join(copy, "report", "gains.md")).read()
    header, _, body = check_markdown(md)
    row = [r for r in body if r[header.index("controller")] == "dobc-scaled"][0]
    assert row[header.index("eps1")] == "inf"
    assert [r for r in body if r[header.index("controller")] == "passive"][0][header.index("c1 [1/s]")] == "-"
    check_booktabs(open(os.path.join(copy, "report", "gains.tex")).read())
    assert "$\\infty$" in open(os.path.join(copy, "report", "gains.tex")).read()
    check_markdown(open(os.path.join(copy, "report", "metrics.md")).read())


def test_missing_point_is_listed_not_fatal(copy):
    _set_outputs(copy, ["json"], [])
    victim = _edit_point(copy, lambda p: p["controller"] == "passive" and p["case"] == 1, lambda d: None)
    os.unlink(os.path.join(copy, "points", f"{victim['hash']}.json"))
    paths = write_report(copy)
    readme = open(paths[-1]).read()
    assert "passive bump limits.travel=0.09" in readme
    rows = read_json(os.path.join(copy, "report", "gains.json"))["rows"]
    assert victim["hash"] not in {r["point"] for r in rows}


def test_no_sweep_skips_sweep_and_pareto(copy):
    with open(os.path.join(copy, "study.resolved.yaml")) as fh:
        study = yaml.safe_load(fh)
    study["sweep"] = {"grid": {}, "zip": {}, "cases": None}
    with open(os.path.join(copy, "study.resolved.yaml"), "w") as fh:
        yaml.safe_dump(study, fh)
    with open(os.path.join(copy, "manifest.json")) as fh:
        manifest = json.load(fh)
    manifest["points"] = manifest["points"][:4]  # case 0 only
    with open(os.path.join(copy, "manifest.json"), "w") as fh:
        json.dump(manifest, fh)
    paths = write_report(copy)
    names = {os.path.basename(p) for p in paths}
    assert not any(n.startswith(("sweep_", "pareto_")) for n in names)
    assert "responses_case0_bump.png" in names
    header, _, _ = check_markdown(open(os.path.join(copy, "report", "gains.md")).read())
    assert "case" not in header and not any(h.startswith("limits.") for h in header)
    assert "Skipped:" in open(paths[-1]).read()


def test_outputs_selection_and_stale_files(copy):
    rep = os.path.join(copy, "report")
    os.makedirs(rep)
    stale = ["gains.csv", "comparison.tex", "responses_case0_bump.png", "sweep_bump.pdf"]
    for name in stale + ["notes.txt"]:
        open(os.path.join(rep, name), "w").close()
    _set_outputs(copy, ["markdown"], ["force"])
    paths = write_report(copy)
    names = sorted(os.listdir(rep))
    assert "notes.txt" in names  # not a report file: left alone
    names.remove("notes.txt")
    assert names == sorted(os.path.basename(p) for p in paths)
    assert {os.path.splitext(n)[1] for n in names} == {".md", ".png", ".pdf", ".txt"}  # .txt: captions
    assert all(n.startswith("force_") for n in names if n.endswith((".png", ".txt")))


def _at_bounds_from_box(result):
    """Free gains within 1e-3 (relative) of their search box, from the box stored with the result."""
    box = result["settings"]["problem"]["bounds"]
    g = result["gains"]
    flat = dict(zip(GAINS, (g["c"] or [None] * 4) + (g["lambda"] or [None] * 2) + (g["epsilon"] or [None] * 2)))
    return at_bounds(flat, box)


def test_gain_tables_list_tuned_gains_at_bounds(results):
    """gains.json/csv/md and comparison.json carry, for each tuned row, the gains on a bound of
    the search box stored with the point (recomputed here); paper and fixed rows have none."""
    d, _ = results
    points = stored_points(d)
    for name in ("gains", "comparison"):
        for row in read_json(os.path.join(d, "report", f"{name}.json"))["rows"]:
            p = points[row["point"]]
            if row["source"] in ("fixed", "paper"):
                assert row["at_bounds"] is None
            else:
                assert row["at_bounds"] == _at_bounds_from_box(p["result"]), row
    tuned = [r for r in read_json(os.path.join(d, "report", "gains.json"))["rows"]
             if r["source"] not in ("fixed", "paper")]
    assert tuned
    csv_rows = read_csv(os.path.join(d, "report", "gains.csv"))
    col = column(list(csv_rows[0]), "at bounds")
    by_point = {r["point"]: r for r in csv_rows if r["source"] not in ("fixed", "paper")}
    for r in tuned:
        sides = ["{} {}".format(" ".join(n for n, x in r["at_bounds"].items() if x == side), side)
                 for side in ("lower", "upper") if side in r["at_bounds"].values()]
        assert by_point[r["point"]][col] == ("; ".join(sides) or "none")  # plain text, never JSON
    with open(os.path.join(d, "report", "gains.md"), encoding="utf-8") as fh:
        md = fh.read()
    assert "at bounds" in md.splitlines()[next(i for i, ln in enumerate(md.splitlines()) if ln.startswith("|"))]
