"""Requirements as columns of every table: `dobtune tune`'s comparison and a study report's
metrics table show each imposed requirement's achieved value and limit for every design
(fixed designs judged under the same requirements), end to end through the CLI.

References: the decay rate against numpy eigenvalues of the loop assembled by hand (conftest's
HandLoop, docs/design.md); the least contact-force change -max(Kt*(xw - r)) against the stored
trajectory's samples (exact);
the tire-load RMS against the exact LTI response (matrix exponential, conftest) of the passive car
and the paper's gains, and against the trapezoid rule on the stored trajectory; the static load
typed as (Mb + Mus) * 9.80665.
"""
from __future__ import annotations

import json
import os
from dataclasses import replace

import numpy as np
import pytest

from dobtune import cli
from dobtune.cli.tables import comparison_table
from dobtune.model.design import Design, Gains
from dobtune.sim.metrics import METRIC_NAMES
from dobtune.tune import ComparisonRow
from testkit import study_text

SIGMA = 145.0  # above the free optimum's ~143 1/s: the requirement is active
G = 9.80665


def _decay(loop):
    return float(-np.max(np.linalg.eigvals(loop.A).real))


def _gains(d):
    return Gains(tuple(d["c"]))


def test_tune_decay_rate_in_json_limits_requirements_and_comparison_table(capfd, monkeypatch, paper_car,
                                                                          hand_loop):
    """The whole `tune --json` path; the comparison's dobc tuning (not checked here; under this
    decay rate it runs its 100 iterations at ~3 s each) gets 3 iterations."""
    import dobtune.tune as package

    tune = package.tune

    def short_dobc(problem, settings, **kw):
        if problem.controller == "dobc":
            settings = replace(settings, max_iter=3)
        return tune(problem, settings, **kw)

    monkeypatch.setattr(package, "tune", short_dobc)
    code = cli.main(["tune", "--controller", "backstepping", "--decay-rate", str(SIGMA), "--t-end", "1",
                     "--starts", "0", "--max-iter", "100", "--jobs", "1", "--json"])
    res = json.loads(capfd.readouterr().out)
    assert code == 0 and res["status"] == "optimal", res["message"]
    assert res["settings"]["problem"]["limits"]["decay_rate"] == SIGMA
    design = Design(paper_car, "backstepping", "physical")
    tuned = _decay(hand_loop(paper_car, design.gain_matrix(_gains(res["gains"]))))
    assert tuned >= SIGMA
    assert res["requirements"]["decay_rate"] == pytest.approx(tuned, rel=1e-9)
    rows = res["comparison"]
    passive, paper, bs_tuned = rows[:3]
    # every design judged under the same requirement: the hand loop's eigenvalues
    expected = {0: _decay(hand_loop(paper_car, np.zeros(6))),
                1: _decay(hand_loop(paper_car, design.gain_matrix(Gains()))), 2: tuned}
    for i, ref in expected.items():
        req = rows[i]["requirements"]["decay_rate"]
        assert req["limit"] == SIGMA and req["sense"] == ">"
        assert req["value"] == pytest.approx(ref, rel=1e-9), rows[i]["label"]
    assert expected[1] == pytest.approx(40.0, rel=1e-9)  # the paper's c = 40 1/s
    assert passive["within_limits"] is False and paper["within_limits"] is False  # slower than SIGMA
    assert bs_tuned["within_limits"] is True and bs_tuned["source"] == "tuned"
    # the comparison table shows the achieved value and the limit in a column each
    # (names on the first header line, units and '(margin)' on the second; the limit is the
    # command's, printed above the table)
    text = comparison_table([ComparisonRow(**r) for r in rows], wide=True)
    lines = text.splitlines()
    assert "decay_rate" in lines[0].split() and "[1/s] (margin)" in lines[1]
    for i, ref in expected.items():
        line = lines[3 + i]
        margin = f"({100 * (ref - SIGMA) / SIGMA:.0f}%)"  # the fraction of the limit left
        assert f"{ref:.4g}" in line.split() and margin in line.split(), line


def test_tune_without_requirements_has_no_requirement_cells(paper_car):
    """No requirement on: the rows carry none and the table has exactly its former columns."""
    row = ComparisonRow("passive", "passive", "physical", "-", "simulated", None,
                        {k: 1.0 for k in METRIC_NAMES}, True)
    assert "requirements" not in row.as_dict()
    header = comparison_table([row]).splitlines()[0].split()
    assert not any("_limit" in h or "_margin" in h for h in header) and "decay_rate" not in header


def _trapezoid_rms(t, x):
    t, x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
    return float(np.sqrt(np.sum((x[1:] ** 2 + x[:-1] ** 2) * np.diff(t)) / 2 / (t[-1] - t[0])))


def test_study_report_tire_load_rms_limit_for_every_design(tmp_path, capfd, paper_car, hand_loop,
                                                           exact_response, ref_metrics):
    limit = 300.0
    study = tmp_path / "reqcols.yaml"
    study.write_text(study_text("reqcols", limit=limit))
    assert cli.main(["run", str(study), "--out", str(tmp_path / "res")]) == 0
    capfd.readouterr()
    folder = tmp_path / "res" / "reqcols"
    with open(folder / "report" / "metrics.json", encoding="utf-8") as fh:
        table = json.load(fh)
    assert {"tire_load_rms_limit", "tire_load_rms_margin", "tire_load_min", "tire_load_min_limit"} <= set(
        table["columns"])
    assert "decay_rate" not in table["columns"] and "end_state" not in table["columns"]  # not imposed
    assert "<name>_limit = its limit" in (folder / "report" / "metrics.md").read_text(encoding="utf-8")
    points = {}
    for name in os.listdir(folder / "points"):
        with open(folder / "points" / name, encoding="utf-8") as fh:
            doc = json.load(fh)
        points[doc["hash"]] = doc
    rows = table["rows"]
    assert [(r["controller"], r["source"]) for r in rows] == [
        ("passive", "fixed"), ("backstepping-paper", "fixed"), ("backstepping-tuned", "paper"),
        ("backstepping-tuned", "tuned")]
    static = (paper_car.Mb + paper_car.Mus) * G
    grid = np.linspace(0.0, 1.0, 1001)
    design = Design(paper_car, "backstepping", "physical")
    exact = {"passive": np.zeros(6), "backstepping-paper": design.gain_matrix(Gains())}
    for r in rows:
        doc = points[r["point"]]
        traj = doc["paper"]["trajectory"] if r["source"] == "paper" else doc["trajectory"]
        tl = np.asarray(traj["signals"]["tire_load"], dtype=float)
        assert r["tire_load_rms_limit"] == limit
        assert r["tire_load_rms_margin"] == pytest.approx((limit - r["tire_load_rms"]) / limit, rel=1e-12)
        # the stored trajectory: its least contact-force change -Kt*(xw - r) exactly, its RMS to the
        # trapezoid rule's error on the 1 ms grid of 7-digit samples (the stored metric is the
        # integrator's quadrature)
        assert r["tire_load_min"] == pytest.approx(float(np.min(-tl)), rel=1e-9, abs=0)
        assert r["tire_load_min_limit"] == pytest.approx(-static, rel=1e-12)
        assert r["tire_load_min_margin"] == pytest.approx((r["tire_load_min"] + static) / static, rel=1e-9)
        assert r["tire_load_rms"] == pytest.approx(_trapezoid_rms(traj["time"], tl), rel=1e-4)
        if r["controller"] in exact:
            _, sig, integ = exact_response(hand_loop(paper_car, exact[r["controller"]]), 0.05, 0.5, 0.25, grid)
            assert r["tire_load_rms"] == pytest.approx(ref_metrics(sig, integ, 1.0)["tire_load_rms"], rel=1e-6)
    fixed_paper, tuned_paper, tuned = rows[1], rows[2], rows[3]
    # the paper's gains as a fixed design and as the tuned point's reference: the same judgement
    for k in ("tire_load_rms", "tire_load_min", "tire_load_rms_margin"):
        assert fixed_paper[k] == pytest.approx(tuned_paper[k], rel=1e-12), k
    assert tuned["tire_load_rms"] <= limit and tuned["tire_load_rms_margin"] >= 0
    assert rows[0]["tire_load_rms_margin"] < 0 and fixed_paper["tire_load_rms_margin"] < 0  # both above 300 N


def test_requirement_cells_margins_by_hand():
    """Margins typed by hand: the fraction of the limit left, > 0 when met, for upper limits,
    lower limits and the negative limit of tire contact (-static load)."""
    from dobtune.tune import Limits
    from dobtune.tune.verify import requirement_cells, requirement_entries

    lim = Limits(tire_load_rms=300.0, tire_contact=True, decay_rate=20.0, rest_at_end=0.05)
    values = {"tire_load_rms": 330.0, "tire_load_min": -1000.0, "decay_rate": 25.0, "end_state": 0.01,
              "contact_margin": 0.75, "static_load": 4000.0}
    cells = requirement_cells(requirement_entries(lim, values), METRIC_NAMES)
    assert list(cells) == ["tire_load_rms_limit", "tire_load_rms_margin", "tire_load_min", "tire_load_min_limit",
                           "tire_load_min_margin", "decay_rate", "decay_rate_limit", "decay_rate_margin",
                           "end_state", "end_state_limit", "end_state_margin"]
    assert cells["tire_load_rms_margin"] == pytest.approx(-0.1, rel=1e-12)       # (300 - 330)/300
    assert cells["tire_load_min_limit"] == -4000.0
    assert cells["tire_load_min_margin"] == pytest.approx(0.75, rel=1e-12)       # (-1000 + 4000)/4000
    assert cells["decay_rate_margin"] == pytest.approx(0.25, rel=1e-12)          # (25 - 20)/20
    assert cells["end_state_margin"] == pytest.approx(0.8, rel=1e-12)            # (0.05 - 0.01)/0.05
    assert requirement_entries(Limits(), values) == {}
