"""Running studies (runner.py, `dobtune run`): per-point result files, skip-if-finished, --force,
hashes that follow the values, a real SIGKILL in the middle of a sweep, Ctrl-C, a failing point,
Dask and the process pool against the serial run, progress lines, the manifest.

Results are compared between runs exactly (the same computation must give the same bytes,
timing fields aside) and, for fixed designs, with direct calls of ``evaluate`` (rel 1e-9).
"""
from __future__ import annotations

import datetime as dt
import glob
import json
import os
import platform
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from dobtune import __version__, cli
from dobtune.study import runner
from dobtune.model.design import Gains
from dobtune.errors import InputError, SimulationError
from dobtune.sim.evaluation import evaluate
from dobtune.study.runner import results_dir, run_study
from dobtune.sim.simulate import SimOptions
from dobtune.study import load_study
from dobtune.study.records import without_timing
from dobtune.model.vehicle import Vehicle
from testkit import write_study

METRICS = ("acc_rms", "acc_peak", "body_travel_peak", "susp_travel_peak", "wheel_travel_peak",
           "force_peak", "force_rms", "tire_load_rms")


def _write(path, text):
    path.write_text(text, encoding="utf-8")
    return str(path)


def _read(path):
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def _point_files(study_dir):
    return sorted(glob.glob(os.path.join(study_dir, "points", "*.json")))


def _tmp_files(study_dir):
    return [os.path.join(d, f) for d, _, fs in os.walk(study_dir) for f in fs if f.startswith(".tmp-")]


def _counting(monkeypatch):
    """The labels of the points executed from now on (serial runs call execute_point through the
    module global)."""
    seen = []
    real = runner.execute_point

    def counting(objects, controller, meta, **kwargs):
        seen.append(meta["label"])
        return real(objects, controller, meta, **kwargs)

    monkeypatch.setattr(runner, "execute_point", counting)
    return seen


@pytest.fixture
def calls(monkeypatch):
    return _counting(monkeypatch)


@pytest.fixture
def fast(tmp_path):
    return write_study(tmp_path, "fast")


# =============================================================================================
# Result files, rerun, --force, hashes
# =============================================================================================

def test_point_files_hold_the_point(tmp_path, fast):
    st = load_study(fast)
    man = run_study(st, str(tmp_path / "out"), progress=False)
    d = tmp_path / "out" / "fast"
    assert man["dir"] == str(d) and man["status"] == "complete"
    files = _point_files(d)
    assert sorted(os.path.basename(f)[:-5] for f in files) == sorted(p.hash for p in st.points())
    opts = SimOptions(t_end=1.0)
    for p in st.points():
        doc = _read(d / "points" / f"{p.hash}.json")
        assert doc["hash"] == p.hash and doc["label"] == p.label and doc["case"] == p.case
        assert doc["overrides"] == p.overrides and doc["format"] == 1 and doc["mode"] == "fixed"
        car = Vehicle(Mb=p.overrides["vehicle.body_mass"])
        gains = Gains(eps=(1.0, 1.0)) if p.controller["type"] == "dobc" else None
        ref = evaluate(p.controller["type"], gains, "scaled" if gains else "physical", vehicle=car,
                       options=opts)
        for k in METRICS:
            assert doc["result"]["metrics"][k] == pytest.approx(ref.metrics[k], rel=1e-9, abs=1e-12), k
        assert doc["status"] == "simulated"
        assert doc["seconds"] > 0
    assert os.path.isfile(d / "study.resolved.yaml")
    assert _tmp_files(d) == []


def test_rerun_skips_finished_points(tmp_path, fast, calls, capsys):
    st = load_study(fast)
    out = str(tmp_path / "out")
    run_study(st, out, progress=False)
    assert len(calls) == 4
    files = _point_files(os.path.join(out, "fast"))
    before = {f: (os.stat(f).st_mtime_ns, open(f, "rb").read()) for f in files}
    time.sleep(0.05)
    man = run_study(load_study(fast), out, progress=True)
    err = capsys.readouterr().err
    assert len(calls) == 4  # nothing recomputed
    assert {f: (os.stat(f).st_mtime_ns, open(f, "rb").read()) for f in _point_files(os.path.join(out, "fast"))} == before
    assert err.count(": cached") == 4
    assert [p["status"] for p in man["points"]] == ["simulated"] * 4


def test_force_recomputes_everything(tmp_path, fast, calls, capsys):
    out = str(tmp_path / "out")
    run_study(load_study(fast), out, progress=False)
    first = {f: without_timing(_read(f)) for f in _point_files(os.path.join(out, "fast"))}
    capsys.readouterr()
    code = cli.main(["run", fast, "--out", out, "--force", "--quiet"])
    err = capsys.readouterr().err
    assert code == 0
    assert len(calls) == 8
    assert not any("/4 " in ln for ln in err.splitlines())  # --quiet: no progress lines
    assert {f: without_timing(_read(f)) for f in _point_files(os.path.join(out, "fast"))} == first


def test_changed_value_reruns_only_the_points_it_affects(tmp_path, fast, calls):
    out = str(tmp_path / "out")
    st0 = load_study(fast)
    run_study(st0, out, progress=False)
    assert len(calls) == 4
    # a value no fixed point depends on: nothing reruns
    run_study(load_study(fast, overrides=[("solver.max_iter", 3), ("objective.force_rms", 1.0)]), out,
              progress=False)
    assert len(calls) == 4
    # the fixed dobc's epsilon: exactly its two points rerun
    st1 = load_study(fast, overrides=[("controllers.dobc-scaled.gains.epsilon", [0.5, 0.5])])
    man = run_study(st1, out, progress=False)
    assert sorted(calls[4:]) == sorted(p.label for p in st1.points() if p.controller["name"] == "dobc-scaled")
    h0 = {p.label: p.hash for p in st0.points()}
    h1 = {p.label: p.hash for p in st1.points()}
    for label in h0:
        assert (h0[label] == h1[label]) == label.startswith("passive"), label
    # the new results are the new design's (independent evaluate), the old files are kept
    for p in st1.points():
        doc = _read(os.path.join(out, "fast", "points", f"{p.hash}.json"))
        if p.controller["name"] == "dobc-scaled":
            ref = evaluate("dobc", Gains(eps=(0.5, 0.5)), "scaled",
                           vehicle=Vehicle(Mb=p.overrides["vehicle.body_mass"]), options=SimOptions(t_end=1.0))
            assert doc["result"]["metrics"]["acc_rms"] == pytest.approx(ref.metrics["acc_rms"], rel=1e-9)
            assert doc["result"]["gains"]["epsilon"] == [0.5, 0.5]
    assert len(_point_files(os.path.join(out, "fast"))) == 6
    assert [e["hash"] for e in man["points"]] == [p.hash for p in st1.points()]


def test_corrupt_point_file_is_recomputed(tmp_path, fast, calls):
    out = str(tmp_path / "out")
    st = load_study(fast)
    run_study(st, out, progress=False)
    victim = os.path.join(out, "fast", "points", f"{st.points()[1].hash}.json")
    good = without_timing(_read(victim))
    with open(victim, "r+b") as fh:
        fh.truncate(100)  # as a disk-full or a foreign copy could leave it
    run_study(load_study(fast), out, progress=False)
    assert calls[4:] == [st.points()[1].label]
    assert without_timing(_read(victim)) == good


def test_leftover_temporary_files_are_cleaned(tmp_path, fast):
    """A SIGKILL during atomic_write leaves its mkstemp file (.tmp-XXXX<name>); the next run must
    not leave such partial files behind."""
    out = str(tmp_path / "out")
    st = load_study(fast)
    run_study(st, out, progress=False)
    d = os.path.join(out, "fast")
    h = st.points()[0].hash
    stale = [os.path.join(d, "points", f".tmp-k1ll3d{h}.json"), os.path.join(d, ".tmp-k1ll3dmanifest.json")]
    for s in stale:
        with open(s, "w") as fh:
            fh.write('{"hash": "' + h + '", "status": "simul')  # cut off mid-write
    man = run_study(load_study(fast), out, progress=False)
    assert man["status"] == "complete"
    assert len(_point_files(d)) == 4  # the partial file was never taken for a result
    assert _tmp_files(d) == []


# =============================================================================================
# 4. A real SIGKILL in the middle of a sweep
# =============================================================================================

def _popen(study, out, cwd):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.Popen([sys.executable, "-m", "dobtune", "run", study, "--out", out],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd, env=env,
                            start_new_session=True)


@pytest.mark.slow  # kills and reruns a 9-point study with tunings (about 1-2 min)
def test_sigkill_then_rerun_gives_the_uninterrupted_results(tmp_path):
    study = write_study(tmp_path, "killme")
    n = len(load_study(study).points())
    assert n == 9
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    ref_out, out = str(tmp_path / "ref"), str(tmp_path / "killed")
    ref = _popen(study, ref_out, cwd)  # the uninterrupted run, alongside
    proc = _popen(study, out, cwd)
    pdir = os.path.join(out, "killme", "points")
    deadline = time.monotonic() + 120
    k = 0
    while time.monotonic() < deadline and proc.poll() is None:
        k = len(glob.glob(os.path.join(pdir, "*.json")))
        if k >= 2:
            break
        time.sleep(0.005)
    assert proc.poll() is None, "the run finished before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)  # the run and any tuning workers it started
    proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    done = _point_files(os.path.join(out, "killme"))
    assert 2 <= len(done) < n, len(done)
    # every file present after the kill is a whole result (atomic rename)
    for f in done:
        assert _read(f)["hash"] == os.path.basename(f)[:-5]
    killed_tmp = _tmp_files(os.path.join(out, "killme"))
    man = _read(os.path.join(out, "killme", "manifest.json"))
    assert man["status"] == "running" and man["finished"] is None
    kept = {f: os.stat(f).st_mtime_ns for f in done}

    again = subprocess.run([sys.executable, "-m", "dobtune", "run", study, "--out", out], capture_output=True,
                           text=True, cwd=cwd, env=dict(os.environ, MPLBACKEND="Agg"), timeout=300)
    assert again.returncode == 0, again.stderr
    assert again.stderr.count(": cached") == len(done)
    assert ref.wait(timeout=300) == 0, ref.stderr.read()
    ref.stdout.close()
    ref.stderr.close()

    d, dref = os.path.join(out, "killme"), os.path.join(ref_out, "killme")
    man = _read(os.path.join(d, "manifest.json"))
    hashes = [e["hash"] for e in man["points"]]
    assert len(hashes) == len(set(hashes)) == n
    assert man["status"] == "complete"
    assert all(e["status"] in ("simulated", "optimal", "unconverged", "infeasible", "failed")
               for e in man["points"])
    files = _point_files(d)
    assert sorted(os.path.basename(f)[:-5] for f in files) == sorted(hashes)  # each exactly once
    for f, mtime in kept.items():
        assert os.stat(f).st_mtime_ns == mtime, "a finished point was recomputed"
    # results equal those of the uninterrupted run, timing aside
    for h in hashes:
        a = without_timing(_read(os.path.join(d, "points", f"{h}.json")))
        b = without_timing(_read(os.path.join(dref, "points", f"{h}.json")))
        assert a == b, h
    # no partial files left, whether or not the kill landed inside a write
    assert _tmp_files(d) == [], f"left after the rerun: {_tmp_files(d)} (after the kill: {killed_tmp})"
    assert os.listdir(cwd) == []


# =============================================================================================
# Ctrl-C, failures, exit codes
# =============================================================================================

def test_keyboard_interrupt_exits_130_and_resumes(tmp_path, fast, monkeypatch, capsys):
    out = str(tmp_path / "out")
    real = runner.execute_point
    seen = []

    def interrupted(objects, controller, meta, **kwargs):
        if len(seen) == 2:
            raise KeyboardInterrupt
        seen.append(meta["label"])
        return real(objects, controller, meta, **kwargs)

    monkeypatch.setattr(runner, "execute_point", interrupted)
    code = cli.main(["run", fast, "--out", out])
    err = capsys.readouterr().err
    assert code == 130 and "interrupted" in err
    man = _read(os.path.join(out, "fast", "manifest.json"))
    assert man["status"] == "interrupted" and man["finished"] is not None
    assert [e["status"] for e in man["points"]] == ["simulated", "simulated", "pending", "pending"]
    assert len(_point_files(os.path.join(out, "fast"))) == 2
    monkeypatch.setattr(runner, "execute_point", real)
    again = run_study(load_study(fast), out, progress=False)
    man = _read(os.path.join(out, "fast", "manifest.json"))
    assert again["status"] == "complete"
    assert man["status"] == "complete" and [e["status"] for e in man["points"]] == ["simulated"] * 4


def test_infeasible_tuning_is_a_result_not_a_failure(tmp_path, capsys):
    """A gain cap no backstepping design on this car can meet: no feasible design exists, so the
    point is 'infeasible' (a result of the study, exit 0), never called tuned."""
    study = _write(tmp_path / "fail.yaml", "name: fail\nscenarios: [{name: bump, t_end: 1.0}]\n"
                   "controllers:\n  - {name: passive, type: passive}\n"
                   "  - {name: bt, type: backstepping, tune: {}}\n"
                   "limits: {gain_cap: 1000.0}\nsolver: {starts: 0, max_iter: 3}\n")
    code = cli.main(["run", study, "--out", str(tmp_path / "out"), "--quiet"])
    capsys.readouterr()
    man = _read(tmp_path / "out" / "fail" / "manifest.json")
    assert [e["status"] for e in man["points"]] == ["simulated", "infeasible"]
    assert code == 0
    doc = _read(tmp_path / "out" / "fail" / man["points"][1]["file"])
    assert doc["result"]["metrics"] is None and "not a tuned design" in doc["result"]["message"]


def _flaky(monkeypatch):
    """Make the dobc point of the 270 kg car raise inside execute_point, as a CVODES failure would."""
    real = runner._execute

    def flaky(objects, controller, meta, *args, **kwargs):
        if meta["label"].startswith("dobc-scaled") and meta["overrides"]["vehicle.body_mass"] == 270.0:
            raise SimulationError("CVODES: too much work")
        return real(objects, controller, meta, *args, **kwargs)

    monkeypatch.setattr(runner, "_execute", flaky)
    return real


def test_point_that_raises_is_recorded_and_retried(tmp_path, fast, monkeypatch):
    """An integrator failure in one point is that point's: the other points still run, the
    manifest and the point file say which one failed and why, and the next run retries it."""
    out = str(tmp_path / "out")
    real = _flaky(monkeypatch)
    st = load_study(fast)
    labels = [p.label for p in st.points()]
    bad = labels.index("dobc-scaled bump vehicle.body_mass=270.0")
    man = run_study(st, out, progress=False)
    statuses = [e["status"] for e in man["points"]]
    assert statuses[bad] == "error"
    assert [s for i, s in enumerate(statuses) if i != bad] == ["simulated"] * 3
    assert man["status"] == "complete"
    doc = _read(os.path.join(out, "fast", man["points"][bad]["file"]))
    assert doc["status"] == "error" and "SimulationError: CVODES: too much work" in doc["error"]
    # the next run (integrator fixed) retries that point only
    monkeypatch.setattr(runner, "_execute", real)
    seen = _counting(monkeypatch)
    man = run_study(load_study(fast), out, progress=False)
    assert seen == [labels[bad]]
    assert [e["status"] for e in man["points"]] == ["simulated"] * 4


def test_point_that_raises_exits_5(tmp_path, fast, monkeypatch, capsys):
    """`dobtune run` with a point in error: exit 5 ('a point failed'), not 2 and no traceback."""
    _flaky(monkeypatch)
    code = cli.main(["run", fast, "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 5, err
    assert "Traceback" not in err


# =============================================================================================
# 5. Dask and the process pool give the serial results
# =============================================================================================

DASK_STUDY = """name: dasky
scenarios:
  - name: bump
    t_end: 1.0
controllers:
  - {name: passive, type: passive}
  - {name: bt, type: backstepping, coordinates: physical, tune: {}}
solver: {starts: 0, max_iter: 4}
sweep:
  grid:
    vehicle.body_mass: [270.0, 310.0]
"""


def _metrics_and_gains(study_dir):
    out = {}
    for f in _point_files(study_dir):
        d = _read(f)
        out[d["hash"]] = (d["status"], d["result"]["metrics"], d["result"]["gains"])
    return out


def _assert_same(a, b, rtol=1e-12):
    assert set(a) == set(b)
    for h in a:
        (sa, ma, ga), (sb, mb, gb) = a[h], b[h]
        assert sa == sb
        assert ga == gb or all(np.allclose(ga[k], gb[k], rtol=rtol, atol=0) for k in ga if ga[k])
        for k in METRICS:
            assert ma[k] == pytest.approx(mb[k], rel=rtol, abs=0), (h, k)


def test_dask_local_cluster_matches_serial(tmp_path):
    distributed = pytest.importorskip("distributed")
    study = load_study(_write(tmp_path / "dask.yaml", DASK_STUDY))
    assert len(study.points()) == 4
    run_study(study, str(tmp_path / "serial"), progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        man = run_study(load_study(_write(tmp_path / "dask.yaml", DASK_STUDY)), str(tmp_path / "dask"),
                        scheduler=client, progress=False)
        # both workers took part
        assert len(client.scheduler_info()["workers"]) == 2
    assert man["status"] == "complete"
    assert [e["status"] for e in man["points"]] != ["pending"] * 4
    a = _metrics_and_gains(tmp_path / "serial" / "dasky")
    b = _metrics_and_gains(tmp_path / "dask" / "dasky")
    _assert_same(a, b)
    assert {s for s, _, _ in a.values()} <= {"simulated", "optimal", "unconverged", "infeasible", "failed"}


def test_process_pool_matches_serial(tmp_path, fast):
    run_study(load_study(fast), str(tmp_path / "serial"), progress=False)
    man = run_study(load_study(fast), str(tmp_path / "pool"), jobs=2, progress=False)
    assert man["status"] == "complete"
    a = {os.path.basename(f): without_timing(_read(f)) for f in _point_files(tmp_path / "serial" / "fast")}
    b = {os.path.basename(f): without_timing(_read(f)) for f in _point_files(tmp_path / "pool" / "fast")}
    assert a == b


# =============================================================================================
# 8. Progress, 9. manifest, results folder
# =============================================================================================

def test_progress_line_per_point(tmp_path, fast):
    env = dict(os.environ, MPLBACKEND="Agg")
    argv = [sys.executable, "-m", "dobtune", "run", fast, "--out", str(tmp_path / "out")]
    r = subprocess.run(argv, capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    st = load_study(fast)
    labels = [p.label for p in st.points()]
    lines = [ln for ln in r.stderr.splitlines() if "/4 " in ln]
    assert len(lines) == 4, r.stderr
    for k, (ln, label) in enumerate(zip(lines, labels), 1):
        assert f" {k}/4 {label}: simulated" in ln, ln
        assert "elapsed" in ln and "ETA" in ln


def test_progress_says_cached_on_rerun(tmp_path, fast, capsys):
    out = str(tmp_path / "out")
    run_study(load_study(fast), out, progress=False)
    st = load_study(fast)
    run_study(st, out, progress=True)
    err = capsys.readouterr().err
    assert [ln.split("] ", 1)[1] .split("  elapsed")[0] for ln in err.splitlines() if "/4 " in ln] == \
        [f"{k}/4 {p.label}: cached" for k, p in enumerate(st.points(), 1)]


def test_manifest_contents(tmp_path):
    import casadi
    text = ("name: mani\nscenarios: [{name: bump, t_end: 1.0}]\ncontrollers:\n"
            "  - {name: passive, type: passive}\n  - {name: bt, type: backstepping, tune: {}}\n"
            "solver: {starts: 0, max_iter: 3}\nsweep:\n  cases:\n    - {solver.seed: 3, limits.travel: 0.07}\n"
            "    - {solver.seed: 7, limits.travel: 0.09}\n")
    path = _write(tmp_path / "mani.yaml", text)
    st = load_study(path)
    t0 = dt.datetime.now(dt.timezone.utc).replace(microsecond=0)
    man = run_study(st, str(tmp_path / "out"), progress=False)
    t1 = dt.datetime.now(dt.timezone.utc)
    disk = _read(tmp_path / "out" / "mani" / "manifest.json")
    assert {k: v for k, v in man.items() if k != "dir"} == disk
    assert disk["dobtune"] == __version__
    assert disk["casadi"] == casadi.__version__
    assert disk["numpy"] == np.__version__
    assert disk["python"] == platform.python_version()
    assert disk["study"] == "mani" and disk["source"] == os.path.abspath(path)
    assert disk["study_hash"] == st.hash() and len(disk["study_hash"]) == 16
    assert disk["seeds"] == [3, 7]
    started = dt.datetime.fromisoformat(disk["started"])
    finished = dt.datetime.fromisoformat(disk["finished"])
    assert t0 <= started <= finished <= t1
    assert disk["status"] == "complete"
    assert "git_commit" in disk
    # one entry per point, in point order, with the status its file holds
    assert [e["hash"] for e in disk["points"]] == [p.hash for p in st.points()]
    assert [e["label"] for e in disk["points"]] == [p.label for p in st.points()]
    for e in disk["points"]:
        assert e["file"] == f"points/{e['hash']}.json"
        assert _read(tmp_path / "out" / "mani" / e["file"])["status"] == e["status"]
    sts = [e["status"] for e in disk["points"]]
    assert sts[0] == sts[2] == "simulated" and sts[1] in ("optimal", "unconverged", "infeasible", "failed")


def test_manifest_with_points_sharing_a_hash(tmp_path, capsys):
    """A seed sweep does not change a passive point: two points, one computation. The manifest
    must still say that both are finished, and the progress must reach 2/2."""
    path = _write(tmp_path / "dup.yaml", "name: dup\nscenarios: [{name: bump, t_end: 1.0}]\n"
                  "controllers:\n  - {name: passive, type: passive}\nsweep:\n  grid: {solver.seed: [0, 1]}\n")
    st = load_study(path)
    assert len(st.points()) == 2 and st.points()[0].hash == st.points()[1].hash
    man = run_study(st, str(tmp_path / "out"), progress=True)
    err = capsys.readouterr().err
    assert man["status"] == "complete"
    assert [e["status"] for e in man["points"]] == ["simulated", "simulated"]
    assert " 2/2 " in err


def test_results_folder_cannot_escape_the_root(tmp_path):
    root = tmp_path / "results"
    root.mkdir()
    assert results_dir(str(root), "ok") == str(root / "ok")
    for bad in ("../evil", "/tmp/x", "a/b", "..", "."):
        with pytest.raises(InputError):
            results_dir(str(root), bad)
    # a symlink named like the study that points elsewhere is refused too, and nothing is written
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    os.symlink(elsewhere, root / "linked")
    with pytest.raises(InputError):
        results_dir(str(root), "linked")
    st = load_study(_write(tmp_path / "l.yaml", "name: linked\nscenarios: [{name: bump, t_end: 0.5}]\n"
                           "controllers:\n  - {name: passive, type: passive}\n"))
    with pytest.raises(InputError):
        run_study(st, str(root), progress=False)
    assert os.listdir(elsewhere) == []


# =============================================================================================
# Progress: ETA without cached points, a line per finished start inside tuned points
# =============================================================================================

class _FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_progress_eta_excludes_cached_points():
    """6 points, 2 cached (read in 1 s), then computed points finishing at 10 s and 30 s after
    the cache was read: the rate is the computed points' mean time (10 s, then 15 s), times the
    points left (3, then 2): ETA 30 s, then 30 s. Counting the cached points as done work would
    give 11/3*3 = 11 s and 31/4*2 = 15.5 s."""
    import io

    clock, out = _FakeClock(), io.StringIO()
    bar = runner.Progress(6, stream=out, clock=clock)
    assert bar.eta() is None  # nothing computed yet
    clock.t += 0.5
    bar.update("a", "simulated", skipped=True)
    clock.t += 0.5
    bar.update("b", "simulated", skipped=True)
    assert bar.eta() is None
    clock.t += 10.0
    bar.update("c", "optimal")
    assert bar.eta() == pytest.approx(10.0 / 1 * 3, rel=1e-12)
    clock.t += 20.0
    bar.update("d", "optimal")
    assert bar.eta() == pytest.approx(30.0 / 2 * 2, rel=1e-12)
    lines = out.getvalue().splitlines()
    assert [ln.split("ETA ")[1] for ln in lines] == ["? s", "? s", "30 s", "30 s"]
    assert "elapsed 31 s" in lines[-1]  # elapsed counts everything (cache reading included)
    clock.t += 15.0
    bar.update("e", "optimal")
    bar.update("f", "optimal")
    assert bar.eta() == 0.0


def test_progress_line_per_finished_start_inside_tuned_points(tmp_path, capsys, monkeypatch):
    """A study with one tuned point run serially with jobs=2: one line per finished start
    (count = the starts in the point's result; objective and seconds as stored), and the point's
    tuning gets the 2 processes for its starts (the docs' per-point parallelism)."""
    import dobtune.tune as tune_mod

    seen = []
    real = tune_mod.tune

    def spy(problem, settings=None, *a, **kw):
        seen.append(settings.jobs)
        return real(problem, settings, *a, **kw)

    monkeypatch.setattr(tune_mod, "tune", spy)
    text = ("name: starts\nscenarios: [{name: bump, t_end: 1.0}]\ncontrollers:\n"
            "  - {name: bt, type: backstepping, coordinates: physical, tune: {}}\n"
            "solver: {starts: 2, max_iter: 3}\noutputs: {figures: []}\n")
    man = run_study(load_study(_write(tmp_path / "starts.yaml", text)), str(tmp_path / "out"), jobs=2)
    err = capsys.readouterr().err
    doc = _read(os.path.join(man["dir"], man["points"][0]["file"]))
    starts = doc["result"]["starts"]
    lines = [ln for ln in err.splitlines() if "bt bump: start " in ln]
    assert len(lines) == len(starts) == 3, err
    for k, ln in enumerate(lines, 1):
        assert f"start {k} of 3 done" in ln, ln
    # each line is one stored start: status, objective (5 digits) and seconds (0.1 s)
    printed = []
    for ln in lines:
        status, rest = ln.split("done: ")[1].split(", objective ")
        obj, secs = rest.split(", ")
        printed.append((status, float(obj), float(secs[:-2])))
    for s in starts:
        match = [p for p in printed if p[0] == s["status"] and p[1] == pytest.approx(s["objective"], rel=1e-4)
                 and abs(p[2] - s["seconds"]) <= 0.051]
        assert match, (s, printed)
    assert seen == [2]


def test_comfort_weighting_gives_a_tuned_point_its_wk_rms(tmp_path):
    """A study's comfort_weighting reports acc_wk_rms for tuned points too, not only for fixed
    ones (the benchmark's tuned rows showed none): the tuned passive car's value equals the Wk
    RMS of the same spring and damper simulated as a fixed design with the Wk filter (1e-6)."""
    f = _write(tmp_path / "wk.yaml", """name: wk
comfort_weighting: true
scenarios: [{name: bump, t_end: 1.0}]
controllers:
  - {name: passive-tuned, type: passive, tune: {}}
solver: {starts: 0, max_iter: 15}
""")
    man = run_study(load_study(f), str(tmp_path / "out"), progress=False)
    (entry,) = man["points"]
    with open(os.path.join(man["dir"], entry["file"]), encoding="utf-8") as fh:
        res = json.load(fh)["result"]
    gains = {k: v for k, v in res["gains"].items() if v is not None}  # beside the null c, lambda, epsilon
    from dobtune.model.design import CONTROLLERS
    fam = CONTROLLERS["passive"]
    ev = evaluate("passive", fam.gains_from_mapping(gains), options=SimOptions(t_end=1.0), weighting="wk")
    assert res["metrics"]["acc_wk_rms"] == pytest.approx(ev.metrics["acc_wk_rms"], rel=1e-6)
    assert res["metrics"]["acc_rms"] == pytest.approx(ev.metrics["acc_rms"], rel=1e-6)
