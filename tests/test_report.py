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

METRICS = ("acc_rms", "acc_peak", "body_travel_peak", "susp_travel_peak", "wheel_travel_peak",
           "force_peak", "force_rms", "tire_load_rms")
GAINS = ("c1", "c2", "c3", "c4", "lambda1", "lambda2", "eps1", "eps2")

TINY = """
name: tiny
vehicle: {name: paper, body_mass: 290.0, wheel_mass: 59.0, spring_stiffness: 16812.0,
          tire_stiffness: 190000.0, damping: 1000.0}
scenarios:
  - name: bump
    road: {type: bump, height: 0.05, start: 0.5, duration: 0.25}
    t_end: 1.5
    dt: 0.002
controllers:
  - {name: passive, type: passive}
  - name: dobc-scaled
    type: dobc
    coordinates: scaled
    gains: {c: [40, 40, 40, 40], lambda: [200, 200], epsilon: [1.0, 1.0]}
  - name: dobc-paper
    type: dobc
    coordinates: physical
    gains: {c: [40, 40, 40, 40], lambda: [200, 200], epsilon: [0.001, 0.001]}
  - name: bs_tuned
    type: backstepping
    coordinates: physical
    tune: {}
limits: {travel: 0.08, force: 2500}
solver: {starts: 0, max_iter: 30}
sweep:
  grid:
    limits.travel: [0.07, 0.09]
"""


# --------------------------------------------------------------------------------------------
# Fixtures
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """A real run of the tiny study and its report: (study folder, written paths)."""
    root = tmp_path_factory.mktemp("report")
    path = root / "tiny.yaml"
    path.write_text(TINY)
    manifest = run_study(load_study(str(path)), str(root / "results"), progress=False)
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


def test_write_report_does_not_simulate(copy, monkeypatch):
    import dobtune.sim.evaluation
    import dobtune.sim.simulate
    import dobtune.tune

    def boom(*args, **kwargs):
        raise AssertionError("the report must not simulate")

    monkeypatch.setattr(dobtune.sim.simulate.ClosedLoop, "simulate", boom)
    monkeypatch.setattr(dobtune.sim.simulate.ClosedLoop, "symbolic", boom)
    monkeypatch.setattr(dobtune.sim.evaluation, "evaluate", boom)
    monkeypatch.setattr(dobtune.tune, "tune", boom)
    _set_outputs(copy, ["csv", "markdown", "latex", "json"], ["responses", "pareto"])
    paths = write_report(copy)
    assert any(p.endswith("responses_case0_bump.png") for p in paths)
    assert any(p.endswith("metrics.csv") for p in paths)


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
    out = {}
    for n, (lo, hi) in box.items():
        if abs(flat[n] - lo) <= 1e-3 * lo:
            out[n] = "lower"
        elif abs(flat[n] - hi) <= 1e-3 * hi:
            out[n] = "upper"
    return out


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
