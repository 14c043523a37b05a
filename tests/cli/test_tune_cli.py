"""`dobtune tune`: the --json contract, exit codes, one-line input errors, the acceptance run.

Numbers in the JSON are checked against independent references: the exact LTI response of the
reported gains (conftest: matrix exponential of the hand-assembled loop), the passive car's exact
metrics, and omega / n_j typed from docs/design.md for the theorem's conditions. The default-suite
runs use reduced budgets (--starts 0: only the paper's-gains start; fewer iterations); the
full default run is the slow acceptance test.

stdout is captured at the file-descriptor level (capfd), so anything CasADi or IPOPT prints
from C++ would also break the "stdout is one JSON object" check.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dobtune import cli
from dobtune.model.design import Design, Gains
from testkit import at_bounds

METRICS = {"acc_rms", "acc_peak", "body_travel_peak", "susp_travel_peak", "wheel_travel_peak",
           "force_peak", "force_rms", "tire_load_rms"}
YOUNG_COUNTS = (3, 1)
GRID = np.linspace(0.0, 3.0, 3001)


def _run(capfd, argv):
    code = cli.main(argv)
    cap = capfd.readouterr()
    return code, cap.out, cap.err


def _omega(car):
    return math.sqrt(car.Kt * car.Mb / (car.Mus * (car.Mb + car.Mus)))


def _gains(d):
    """Gains from a JSON gains object (backstepping: lambda/epsilon are null)."""
    lam = d["lambda"] or [1.0, 1.0]
    eps = [math.inf if e in ("inf", None) else e for e in (d["epsilon"] or ["inf", "inf"])]
    return Gains(tuple(d["c"]), tuple(lam), tuple(eps))


@pytest.fixture(scope="module")
def exact(paper_car, hand_loop, exact_response, ref_metrics):
    def run(controller, coordinates, gains):
        K = Design(paper_car, controller, coordinates).gain_matrix(gains)
        loop = hand_loop(paper_car, K, gains.lam, observer=(controller == "dobc"))
        assert np.all(np.linalg.eigvals(loop.A).real < 0)
        _, sig, integ = exact_response(loop, 0.05, 0.5, 0.25, GRID)
        return ref_metrics(sig, integ, 3.0)
    return run


def _check_contract(res, controller="dobc", coordinates="scaled"):
    """Fields and types of the `tune --json` object (not values)."""
    assert isinstance(res, dict)
    assert res["controller"] == controller and res["coordinates"] == coordinates
    assert res["status"] in ("optimal", "unconverged", "infeasible", "failed")
    assert isinstance(res["at_bounds"], dict)
    assert set(res["at_bounds"].values()) <= {"lower", "upper"}
    assert isinstance(res["message"], str) and res["message"]
    assert set(res["gains"]) >= {"c", "lambda", "epsilon"}
    assert len(res["gains"]["c"]) == 4
    if res["metrics"] is not None:
        assert set(res["metrics"]) >= METRICS
        assert all(isinstance(res["metrics"][k], float) for k in METRICS)
    for name, c in res["constraints"].items():
        assert set(c) >= {"value", "limit"}, name
    assert {"susp_travel_peak", "force_peak"} <= set(res["constraints"])
    assert isinstance(res["starts"], list) and res["starts"]
    for s in res["starts"]:
        assert set(s) >= {"status", "objective", "iterations", "seconds"}
        assert isinstance(s["status"], str)
        assert s["objective"] is None or isinstance(s["objective"], float)
        assert isinstance(s["iterations"], int) and s["iterations"] >= 0
        assert isinstance(s["seconds"], (int, float)) and s["seconds"] >= 0
    rows = res["comparison"]
    # a tuned row is 'tuned' only when that tuning ended optimal
    label = {"optimal": "tuned", "unconverged": "unconverged", "infeasible": "least-violating",
             "failed": "unverified"}
    assert [(r["label"], r["source"]) for r in rows] == [
        ("passive", "-"), ("backstepping (physical)", "paper"),
        ("backstepping (physical)", label[rows[2]["status"]]),
        ("dobc (physical)", "paper"), ("dobc (scaled)", label[rows[4]["status"]])]
    for r in rows:
        assert set(r) >= {"label", "controller", "coordinates", "source", "status", "gains",
                          "metrics", "within_limits", "reason"}
        if r["metrics"] is not None:
            assert set(r["metrics"]) >= METRICS
    refused = rows[3]
    assert refused["status"] == "refused" and refused["metrics"] is None
    assert isinstance(refused["reason"], str) and len(refused["reason"]) > 20
    assert refused["within_limits"] is None
    return rows


def _within(m, travel=0.08, force=2500.0):
    return m["susp_travel_peak"] <= travel and m["force_peak"] <= force


# --------------------------------------------------------------------------------------------
# --json contract on a reduced budget
# --------------------------------------------------------------------------------------------

def test_tune_json_contract_and_numbers(capfd, paper_car, exact, passive_reference):
    code, out, err = _run(capfd, ["tune", "--json", "--starts", "0", "--max-iter", "80", "--jobs", "1"])
    res = json.loads(out)  # stdout is exactly one JSON object
    rows = _check_contract(res)
    assert code == 0 and res["status"] == "optimal", res["message"]
    assert len(res["starts"]) == 1  # --starts 0: the paper's-gains start only
    g = _gains(res["gains"])
    ex = exact("dobc", "scaled", g)
    for k in METRICS:
        assert res["metrics"][k] == pytest.approx(ex[k], rel=1e-6, abs=1e-9), k
    cons = res["constraints"]
    assert cons["susp_travel_peak"] == {"value": pytest.approx(ex["susp_travel_peak"], rel=1e-6),
                                        "limit": 0.08}
    assert cons["force_peak"] == {"value": pytest.approx(ex["force_peak"], rel=1e-6), "limit": 2500.0}
    assert _within(ex)
    om = _omega(paper_car)
    for j, n in enumerate(YOUNG_COUNTS):
        c = cons[f"theorem{j + 1}"]
        assert c["value"] == pytest.approx(g.lam[j] / om, rel=1e-12)
        assert c["limit"] == pytest.approx(n * g.eps[j], rel=1e-12)
        assert c["value"] > c["limit"]
    # comparison rows carry numbers an independent computation reproduces
    passive, bs_paper, bs_tuned, _, dobc_tuned = rows
    for k in METRICS - {"force_peak", "force_rms"}:
        assert passive["metrics"][k] == pytest.approx(passive_reference[k], rel=1e-6), k
    ref = exact("backstepping", "physical", Gains())
    assert bs_paper["metrics"]["acc_rms"] == pytest.approx(ref["acc_rms"], rel=1e-6)
    assert bs_paper["within_limits"] is _within(ref)
    assert bs_tuned["status"] == "optimal" and bs_tuned["reason"] is None
    bt = exact("backstepping", "physical", _gains(bs_tuned["gains"]))
    assert bs_tuned["metrics"]["acc_rms"] == pytest.approx(bt["acc_rms"], rel=1e-6)
    assert bs_tuned["within_limits"] is True and _within(bt)
    assert bt["acc_rms"] < ref["acc_rms"]
    assert dobc_tuned["status"] == res["status"] and dobc_tuned["gains"] == res["gains"]
    assert dobc_tuned["metrics"] == res["metrics"] and dobc_tuned["within_limits"] is True


# --------------------------------------------------------------------------------------------
# Infeasible limits
# --------------------------------------------------------------------------------------------

def test_tune_force_limit_10_is_infeasible_exit_4(capfd):
    """A 10 N force limit cannot be met on the 5 cm bump: exit 4, status infeasible, and nothing
    calls the result tuned. Reduced budget (--starts 0 --max-iter 30). (Before commit 05defe3,
    smaller budgets turned the verdict into 'failed', exit 5: see
    test_tune.py::test_infeasible_limits_reported_infeasible_with_small_budget.)"""
    code, out, err = _run(capfd, ["tune", "--force-limit", "10", "--starts", "0", "--max-iter", "30",
                                  "--jobs", "1", "--json"])
    res = json.loads(out)
    rows = _check_contract(res)
    assert code == 4
    assert res["status"] == "infeasible"
    assert "not a tuned design" in res["message"]
    assert all(s["violation"] is None or s["violation"] > 1e-6 for s in res["starts"])
    # the reported design breaks the limit it was asked to meet, and says so
    c = res["constraints"]["force_peak"]
    assert c["limit"] == 10.0 and c["value"] > 10.0
    for r in (rows[2], rows[4]):  # both tuned rows: neither controller can meet 10 N
        assert r["status"] in ("infeasible", "failed")
        assert r["within_limits"] is not True
        assert isinstance(r["reason"], str) and r["reason"]
    assert rows[4]["status"] == "infeasible" and "not a tuned design" in rows[4]["reason"]
    # and the comparison's source column does not call them tuned either
    assert [r["source"] for r in (rows[2], rows[4])] == [
        {"infeasible": "least-violating", "failed": "unverified"}[r["status"]] for r in (rows[2], rows[4])]


def test_tuning_summary_does_not_call_an_infeasible_design_tuned():
    """The text summary (what `dobtune tune` prints without --json) of an infeasible result."""
    from dobtune.tune import Limits, SolverSettings, TuningProblem, tune

    res = tune(TuningProblem(limits=Limits(force=10.0)), SolverSettings(starts=0, max_iter=30))
    assert res.status == "infeasible", res.message
    text = cli.tuning_summary(res)
    first = text.splitlines()[0]
    assert first.startswith("status: infeasible")
    assert "NOT A TUNED DESIGN" in text
    force_line = next(line for line in text.splitlines() if line.strip().startswith("force_peak"))
    assert "VIOLATED" in force_line


# --------------------------------------------------------------------------------------------
# Bad input: exit 2, one line on stderr, nothing on stdout, no tuning started
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("args", [
    ["--fix", "foo=1"],
    ["--fix", "c1=abc"],
    ["--fix", "c1"],
    ["--fix", "c1=-3"],
    ["--fix", "lambda1=nan"],
    ["--fix", "eps1=inf"],                       # theorem on by default
    ["--controller", "backstepping", "--fix", "eps1=1"],
    ["--travel-limit", "-1"],
    ["--force-limit", "0"],
    ["--starts", "x"],
    ["--starts", "-1"],
    ["--max-iter", "0"],
    ["--jobs", "0"],
    ["--bound", "c1=5:1"],
    ["--bound", "c1=0:5"],
    ["--bound", "c1=1:inf"],
    ["--bound", "c1=a:b"],
    ["--bound", "foo=1:2"],
    ["--constraints", "everywhere"],
    ["--max-seconds", "0"],
    ["--max-seconds", "inf"],
    ["--max-seconds", "soon"],
], ids=lambda a: " ".join(a))


def test_tune_bad_input_one_line_exit_2(capfd, args):
    code, out, err = _run(capfd, ["tune", "--json", *args])
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("dobtune: error:")
    assert "Traceback" not in err
    # the message names the option the user typed (the last one given)
    assert [a for a in args if a.startswith("--")][-1] in lines[0], lines[0]


# --------------------------------------------------------------------------------------------
# Full budget (slow)
# --------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_tune_default_full_budget_acceptance(capfd, paper_car, exact, passive_reference):
    """`dobtune tune --json` with every default (8 + 1 starts, 50 iterations, jobs min(2, cores),
    both controllers for the comparison): optimal, >= 45 % below passive, limits honoured by
    the exact re-simulation of the reported gains, theorem met, exit 0."""
    code, out, err = _run(capfd, ["tune", "--json"])
    res = json.loads(out)
    rows = _check_contract(res)
    assert code == 0 and res["status"] == "optimal", res["message"]
    assert len(res["starts"]) == 9
    g = _gains(res["gains"])
    ex = exact("dobc", "scaled", g)
    assert res["metrics"]["acc_rms"] == pytest.approx(ex["acc_rms"], rel=1e-6)
    assert ex["acc_rms"] <= 0.55 * passive_reference["acc_rms"]
    assert _within(ex)
    om = _omega(paper_car)
    assert all(lam / om > n * eps for lam, n, eps in zip(g.lam, YOUNG_COUNTS, g.eps))
    # the full budget is at least as good as the paper's start alone (within solver tolerance)
    paper_start = res["starts"][-1]
    assert paper_start["objective"] is None or \
        ex["acc_rms"] / passive_reference["acc_rms"] <= paper_start["objective"] * (1 + 1e-6)
    bt = exact("backstepping", "physical", _gains(rows[2]["gains"]))
    assert rows[2]["status"] == "optimal" and _within(bt)
    assert ex["acc_rms"] < bt["acc_rms"]  # the proposed law, tuned, beats tuned backstepping


# --------------------------------------------------------------------------------------------
# Honest statuses, gains at bounds, a progress line per start
# --------------------------------------------------------------------------------------------

def test_tune_five_iterations_is_unconverged_exit_6(capfd):
    """`tune --starts 1 --max-iter 5 --json`: no start converges in 5 iterations (IPOPT says
    Maximum_Iterations_Exceeded for each), so the verified best design is 'unconverged', exit 6,
    and the comparison does not call it tuned. stderr has one progress line per start of each
    tuning: 2 for dobc, 2 for the comparison's backstepping tuning."""
    code, out, err = _run(capfd, ["tune", "--starts", "1", "--max-iter", "5", "--jobs", "1", "--json"])
    res = json.loads(out)
    rows = _check_contract(res)
    assert all(not s["status"].startswith(("Solve_Succeeded", "Solved_To_Acceptable")) for s in res["starts"])
    assert res["status"] == "unconverged" and code == 6, res["message"]
    assert rows[4]["source"] == "unconverged" and rows[4]["at_bounds"] == res["at_bounds"]
    mine = [ln for ln in err.splitlines() if ln.startswith("[dobc] ")]
    assert len(mine) == len(res["starts"]) == 2, err
    for k, ln in enumerate(mine, 1):
        assert ln.startswith(f"[dobc] {k}/2 done")
        obj = float(ln.split("objective ")[1].split(",")[0])
        assert any(s["objective"] == pytest.approx(obj, rel=1e-4) for s in res["starts"]), ln
    assert len([ln for ln in err.splitlines() if ln.startswith("[comparison] ")]) == 2


def test_tune_lists_gains_on_the_bound_given(capfd):
    """`--fix eps1=1 --bound lambda1=100:1000 --bound lambda2=1:50` with --no-theorem: the JSON's
    at_bounds is exactly the free gains within 1e-3 (relative) of the box given on the command
    line (recomputed here from the reported gains), and the text table has the column."""
    argv = ["tune", "--starts", "0", "--max-iter", "30", "--jobs", "1", "--no-theorem", "--fix", "eps1=1",
            "--bound", "lambda1=100:1000", "--bound", "lambda2=1:50"]
    code, out, err = _run(capfd, argv + ["--json"])
    res = json.loads(out)
    box = {"c1": (0.5, 500.0), "c2": (0.5, 500.0), "c3": (0.5, 500.0), "c4": (0.5, 500.0),
           "lambda1": (100.0, 1000.0), "lambda2": (1.0, 50.0), "eps2": (1e-2, 1e3)}
    g = dict(zip(["c1", "c2", "c3", "c4", "lambda1", "lambda2", "eps1", "eps2"],
                 res["gains"]["c"] + res["gains"]["lambda"] + res["gains"]["epsilon"]))
    ref = at_bounds(g, box)
    assert res["at_bounds"] == ref
    assert "eps1" not in res["at_bounds"]  # fixed, not searched
    text = cli.comparison_table([cli_row for cli_row in _rows_from_json(res["comparison"])])
    if ref:  # under the gains of the tuned row: the gains on a bound, by name
        line = next(ln for ln in text.splitlines() if "at a bound of the search box:" in ln)
        assert all(n in line for n in ref), line


def _rows_from_json(rows):
    from dobtune.tune import ComparisonRow
    return [ComparisonRow(**r) for r in rows]
