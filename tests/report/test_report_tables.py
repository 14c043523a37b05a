"""The report's tables: the report.tables block and the options of `dobtune report`, LaTeX that
fits a column or a page (the width rule against Computer Modern's metrics, and pdflatex where
installed), plain CSV, and the same rows in every format.

References: the TFM widths of cmr10/cmr8/cmmi10/cmr7 (typed in below from the fonts' metrics);
pdflatex's own measurement of every cell (``\\settowidth``) and its log (no overfull box) when it
is installed; the numbers parsed back from each format against the JSON table (full precision)
to the stated digits; csv.reader (and pandas when installed) against the JSON rows.
"""
from __future__ import annotations

import glob
import json
import os
import re
import shutil

import pytest
import yaml

from dobtune import cli
from dobtune.report import (TableSettings, latex_header, math_symbol, report_tables, write_report)
from dobtune.report import latex as L
from dobtune.report.results import ReportProgress, load_results
from dobtune.report.tables import Column, gain_columns, latex_table, markdown_table, metric_columns
from dobtune.study import load_study
from dobtune.study.runner import run_study
from report_checks import (PDFLATEX, check_compiles, check_csv, check_design_names, check_estimates, check_fits,
                           check_headers, check_same_rows, close_to_digits, fits, floats, md_table, pdflatex_log,
                           raw_headers, set_study, unbreak)
from testkit import REPO_ROOT, read_json, study_text


# --------------------------------------------------------------------------------------------
# Reports to look at: the tiny study and the paper study (smallest budget, no figures)
# --------------------------------------------------------------------------------------------

def _run(path, root, overrides=()):
    study = load_study(str(path), overrides=[("outputs.figures", [])] + list(overrides))
    manifest = run_study(study, str(root), progress=False)
    write_report(manifest["dir"])
    return manifest["dir"]


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    """{name: study folder} of the tiny study and the shipped paper study (reduced budget)."""
    root = tmp_path_factory.mktemp("tables")
    (root / "tiny.yaml").write_text(study_text("tiny").replace("max_iter: 30", "max_iter: 5"))
    out = {"tiny": _run(root / "tiny.yaml", root / "results")}
    out["paper_reproduction"] = _run(os.path.join(REPO_ROOT, "studies", "paper_reproduction.yaml"),
                                     root / "results", [("solver.starts", 0), ("solver.max_iter", 2),
                                                        ("scenarios.bump.t_end", 1.0)])
    return out


@pytest.fixture
def tiny_copy(reports, tmp_path):
    dst = tmp_path / "tiny"
    shutil.copytree(reports["tiny"], dst)
    return str(dst)


# --------------------------------------------------------------------------------------------
# Parsing the LaTeX back (independent of the writer)
# --------------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------------
# The width rule (pure Python)
# --------------------------------------------------------------------------------------------

# TFM widths, pt: cmr10 digits 5.0, 'a' 5.0, 'm' 8.333; cmr8 digits 4.25; cmmi10 'c' 4.327;
# cmr7 digits 4.05; cmmi10 lambda 5.833
@pytest.mark.parametrize("tex, font, exact", [
    ("0123456789", "normalsize", 50.0),
    ("0123456789", "footnotesize", 42.5),
    ("mama", "normalsize", 26.67),
    ("$c_1$", "normalsize", 4.327 + 4.05),
    ("$\\lambda_2$", "normalsize", 5.833 + 4.05),
    ("\\shortstack{0123\\\\\\relax 01234567}", "normalsize", 40.0),  # the widest line
])


def test_width_estimate_against_font_metrics(tex, font, exact):
    est = L.text_width(tex, font)
    assert exact <= est <= 1.2 * exact, (tex, est, exact)


def test_every_report_tabular_fits_its_width(reports):
    check_fits(reports)


def _wide_rows(n_rows=7, n_gains=14):
    rows = []
    for i in range(n_rows):
        r = {"controller": f"controller-number-{i}", "source": "least-violating", "_shown": True,
             "status": "optimal", "point": f"p{i}", "reason": None}
        r.update({f"k{j}": (-1.234567e-166 * (j + 1)) ** (1 if i % 2 else 1) for j in range(n_gains)})
        rows.append(r)
    cols = [Column("controller", "controller", "controller"), Column("source", "source", "source")]
    cols += [Column(f"k{j}", f"k{j}", math_symbol(f"k{j}"), "1/s", numeric=True) for j in range(n_gains)]
    return cols, rows


@pytest.mark.parametrize("layout", ["split", "transpose", "auto"])
@pytest.mark.parametrize("width", ["column", "page", "auto"])
def test_wide_table_is_split_never_shrunk(layout, width):
    """14 columns of -1.235e-166 against 7 long design names: several tables, each fitting, the
    design's name in every one, every value once; transposed: every design a column once."""
    cols, rows = _wide_rows()
    settings = TableSettings(width=width, layout=layout, font="normalsize")
    text = latex_table(cols, rows, "Wide.", "tab:wide", settings, labels=[0, 1])
    fl = fits(text)
    assert len(fl) > 1
    envs = {env for env, *_ in fl}
    assert len(envs) == 1 and (width != "page" or envs == {"table*"})
    seen = []
    marks = []
    floats(text, marks)
    for (env, font, spec, head, body), tr in zip(fl, marks):
        if tr:  # transposed: designs as columns, headed by their stacked names
            assert layout != "split"
            for k, h in enumerate(head[1:], 1):
                name = re.search(r"controller-number-\d", unbreak(h)).group(0)
                seen += [(name, b[0]) for b in body]
        else:
            assert layout != "transpose" and head[:2] == ["controller", "source"]
            seen += [(b[0], h) for b in body for h in head[2:]]
    assert len(seen) == len(set(seen)) == len(rows) * (len(cols) - 2)  # every value once


@pytest.mark.parametrize("layout", ["split", "transpose"])
def test_no_part_holds_a_single_design(layout):
    """A table one row longer than a float holds (split), or with more fields than a float's
    height (transposed), is cut into even parts: never one design alone beside full parts.
    The reference: 300 pt of rows at 12 pt a row (normalsize) hold 25 rows."""
    n_rows = int(L._ROWS_HEIGHT // L._ROW_PT["normalsize"]) + 1
    cols, rows = _wide_rows(n_rows=n_rows if layout == "split" else 6, n_gains=1 if layout == "split" else 30)
    text = latex_table(cols, rows, "Long.", "tab:long", TableSettings(width="page", layout=layout), labels=[0])
    marks = []
    fl = floats(text, marks)
    shown = [len(head) - 1 if tr else len(body) for (env, font, spec, head, body), tr in zip(fl, marks)]
    assert len(fl) >= 2 and min(shown) >= 2, shown
    if layout == "split":
        assert sorted(shown) == [n_rows // 2, n_rows - n_rows // 2]  # 13 + 13, not 25 + 1
    else:  # 30 fields: two runs of fields, each part with every design of its group
        assert all(tr for tr in marks) and sum(shown) == 2 * len(rows)


def test_design_names_break_after_hyphens_only_where_too_wide():
    """A transposed design's name breaks after its hyphens to the width of its values (cmr10:
    'skyhook-' 38.3 pt, 'groundhook' 53.6 pt), never inside math or a command."""
    assert L.hyphen_lines("skyhook-groundhook", 30.0) == ["skyhook-", "groundhook"]
    assert L.hyphen_lines("skyhook-groundhook", 200.0) == ["skyhook-groundhook"]
    assert L.hyphen_lines("least-violating", 10.0) == ["least-", "violating"]
    assert L.hyphen_lines("$-1.5$", 1.0) == ["$-1.5$"] and L.hyphen_lines("-", 1.0) == ["-"]


def test_limits_key_and_legend():
    """A keyed column shows L1, L2 in order of first appearance, each text once in the legend
    under every part that shows its key; the other formats keep the text."""
    cols = [Column("controller", "controller", "controller"),
            Column("limits", "limits", "limits", keyed="L"), Column("x", "x", "$x$", "m", numeric=True)]
    long = ["travel 0.08 m, force 2500 N", "travel 0.08 m, force 2500 N, tire-load RMS 500 N"]
    rows = [{"controller": f"c{i}", "limits": long[i % 2], "x": 0.5 + i, "_shown": True, "status": "optimal",
             "point": f"p{i}", "reason": None} for i in range(4)]
    text = latex_table(cols, rows, "Keyed.", "tab:keyed", TableSettings(width="column"))
    (env, font, spec, head, body), = floats(text)
    assert env == "table" and [b[1] for b in body] == ["L1", "L2", "L1", "L2"]
    assert text.count(f"L1: {long[0]}\\par") == 1 and text.count(f"L2: {long[1]}\\par") == 1
    assert long[0] in markdown_table(cols, rows)


def test_headers_from_one_map():
    assert math_symbol("c1") == "$c_1$"
    assert math_symbol("lambda2") == "$\\lambda_2$"
    assert math_symbol("eps1") == "$\\varepsilon_1$"
    assert math_symbol("k_p") == "$k_\\mathrm{p}$"
    assert math_symbol("kp12") == "$\\mathit{kp}_{12}$"
    assert latex_header("acc_wk_rms") == "$a_\\mathrm{w}$ RMS"
    wk = [c for c in metric_columns(["acc_wk_rms"]) if c.key == "acc_wk_rms"][0]
    assert wk.latex_cell(stacked=False) == "$a_\\mathrm{w}$ RMS [m/s$^2$]"
    assert wk.title == "acc_wk_rms [m/s^2]"


def test_columns_come_from_the_rows():
    """Gains and margins the rows declare (another controller family, another requirement) get
    columns with math headers, no change to the layout code."""
    rows = [{"_gain_keys": ("c1", "k_p", "tau1"), "_margin_keys": ("travel_margin", "tire_load_margin")}]
    gains = [c.key for c in gain_columns(rows)]
    assert gains[:8] == ["c1", "c2", "c3", "c4", "lambda1", "lambda2", "eps1", "eps2"]
    assert gains[8:] == ["k_p", "tau1", "at_bounds"]
    heads = {c.key: c.latex for c in gain_columns(rows)}
    assert heads["k_p"] == "$k_\\mathrm{p}$" and heads["tau1"] == "$\\tau_1$"
    margins = [c.key for c in metric_columns(rows=rows)][-3:]
    assert margins == ["travel_margin", "force_margin", "tire_load_margin"]


# --------------------------------------------------------------------------------------------
# Headers: labels with units, never a raw key
# --------------------------------------------------------------------------------------------


def test_raw_header_detector():
    """The detector itself, on the raw headers of the review and on proper ones."""
    assert raw_headers(["limits.tire\\_load\\_rms", "acc\\_wk\\_rms", "vehicle.body_mass"]) == \
        ["limits.tire\\_load\\_rms", "acc\\_wk\\_rms", "vehicle.body_mass"]
    assert raw_headers(["$\\ddot x_s$ RMS [m/s$^2$]", "$k_\\mathrm{body\\,rate}$", "0.08", "ratio to bound"]) == []


def test_every_report_header_is_a_label(reports):
    assert check_headers(reports) > 50


def _shipped_sweep_keys():
    keys = []
    for path in sorted(glob.glob(os.path.join(REPO_ROOT, "studies", "*.yaml"))):
        with open(path, encoding="utf-8") as fh:
            keys += list(((yaml.safe_load(fh).get("sweep") or {}).get("grid") or {}))
    return keys


def test_every_gain_requirement_and_swept_key_header():
    """Headers of every column the shipped studies can produce, against the registries they
    come from: every parameter of every controller family (math mode, the family's unit),
    every requirement cell (the unit of dobtune.tune.verify) and every key a shipped study
    sweeps (its unit), none raw."""
    from dobtune.model.design import CONTROLLERS
    from dobtune.report.columns import _LATEX_UNITS, make_column, key_unit
    from dobtune.tune.verify import REQUIREMENT_UNITS

    def unit_tex(unit):
        return f"[{_LATEX_UNITS[unit]}]" if unit else None

    params = {p.name: p.unit for f in CONTROLLERS.values() for p in f.parameters or ()}
    assert {"c_sky", "k_body_rate", "q_acc", "spring_stiffness"} <= set(params)
    cols = gain_columns([{"_gain_keys": tuple(params)}])
    for c in cols[:-1]:
        head = c.latex_cell(stacked=False)
        assert head.startswith("$") and not raw_headers([head]), head
        assert c.unit == params[c.key] and (params[c.key] is None or head.endswith(unit_tex(params[c.key]))), head
    for name, unit in REQUIREMENT_UNITS.items():
        for key, u in ((name, unit), (name + "_limit", unit), (name + "_margin", None)):
            head = [c for c in metric_columns([key]) if c.key == key][0].latex_cell(stacked=False)
            assert not raw_headers([head]) and (u is None or head.endswith(unit_tex(u))), head
    swept = _shipped_sweep_keys()
    assert {"limits.travel", "limits.force", "vehicle.body_mass", "limits.tire_load_rms"} <= set(swept)
    want = {"limits.travel": "m", "limits.force": "N", "vehicle.body_mass": "kg", "limits.tire_load_rms": "N"}
    for k in swept:
        c = make_column(k, key_unit(k))
        head = c.latex_cell(stacked=False)
        assert not raw_headers([head]) and head.endswith(unit_tex(want[k])), head


# --------------------------------------------------------------------------------------------
# pdflatex: every .tex compiles, no overfull box, no font below 7 pt, the estimate is an upper bound
# --------------------------------------------------------------------------------------------


@pytest.mark.skipif(PDFLATEX is None, reason="pdflatex is not installed")
def test_report_tables_compile_without_overfull_boxes(reports, tmp_path):
    check_compiles(reports, tmp_path)


@pytest.mark.skipif(PDFLATEX is None, reason="pdflatex is not installed")
def test_width_estimate_is_an_upper_bound_of_latex(reports, tmp_path):
    check_estimates(reports, tmp_path)


# --------------------------------------------------------------------------------------------
# The benchmark's decision table: every column in each part, at most 2 parts (issue 22)
# --------------------------------------------------------------------------------------------

#: the decision columns of studies/benchmark.yaml's results (its sweep key, names, status, the
#: objective, vs passive, and the margin of every limit and requirement it imposes)
BENCHMARK_DECISION = ["limits.tire_load_rms", "scenario", "controller", "status", "acc_rms", "vs_passive",
                      "travel_margin", "force_margin", "tire_load_min_margin", "decay_rate_margin",
                      "tire_load_rms_margin"]


def test_benchmark_decision_table_is_at_most_two_parts_with_every_column(benchmark_shaped, tmp_path):
    """The decision table of a benchmark-shaped result (every controller family, every decision
    column, 3 cases x 2 roads: more rows than the benchmark's 51): at most 2 floats, each a
    table* holding every column (split by rows, never by columns), fitting \\textwidth by the
    width rule; its abbreviated heads are explained in the caption; the same numbers as its JSON
    rows; and (pdflatex installed) in a two-column article it compiles as at most 2 floats with
    no overfull box, LaTeX's own width of each tabular within \\textwidth."""
    from dobtune.model.design import CONTROLLERS

    doc = read_json(os.path.join(benchmark_shaped, "report", "decision.json"))
    assert [c for c in doc["columns"] if c not in ("reason", "point")] == BENCHMARK_DECISION
    assert {r["type"] for r in read_json(os.path.join(benchmark_shaped, "report", "gains.json"))["rows"]} == set(CONTROLLERS)
    assert len(doc["rows"]) > 51
    tex = os.path.join(benchmark_shaped, "report", "decision.tex")
    text = open(tex, encoding="utf-8").read()
    fl = fits(text)
    assert 1 <= len(fl) <= 2 and all(env == "table*" and len(head) == len(BENCHMARK_DECISION)
                                     for env, font, spec, head, body in fl), [(f[0], len(f[3])) for f in fl]
    assert sum(len(body) for *_, body in fl) == len(doc["rows"])
    caption = re.search(r"\\caption\{(.*?)\}\n", text).group(1)
    for short in ("vs P = vs passive", "TL RMS = tire-load RMS", "contact = least contact-force change",
                  "TL RMS limit ="):
        assert short in caption, short
    check_same_rows({"bench": benchmark_shaped})
    if PDFLATEX is None:
        pytest.skip("pdflatex is not installed: the decision table was not compiled")
    check_compiles({"bench": benchmark_shaped}, tmp_path)  # also LaTeX's own widths
    log, _ = pdflatex_log(tmp_path, f"\\input{{{tex}}}")
    assert "Overfull \\hbox" not in log and "Float too large" not in log
    assert len(re.findall(r"\\begin\{table\*\}", text)) <= 2


# --------------------------------------------------------------------------------------------
# CSV: plain, provenance beside it; the same rows in every format
# --------------------------------------------------------------------------------------------


def test_csv_loads_plainly_into_the_json_rows(reports):
    assert check_csv(reports) >= 6


def test_same_rows_in_every_format(reports):
    check_same_rows(reports)


# --------------------------------------------------------------------------------------------
# The report: block and the options of `dobtune report`
# --------------------------------------------------------------------------------------------

def test_report_block_chooses_columns_designs_and_digits(tiny_copy):
    def edit(doc):
        doc["report"] = {"tables": {"columns": {"metrics": ["controller", "source", "acc_rms"]},
                                    "digits": 3, "designs": ["passive", "bs_tuned"]}}
    set_study(tiny_copy, edit)
    write_report(tiny_copy)
    doc = read_json(os.path.join(tiny_copy, "report", "metrics.json"))
    assert doc["columns"] == ["controller", "source", "acc_rms", "reason", "point"]
    assert {r["controller"] for r in doc["rows"]} == {"passive", "bs_tuned"}
    header, rows = md_table(os.path.join(tiny_copy, "report", "metrics.md"))
    t_end = yaml.safe_load(open(os.path.join(tiny_copy, "study.resolved.yaml")))["scenarios"][0]["t_end"]
    assert header == ["controller", "source", f"acc_rms [0, {t_end:g} s] [m/s^2]"]  # the RMS window stated
    for r, want in zip(rows, doc["rows"]):
        if want["acc_rms"] is not None:
            assert close_to_digits(r[2], want["acc_rms"], 3)
            assert len(re.sub(r"[^0-9]", "", r[2]).lstrip("0")) <= 3
    gains = read_json(os.path.join(tiny_copy, "report", "gains.json"))
    assert "c1" in gains["columns"] and {r["controller"] for r in gains["rows"]} == {"passive", "bs_tuned"}
    fl = floats(open(os.path.join(tiny_copy, "report", "metrics.tex")).read())
    assert len(fl) == 1 and fl[0][0] == "table"  # three columns fit a column


def _cli(capsys, *argv):
    code = cli.main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_report_options(tiny_copy, capsys):
    code, out, err = _cli(capsys, "report", tiny_copy, "--columns", "metrics=controller,acc_rms",
                          "--columns", "gains=controller,c1", "--digits", "2", "--designs", "passive,dobc-scaled")
    assert code == 0, err
    doc = read_json(os.path.join(tiny_copy, "report", "metrics.json"))
    assert doc["columns"] == ["controller", "acc_rms", "reason", "point"]
    assert {r["controller"] for r in doc["rows"]} == {"passive", "dobc-scaled"}
    header, rows = md_table(os.path.join(tiny_copy, "report", "metrics.md"))
    for r, want in zip(rows, doc["rows"]):
        assert close_to_digits(r[1], want["acc_rms"], 2)
    assert read_json(os.path.join(tiny_copy, "report", "gains.json"))["columns"][:2] == ["controller", "c1"]


@pytest.mark.parametrize("argv, words", [
    (["--columns", "metrics=controller,acc_rmss"], ["--columns", "unknown column 'acc_rmss'", "did you mean 'acc_rms'"]),
    (["--columns", "metric=controller"], ["--columns", "TABLE=COLUMN", "'metric=controller'"]),
    (["--columns", "metrics"], ["--columns", "TABLE=COLUMN"]),
    (["--designs", "pasive"], ["--designs", "controller names", "'pasive'"]),
    (["--digits", "0"], ["--digits", "whole number >= 1"]),
])


def test_bad_report_options_one_line_exit_2(tiny_copy, capsys, argv, words):
    before = {f: os.path.getmtime(f) for f in glob.glob(os.path.join(tiny_copy, "report", "*"))}
    code, out, err = _cli(capsys, "report", tiny_copy, *argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dobtune: error: ") and "Traceback" not in err
    for w in words:
        assert w in lines[0], (w, lines[0])
    after = {f: os.path.getmtime(f) for f in glob.glob(os.path.join(tiny_copy, "report", "*"))}
    assert after == before  # nothing written


def test_unknown_column_in_the_study_names_file_and_key(tiny_copy, capsys):
    set_study(tiny_copy, lambda d: d.update(report={"tables": {"columns": {"gains": ["controler"]}}}))
    code, out, err = _cli(capsys, "report", tiny_copy)
    assert code == 2
    line = err.strip()
    assert "study.resolved.yaml: report.tables.columns.gains: unknown column 'controler'" in line
    assert "did you mean 'controller'" in line and "\n" not in line


def test_edited_report_block_is_checked_again(tiny_copy, capsys):
    set_study(tiny_copy, lambda d: d.update(report={"tables": {"digits": "many", "layot": "split"}}))
    code, out, err = _cli(capsys, "report", tiny_copy)
    assert code == 2 and "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 2
    assert lines[0].startswith("dobtune: error: ")
    assert sum("study.resolved.yaml: report.tables.digits: expected an integer; found 'many'" in ln
               for ln in lines) == 1
    assert sum("study.resolved.yaml: report.tables.layot: unknown key 'layot'" in ln for ln in lines) == 1


def test_report_block_is_validated(tmp_path, capsys):
    p = tmp_path / "s.yaml"
    p.write_text("name: s\ncontrollers:\n  - {name: passive, type: passive}\nreport:\n  tables:\n"
                 "    designs: [pasive]\n    digits: 0\n    latex: {width: colum, font: tiny}\n"
                 "    columns: {metric: [a]}\n    colums: {}\n")
    code, out, err = _cli(capsys, "validate", str(p))
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 6, lines
    for key in ("report.tables.designs.0", "report.tables.digits", "report.tables.latex.width",
                "report.tables.latex.font", "report.tables.columns.metric", "report.tables.colums"):
        assert sum(key + ":" in ln for ln in lines) == 1, key


# --------------------------------------------------------------------------------------------
# Progress and kept figures
# --------------------------------------------------------------------------------------------

def test_progress_line_during_a_long_step():
    import io
    import time

    now = [0.0]
    buf = io.StringIO()
    prog = ReportProgress(buf, clock=lambda: now[0])
    with prog.during("drawing figures", every=5.0, poll=0.005):
        time.sleep(0.05)
        assert buf.getvalue() == ""  # under a second: nothing
        now[0] = 1.5
        deadline = time.monotonic() + 5
        while "drawing figures" not in buf.getvalue() and time.monotonic() < deadline:
            time.sleep(0.005)
        now[0] = 3.0
        time.sleep(0.05)
    assert buf.getvalue() == "report: drawing figures, elapsed 2 s\n"  # then not before 5 s more


def test_figures_of_unchanged_inputs_are_kept(tiny_copy, monkeypatch):
    from dobtune.report.outputs import FigureJob

    set_study(tiny_copy, lambda d: d.update(outputs={"tables": ["json"], "figures": ["force"]}))
    first = write_report(tiny_copy)
    drawn = [p for p in first if p.endswith(".png")]
    assert drawn
    calls = []  # one a figure drawn
    real = FigureJob.__call__
    monkeypatch.setattr(FigureJob, "__call__", lambda job: calls.append(1) or real(job))
    assert write_report(tiny_copy) == first and calls == []  # same inputs: kept
    set_study(tiny_copy, lambda d: d.update(report={"tables": {"digits": 3}}))
    assert write_report(tiny_copy) == first and calls == []  # a table setting: figures kept
    os.unlink(drawn[0])
    assert write_report(tiny_copy) == first and len(calls) == 1  # a file gone: that figure redrawn
    point = glob.glob(os.path.join(tiny_copy, "points", "*.json"))[0]
    doc = read_json(point)
    doc["seconds"] = (doc.get("seconds") or 0) + 1.0
    with open(point, "w") as fh:
        json.dump(doc, fh)
    write_report(tiny_copy)
    assert len(calls) == 1 + len(drawn)  # a point file changed: every figure redrawn


# --------------------------------------------------------------------------------------------
# The other shipped studies (reduced budget): slow
# --------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_every_shipped_study_report_fits_loads_and_compiles(tmp_path):
    """Every shipped study but the paper's (in the default suite), at 1 start of 1 iteration and
    1 s horizons (the benchmark's also at a 10 ms grid, its bump early and its road of 10
    sinusoids): every tabular fits by the width rule with no one-design part, every header is
    a label, every CSV loads into its JSON rows, the formats agree, every design is named alike
    in every table, and (pdflatex installed) every .tex compiles without an overfull box or a
    font below 7 pt."""
    out = {}
    names = sorted(os.path.basename(p)[:-5] for p in glob.glob(os.path.join(REPO_ROOT, "studies", "*.yaml")))
    assert {"benchmark", "sweep_limits", "sweep_vehicle", "robust_iso_roads"} <= set(names)
    for name in names:
        if name == "paper_reproduction":
            continue
        path = os.path.join(REPO_ROOT, "studies", f"{name}.yaml")
        with open(path, encoding="utf-8") as fh:
            raw = yaml.safe_load(fh)
        scen = raw.get("scenarios") or [{"name": "bump"}]
        horizons = [(f"scenarios.{sc['name']}.t_end", 1.0) for sc in scen]
        if name == "benchmark":
            horizons += [(f"scenarios.{sc['name']}.dt", 0.01) for sc in scen]
            horizons += [("scenarios.bump.road.start", 0.1), ("scenarios.iso-C.road.components", 10)]
        out[name] = _run(path, tmp_path / "results", [("solver.starts", 0), ("solver.max_iter", 1)] + horizons)
    assert os.path.exists(os.path.join(out["robust_iso_roads"], "report", "robust.tex"))
    assert {"bound.tex", "stationary.tex", "robust.tex"} <= set(os.listdir(os.path.join(out["benchmark"], "report")))
    check_fits(out)
    check_headers(out)
    assert check_csv(out) >= 15
    check_same_rows(out)
    for folder in out.values():
        check_design_names(folder)
    if PDFLATEX is not None:
        (tmp_path / "tex").mkdir()
        check_compiles(out, tmp_path / "tex")
