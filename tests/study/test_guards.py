"""Size guards (points, samples, point files), report integrity and one-line errors (issue 9)."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time

import pytest

from dobtune import cli
from dobtune.report import ReportProgress
from dobtune.study import count_points, load_study, point_file_bytes, samples
from testkit import BAD_STUDIES_DIR, SHIPPED_STUDIES_DIR

BAD = BAD_STUDIES_DIR
PASSIVE = "name: s\ncontrollers:\n  - {name: passive, type: passive}\n"


def _main(capfd, argv):
    capfd.readouterr()
    code = cli.main(argv)
    return (code,) + capfd.readouterr()


def test_million_point_grid_refused_fast_and_small():
    # a fresh wrapper process, so that its RUSAGE_CHILDREN is the validate process alone
    code = ("import resource, subprocess, sys, time; t = time.perf_counter(); "
            "r = subprocess.run([sys.executable, '-m', 'dobtune', 'validate', sys.argv[1]], "
            "capture_output=True, text=True); "
            "print(r.returncode, time.perf_counter() - t, "
            "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); print(r.stderr, end='')")
    r = subprocess.run([sys.executable, "-c", code, os.path.join(BAD, "too_many_points.yaml")],
                       capture_output=True, text=True, timeout=60)
    head, *err = r.stdout.splitlines()
    rc, seconds, rss_kb = head.split()
    print(f"validate of 10^6 points: exit {rc}, {float(seconds):.2f} s, peak RSS {int(rss_kb) / 1024:.0f} MB")
    assert int(rc) == 2 and len(err) == 1
    assert f"found {10 ** 6} points" in err[0] and "at most 1000 points" in err[0]
    assert int(rss_kb) < 200 * 1024 and float(seconds) < 30


SWEEPS = {
    "grid": ("sweep: {grid: {limits.travel: [0.06, 0.08, 0.1], limits.force: [1500, 2500]}}", 6),
    "zip": ("sweep: {zip: {limits.travel: [0.06, 0.08], limits.force: [1500, 2500]}}", 2),
    "grid x zip x cases": ("sweep: {grid: {limits.travel: [0.06, 0.08]}, zip: {limits.force: [1500, 2500]},"
                           " cases: [{solver.seed: 1}, {solver.seed: 2}, {solver.seed: 3}]}", 12),
}


@pytest.mark.parametrize("kind", SWEEPS)
def test_point_count_matches_the_expansion(tmp_path, kind):
    text, combos = SWEEPS[kind]
    body = ("name: s\nscenarios: [{name: a}, {name: b}]\ncontrollers:\n  - {name: passive, type: passive}\n"
            "  - {name: t, type: backstepping, tune: {}}\n"
            "  - {name: r, type: dobc, coordinates: scaled, tune: {aggregate: mean}}\n" + text + "\n")
    f = tmp_path / "s.yaml"
    f.write_text(body)
    study = load_study(str(f))
    pts = study.points()
    # per combination: passive and t on each of 2 scenarios, r once (robust)
    assert count_points(study.doc) == (len(pts), sum(p.tuned for p in pts)) == (5 * combos, 3 * combos)
    n = len(pts)
    f.write_text(body)
    assert cli.main(["validate", str(f), "--max-points", str(n)]) == 0
    assert cli.main(["validate", str(f), "--max-points", str(n - 1)]) == 2


def test_sample_limit_boundary(tmp_path, capfd):
    f = tmp_path / "s.yaml"
    f.write_text(PASSIVE + "scenarios: [{name: a, t_end: 1.0, dt: 0.001}]\n")
    assert samples(1.0, 0.001) == 1001
    assert _main(capfd, ["validate", str(f), "--max-samples", "1001"])[0] == 0
    code, out, err = _main(capfd, ["validate", str(f), "--max-samples", "1000"])
    assert code == 2 and out == "" and len(err.splitlines()) == 1 and "1001 samples" in err


def test_point_file_estimate_bounds_the_written_file(tmp_path, capfd):
    f = tmp_path / "s.yaml"
    f.write_text(PASSIVE + "scenarios: [{name: a, t_end: 1.0, dt: 0.001}]\n")
    assert _main(capfd, ["run", str(f), "--out", str(tmp_path / "r"), "--quiet"])[0] == 0
    study = load_study(str(f))
    (p,) = study.points()
    actual = os.path.getsize(tmp_path / "r" / "s" / "points" / f"{p.hash}.json")
    estimate = point_file_bytes(study.doc, study.doc["scenarios"][0])
    # an upper bound, and the trajectory part within 3x of the whole written file
    assert actual <= estimate and estimate - 2 ** 20 <= 3 * actual, (actual, estimate)


def test_scheduler_not_an_address_is_one_line(tmp_path, capfd):
    f = tmp_path / "s.yaml"
    f.write_text(PASSIVE)
    code, out, err = _main(capfd, ["run", str(f), "--out", str(tmp_path / "r"), "--scheduler", "notanaddress"])
    assert code == 2 and out == "" and len(err.splitlines()) == 1, err
    assert err.startswith("dobtune: error: --scheduler:") and "notanaddress" in err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("where", ["s", "s/points"])
def test_out_folder_collides_with_a_file(tmp_path, capfd, where):
    f = tmp_path / "s.yaml"
    f.write_text(PASSIVE)
    target = tmp_path / "r" / where
    target.parent.mkdir(parents=True)
    target.write_text("")
    code, out, err = _main(capfd, ["run", str(f), "--out", str(tmp_path / "r")])
    assert code == 2 and out == "" and len(err.splitlines()) == 1, err
    assert err.startswith("dobtune: error: --out:") and str(target) in err


def test_road_type_list_through_set(capfd):
    study = os.path.join(SHIPPED_STUDIES_DIR, "paper_reproduction.yaml")
    code, out, err = _main(capfd, ["validate", study, "--set", "scenarios.bump.road={type: [bump, step]}"])
    assert code == 2 and out == "" and len(err.splitlines()) == 1 and "road.type" in err, err


def _two_points(tmp_path, capfd):
    f = tmp_path / "s.yaml"
    f.write_text(PASSIVE + "scenarios: [{name: a, t_end: 1.0}, {name: b, t_end: 1.5}]\n")
    assert _main(capfd, ["run", str(f), "--out", str(tmp_path / "r"), "--quiet"])[0] == 0
    d = tmp_path / "r" / "s"
    files = [os.path.join(d, e["file"]) for e in json.loads((d / "manifest.json").read_text())["points"]]
    return f, d, files


def test_report_names_missing_and_corrupt_point_files(tmp_path, capfd):
    _, d, (a, b) = _two_points(tmp_path, capfd)
    assert _main(capfd, ["report", str(d)])[0] == 0
    with open(a, "r+") as fh:
        fh.truncate(100)  # corrupt
    code, out, err = _main(capfd, ["report", str(d)])
    assert code == cli.EXIT_INCOMPLETE == 7 and "report:" in out
    assert [ln for ln in err.splitlines() if ln.startswith("dobtune: warning:")][0].startswith(f"dobtune: warning: {a}")
    assert "1 of 2 point file(s)" in err
    os.unlink(b)
    with open(a, "w") as fh:
        json.dump([1, 2], fh)  # valid JSON, not a point
    code, out, err = _main(capfd, ["report", str(d)])
    warn = [ln for ln in err.splitlines() if ln.startswith("dobtune: warning:")]
    assert code == 7 and len(warn) == 2 and a in warn[0] and "corrupt" in warn[0] and b in warn[1]


def test_run_ends_incomplete_when_its_report_is(tmp_path, capfd, monkeypatch):
    f, d, (a, _) = _two_points(tmp_path, capfd)
    from dobtune.study import runner
    real = runner.run_study

    def run_then_corrupt(*args, **kwargs):
        manifest = real(*args, **kwargs)
        with open(a, "w") as fh:
            fh.write("{")
        return manifest

    monkeypatch.setattr(runner, "run_study", run_then_corrupt)
    code, out, err = _main(capfd, ["run", str(f), "--out", str(tmp_path / "r"), "--quiet"])
    assert code == 7 and f"dobtune: warning: {a}" in err


def test_report_progress_after_one_second_then_once_a_second():
    import io
    now = [0.0]
    buf = io.StringIO()
    prog = ReportProgress(buf, clock=lambda: now[0])
    for t in (0.2, 0.9, 1.1, 1.5, 2.05, 2.1, 3.2):
        now[0] = t
        prog("stage", 1, 2)
    # the fake clock: 1.1 (first past 1 s), 2.1 (1 s later), 3.2; not 0.2, 0.9, 1.5, 2.05
    assert [ln.split("elapsed ")[1] for ln in buf.getvalue().splitlines()] == ["1 s", "2 s", "3 s"]


@pytest.mark.parametrize("argv", [
    ["simulate", "--controller", "passive", "--t-end", "100", "--dt", "1e-5"],
    ["tune", "--t-end", "100", "--dt", "1e-5"],
    ["assess", "--t-end", "100", "--dt", "1e-5"],
    ["bound", "--t-end", "3", "--dt", "2e-6"],
])
def test_cli_grid_guard_before_work(argv, capsys):
    """The CLI refuses the grids a study file may not ask for (issue 9: t_end 100, dt 1e-5), with
    one line and exit 2, before building anything: the count in the message is t_end/dt + 1."""
    t0 = time.perf_counter()
    code = cli.main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--dt" in err[0] and "1000000" in err[0]
    t_end, dt = float(argv[argv.index("--t-end") + 1]), float(argv[argv.index("--dt") + 1])
    if argv[0] == "bound":
        dt /= 2
    assert f"{math.floor(t_end / dt) + 1:.4g} samples" in err[0]
    assert time.perf_counter() - t0 < 30  # against hangs only: nothing was simulated


def test_validate_counts_the_tune_initial_start(tmp_path, capfd):
    """`validate`'s prediction counts a tuned point's starts as the tuning runs them:
    solver.starts space-filling, the paper's (or the family's defaults), and one more for
    tune.initial (3 + 1 + 1 for the first controller, 3 + 1 for the second)."""
    f = tmp_path / "s.yaml"
    f.write_text("name: s\nscenarios: [{name: a}]\nsolver: {starts: 3}\ncontrollers:\n"
                 "  - {name: t, type: skyhook, tune: {initial: {c_sky: 1500.0}}}\n"
                 "  - {name: u, type: skyhook, tune: {}}\n")
    code, out, _ = _main(capfd, ["validate", str(f)])
    assert code == 0 and "2 tuning(s) (9 IPOPT starts)" in out
