"""Verification that does not bend to the user (issue 22, item 1).

Whatever tolerances a user gives, `simulate`, `assess`, `tune` and a study point either exit 0
with numbers within 1e-5 (relative) of a tight solution, exit 5 (`unverified`, one line naming
the tolerance to tighten), or refuse the tolerances up front (exit 2). References: the exact
passive response by matrix exponential (``passive_reference``) and, for the other families, a
fresh CVODES solution at reltol 1e-12, abstol 1e-14 with the step bounded by half the bump's
shortest feature (measured: the check at reltol 1e-10 agrees with it to 1.4e-8, so its own error
is far below the 1e-5 judged here).
"""
from __future__ import annotations

import json
import os

import pytest

from dobtune import cli
from dobtune.model.design import CONTROLLERS, FamilyGains
from dobtune.sim.evaluation import CHECK_ABSTOL, CHECK_RELTOL, VERIFY_RTOL, evaluate
from dobtune.sim.metrics import compute_metrics
from dobtune.sim.simulate import SimOptions
from testkit import PAPER_YAML

FAMILIES = ("passive", "skyhook", "backstepping")
#: reltol, abstol: accepted but looser than the defaults (1e-5: every family unverified on the
#: bump; 1e-6: some pass, some not; 1e-7 all pass, docs/verification.md)
ACCEPTED = ((1e-5, 1e-10), (1e-6, 1e-8), (1e-7, 1e-9))


def _run(capsys, argv):
    code = cli.main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _relative(a, b):
    return abs(a - b) / max(abs(a), abs(b), 1e-12)


@pytest.fixture(scope="module")
def tight():
    """{family: metrics} of a fresh CVODES solution at reltol 1e-12, abstol 1e-14 (default gains)."""
    out = {}
    for name in FAMILIES:
        fam = CONTROLLERS[name]
        ev = evaluate(name, None if fam.recursion else FamilyGains(name), fam.fixed_coordinates)
        traj = ev.loop.simulate(ev.gains, SimOptions(reltol=1e-12, abstol=1e-14, max_num_steps=10**6),
                                fresh=True, max_step=ev.loop.road.shortest_feature / 2)
        out[name] = compute_metrics(traj)
    return out


@pytest.mark.parametrize("tolerances", [("1", None), ("0.1", "0.01"), ("1e-6", "1e-4")])
def test_simulate_refuses_loose_tolerances(capsys, tolerances):
    rt, at = tolerances
    argv = ["simulate", "--controller", "passive", "--reltol", rt] + (["--abstol", at] if at else [])
    code, out, err = _run(capsys, argv)
    assert code == 2 and out == ""
    line, = err.strip().splitlines()
    key = "--reltol" if float(rt) > 1e-5 else "--abstol"
    assert key in line and "at most 1e-05" in line and "found" in line


@pytest.mark.parametrize("tolerances", ACCEPTED)
def test_simulate_never_exits_0_off_the_tight_solution(capsys, tight, passive_reference, tolerances):
    rt, at = tolerances
    code, out, err = _run(capsys, ["simulate", "--controller", ",".join(FAMILIES), "--json",
                                   "--reltol", str(rt), "--abstol", str(at)])
    res = json.loads(out)
    assert code in (0, 5)
    for name, r in zip(FAMILIES, res):
        chk = r["check"]
        # the check's own settings are fixed: the defaults tightened 100x, a fixed threshold
        assert (chk["reltol"], chk["abstol"], chk["threshold"]) == (CHECK_RELTOL, CHECK_ABSTOL, VERIFY_RTOL)
        if r["status"] == "unverified":
            assert code == 5 and r["metrics"] is None
            assert chk["max_relative_difference"] > VERIFY_RTOL
            assert "--reltol 1e-08" in r["reason"] or "--abstol 1e-10" in r["reason"]
            assert sum(name in line and "unverified" in line for line in err.splitlines()) == 1
            continue
        assert r["status"] == "simulated"
        for k, v in r["metrics"].items():
            assert _relative(v, tight[name][k]) <= VERIFY_RTOL, (name, k)
            if name == "passive" and passive_reference[k] != 0.0:
                assert _relative(v, passive_reference[k]) <= VERIFY_RTOL, k
    if code == 0:
        assert all(r["status"] == "simulated" for r in res)


def test_simulate_loosest_accepted_is_unverified_with_the_fix(capsys):
    """At reltol 1e-5 every family is 2e-5 to 2e-4 off: exit 5, one line each naming the default."""
    code, out, err = _run(capsys, ["simulate", "--controller", "passive,backstepping", "--reltol", "1e-5"])
    assert code == 5
    lines = [x for x in err.splitlines() if "unverified" in x]
    assert len(lines) == 2 and all("--reltol 1e-08" in x and "solver.reltol 1e-08" in x for x in lines)
    assert "unverified" in out  # the table's cells say so too, no number


def test_assess_unverified(capsys):
    code, out, err = _run(capsys, ["assess", "--controller", "passive", "--reltol", "1e-5", "--json"])
    assert code == 5 and json.loads(out) == []
    assert "--reltol 1e-08" in err and "unverified" in err


def test_response_takes_no_tolerances(capsys):
    """`response` is exact (frequency domain, no integrator): nothing to verify, no --reltol."""
    code, out, err = _run(capsys, ["response", "--controller", "passive", "--reltol", "1"])
    assert code == 2 and "--reltol" in err


def test_tune_loose_tolerance_unverified(capsys):
    """A tuning at reltol 1e-5: the passive car that scales its objective already fails the fixed
    check, so the tuning stops before any work: exit 5, one line naming the tolerance."""
    code, out, err = _run(capsys, ["tune", "--controller", "skyhook", "--starts", "0", "--max-iter", "5",
                                   "--reltol", "1e-5", "--json"])
    assert code == 5 and out == ""
    line, = err.strip().splitlines()
    assert "unverified" in line and "--reltol 1e-08" in line


def test_tuned_design_unverified_is_failed(monkeypatch):
    """A tuned design whose metrics fail the check is status failed (exit 5), with the reason."""
    from dobtune.sim import evaluation
    from dobtune.tune import Limits, SolverSettings, TuningProblem, tune

    pb = TuningProblem(controller="skyhook", limits=Limits(0.08, 2500.0), options=SimOptions(reltol=1e-6,
                                                                                             abstol=1e-8))
    from dobtune.tune import verify

    def strict(*args, **kwargs):  # the tuned design's check only (the passive scale keeps 1e-5)
        with monkeypatch.context() as m:
            m.setattr(evaluation, "VERIFY_RTOL", 1e-9)  # every design fails a check this strict
            return evaluation.evaluate(*args, **kwargs)

    monkeypatch.setattr(verify, "evaluate", strict)
    res = tune(pb, SolverSettings(starts=0, max_iter=5))
    assert res.status == "failed" and res.message.startswith("unverified")
    assert "--reltol 1e-08" in res.message


def _study(tmp_path, reltol, abstol, controllers="[{name: passive, type: passive}]"):
    path = tmp_path / "loose.yaml"
    path.write_text(f"""name: loose
vehicle: {PAPER_YAML}
scenarios:
  - name: bump
    road: {{type: bump, height: 0.05, start: 0.5, duration: 0.25}}
    t_end: 3.0
    dt: 0.001
controllers: {controllers}
limits: {{travel: 0.08, force: 2500}}
solver: {{starts: 0, seed: 0, max_iter: 5, reltol: {reltol}, abstol: {abstol}}}
outputs: {{tables: [json], figures: []}}
""", encoding="utf-8")
    return str(path)


def test_study_refuses_loose_tolerances(capsys, tmp_path):
    code, out, err = _run(capsys, ["run", _study(tmp_path, 0.1, 0.01), "--out", str(tmp_path / "out")])
    assert code == 2
    assert "solver.reltol: expected a number <= 1e-05; found 0.1" in err
    assert "solver.abstol: expected a number <= 1e-05; found 0.01" in err
    assert not (tmp_path / "out").exists()  # nothing half-written


def test_study_point_loose_tolerance_unverified(capsys, tmp_path, passive_reference):
    out_root = tmp_path / "out"
    code, out, err = _run(capsys, ["run", _study(tmp_path, 1e-5, 1e-10), "--out", str(out_root), "--quiet"])
    assert code == 5
    with open(out_root / "loose" / "manifest.json", encoding="utf-8") as fh:
        manifest = json.load(fh)
    assert [p["status"] for p in manifest["points"]] == ["unverified"]
    text = " ".join(err.split())  # the line is wrapped at 100 columns
    assert text.count("unverified:") == 1 and "solver.reltol 1e-08" in text
    # the same point at reltol 1e-7 is verified, and within 1e-5 of the exact solution
    code, out, err = _run(capsys, ["run", _study(tmp_path, 1e-7, 1e-9), "--out", str(tmp_path / "ok"),
                                   "--quiet"])
    assert code == 0
    points = os.path.join(tmp_path, "ok", "loose", "points")
    name, = os.listdir(points)
    with open(os.path.join(points, name), encoding="utf-8") as fh:
        metrics = json.load(fh)["result"]["metrics"]
    for k, ref in passive_reference.items():
        if ref != 0.0:
            assert _relative(metrics[k], ref) <= VERIFY_RTOL, k


def test_study_tuned_point_loose_tolerance_names_the_fix(capsys, tmp_path):
    """A tuned point at reltol 1e-5: the passive car that scales its objective is unverified, so
    the point cannot run (status error), the run exits 5 and says which tolerance to tighten."""
    controllers = "[{name: sky, type: skyhook, tune: {}}]"
    path = _study(tmp_path, 1e-5, 1e-10, controllers)
    code, out, err = _run(capsys, ["run", path, "--out", str(tmp_path / "out"), "--quiet"])
    assert code == 5
    text = " ".join(err.split())
    assert "point 'sky bump' error" in text and "unverified" in text and "solver.reltol 1e-08" in text
