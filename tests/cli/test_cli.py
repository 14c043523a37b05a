"""The `dobtune` command (cli.py): exit codes, the --json contract, one-line input errors."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from dobtune import cli
from dobtune.study.config import default_vehicle_path, load_vehicle
from dobtune.model.design import Design, Gains
from dobtune.model.vehicle import Vehicle
from testkit import SHIPPED_STUDIES_DIR

METRICS = {"acc_rms", "acc_peak", "body_travel_peak", "susp_travel_peak", "wheel_travel_peak",
           "force_peak", "force_rms", "tire_load_rms"}


def _run(capsys, argv):
    code = cli.main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_dobc_physical_paper_gains_refused(capsys):
    code, out, err = _run(capsys, ["simulate", "--controller", "dobc", "--json"])
    assert code == 3
    res = json.loads(out)
    assert isinstance(res, list) and len(res) == 1
    r = res[0]
    assert r["controller"] == "dobc" and r["coordinates"] == "physical"
    assert r["realizable"] is False
    assert isinstance(r["reason"], str) and len(r["reason"]) > 20
    assert r["metrics"] is None
    assert r["diagnostics"]["max_abs_gain"] > 1e160


def test_passive_and_backstepping_json(capsys, paper_car, passive_reference, hand_loop,
                                       exact_response, ref_metrics):
    code, out, err = _run(capsys, ["simulate", "--controller", "passive,backstepping", "--json"])
    assert code == 0
    res = json.loads(out)
    assert isinstance(res, list) and len(res) == 2
    assert [r["controller"] for r in res] == ["passive", "backstepping"]
    for r in res:
        for key in ("controller", "coordinates", "gains", "theorem_conditions", "realizable",
                    "reason", "diagnostics", "metrics"):
            assert key in r, key
        assert set(r["gains"]) >= {"c", "lambda", "epsilon"}
        assert set(r["diagnostics"]) >= {"max_abs_gain", "fastest_pole", "slowest_pole", "stable"}
        assert set(r["metrics"]) == METRICS
        assert r["realizable"] is True and r["reason"] is None
        assert r["theorem_conditions"] is None
        assert r["diagnostics"]["stable"] is True
    passive, back = res
    # passive acc_rms against the exact LTI reference; CLI default reltol 1e-8 -> 1e-6 relative
    for k in METRICS - {"force_peak", "force_rms"}:
        assert passive["metrics"][k] == pytest.approx(passive_reference[k], rel=1e-6), k
    assert passive["metrics"]["force_peak"] == 0.0 and passive["metrics"]["force_rms"] == 0.0
    # backstepping (physical, c = 40) against its exact reference; its larger gains (~3e5) make
    # the default-tolerance run less accurate, so 1e-5 (the code's own agreement threshold)
    d = Design(paper_car, "backstepping", "physical")
    hl = hand_loop(paper_car, d.gain_matrix(Gains()), None, observer=False)
    _, sig, integ = exact_response(hl, 0.05, 0.5, 0.25, np.linspace(0.0, 3.0, 3001), nodes=16)
    ref = ref_metrics(sig, integ, 3.0)
    for k in METRICS:
        assert back["metrics"][k] == pytest.approx(ref[k], rel=1e-5), k
    assert back["gains"]["c"] == [40.0, 40.0, 40.0, 40.0]
    # slowest/fastest pole of the passive car: eigenvalues of the hand-typed plant. The two
    # matrices agree to rounding; an eigenvalue moves by up to eps ||A|| times its condition
    # number (about 500 and 1400 here), i.e. 1.2e-8 and 5.6e-9 of the poles' real parts
    ev = np.linalg.eigvals(hand_loop(paper_car, np.zeros(6)).A)
    assert passive["diagnostics"]["fastest_pole"] == pytest.approx(np.abs(ev.real).max(), rel=2e-8)
    assert passive["diagnostics"]["slowest_pole"] == pytest.approx(np.abs(ev.real).min(), rel=2e-8)
    assert passive["diagnostics"]["max_abs_gain"] == 0.0


def test_epsilon_inf_accepted(capsys, paper_car, designs, hand_loop, exact_response, ref_metrics,
                              az_matrix):
    code, out, err = _run(capsys, ["simulate", "--controller", "dobc", "--coordinates", "scaled",
                                   "--epsilon", "inf,inf", "--json"])
    assert code == 0, err
    r = json.loads(out)[0]
    assert r["realizable"] is True
    assert r["theorem_conditions"] is False
    assert [float(e) for e in r["gains"]["epsilon"]] == [math.inf, math.inf]
    assert r["diagnostics"]["stable"] is True
    # eps = inf: c_hat = 0, poles eig(A_z)*omega U {-200, -200}; slowest/fastest from those
    gains = Gains(eps=(math.inf, math.inf))
    d = designs[("dobc", "scaled")]
    w = d.coordinates.omega
    poles = np.concatenate([np.linalg.eigvals(az_matrix(gains.c, [0, 0, 0], w)) * w, [-200.0, -200.0]])
    assert r["diagnostics"]["fastest_pole"] == pytest.approx(np.abs(poles.real).max(), rel=1e-8)
    assert r["diagnostics"]["slowest_pole"] == pytest.approx(np.abs(poles.real).min(), rel=1e-8)
    # metrics against the exact LTI response (CLI default tolerances: 1e-5 relative)
    hl = hand_loop(paper_car, d.gain_matrix(gains), gains.lam, observer=True)
    _, sig, integ = exact_response(hl, 0.05, 0.5, 0.25, np.linspace(0.0, 3.0, 3001), nodes=16)
    ref = ref_metrics(sig, integ, 3.0)
    for k in METRICS:
        assert r["metrics"][k] == pytest.approx(ref[k], rel=1e-5), k


BAD_INPUT = [
    # (argv tail, option that must be named, any of these spellings of the offending value)
    (["--lambda", "-1,200"], "--lambda", ["'-1'", "-1,200"]),
    (["--lambda", "0,200"], "--lambda", ["'0'", "0,200"]),
    (["--c", "1,2,3"], "--c", ["1,2,3"]),
    (["--controller", "foo"], "--controller", ["foo"]),
    (["--c", "a,b,c,d"], "--c", ["'a'", "a,b,c,d"]),
    (["--vehicle", "/nonexistent.yaml"], None, ["/nonexistent.yaml"]),
    (["--t-end", "-1"], "--t-end", ["-1"]),
    (["--epsilon", "nan,1"], "--epsilon", ["nan"]),
    (["--lambda=-1,200"], "--lambda", ["'-1'", "-1,200"]),
]
BAD_IDS = ["lambda-negative", "lambda-zero", "c-count", "controller-foo", "c-non-numeric",
           "vehicle-missing", "t-end-negative", "epsilon-nan", "lambda-negative-equals-form"]


def _assert_one_line_error(code, out, err, option, values):
    assert code == 2
    assert out == ""
    lines = err.strip("\n").split("\n")
    assert len(lines) == 1, err
    assert "Traceback" not in err
    if option is not None:
        assert option in lines[0], lines[0]
    assert any(v in lines[0] for v in values), lines[0]


@pytest.mark.parametrize("tail,option,values", BAD_INPUT, ids=BAD_IDS)
def test_bad_input_one_line(capsys, tail, option, values):
    code, out, err = _run(capsys, ["simulate", "--controller", "passive", *tail])
    _assert_one_line_error(code, out, err, option, values)


def _write(path, text):
    path.write_text(text, encoding="utf-8")
    return str(path)


def test_bad_vehicle_negative_mass(capsys, tmp_path):
    p = _write(tmp_path / "neg.yaml", "body_mass: -290.0\nwheel_mass: 59.0\nspring_stiffness: 16812.0\n"
               "tire_stiffness: 190000.0\ndamping: 1000.0\n")
    code, out, err = _run(capsys, ["simulate", "--controller", "passive", "--vehicle", p])
    _assert_one_line_error(code, out, err, "body_mass", ["-290"])


def test_bad_vehicle_unknown_key(capsys, tmp_path):
    p = _write(tmp_path / "unk.yaml", "body_mass: 290.0\nwheel_mass: 59.0\nspring_stiffness: 16812.0\n"
               "tire_stiffness: 190000.0\ndamping: 1000.0\nwheel_radius: 0.3\n")
    code, out, err = _run(capsys, ["simulate", "--controller", "passive", "--vehicle", p])
    _assert_one_line_error(code, out, err, None, ["wheel_radius"])


def test_default_vehicle_file(paper_yaml):
    v = load_vehicle(paper_yaml)
    assert (v.Mb, v.Mus, v.Ka, v.Kt, v.Ca) == (290.0, 59.0, 16812.0, 190000.0, 1000.0)
    # the default (no path) is the same car, read from the checkout's file
    assert default_vehicle_path() == paper_yaml
    d = load_vehicle()
    assert (d.Mb, d.Mus, d.Ka, d.Kt, d.Ca) == (290.0, 59.0, 16812.0, 190000.0, 1000.0)
    assert Vehicle.from_mapping(v.to_mapping()) == v


def test_module_entry_point_subprocess(tmp_path, passive_reference):
    """`python -m dobtune` from an unrelated directory: JSON on stdout, exit 0; and a bad value
    gives exit 2 with one line on stderr."""
    proc = subprocess.run([sys.executable, "-m", "dobtune", "simulate", "--controller", "passive",
                           "--json"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)[0]
    assert r["metrics"]["acc_rms"] == pytest.approx(passive_reference["acc_rms"], rel=1e-6)
    proc = subprocess.run([sys.executable, "-m", "dobtune", "simulate", "--controller", "foo"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "foo" in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("kind", ["a file", "under a file"])
def test_unwritable_output_folders_are_bad_input(capsys, tmp_path, kind):
    """--plot (simulate) and --out (run) that cannot be writable folders: exit 2, one line naming
    the option and the path, no traceback, nothing written (the file is left as it was)."""
    f = tmp_path / "afile"
    f.write_text("keep")
    target = str(f) if kind == "a file" else str(f / "sub")
    code, out, err = _run(capsys, ["simulate", "--controller", "passive", "--plot", target])
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "--plot" in err and target in err and "Traceback" not in err
    study = os.path.join(SHIPPED_STUDIES_DIR, "paper_reproduction.yaml")
    code, out, err = _run(capsys, ["run", study, "--out", target, "--quiet"])
    assert code == 2
    assert err.strip().splitlines()[-1].startswith("dobtune: error: --out") and target in err
    assert f.read_text() == "keep"


def test_unreachable_scheduler_is_bad_input_and_writes_nothing(capsys, tmp_path, monkeypatch):
    """An address no Dask scheduler answers at: exit 2, one line naming --scheduler, and no
    results folder (the connection is made before anything is written)."""
    distributed = pytest.importorskip("distributed")

    def refuse(address, timeout=None):
        raise OSError(f"Timed out trying to connect to {address} after {timeout} s")

    monkeypatch.setattr(distributed, "Client", refuse)
    study = os.path.join(SHIPPED_STUDIES_DIR, "paper_reproduction.yaml")
    code, out, err = _run(capsys, ["run", study, "--out", str(tmp_path / "res"), "--quiet",
                                   "--scheduler", "tcp://127.0.0.1:1"])
    assert code == 2
    last = err.strip().splitlines()[-1]
    assert last.startswith("dobtune: error: --scheduler") and "tcp://127.0.0.1:1" in last
    assert not (tmp_path / "res" / "paper_reproduction").exists()


def test_wide_text_tables_are_stacked_to_100_columns(capsys):
    """`assess` prints 11 columns (about 190 characters on one line): stacked tables at most 100
    characters wide, each repeating the rung's name, every column once, every rung in each."""
    from dobtune.cli.tables import RUNG_HEADER

    code, out, err = _run(capsys, ["assess", "--controller", "passive"])
    assert code == 0, err
    lines = out.splitlines()
    assert max(len(ln) for ln in lines) <= 100
    heads = [ln for ln in lines if ln.startswith("rung ")]
    assert len(heads) >= 2
    for title in RUNG_HEADER:
        assert sum(title in h for h in heads) == 1, title
    rungs = [ln.split("  ")[0] for ln in lines[lines.index(heads[0]) + 2:] if ln.strip()][:3]
    for h in heads:  # each block lists the same rungs, in the same order
        block = lines[lines.index(h) + 2:]
        assert [ln.split("  ")[0] for ln in block[:3]] == rungs
