"""Messages that name the fix (issue 22, item 4): each bad input a new user typed gives one line
saying what was expected and what to type, exit 2; run from a folder outside the repository."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from dobtune import cli

PAPER_CAR = (290.0, 59.0, 16812.0, 190000.0, 1000.0)  # configs/vehicles/paper.yaml, the published car


@pytest.fixture
def outside(tmp_path, monkeypatch):
    """The working directory is an empty folder outside the checkout, as for a new user."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _line(capsys, argv):
    """(exit code, the one stderr line) of ``dobtune ARGV``; stdout must stay empty."""
    code = cli.main(argv)
    cap = capsys.readouterr()
    lines = cap.err.strip("\n").split("\n")
    assert cap.out == "" and len(lines) == 1 and "Traceback" not in cap.err, cap.err
    return code, lines[0]


CASES = [
    # (argv, substrings of the one line: what was expected and what to type)
    (["simulate", "--controller", "dobc", "--gain", "c_sky=1"],
     ["--gain: dobc takes no --gain (c_sky is a gain of skyhook, skyhook-groundhook: add it to --controller, "
      "e.g. --controller skyhook --gain c_sky=1)", "found 'c_sky=1'"]),
    (["simulate", "--controller", "backstepping", "--gain", "k=1"],
     ["backstepping takes no --gain (their gains are --c c1,c2,c3,c4, --lambda l1,l2 and --epsilon e1,e2)"]),
    (["simulate", "--controller", "passive", "--gain", "c_sky=1"],
     ["c_sky is a gain of skyhook, skyhook-groundhook, not of passive (add it: --controller passive,skyhook)"]),
    (["simulate", "--controller", "skyhook", "--gain", "c_skyy=1"],
     ["unknown gain 'c_skyy' (did you mean 'c_sky'?)", "NAME one of c_sky"]),
    (["simulate", "--controller", "passive", "--stationary"],
     ["--stationary: needs a stationary random road: add --road iso8608,road_class=C,speed=20",
      "found no --road"]),
    (["simulate", "--controller", "passive", "--stationary", "--road", "bump"],
     ["add --road iso8608,road_class=C,speed=20", "found --road bump"]),
    (["tune", "--stationary"],
     ["--stationary: needs a stationary random road: add --road iso8608,road_class=C,speed=20",
      "found no --road"]),
    (["simulate", "--controller", "passive", "--implementation", "none.yaml"],
     ["--implementation: the file is missing (and no preset has that name); expected a file or one of "
      "ideal, typical; found 'none.yaml'"]),
    (["simulate", "--controller", "passive", "--implementation", "typcal"],
     ["(did you mean 'typical'?), and the file is missing"]),
    (["simulate", "--controller", "dobcc"],
     ["--controller: unknown controller 'dobcc' (did you mean 'dobc'?)"]),
    (["tune", "--controller", "dobcc"], ["invalid choice: 'dobcc' (did you mean 'dobc'?)"]),
    (["assess", "--controller", "skyhok"], ["invalid choice: 'skyhok' (did you mean 'skyhook'?)"]),
    (["simulate", "--controller", "passive", "--vehicle", "nocar.yaml"],
     ["nocar.yaml: the file is missing; expected an existing vehicle YAML file (or paper"]),
    (["run", "nostudy.yaml"], ["nostudy.yaml: the file is missing; expected a study YAML file"]),
    # a horizon that ends before the bump: the passive car's RMS, the objective's divisor, is 0
    (["tune", "--controller", "skyhook", "--t-end", "0.5"],
     ["--t-end: the passive car's acc_rms on scenario 'nominal' over [0, 0.5] s is 0", "found T = 0.5 s"]),
    (["tune", "--controller", "skyhook", "--t-end", "0.5", "--implementation", "typical"],
     ["--t-end: the passive car's acc_rms on scenario 'nominal' over [0, 0.5] s is 0"]),
]


@pytest.mark.parametrize("argv,says", CASES, ids=[" ".join(a)[:50] for a, _ in CASES])
def test_message_names_the_fix(capsys, outside, argv, says):
    code, line = _line(capsys, argv)
    assert code == 2
    for text in says:
        assert text in line, (text, line)


def test_vehicle_key_did_you_mean(capsys, outside):
    (outside / "car.yaml").write_text("body_mass: 290\nwheel_mass: 59\nspring_stiffnes: 16812\n"
                                      "tire_stiffness: 190000\ndamping: 1000\n")
    code, line = _line(capsys, ["simulate", "--controller", "passive", "--vehicle", "car.yaml"])
    assert code == 2
    assert "car.yaml: spring_stiffnes: unknown key 'spring_stiffnes' (did you mean 'spring_stiffness'?)" in line


def test_sweep_key_did_you_mean_gives_the_full_path(capsys, outside):
    (outside / "s.yaml").write_text("name: s\ncontrollers:\n  - {name: passive, type: passive}\n"
                                    "sweep:\n  grid:\n    limits.travell: [0.06, 0.08]\n")
    code, line = _line(capsys, ["validate", "s.yaml"])
    assert code == 2
    assert "s.yaml:6: sweep.grid.limits.travell: sweep key 'limits.travell' does not exist " \
           "(did you mean 'limits.travel'?)" in line


def _results(root, name):
    """A folder laid out as `dobtune run` leaves it (manifest.json, report/, points/)."""
    d = root / name
    (d / "report").mkdir(parents=True)
    (d / "points").mkdir()
    (d / "manifest.json").write_text("{}")
    return d


def test_report_of_a_folder_without_manifest_points_to_the_results(capsys, outside):
    a, b = _results(outside / "out", "study_a"), _results(outside / "out", "study_b")
    expected = "expected a study results folder (with manifest.json); found "
    code, line = _line(capsys, ["report", str(outside / "out")])
    assert code == 2 and expected + "a results root holding 2 studies: study_a, study_b " \
        f"(type: dobtune report {a})" in line, line
    for sub in ("report", "points"):
        code, line = _line(capsys, ["report", str(b / sub)])
        assert code == 2 and f"found the {sub}/ folder of a study's results (type: dobtune report {b})" in line
    code, line = _line(capsys, ["report", "nothing"])
    assert code == 2 and expected + "nothing: the folder is missing" in line
    (outside / "empty").mkdir()
    code, line = _line(capsys, ["report", "empty"])
    assert code == 2 and "dobtune run STUDY.yaml --out empty writes" in line


def test_default_vehicle_found_from_any_directory(tmp_path):
    """The help's default, configs/vehicles/paper.yaml, and the name paper find the packaged
    car from a folder outside the repository (a subprocess: a new user's `dobtune`), and give
    the same numbers as no --vehicle; a real file of that relative path is still read first."""
    env = dict(os.environ, PYTHONPATH=os.path.dirname(os.path.dirname(cli.__file__)) + os.pathsep
               + os.environ.get("PYTHONPATH", ""))
    out = {}
    for tail in ([], ["--vehicle", "configs/vehicles/paper.yaml"], ["--vehicle", "paper"]):
        proc = subprocess.run([sys.executable, "-m", "dobtune", "simulate", "--controller", "passive",
                               "--t-end", "1", "--json", *tail], cwd=tmp_path, capture_output=True,
                              text=True, timeout=120, env=env)
        assert proc.returncode == 0, proc.stderr
        out[tuple(tail)] = json.loads(proc.stdout)[0]["metrics"]["acc_rms"]
    # the same car and simulation give the same value to rounding; another car's differs by percents
    base = out[()]
    assert all(v == pytest.approx(base, rel=1e-9) for v in out.values()), out


def test_relative_vehicle_path_prefers_the_real_file(outside):
    from dobtune.study.config import load_vehicle, vehicle_path

    (outside / "configs" / "vehicles").mkdir(parents=True)
    (outside / "configs" / "vehicles" / "paper.yaml").write_text(
        "name: heavy\nbody_mass: 400\nwheel_mass: 59\nspring_stiffness: 16812\ntire_stiffness: 190000\n"
        "damping: 1000\n")
    assert vehicle_path("configs/vehicles/paper.yaml") == os.path.join("configs", "vehicles", "paper.yaml")
    assert load_vehicle("configs/vehicles/paper.yaml").Mb == 400.0
    os.remove(outside / "configs" / "vehicles" / "paper.yaml")
    v = load_vehicle("configs/vehicles/paper.yaml")
    assert (v.Mb, v.Mus, v.Ka, v.Kt, v.Ca) == PAPER_CAR


def test_tune_through_an_implementation_takes_every_family(outside):
    """`tune --implementation typical --controller skyhook` once said `--c: expected 4 values;
    found 1: [2000.0]` (exit 2): it tunes c_sky now (one iteration: unconverged, exit 6, or
    optimal, exit 0), no error line, the JSON's gains by the family's name."""
    env = dict(os.environ, PYTHONPATH=os.path.dirname(os.path.dirname(cli.__file__)) + os.pathsep
               + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-m", "dobtune", "tune", "--implementation", "typical", "--controller",
                           "skyhook", "--max-iter", "1", "--starts", "0", "--t-end", "1", "--json"],
                          cwd=outside, capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode in (0, 6), proc.stderr
    assert "error" not in proc.stderr and "expected 4 values" not in proc.stderr, proc.stderr
    out = json.loads(proc.stdout)
    assert out["controller"] == "skyhook" and out["gains"]["c_sky"] > 0 and out["gains"]["c"] is None
    assert out["status"] == ("optimal" if proc.returncode == 0 else "unconverged")
