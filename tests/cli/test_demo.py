"""`make demo` (dobtune.cli.demo): the paper's problem beside the same tuning under the benchmark's
requirements, summarised in at most 100 columns.

The demo runs two small studies here (the shipped ones take minutes): the summary's ratios are
checked against the stored point files and bounds they come from, and the physical limit against
its defining property: it is a lower bound of every design under the same limits (the tuned
design adds a decay rate the bound does not have, so the bound stays a relaxation).
"""
from __future__ import annotations

import json
import os

import pytest

from dobtune.cli import demo
from testkit import SHIPPED_STUDIES_DIR, write_study


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("demo")
    studies = []
    for label, name, limits in (
            ("paper limits", "small_paper", "{travel: 0.08, force: 2500}"),
            ("+ requirements", "small_requirements",
             "{travel: 0.08, force: 2500, tire_contact: true, decay_rate: 3.0, tire_load_rms: 600.0}")):
        studies.append((label, write_study(tmp, "demo_small", file=f"{name}.yaml", name=name, limits=limits)))
    return tmp, studies


def test_demo_output_fits_100_columns(ran, capfd, monkeypatch):
    tmp, studies = ran
    monkeypatch.chdir(tmp)  # results/<study> as `make demo` writes them, not pytest's long paths
    code = demo.main([], studies=studies, out="results")  # with the run's progress lines
    out, err = capfd.readouterr()
    assert code == 0
    lines = (out + err).splitlines()
    assert max(len(x) for x in lines) <= demo.WIDTH, max(lines, key=len)
    assert "how much better than passive" in out and "+ requirements" in out
    # the paper's limits: the limit is zero, said with its fix; the requirements: a number
    assert "-> 0" in out and "--decay-rate 3" in out
    # `run` says it once per note (stderr), and the report's summary file keeps it
    assert " ".join(err.split()).count("this problem's limit is zero") == 1
    with open(os.path.join("results", "small_paper", "report", "README.md"), encoding="utf-8") as fh:
        readme = fh.read()
    assert "skyhook-tuned bump: this problem's limit is zero" in readme
    with open(os.path.join("results", "small_requirements", "report", "README.md"), encoding="utf-8") as fh:
        assert "limit is zero" not in fh.read()


def _point(folder, controller):
    pdir = os.path.join(folder, "points")
    for name in os.listdir(pdir):
        with open(os.path.join(pdir, name), encoding="utf-8") as fh:
            doc = json.load(fh)
        if doc["controller"] == controller:
            return doc


def test_summary_ratios_and_the_bound(ran):
    from dobtune.report.results import load_results

    tmp, studies = ran
    folder = os.path.join(tmp, "results", "small_requirements")
    if not os.path.exists(folder):  # the width test runs the demo; run it here when alone
        demo.main(["--quiet"], studies=studies, out=str(tmp / "results"))
    rows = {r[1]: r for r in demo.summary_rows("+ requirements", load_results(folder))}
    passive = _point(folder, "passive")["result"]["metrics"]["acc_rms"]
    tuned = _point(folder, "skyhook-tuned")["result"]["metrics"]["acc_rms"]
    assert rows["passive"][4] == pytest.approx(1.0, rel=1e-12)
    assert rows["skyhook-tuned"][3] == tuned
    assert rows["skyhook-tuned"][4] == pytest.approx(tuned / passive, rel=1e-12)
    bound = rows["skyhook-tuned"][5]
    bdir = os.path.join(folder, "bounds")
    doc = json.load(open(os.path.join(bdir, os.listdir(bdir)[0]), encoding="utf-8"))
    assert bound == doc["result"]["acc_rms"] and doc["result"]["converged"]
    assert 0 < bound <= tuned  # a lower bound of every design under the same limits
    assert rows["skyhook-tuned"][6] == pytest.approx(tuned / bound, rel=1e-12) and rows["skyhook-tuned"][6] >= 1


def test_paper_requirements_study_runs(tmp_path):
    """studies/paper_requirements.yaml with a reduced budget (no space-filling start, 5 IPOPT
    iterations, T = 1 s; its bound is left to the demo): every design it calls within the limits
    meets the requirements when re-simulated here from its stored gains (tire-load RMS and least
    tire load on a fresh simulation, the decay rate from numpy's eigenvalues of the closed loop)."""
    from dobtune.model.design import Gains
    from dobtune.model.vehicle import Vehicle
    from dobtune.sim.evaluation import evaluate
    from dobtune.sim.simulate import SimOptions
    from dobtune.study import load_study
    from dobtune.study.runner import run_study

    reduced = [("solver.starts", 0), ("solver.max_iter", 5), ("scenarios.bump.t_end", 1.0),
               ("analysis.bound", False)]
    st = load_study(os.path.join(SHIPPED_STUDIES_DIR, "paper_requirements.yaml"), overrides=reduced)
    man = run_study(st, str(tmp_path), progress=False)
    assert man["status"] == "complete" and len(man["points"]) == 3
    static = Vehicle().static_load
    checked = 0
    for entry in man["points"]:
        with open(os.path.join(tmp_path, "paper_requirements", entry["file"]), encoding="utf-8") as fh:
            doc = json.load(fh)
        if doc["mode"] != "tuned" or doc["status"] not in ("optimal", "unconverged"):
            continue
        res, g = doc["result"], doc["result"]["gains"]
        gains = Gains(tuple(g["c"]), tuple(g.get("lambda") or (200.0, 200.0)),
                      tuple(g.get("epsilon") or (0.001, 0.001)))
        ev = evaluate(doc["controller_type"], gains, res["coordinates"], options=SimOptions(t_end=1.0))
        assert ev.metrics["tire_load_rms"] <= 400.0 * (1 + 1e-5)
        assert max(ev.assessment.trajectory.signals["tire_load"]) <= static  # the tire never lifts off
        assert ev.assessment.diagnostics.slowest_pole >= 3.0 * (1 - 1e-9)
        checked += 1
    assert checked >= 1
