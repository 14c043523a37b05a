"""Tables shaped for a paper (issue 22, item 5): the decision table, numbers without exponents,
plain CSV cells, captions without provenance, the RMS window [0, T] in the headers, only the
columns that hold a value, refused rows of a sweep shown once, and terminal tables at most 100
characters wide. References: the stored JSON rows (full precision) and Python's own ``%g``
rounding of the same values."""
from __future__ import annotations

import csv
import glob
import json
import math
import os
import re

import pytest
import yaml

from dobtune import cli
from dobtune.report import write_report
from dobtune.report.columns import fmt_number
from dobtune.report.results import load_results
from dobtune.report.tables import decision_text
from dobtune.study import load_study
from dobtune.study.runner import run_study
from testkit import study_text

#: the tiny study with a skyhook design beside the paper's laws (a family with its own gain)
STUDY = study_text("tiny").replace("controllers:\n", "controllers:\n  - {name: sky, type: skyhook, gains: {c_sky: 2500.0}}\n")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A real run of the tiny sweep (limits.travel 0.07, 0.09; dobc-paper refused in both
    cases) and its report, tables only."""
    root = tmp_path_factory.mktemp("shape")
    (root / "s.yaml").write_text(STUDY.replace("max_iter: 30", "max_iter: 5"))
    study = load_study(str(root / "s.yaml"), overrides=[("outputs.figures", [])])
    manifest = run_study(study, str(root / "results"), progress=False)
    write_report(manifest["dir"])
    return manifest["dir"]


def _json(folder, name):
    with open(os.path.join(folder, "report", f"{name}.json"), encoding="utf-8") as fh:
        return json.load(fh)


def _t_end(folder):
    with open(os.path.join(folder, "study.resolved.yaml"), encoding="utf-8") as fh:
        return yaml.safe_load(fh)["scenarios"][0]["t_end"]


@pytest.mark.parametrize("digits", [1, 2, 3, 4, 6])
def test_digits_are_significant_without_exponents_below_1e6(digits):
    """The printed number is Python's %g rounding of the value (the reference), written out in
    full from 1e-3 to 1e6 (1137 N to 3 digits is 1140, not 1.14e+03)."""
    values = [1137.0, 0.9117, 1.2645682979018178, 999.96, -0.0427, 123456.7, 2.5e-3, 16812.0, 5.0, 40.0,
              -2678.4, 0.00101, 999999.0]
    for v in values:
        text = fmt_number(v, digits)
        want = float(f"{v:.{digits}g}")
        if abs(want) < 1e6:
            assert "e" not in text, (v, digits, text)
        assert math.isclose(float(text), want, rel_tol=1e-12), (v, digits, text)
    assert fmt_number(1137.0, 3) == "1140" and fmt_number(3.2e166, 3) == "3.2e+166"


def test_decision_table_columns_and_ratio_to_passive(folder):
    """decision: the design's name, status, the objective (acc_rms), vs passive, the margins of
    the limits; vs passive equals acc_rms over the passive row's of the same case, read from
    the metrics table; the published gains beside a tuning are not decisions (comparison)."""
    dec, met = _json(folder, "decision"), _json(folder, "metrics")
    assert dec["columns"][:6] == ["limits.travel", "scenario", "controller", "status", "acc_rms", "vs_passive"]
    assert {"travel_margin", "force_margin"} <= set(dec["columns"])
    passive = {r["limits.travel"]: r["acc_rms"] for r in met["rows"] if r["controller"] == "passive"}
    checked = 0
    for r in dec["rows"]:
        if r["acc_rms"] is not None and r["limits.travel"] in passive:
            assert r["vs_passive"] == pytest.approx(r["acc_rms"] / passive[r["limits.travel"]], rel=1e-12)
            checked += 1
    assert checked >= 4
    assert not any(r["point"] and r["controller"] == "bs_tuned" and r["status"] == "simulated" for r in dec["rows"])


def test_refused_rows_of_a_sweep_appear_once_with_a_note(folder):
    """dobc-paper is refused in both cases: one row, its case 'all', its reason saying so."""
    for name in ("decision", "metrics", "gains"):
        rows = [r for r in _json(folder, name)["rows"] if r["controller"] == "dobc-paper"]
        assert len(rows) == 1, name
        assert rows[0]["limits.travel"] == "all" and "the same in all 2 cases: shown once" in rows[0]["reason"]
    md = open(os.path.join(folder, "report", "metrics.md"), encoding="utf-8").read()
    assert md.count("| dobc-paper") == 1


def test_only_columns_with_a_value_and_each_family_by_its_gains(folder):
    """Every column of the gains table has a value in some row (no empty columns); the skyhook
    row shows its own c_sky, the recursion's rows their c1..eps2."""
    gains = _json(folder, "gains")
    for key in gains["columns"]:
        if key not in ("reason", "point", "controller", "status"):
            assert any(r.get(key) is not None for r in gains["rows"]), key
    sky = next(r for r in gains["rows"] if r["controller"] == "sky")
    assert sky["c_sky"] == pytest.approx(2500.0, rel=1e-12) and sky["c1"] is None
    assert "spring_stiffness" not in gains["columns"]  # no design of the study sets it


def test_csv_cells_are_plain_values(folder):
    """No CSV cell holds JSON; a tuned design's gains at a bound read 'c1 c2 lower'."""
    for path in glob.glob(os.path.join(folder, "report", "*.csv")):
        with open(path, newline="", encoding="utf-8") as fh:
            for row in csv.reader(fh):
                assert not any(c.startswith(("{", "[")) for c in row), (path, row)
    with open(os.path.join(folder, "report", "gains.csv"), newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    bounds = [r["at bounds"] for r in rows if r["at bounds"]]
    assert bounds and all(re.fullmatch(r"none|[\w ]+ (lower|upper)(; [\w ]+ (lower|upper))?", b) for b in bounds)


def test_captions_have_no_hash_or_versions_and_headers_state_the_rms_window(folder):
    """The hash and versions are in the .tex comments and the Markdown's HTML comment (the
    provenance beside the table), never in a caption or visible text; every RMS header says
    [0, T] with the study's T, and the caption says it in words."""
    manifest = json.load(open(os.path.join(folder, "manifest.json"), encoding="utf-8"))
    t = _t_end(folder)
    for name in ("decision", "gains", "metrics", "comparison"):
        path = os.path.join(folder, "report", f"{name}.tex")
        text = open(path, encoding="utf-8").read()
        captions = " ".join(re.findall(r"\\caption\{(.*)\}", text))
        assert manifest["study_hash"] not in captions and "CasADi" not in captions and "dobtune 0" not in captions
        comments = "\n".join(ln for ln in text.splitlines() if ln.startswith("%"))
        assert manifest["study_hash"] in comments
        if "RMS" in text:
            assert f"[0,~{t:g}\\,s]" in text and f"over [0, T], T = {t:g} s" in captions, path
    md = open(os.path.join(folder, "report", "decision.md"), encoding="utf-8").read()
    visible = re.sub(r"<!--.*?-->", "", md, flags=re.S)
    assert manifest["study_hash"] not in visible and manifest["study_hash"] in md
    assert f"acc_rms [0, {t:g} s] [m/s^2]" in md
    side = json.load(open(os.path.join(folder, "report", "decision.csv.json"), encoding="utf-8"))
    assert side["rms_window"] == f"[0, {t:g} s]"


def test_decision_text_fits_100_columns_and_wide_shows_all(folder):
    results = load_results(folder)
    text = decision_text(results)
    assert max(len(ln) for ln in text.splitlines()) <= 100
    wide = decision_text(results, wide=True)
    cols = _json(folder, "decision")["columns"]
    head = wide.splitlines()[0]
    assert all(c in head for c in cols if c not in ("reason", "point", "vs_passive"))
    assert f"RMS over [0, {_t_end(folder):g} s]" in text


def test_columns_presets_of_the_report(folder, tmp_path, capsys):
    """--columns decision: each table keeps only the decision columns it has; --columns all:
    every column (the default)."""
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    full = _json(str(copy), "metrics")["columns"]
    decision = set(_json(str(copy), "decision")["columns"])
    assert cli.main(["report", str(copy), "--columns", "decision", "--jobs", "1"]) == 0
    cols = _json(str(copy), "metrics")["columns"]
    assert set(cols) <= decision | {"reason", "point"} and len(cols) < len(full)
    assert cli.main(["report", str(copy), "--columns", "all", "--jobs", "1"]) == 0
    assert _json(str(copy), "metrics")["columns"] == full
    capsys.readouterr()
    assert cli.main(["report", str(copy), "--columns", "decisions"]) == 2
    assert "expected decision, all, or TABLE=COLUMN" in capsys.readouterr().err


def test_tune_comparison_shows_the_family_gains_and_fits_100_columns(capsys):
    """`tune --controller skyhook --decay-rate 3`: the comparison names c_sky (the default and
    the tuned value), every line at most 100 characters; --columns all --wide shows the c_sky
    column and every metric."""
    argv = ["tune", "--controller", "skyhook", "--decay-rate", "3", "--starts", "0", "--max-iter", "5",
            "--t-end", "1.5"]
    code = cli.main(argv)
    out = capsys.readouterr().out
    assert code in (0, 6)
    table = out.split("comparison under the same limits:")[1]
    assert "skyhook [default]: c_sky = 2000 N s/m" in table
    assert re.search(r"skyhook \[(tuned|unconverged)\]: c_sky = \d+ N s/m", table)
    assert "RMS over [0, 1.5 s]" in table and "vs passive" in table
    assert max(len(ln) for ln in out.splitlines() if not ln.startswith(("status:", "metrics:", "requirements"))) <= 100
    cli.main(argv + ["--columns", "all", "--wide"])
    wide = capsys.readouterr().out.split("comparison under the same limits:")[1]
    assert "c_sky" in wide.splitlines()[1] and "tire_load_rms" in wide.splitlines()[1]


def test_a_tuned_design_the_ideal_loop_refused_says_refused_in_its_metric_cells():
    """A tuning through an implementation whose design the ideal loop refuses (no ideal-loop
    metrics) keeps the tuning's status in its status cell, with the reason as a note, and its
    metric cells say "refused", not the tuning's status ("optimal" there read as a value)."""
    from dobtune.report.columns import display_cell, make_column
    from dobtune.report.rows import IDEAL_REFUSED

    row = {"status": "optimal", "_shown": False, "reason": IDEAL_REFUSED, "acc_rms": None}
    notes = {}
    assert display_cell(row, make_column("acc_rms", "m/s^2", metric=True), "markdown", notes) == "refused"
    assert display_cell(row, make_column("status"), "markdown", notes) == "optimal (1)"
    assert list(notes) == [IDEAL_REFUSED]
    refused = dict(row, status="refused")
    assert display_cell(refused, make_column("acc_rms", "m/s^2", metric=True), "markdown", {}) == "refused"
