"""Budgets that mean what they say (issue 22, item 6).

``--max-seconds`` is the budget of the whole `dobtune tune` command (the comparison's tuning
shares it), and the paper's or the family's default start always runs first, so a tiny budget
still gives a result at least as good as that start. The reference is the default start's own
objective, evaluated independently (``evaluate`` of the default gains, normalised by the passive
car as the objective is); both sides are verified simulations at the default tolerances, which
agree with a tight solution to 7e-7 (docs/verification.md), so 1e-5 (relative) is a safe margin.
"""
from __future__ import annotations

import json
import time

import pytest

from dobtune import cli
from dobtune.model.design import FamilyGains, Gains
from dobtune.sim.evaluation import evaluate
from dobtune.tune import Limits, SolverSettings, TuningProblem, tune
from dobtune.tune.solve import run_order

LIMITS = Limits(0.08, 2500.0)


def _default_objective(controller, coordinates="physical"):
    gains = Gains() if controller == "backstepping" else FamilyGains(controller)
    return (evaluate(controller, gains, coordinates).metrics["acc_rms"]
            / evaluate("passive").metrics["acc_rms"])


@pytest.mark.parametrize("jobs", [1, 2])
def test_tiny_budget_never_worse_than_the_default_start(jobs):
    pb = TuningProblem(controller="skyhook", limits=LIMITS)
    res = tune(pb, SolverSettings(starts=3, jobs=jobs, max_seconds=1e-3))
    ran = {s.index for s in res.starts}
    assert 3 in ran  # the default start (the last index) ran, though the budget was spent at once
    assert res.metrics is not None and res.status in ("optimal", "unconverged")
    tuned = res.metrics["acc_rms"] / evaluate("passive").metrics["acc_rms"]
    ref = _default_objective("skyhook")
    assert tuned <= ref * (1 + 1e-5)
    assert res.best.objective <= ref * (1 + 1e-5)


def test_tiny_budget_paper_start_backstepping():
    """The recursion's default start is the paper's gains (c = 40): run first, never bettered by
    a worse end point (a 3 kN force limit: the paper's gains need 2.68 kN, so the start is feasible)."""
    pb = TuningProblem(controller="backstepping", coordinates="physical", limits=Limits(0.08, 3000.0))
    res = tune(pb, SolverSettings(starts=2, jobs=1, max_seconds=1e-3))
    assert [s.index for s in res.starts] == [2] and res.starts_skipped == 2
    assert res.best.feasible
    assert res.best.objective <= _default_objective("backstepping") * (1 + 1e-5)


def test_run_order_default_first():
    assert run_order(4) == [3, 0, 1, 2] and run_order(1) == [0] and run_order(0) == []


def test_budget_shares_what_is_left():
    from dobtune.cli.tune import Budget

    now = [100.0]
    b = Budget(10.0, clock=lambda: now[0])
    st = SolverSettings()
    assert b.share(st, 2).max_seconds == pytest.approx(5.0)
    now[0] += 3.0  # the first tuning took 3 s of its 5: the second gets all 7 left
    assert b.share(st, 1).max_seconds == pytest.approx(7.0)
    now[0] += 20.0  # spent: each tuning still runs its default start, stopped at once
    assert b.share(st, 1).max_seconds == pytest.approx(1e-3)
    assert Budget(None).share(st, 2) is st


def test_tune_command_budget_covers_the_comparison(capsys, monkeypatch):
    """Every tuning `tune` runs (its own and the comparison's) ends by the command's deadline
    (IPOPT's wall-time limit; a start begun before it ends at it)."""
    import dobtune.tune as package

    real, deadlines = package.tune, []

    def recording(problem, settings, **kw):
        now = time.monotonic()
        deadlines.append((problem.controller, now, now + settings.max_seconds))
        return real(problem, settings, **kw)

    monkeypatch.setattr(package, "tune", recording)
    t0 = time.monotonic()
    code = cli.main(["tune", "--controller", "backstepping", "--starts", "2", "--jobs", "1",
                     "--max-seconds", "0.5", "--force-limit", "3000", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code in (0, 6)
    assert [c for c, _, _ in deadlines] == ["backstepping", "dobc"]  # the comparison tuned dobc too
    # by the command's deadline, or (budget spent) the 1 ms that runs the default start alone. The
    # budget starts inside the command, after t0 and before the first tuning: its deadline is at
    # most the first tuning's start + 0.5 s (t0 + 0.5 would count the parsing against it, a race
    # on a loaded machine); a budget spent twice puts the comparison's deadline past that
    first = deadlines[0][1]
    assert t0 <= first
    assert all(d <= max(first + 0.5, now) + 1e-3 + 1e-9 for _, now, d in deadlines)
    assert out["time_budget"]["max_seconds"] <= 0.25 + 1e-9  # at most half: the other half for dobc
