"""An interrupted report is never taken as whole (issue 22, item 2).

A report folder holds a complete plain report; `dobtune report DIR --figure-size one` is then
stopped by a real SIGINT or SIGTERM at five moments: in the middle of the tables, after the
tables are recorded, in the middle of a figure (its PNG renamed into place, its PDF not yet),
after the first figure is recorded, and just before the README. The child synchronises on
events only: it prints one line on stderr where it stops (tests/stop_at.py: a wrapper round
``os.replace`` or ``Record.add``) and waits in ``signal.pause()``; the test reads that line,
then sends the signal. The report is then run again with other options (or the same), and its folder must be
the folder of one uninterrupted report with those options, made from a copy of the same
results: the same files, the tables and README byte for byte, each figure recorded with the
same key (options and inputs) and of the same size in pixels (one- or two-column width, read
from the PNG), no temporary file left.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys

import pytest

from dobtune.cli import main
from dobtune.report.write import REPORT_RECORD
from testkit import REPO_ROOT, STOP_AT, run_study_file, subprocess_env


@pytest.fixture(scope="module")
def reported(tmp_path_factory, paper_yaml):
    """A results folder of the tiny study with a complete plain report."""
    directory = run_study_file(tmp_path_factory.mktemp("interrupt"), "tiny_plain", vehicle=paper_yaml)["dir"]
    assert main(["report", directory]) == 0
    return directory


_REFERENCES = {}


def _reference(reported, tmp_path_factory, options):
    """The folder of one uninterrupted report with ``options`` over a copy of the results."""
    key = tuple(options)
    if key not in _REFERENCES:
        copy = str(tmp_path_factory.mktemp("reference") / "tiny")
        shutil.copytree(reported, copy)
        assert main(["report", copy, *options]) == 0
        _REFERENCES[key] = copy
    return _REFERENCES[key]


def _interrupted(directory, where, what, signum):
    """`dobtune report DIR --figure-size one` stopped by ``signum`` at (where, what)."""
    env = subprocess_env()
    proc = subprocess.Popen([sys.executable, STOP_AT, where, what, "report", directory, "--figure-size", "one"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO_ROOT)
    try:
        lines = []
        for line in proc.stderr:  # blocks until the child writes: no sleep, no timing
            lines.append(line)
            if line.startswith("STOPPED HERE"):
                break
        assert lines and lines[-1].startswith("STOPPED HERE"), "".join(lines)
        os.kill(proc.pid, signum)
        rest = proc.stderr.read()
        assert proc.wait(timeout=60) == 128 + signum, rest
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert f"dobtune: interrupted by {signal.Signals(signum).name}" in rest


def _png_size(path):
    from PIL import Image

    with Image.open(path) as im:
        return im.size


def _folder(directory):
    """(every file of report/, {table or README: bytes}, {figure: (record key, PNG size)})."""
    folder = os.path.join(directory, "report")
    with open(os.path.join(directory, REPORT_RECORD), encoding="utf-8") as fh:
        record = json.load(fh)["outputs"]
    names = sorted(os.listdir(folder))
    figures = {n: (record[n]["key"], _png_size(os.path.join(folder, n)) if n.endswith(".png") else None)
               for n in names if n.endswith((".png", ".pdf"))}
    texts = {}
    for n in names:
        if n not in figures:
            with open(os.path.join(folder, n), "rb") as fh:
                texts[n] = fh.read()
    return names, texts, figures, sorted(record)


# five moments, each with a signal and the options of the report run after it
MOMENTS = [
    pytest.param("replace", "metrics.md", signal.SIGINT, [], id="in-the-tables-SIGINT"),
    pytest.param("recorded", "1", signal.SIGTERM, [], id="tables-recorded-SIGTERM"),
    pytest.param("replace", "responses_case0_bump.pdf", signal.SIGINT, ["--digits", "3"], id="mid-figure-SIGINT"),
    pytest.param("recorded", "3", signal.SIGTERM, ["--figure-size", "one"], id="first-figure-recorded-SIGTERM"),
    pytest.param("replace", "README.md", signal.SIGTERM, ["--formats", "png"], id="before-readme-SIGTERM"),
]


@pytest.mark.parametrize("where, what, signum, options", MOMENTS)
def test_an_interrupted_report_is_redone_by_the_next(reported, tmp_path, tmp_path_factory, where, what, signum,
                                                     options):
    directory = str(tmp_path / "tiny")
    shutil.copytree(reported, directory)
    _interrupted(directory, where, what, signum)
    assert main(["report", directory, *options]) == 0
    got, want = _folder(directory), _folder(_reference(reported, tmp_path_factory, options))
    assert got[0] == want[0]  # the same files (none left from the interrupted report, no temporary file)
    assert got[1] == want[1]  # the tables, data files and README, byte for byte
    assert got[2] == want[2]  # every figure recorded with the same options and inputs, and of the same size
    assert got[3] == want[3] == sorted(want[0])  # every output recorded complete, nothing else


def test_the_interrupted_report_left_figures_of_both_sizes_unrecorded(reported, tmp_path):
    # the case, checked from the files: after the stop some figures are one column wide
    # and the others two, and only the files written complete are recorded with the new options
    directory = str(tmp_path / "tiny")
    shutil.copytree(reported, directory)
    _interrupted(directory, "replace", "force_case0_bump.png", signal.SIGINT)
    folder = os.path.join(directory, "report")
    widths = {n: _png_size(os.path.join(folder, n))[0] for n in ("responses_case0_bump.png", "force_case0_bump.png")}
    assert widths["responses_case0_bump.png"] == round(3.5 * 300)  # one column, drawn before the stop
    assert widths["force_case0_bump.png"] == round(7.2 * 300)  # two columns, from the first report
    with open(os.path.join(directory, REPORT_RECORD), encoding="utf-8") as fh:
        record = json.load(fh)["outputs"]
    assert record["responses_case0_bump.png"]["options"]["figures"]["size"] == "one"
    assert "force_case0_bump.png" not in record and "README.md" not in record
