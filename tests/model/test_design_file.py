"""Design files (docs/export.md): validation, round trip, and a tuned point's design given back
to `simulate --design` reproducing the point's metrics."""
from __future__ import annotations

import json
import math

import pytest

from dobtune.cli.main import main
from dobtune.errors import InputError
from dobtune.model.design import Design, FamilyGains, Gains
from dobtune.model.designfile import DesignFile
from dobtune.model.vehicle import Vehicle
from dobtune.study.designs import load_design_file, save_design_file

CAR = Vehicle().to_mapping()
DOBC = {"controller": "dobc", "coordinates": "scaled", "vehicle": CAR,
        "gains": {"c1": 5, "c2": 5, "c3": 5, "c4": 5, "lambda1": 20, "lambda2": 20, "eps1": 1, "eps2": "inf"}}


def _write(path, text):
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("design,gains", [
    (Design(Vehicle(), "dobc", "scaled", levelling=0.5), Gains((3, 4, 5, 6), (20, 30), (1.5, math.inf))),
    (Design(Vehicle(Mb=250.0), "backstepping", "physical"), Gains((10, 20, 30, 40))),
    (Design(Vehicle(), "skyhook", "physical", parametrised=True), FamilyGains("skyhook", (("c_sky", 1234.5),))),
    (Design(Vehicle(), "passive", "physical"), None),
])
def test_round_trip_gives_the_same_law(tmp_path, design, gains):
    """Written (YAML and JSON) and read back, the design's law has the same gain matrix: exactly
    the same floats, since YAML and JSON keep every digit of a double."""
    df = DesignFile.from_design(design, gains)
    for name in ("d.yaml", "d.json"):
        back = load_design_file(save_design_file(tmp_path / name, df))
        assert back == df
        d2, g2 = back.design(), back.gains_object()
        assert (d2.gain_matrix(g2) == design.gain_matrix(gains)).all()
        assert d2.levelling == design.levelling and d2.vehicle == design.vehicle


@pytest.mark.parametrize("change,needle", [
    ({"colour": "red"}, "unknown key 'colour'"),
    ({"controller": "pid"}, "controller: expected passive | "),
    ({"gains": dict(DOBC["gains"], c9=1)}, "gains.c9"),
    ({"gains": dict(DOBC["gains"], c1="fast")}, "gains.c1: expected a positive number"),
    ({"gains": {k: v for k, v in DOBC["gains"].items() if k != "lambda2"}}, "missing gain 'lambda2'"),
    ({"vehicle": dict(CAR, body_mass=-1)}, "vehicle.body_mass"),
    ({"coordinates": "polar"}, "coordinates: expected physical | scaled"),
    ({"format": "dobtune-design/9"}, "format"),
    ({"levelling": "soon"}, "levelling"),
])
def test_bad_files_are_one_line_exit_2(tmp_path, capsys, change, needle):
    path = _write(tmp_path / "bad.json", json.dumps(dict(DOBC, **change)))
    with pytest.raises(InputError, match=None) as err:
        load_design_file(path)
    assert needle in str(err.value) and path in str(err.value)
    assert main(["simulate", "--design", path]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and path in lines[0]


def test_missing_file_is_called_missing(tmp_path, capsys):
    path = str(tmp_path / "none.yaml")
    for cmd in (["simulate"], ["response"], ["assess"], ["export", "--implementation", "typical"]):
        assert main(cmd + ["--design", path]) == 2
        err = capsys.readouterr().err
        assert "missing file" in err and path in err and len(err.strip().splitlines()) == 1


def test_design_options_beside_a_design_file_are_refused(tmp_path, capsys):
    path = _write(tmp_path / "d.json", json.dumps(DOBC))
    assert main(["simulate", "--design", path, "--lambda", "1,2"]) == 2
    assert "--lambda" in capsys.readouterr().err


def test_simulate_and_assess_take_the_file(tmp_path, capsys):
    """`simulate --design` gives the same metrics as the same design typed as options (the same
    CVODES run: 1e-12 relative)."""
    path = _write(tmp_path / "d.yaml", json.dumps(DOBC))
    assert main(["simulate", "--design", path, "--json"]) == 0
    by_file = json.loads(capsys.readouterr().out)
    assert main(["simulate", "--controller", "dobc", "--coordinates", "scaled", "--c", "5,5,5,5",
                 "--lambda", "20,20", "--epsilon", "1,inf", "--json"]) == 0
    by_options = json.loads(capsys.readouterr().out)
    assert len(by_file) == 1 and by_file[0]["controller"] == "dobc"
    for k, v in by_options[0]["metrics"].items():
        assert by_file[0]["metrics"][k] == pytest.approx(v, rel=1e-12), k


def test_tuned_point_design_reproduces_its_metrics(tmp_path, capsys):
    """A study's tuned point writes designs/<controller>.<scenario>.<hash>.yaml; given back to
    `simulate --design` it reproduces the point's metrics to 1e-9 (relative)."""
    from dobtune.study import load_study
    from dobtune.study.runner import run_study

    study = _write(tmp_path / "s.yaml", "name: s\ncontrollers:\n"
                   "  - {name: bt, type: backstepping, coordinates: physical, tune: {}}\n"
                   "  - {name: sky, type: skyhook, tune: {}}\n"
                   "solver: {starts: 0, max_iter: 4}\noutputs: {figures: []}\nanalysis: {bound: false}\n")
    man = run_study(load_study(study), str(tmp_path / "out"), progress=False)
    out = tmp_path / "out" / "s" / "designs"
    files = sorted(out.iterdir())
    assert len(files) == 2
    for entry in man["points"]:
        point = json.loads((tmp_path / "out" / "s" / entry["file"]).read_text())
        (path,) = [f for f in files if f.name.startswith(entry["controller"] + ".") and entry["hash"] in f.name]
        assert main(["simulate", "--design", str(path), "--json"]) == 0
        (sim,) = json.loads(capsys.readouterr().out)
        stored = point["result"]["metrics"]
        for k, v in stored.items():
            assert sim["metrics"][k] == pytest.approx(v, rel=1e-9, abs=1e-12), (entry["controller"], k)


def test_study_fixed_controller_takes_a_design_file(tmp_path):
    """`design: FILE` in a study's fixed controller: the same metrics as `simulate --design`
    (the same CVODES run), the file's bytes in the point's hash, and bad uses refused naming the
    study, the point and the key."""
    from dobtune.study import StudyError, load_study
    from dobtune.study.runner import run_study

    _write(tmp_path / "d.json", json.dumps(DOBC))
    text = ("name: fromfile\ncontrollers:\n  - {name: mine, type: dobc, design: d.json}\n"
            "outputs: {figures: []}\nanalysis: {bound: false}\n")
    study = _write(tmp_path / "s.yaml", text)
    man = run_study(load_study(study), str(tmp_path / "out"), progress=False)
    (entry,) = man["points"]
    point = json.loads((tmp_path / "out" / "fromfile" / entry["file"]).read_text())
    assert point["status"] == "simulated"
    from dobtune.sim.evaluation import evaluate
    df = load_design_file(str(tmp_path / "d.json"))
    ref = evaluate("dobc", df.gains_object(), "scaled", vehicle=df.vehicle).metrics
    for k, v in ref.items():
        assert point["result"]["metrics"][k] == pytest.approx(v, rel=1e-12), k
    h0 = load_study(study).points()[0].hash
    _write(tmp_path / "d.json", json.dumps(dict(DOBC, gains=dict(DOBC["gains"], c1=6))))
    assert load_study(study).points()[0].hash != h0
    for bad, needle in (("{name: mine, type: skyhook, design: d.json}", "type: expected the design file's family"),
                        ("{name: mine, type: dobc, design: d.json, gains: {c: [1, 2, 3, 4]}}", "gains"),
                        ("{name: mine, type: dobc, design: gone.json}", "missing file")):
        _write(tmp_path / "bad.yaml", text.replace("{name: mine, type: dobc, design: d.json}", bad))
        with pytest.raises(StudyError) as err:
            load_study(str(tmp_path / "bad.yaml")).points()
        assert needle in str(err.value) and "point 'mine" in str(err.value)


@pytest.mark.slow
def test_point_tuned_through_an_implementation_reproduces_its_metrics(tmp_path, capsys):
    """A point tuned through `typical` (a short budget: any design it ends with) writes its design
    file; `simulate --design FILE --implementation typical` reproduces both the point's ideal
    metrics and its metrics on the implementation to 1e-9."""
    from dobtune.study import load_study
    from dobtune.study.runner import run_study

    study = _write(tmp_path / "s.yaml", "name: s\nimplementation: typical\ncontrollers:\n"
                   "  - {name: dobc, type: dobc, tune: {}}\nlimits: {theorem: false}\n"
                   "solver: {starts: 0, max_iter: 30}\noutputs: {figures: []}\nanalysis: {bound: false}\n")
    man = run_study(load_study(study), str(tmp_path / "out"), progress=False)
    (entry,) = man["points"]
    point = json.loads((tmp_path / "out" / "s" / entry["file"]).read_text())
    (path,) = (tmp_path / "out" / "s" / "designs").iterdir()
    assert main(["simulate", "--design", str(path), "--implementation", "typical", "--json"]) == 0
    (sim,) = json.loads(capsys.readouterr().out)
    for k, v in point["result"]["metrics"].items():
        assert sim["metrics"][k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
    if point["implementation"]["metrics"] is not None:
        for k, v in point["implementation"]["metrics"].items():
            assert sim["implementation"]["metrics"][k] == pytest.approx(v, rel=1e-9, abs=1e-12), k


def test_tune_save_design(tmp_path, capsys):
    """`tune --save-design FILE` (JSON here) writes the tuned design; `simulate --design FILE`
    gives the tuned metrics to 1e-9. A folder as the FILE is refused before any work."""
    path = tmp_path / "sky.json"
    assert main(["tune", "--controller", "skyhook", "--starts", "0", "--max-iter", "3", "--json",
                 "--save-design", str(path)]) in (0, 6)
    tuned = json.loads(capsys.readouterr().out)
    doc = json.loads(path.read_text())
    assert doc["controller"] == "skyhook" and doc["gains"] == {"c_sky": tuned["gains"]["c_sky"]}
    assert main(["simulate", "--design", str(path), "--json"]) == 0
    (sim,) = json.loads(capsys.readouterr().out)
    for k, v in tuned["metrics"].items():
        assert sim["metrics"][k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
    assert main(["tune", "--save-design", str(tmp_path)]) == 2
    assert "--save-design" in capsys.readouterr().err
