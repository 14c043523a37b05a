"""Checks of a report's tables shared by the report tests (not a test module): every tabular
fits its width by the rule of report/latex.py (no one-design part), every header is a label,
every CSV loads into its JSON rows, the formats hold the same rows, every .tex compiles
(pdflatex, where installed) and every design is named alike in every table.

Used by tests/report/test_report_tables.py (the tiny and the paper study, the shipped studies)
and tests/report/test_benchmark_report.py (the benchmark's bound and stationary tables).
"""
from __future__ import annotations

import csv
import glob
import json
import math
import os
import re
import shutil
import subprocess

import yaml

from dobtune.report import latex as L
from testkit import read_json, read_points


TABLES = ("decision", "gains", "metrics", "comparison", "robust", "bound", "stationary")


PDFLATEX = shutil.which("pdflatex")


#: LaTeX's \columnwidth and \textwidth of the test document (twocolumn, a4paper, 10pt), pt
DOC_WIDTHS = {"table": 221.5, "table*": 452.97}
#: the design size (pt) of the sub- and superscripts of each table font in a 10 pt class (size10.clo)
FONT_SCRIPT_PT = {"normalsize": 7, "small": 6, "footnotesize": 6}


def _tex_files(reports):
    return sorted(f for d in reports.values() for f in glob.glob(os.path.join(d, "report", "*.tex")))


def set_study(directory, edit):
    path = os.path.join(directory, "study.resolved.yaml")
    with open(path, encoding="utf-8") as fh:
        doc = yaml.safe_load(fh)
    edit(doc)
    with open(path, "w", encoding="utf-8") as fh:
        yaml.safe_dump(doc, fh)


def floats(text, marks=None):
    """[(environment, font command, spec, header cells, body rows)] of every float in ``text``;
    ``marks`` (a list) gets, per float, whether it is transposed (designs as columns)."""
    out, transposed = [], marks if marks is not None else []
    for m in re.finditer(r"\\begin\{(table\*?)\}(.*?)\\end\{\1\}", text, re.S):
        env, inner = m.group(1), m.group(2)
        font = re.findall(r"^\\(normalsize|small|footnotesize|scriptsize|tiny)\s*$", inner, re.M)
        t = re.search(r"\\begin\{tabular\}\{([lrc]+)\}(.*?)\\end\{tabular\}", inner, re.S)
        assert t, "a float without a tabular"
        lines = [ln.strip() for ln in t.group(2).splitlines()]
        rows = [re.split(r"(?<!\\)&", ln[:-2]) for ln in lines if ln.endswith("\\\\")]
        rows = [[c.strip() for c in r] for r in rows]
        assert all(len(r) == len(t.group(1)) for r in rows)
        out.append((env, font, t.group(1), rows[0], rows[1:]))
        transposed.append("% transposed" in inner)
    return out


def unbreak(cell):
    """A transposed design's name cells joined where they break after a hyphen (skyhook- /
    groundhook in a stacked header)."""
    return cell.replace("-\\\\\\relax ", "-")


def tabcolseps(text):
    """The \\tabcolsep (pt) each float of ``text`` sets, in order."""
    return [float(m.group(1)) for m in re.finditer(r"\\setlength\{\\tabcolsep\}\{([\d.]+)pt\}", text)]


def fits(text):
    """Assert every tabular of ``text`` fits its float's width by the rule: each column as wide
    as its longest cell at the float's font size plus 2*tabcolsep (the float's own), summed."""
    assert "\\resizebox" not in text and "\\scalebox" not in text
    fl = floats(text)
    assert fl and len(tabcolseps(text)) == len(fl)
    for (env, font, spec, head, body), sep in zip(fl, tabcolseps(text)):
        assert font and font[0] in ("normalsize", "small", "footnotesize"), font
        assert sep >= 3.0  # half of LaTeX's default; booktabs tables are set at 3-6 pt
        total = sum(max(L.text_width(c, font[0]) for c in col) + 2 * sep
                    for col in zip(head, *body))
        limit = L.WIDTHS["column"] if env == "table" else L.WIDTHS["page"]
        assert total <= limit, (env, total, limit)
    return fl


def check_fits(reports):
    """Every tabular of every report in ``reports`` fits its float by the width rule, and no
    float of a table of several designs shows only one (a body row, or a transposed column)."""
    for f in _tex_files(reports):
        with open(f, encoding="utf-8") as fh:
            text = fh.read()
        fits(text)
        designs = len(read_json(f[:-len(".tex")] + ".json")["rows"])
        marks = []
        for (env, font, spec, head, body), tr in zip(floats(text, marks), marks):
            shown = len(head) - 1 if tr else len(body)
            assert designs < 2 or shown >= 2, (f, shown, designs)


#: a raw key outside math: an escaped underscore, or a dotted path (a letter on both sides)
_RAW = re.compile(r"\\_|[A-Za-z]\.[A-Za-z]")


def latex_headers(text):
    """Every header cell of every float in ``text``: a split part's header row; a transposed
    part's first header (the names of the label fields) and its first column (the fields)."""
    out, marks = [], []
    for (env, font, spec, head, body), tr in zip(floats(text, marks), marks):
        out += [head[0]] + [b[0] for b in body] if tr else head
    return out


def raw_headers(headers):
    """The headers that show a raw key (math, a symbol's subscripts, is left out)."""
    return [h for h in headers if _RAW.search(re.sub(r"\$[^$]*\$", "", h))]


def check_headers(reports):
    """Every header of every table of every report in ``reports`` is a label: no escaped
    underscore or dotted key outside math; returns how many were read."""
    headers = [h for f in _tex_files(reports) for h in latex_headers(open(f, encoding="utf-8").read())]
    assert headers and raw_headers(headers) == []
    return len(headers)


def pdflatex_log(folder, body):
    doc = ("\\pdfobjcompresslevel=0\n\\documentclass[twocolumn,a4paper,10pt]{article}\n"
           "\\usepackage{booktabs}\n\\begin{document}\n" + body + "\n\\end{document}\n")
    (folder / "doc.tex").write_text(doc, encoding="utf-8")
    out = subprocess.run([PDFLATEX, "-interaction=nonstopmode", "-halt-on-error", "doc.tex"], cwd=folder,
                         capture_output=True, text=True, timeout=300)
    log = (folder / "doc.log").read_text(encoding="latin-1")
    assert out.returncode == 0, log[-3000:]
    pdf = folder / "doc.pdf"
    return log, pdf.read_bytes() if pdf.exists() else b""


def check_compiles(reports, tmp_path):
    """Every .tex in a two-column article with booktabs: it compiles, the log has no 'Overfull',
    LaTeX's own width of each table is within its float's width, and every font in the PDF is
    a Computer Modern of design size 7 pt or more (a table at 10 pt, its sub- and superscripts
    7 pt), or 6 pt where a table is set at 9 or 8 pt (the scripts LaTeX's 10 pt class gives
    \\small and \\footnotesize)."""
    files = _tex_files(reports)
    body = ["\\newlength\\tw"]
    smallest = min((FONT_SCRIPT_PT[fl[1][0]] for f in files for fl in floats(open(f, encoding="utf-8").read())),
                   default=7)
    for k, f in enumerate(files):
        text = open(f, encoding="utf-8").read()
        body.append(f"\\input{{{f}}}\\clearpage")
        for j, ((env, font, spec, head, rows), sep) in enumerate(zip(floats(text), tabcolseps(text))):
            tab = "\n".join(["\\begin{tabular}{" + spec + "}"] + [" & ".join(r) + " \\\\" for r in [head] + rows]
                            + ["\\end{tabular}"])
            body.append(f"\\settowidth{{\\tw}}{{\\{font[0]}\\setlength{{\\tabcolsep}}{{{sep:g}pt}}{tab}}}"
                        f"\\typeout{{WIDTH {k} {j} {env} \\the\\tw}}")
    log, pdf = pdflatex_log(tmp_path, "\n".join(body))
    assert "Overfull" not in log and "Float too large" not in log
    widths = re.findall(r"WIDTH (\d+) (\d+) (table\*?) ([\d.]+)pt", log)
    assert len(widths) == sum(len(floats(open(f).read())) for f in files)
    for k, j, env, w in widths:
        assert float(w) <= DOC_WIDTHS[env], (files[int(k)], j, w)
    fonts = set(re.findall(rb"/BaseFont\s*/[A-Z]{6}\+([A-Za-z]+?)(\d+)", pdf))
    assert fonts
    assert all(int(size) >= smallest for _, size in fonts), (fonts, smallest)


def check_estimates(reports, tmp_path):
    """Every cell of every report table, measured by pdflatex at its font size: the estimate is
    at least LaTeX's width and at most 40% (+3 pt) above it."""
    cells = set()
    for f in _tex_files(reports):
        for env, font, spec, head, rows in floats(open(f, encoding="utf-8").read()):
            cells |= {(font[0], c) for c in head + [x for r in rows for x in r] if c}
    cells = sorted(cells)
    body = ["\\newlength\\tw"] + [f"\\settowidth{{\\tw}}{{\\{font} {c}}}\\typeout{{CELL {i} \\the\\tw}}"
                                  for i, (font, c) in enumerate(cells)]
    log, _ = pdflatex_log(tmp_path, "\n".join(body))
    got = {int(i): float(w) for i, w in re.findall(r"CELL (\d+) ([\d.]+)pt", log)}
    assert len(got) == len(cells)
    for i, (font, c) in enumerate(cells):
        est = L.text_width(c, font)
        assert got[i] <= est <= 1.4 * got[i] + 3.0, (c, font, est, got[i])


def _csv_value(cell, value):
    """A CSV cell against the JSON table's value: exact for numbers (full precision)."""
    if value is None:
        return cell == ""
    if isinstance(value, bool):
        return cell == ("true" if value else "false")
    if value == "inf":
        return cell == "inf"
    if isinstance(value, (int, float)):
        return float(cell) == float(value)
    if isinstance(value, (dict, list)):  # plain text, never JSON: 'c1 c2 lower; q upper', 'a; b', 'none'
        if cell.startswith(("{", "[")):
            return False
        parts = [f"{k}" for k in value] + ([str(v) for v in value.values()] if isinstance(value, dict) else [])
        return all(p in cell for p in parts) and (value or cell == "none")
    return cell == str(value)


def _report_tables(reports):
    for d in reports.values():
        for name in TABLES:
            path = os.path.join(d, "report", f"{name}.json")
            if os.path.exists(path):
                yield d, name, read_json(path)


def check_csv(reports):
    """Every CSV of ``reports`` read by csv.reader (and pandas) holds its JSON table's rows;
    returns how many tables were read."""
    manifest_keys = ("study", "study_hash", "dobtune", "casadi", "git_commit")
    n = 0
    for d, name, doc in _report_tables(reports):
        path = os.path.join(d, "report", f"{name}.csv")
        with open(path, newline="", encoding="utf-8") as fh:
            text = fh.read()
        assert not any(ln.startswith("#") for ln in text.splitlines())
        with open(path, newline="", encoding="utf-8") as fh:
            header, *rows = list(csv.reader(fh))
        side = read_json(path + ".json")
        manifest = read_json(os.path.join(d, "manifest.json"))
        assert {k: side[k] for k in manifest_keys} == {k: manifest[k] for k in manifest_keys}
        assert side["columns"] == doc["columns"] and side["header"] == header and side["rows"] == len(rows)
        assert len(header) == len(doc["columns"])
        assert len(rows) == len(doc["rows"])
        for row, want in zip(rows, doc["rows"]):
            for cell, key in zip(row, doc["columns"]):
                assert _csv_value(cell, want[key]), (name, key, cell, want[key])
        try:
            import pandas
        except ImportError:
            pandas = None
        if pandas is not None:
            frame = pandas.read_csv(path)
            assert list(frame.columns) == header and len(frame) == len(doc["rows"])
        n += 1
    return n


def close_to_digits(text, value, digits):
    """A Markdown/LaTeX number cell is the JSON value to ``digits`` significant digits."""
    t = text.replace("$", "").replace("\\times10^", "e").replace("{", "").replace("}", "")
    if t.endswith("%"):  # a margin in whole percent (the decision table): rounded to 0.5 point
        return abs(float(t.rstrip("%").rstrip("\\")) - 100 * value) <= 0.5 + 1e-9
    got = float(t)
    return math.isclose(got, value, rel_tol=0.51 * 10 ** (1 - digits), abs_tol=1e-300)


def md_table(path):
    lines = [ln for ln in open(path, encoding="utf-8").read().splitlines() if ln.startswith("|")]
    cells = [[c.strip() for c in re.split(r"(?<!\\)\|", ln.strip())[1:-1]] for ln in lines]
    return cells[0], cells[2:]


def _latex_grid(path, keys):
    """The LaTeX table reassembled: {row number: {column header: cell}} over every part (split or
    transposed), matching rows by their order."""
    grid = {}
    offset = {}
    marks = []
    for (env, font, spec, head, body), tr in zip(floats(open(path, encoding="utf-8").read(), marks), marks):
        if tr:  # transposed: columns are rows (the parts of one group of designs share a header)
            key = ("t",) + tuple(head)
            if key not in offset:
                offset[key] = offset.get("t", 0)
                offset["t"] = offset[key] + len(head) - 1
            start = offset[key]
            for j in range(1, len(head)):
                grid.setdefault(start + j - 1, {}).update({b[0]: b[j] for b in body}, _design=head[j])
        else:
            key = tuple(head)
            start = offset.get(key, 0)
            for i, b in enumerate(body):
                grid.setdefault(start + i, {}).update(dict(zip(head, b)))
            offset[key] = start + len(body)
    return grid


def check_same_rows(reports):
    """JSON (full precision) is the reference: Markdown and LaTeX show the same rows in the same
    order, the same columns and the same numbers to 4 significant digits; hidden metrics say
    the status; a keyed LaTeX cell (L1, ...) is in the legend under its table with the JSON's
    text."""
    from dobtune.report import latex_escape

    for d, name, doc in _report_tables(reports):
        cols = [c for c in doc["columns"] if c not in ("reason", "point")]
        header, md_rows = md_table(os.path.join(d, "report", f"{name}.md"))
        assert len(header) == len(cols) and len(md_rows) == len(doc["rows"])
        grid = _latex_grid(os.path.join(d, "report", f"{name}.tex"), cols)
        with open(os.path.join(d, "report", f"{name}.tex"), encoding="utf-8") as fh:
            tex_text = fh.read()
        assert sorted(grid) == list(range(len(doc["rows"])))
        for k, want in enumerate(doc["rows"]):
            for j, key in enumerate(cols):
                v, md = want[key], md_rows[k][j]
                if isinstance(v, (int, float)) and not isinstance(v, bool):
                    assert close_to_digits(md, v, 4), (name, key, md, v)
                elif v is None:
                    assert md == "-" or md.startswith(want["status"]), (name, key, md)
                elif isinstance(v, str):
                    assert md.startswith(v.replace("|", "\\|")), (name, key, md, v)
            tex = {key: unbreak(c) for key, c in grid[k].items()}
            if "_design" not in tex:
                assert len(tex) == len(cols), (name, k, list(tex))
            assert any(latex_escape(want["controller"]) in c for c in tex.values())
            # a margin whose head carries its unit [%] (the decision table's abbreviated heads)
            cells = [c + "\\%" if name == "decision" and "[\\%]" in k2 and re.fullmatch(r"\$?-?\d+\$?", c) else c
                     for k2, c in tex.items() if k2 != "_design"]
            cells += re.split(r"\\\\\\relax ", tex.get("_design", "").replace("\\shortstack{", "")[:-1])
            tex_nums = [c for c in cells if re.fullmatch(r"\$?-?[\d.]+(\\times10\^\{-?\d+\})?\$?(\\%)?", c)]
            for v in (want[c] for c in cols):
                if isinstance(v, float) and v != 0:
                    assert any(close_to_digits(c, v, 4) for c in tex_nums), (name, k, v, tex_nums)
            keyed = [c for c in cells if re.fullmatch(r"L\d+", c)]
            assert len(keyed) == (1 if want.get("limits") else 0), (name, k, keyed)
            for c in keyed:  # the legend under the table gives the JSON's text
                assert f"\n{c}: {latex_escape(want['limits'])}\\par" in tex_text, (name, c, want["limits"])


#: the cells that name a design (design_fields), besides the point and the swept keys (no sweep:
#: no case column, None)
_NAME = ("case", "scenario", "controller", "type", "coordinates", "source")


def manifest_entries(directory, point):
    """The manifest's entries of stored point ``point`` (one per case that shares it)."""
    with open(os.path.join(directory, "manifest.json")) as fh:
        return [e for e in json.load(fh)["points"] if e["hash"] == point]


def check_design_names(directory):
    """Every design (a point's tuned or fixed design, or the published gains beside it) has the
    same name cells in every table of the report in ``directory`` that shows it; the stationary
    table names the same set of designs as the gains table's shown ones, the bound table some
    of its tuned ones (the references aside); the names say what the point files say (the
    source: the tuning's outcome, independently typed here). Returns ({table: {(key, name)}},
    {hash: point file})."""
    stored = read_points(directory)
    names, sets = {}, {}
    for table in ("gains", "metrics", "comparison", "bound", "stationary"):
        path = os.path.join(directory, "report", f"{table}.json")
        sets[table] = set()
        for r in (json.load(open(path)) if os.path.exists(path) else {"rows": []})["rows"]:
            if r["source"] in ("bound", "reference"):
                continue
            key = (r["point"], r["source"] == "paper", r.get("case"))  # a point may serve several cases
            name = tuple(r.get(k) for k in _NAME)
            names.setdefault(key, set()).add(name)
            sets[table].add((key, name))
    assert all(len(v) == 1 for v in names.values()), {k: v for k, v in names.items() if len(v) > 1}
    designs = {x for x in sets["gains"] if not x[0][1]}
    shown = {x for x in designs if stored[x[0][0]]["status"] in ("simulated", "optimal", "unconverged", "infeasible")}
    if sets["stationary"]:  # a point shared by several cases once: the same design on the same road
        assert {x[0][:2] for x in sets["stationary"]} == {x[0][:2] for x in shown} and sets["stationary"] <= shown
    assert sets["bound"] <= {x for x in designs if stored[x[0][0]]["mode"] == "tuned"}
    assert sets["metrics"] == sets["gains"] and sets["comparison"] <= sets["gains"]
    tuned_source = {"optimal": "tuned", "unconverged": "unconverged", "infeasible": "least-violating",
                    "failed": "unverified"}
    for (h, paper, _), ((case, scen, ctrl, kind, coords, source),) in names.items():
        d = stored[h]
        assert (scen, ctrl, kind) == (d["scenario"], d["controller"], d["controller_type"])
        # 'all': a design refused alike in every case of a sweep, shown once (issue 22)
        assert case is None or case == "all" or case in [e["case"] for e in manifest_entries(directory, h)]
        assert source == ("paper" if paper else "fixed" if d["mode"] == "fixed" else
                          tuned_source.get(d["status"], "not tuned"))
    return sets, stored
