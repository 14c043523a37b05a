"""Cache keys from file content (issue 9, part 2): a point's hash covers the bytes of every CSV
road it reads and the values of the vehicle file, so editing one recomputes exactly the points
that read it, and the stored results record the sha256 of every input file used.

References: hashlib.sha256 of the files' bytes as written by the test; the recomputed point's
metrics against a direct ``evaluate`` on the edited file (rel 1e-9); which points ran, from the
runner's own progress lines ('simulated' vs 'cached') and the point files' bytes (a cached point's
file is not rewritten).
"""
from __future__ import annotations

import hashlib
import json
import os

import numpy as np
import pytest

from dobtune.sim.evaluation import evaluate
from dobtune.model.road import read_road_csv
from dobtune.study.runner import run_study
from dobtune.sim.simulate import SimOptions
from dobtune.study import load_study
from dobtune.model.vehicle import Vehicle

STUDY = """name: files
vehicle: {vehicle}
scenarios:
  - {{name: road_a, t_end: 1.0, road: {{type: csv, file: roads/a.csv}}}}
  - {{name: road_b, t_end: 1.0, road: {{type: csv, file: roads/b.csv}}}}
  - {{name: bump, t_end: 1.0}}
controllers:
  - {{name: passive, type: passive}}
"""

CAR = """# the published car
name: testcar
body_mass: {mb}
wheel_mass: 59.0
spring_stiffness: 16812.0
tire_stiffness: 190000.0
damping: 1000.0
"""


def _bump_csv(path, height):
    """A 1 ms table of a (1 - cos) bump of ``height`` m on [0.3, 0.5) s, flat elsewhere."""
    t = np.linspace(0.0, 1.0, 1001)
    z = np.where((t >= 0.3) & (t < 0.5), 0.5 * height * (1 - np.cos(2 * np.pi * (t - 0.3) / 0.2)), 0.0)
    path.write_text("time_s,height_m\n" + "".join(f"{a:.17g},{b:.17g}\n" for a, b in zip(t, z)))


@pytest.fixture
def study_dir(tmp_path):
    d = tmp_path / "study"
    (d / "roads").mkdir(parents=True)
    (d / "vehicles").mkdir()
    _bump_csv(d / "roads" / "a.csv", 0.02)
    _bump_csv(d / "roads" / "b.csv", 0.03)
    (d / "vehicles" / "dobtune_test_car.yaml").write_text(CAR.format(mb=290.0))
    (d / "s.yaml").write_text(STUDY.format(vehicle="vehicles/dobtune_test_car.yaml"))
    return d


def _run(study_dir, out, capsys):
    """(manifest, {scenario: 'simulated' | 'cached'} from the progress lines)."""
    capsys.readouterr()
    man = run_study(load_study(str(study_dir / "s.yaml")), out, progress=True)
    err = capsys.readouterr().err
    what = {}
    for ln in err.splitlines():
        if "/3 " in ln:
            label, status = ln.split("/3 ", 1)[1].split("  elapsed")[0].rsplit(": ", 1)
            what[label.split()[1]] = status
    return man, what


def _files(out):
    """{point file: its bytes}."""
    d = os.path.join(out, "files", "points")
    return {f: open(os.path.join(d, f), "rb").read() for f in sorted(os.listdir(d))}


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _point(out, man, scenario):
    entry = next(p for p in man["points"] if p["scenario"] == scenario)
    with open(os.path.join(out, "files", entry["file"]), encoding="utf-8") as fh:
        return json.load(fh)


def test_editing_a_csv_road_recomputes_exactly_the_points_that_read_it(study_dir, tmp_path, capsys):
    out = str(tmp_path / "out")
    man, what = _run(study_dir, out, capsys)
    assert what == {"road_a": "simulated", "road_b": "simulated", "bump": "simulated"}
    first_a, before = _point(out, man, "road_a"), _files(out)
    _bump_csv(study_dir / "roads" / "a.csv", 0.04)  # the edit: the same rows, twice as high
    man, what = _run(study_dir, out, capsys)
    assert what == {"road_a": "simulated", "road_b": "cached", "bump": "cached"}
    after = _files(out)
    new = [f for f in after if f not in before]
    assert new == [next(p["file"] for p in man["points"] if p["scenario"] == "road_a").split("/")[1]]
    assert {f: after[f] for f in before} == before  # nothing else rewritten (the old a kept)
    doc = _point(out, man, "road_a")
    # the stored result records the digest of the bytes it used (config and road settings)
    assert doc["config"]["files"]["roads/a.csv"] == _sha(study_dir / "roads" / "a.csv")
    assert doc["result"]["settings"]["road"]["sha256"] == _sha(study_dir / "roads" / "a.csv")
    assert first_a["config"]["files"]["roads/a.csv"] != doc["config"]["files"]["roads/a.csv"]
    assert _point(out, man, "road_b")["config"]["files"]["roads/b.csv"] == _sha(study_dir / "roads" / "b.csv")
    # the recomputed point is the edited road's (independent evaluate of the new file)
    ref = evaluate("passive", vehicle=Vehicle(), road=read_road_csv(study_dir / "roads" / "a.csv"),
                   options=SimOptions(t_end=1.0))
    assert doc["result"]["metrics"]["acc_rms"] == pytest.approx(ref.metrics["acc_rms"], rel=1e-9)
    assert doc["result"]["metrics"]["acc_rms"] == pytest.approx(2 * first_a["result"]["metrics"]["acc_rms"],
                                                                rel=1e-6)  # the passive car is linear
    # a third run with nothing edited computes nothing
    _, what = _run(study_dir, out, capsys)
    assert set(what.values()) == {"cached"} and _files(out) == after


def test_editing_the_vehicle_file_recomputes_the_points_that_read_it(study_dir, tmp_path, capsys):
    """Every point reads the study's vehicle file: a changed mass recomputes all three. The
    vehicle's content enters the hash as its validated values (inlined, so that
    study.resolved.yaml reloads to the same hashes): an edit of a comment alone cannot change a
    result and recomputes nothing. Each point file records the file's sha256 it was run with."""
    out = str(tmp_path / "out")
    car = study_dir / "vehicles" / "dobtune_test_car.yaml"
    _run(study_dir, out, capsys)
    car.write_text(CAR.format(mb=310.0))
    man, what = _run(study_dir, out, capsys)
    assert what == {"road_a": "simulated", "road_b": "simulated", "bump": "simulated"}
    doc = _point(out, man, "bump")
    assert doc["input_files"] == {"vehicles/dobtune_test_car.yaml": _sha(car)}
    assert _point(out, man, "road_a")["input_files"] == {"vehicles/dobtune_test_car.yaml": _sha(car),
                                                         "roads/a.csv": _sha(study_dir / "roads" / "a.csv")}
    ref = evaluate("passive", vehicle=Vehicle(Mb=310.0), options=SimOptions(t_end=1.0))
    assert doc["result"]["metrics"]["acc_rms"] == pytest.approx(ref.metrics["acc_rms"], rel=1e-9)
    car.write_text(CAR.format(mb=310.0).replace("# the published car", "# a heavier body"))
    before = _files(out)
    _, what = _run(study_dir, out, capsys)
    assert set(what.values()) == {"cached"} and _files(out) == before
    # with the vehicle left alone, editing one road file reruns only its point
    _bump_csv(study_dir / "roads" / "b.csv", 0.01)
    _, what = _run(study_dir, out, capsys)
    assert what == {"road_a": "cached", "road_b": "simulated", "bump": "cached"}
    after = _files(out)
    assert len(after) == len(before) + 1 and {f: after[f] for f in before} == before
