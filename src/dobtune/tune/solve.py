"""tune(): multi-start IPOPT over a process pool within a time budget, then verification.

Imports the base, model and sim layers and the other tune modules.
"""
from __future__ import annotations

import time
from dataclasses import replace

from dobtune import GAIN_NAMES, interrupt
from dobtune.tune.nlp import TuningNLP
from dobtune.tune.problem import TuningProblem
from dobtune.tune.results import STATUS_OPTIMAL
from dobtune.tune.settings import SolverSettings
from dobtune.tune.starts import start_points
from dobtune.tune.verify import _conclude

#: the one TuningNLP a worker process keeps (for the problem it last solved): bounded to one entry
_WORKER_NLP = {}


def _solve_in_worker(problem, settings, theta0, index, deadline=None, nlp_factory=TuningNLP):
    """One start in a worker process; None when the time budget ran out before it began
    (``deadline`` is a ``time.monotonic()`` value: the clock is system-wide on Linux)."""
    if deadline is not None and time.monotonic() >= deadline:
        return None
    key = (nlp_factory, problem, settings)
    if key not in _WORKER_NLP:
        _WORKER_NLP.clear()
        _WORKER_NLP[key] = nlp_factory(problem, settings)
    res = _WORKER_NLP[key].solve(theta0, deadline)
    res.index = index
    return res


def run_order(n):
    """The order the ``n`` starts of :func:`~dobtune.tune.starts.start_points` run in: the default
    start (the paper's gains, a family's defaults: the last) first, so a budget always leaves it
    run and the result is never worse than it (a start never ends worse than where it began,
    :meth:`~dobtune.tune.nlp.TuningNLP.solve`); then the others in index order. Results keep
    their index, so the order changes no result."""
    return [n - 1] + list(range(n - 1)) if n else []


def _run_starts(nlp, problem, starts, deadline, settings, progress, nlp_factory):
    """Each start's :class:`StartResult` by index (None: not run, the budget was spent), run in
    :func:`run_order`, over a process pool when ``settings.jobs`` > 1."""
    results = [None] * len(starts)
    n = len(starts)
    order = run_order(n)
    if settings.jobs > 1 and n > 1:
        # the workers are forked (interrupt.process_pool): each inherits this process's NLP, the
        # one it would build, instead of building it again (3-4 s each for the mixed tuning
        # through an implementation); under another start method each builds its own
        _WORKER_NLP.clear()
        _WORKER_NLP[(nlp_factory, problem, settings)] = nlp
        try:
            _run_pool(problem, starts, deadline, settings, progress, nlp_factory, order, results)
        finally:
            _WORKER_NLP.clear()
    else:
        for done, k in enumerate(order):
            if done > 0 and deadline is not None and time.monotonic() >= deadline:
                break  # the budget is spent (the default start runs first, so there is a result)
            results[k] = nlp.solve(starts[k], deadline)
            results[k].index = k
            if progress:
                progress(done + 1, n, results[k])
    return results


def _run_pool(problem, starts, deadline, settings, progress, nlp_factory, order, results):
    """The starts of :func:`_run_starts` over a process pool, into ``results`` by index."""
    from concurrent.futures import as_completed
    n = len(starts)
    with interrupt.process_pool(min(settings.jobs, n)) as ex:
        futs = {ex.submit(_solve_in_worker, problem, settings, starts[k], k, deadline, nlp_factory): k
                for k in order}
        done = 0
        for fut in as_completed(futs):
            r = None if fut.cancelled() else fut.result()
            if deadline is not None and time.monotonic() >= deadline:
                for f in futs:  # the budget is spent: starts not begun are not begun
                    f.cancel()
            if r is None:
                continue
            results[futs[fut]] = r
            done += 1
            if progress:
                progress(done, n, r)


def tune(problem=None, settings=None, *, progress=None, extra_starts=None, nlp_factory=TuningNLP,
         conclude=_conclude, weighting=None):
    """Tune the gains of ``problem`` by multi-start IPOPT and verify the answer.

    Parameters
    ----------
    problem : TuningProblem, optional
        Default: dobc in scaled coordinates on the paper's car and bump, 0.08 m and 2500 N.
    settings : SolverSettings, optional
    progress : callable, optional
        Called as ``progress(k, n, StartResult)`` when each start finishes (k-th finished of n).
    extra_starts : list of dict, optional
        More start points, {gain name: value} (others at the paper's values), projected.
    nlp_factory : callable, optional
        ``nlp_factory(problem, settings)`` builds the NLP (default :class:`TuningNLP`; hashable,
        it keys the worker's cached NLP).
    conclude : callable, optional
        ``conclude(nlp, start_results, seconds)`` verifies the best start (default the
        CVODES verification, returning a :class:`TuningResult`).
    weighting : {None, 'wk'}, optional
        The verification also runs the ISO 2631-1 Wk filter, so the tuned design's metrics
        include ``acc_wk_rms`` (a study's ``comfort_weighting``) even when the objective does
        not use it (it always runs when the objective does).

    Returns
    -------
    TuningResult
    """
    problem = problem or TuningProblem()
    settings = settings or SolverSettings()
    t0 = time.perf_counter()
    deadline = None if settings.max_seconds is None else time.monotonic() + settings.max_seconds
    nlp = nlp_factory(problem, settings)
    extra = list(extra_starts or [])
    if problem.warm_start:
        # tune on the one scenario first (cheap); its design becomes a start of the full problem
        one = next(sc for sc in problem.scenarios if sc.name == problem.warm_start)
        pre_settings = settings if deadline is None else replace(
            settings, max_seconds=max(deadline - time.monotonic(), 1e-3))
        pre = tune(replace(problem, scenarios=(one,), warm_start=None), pre_settings)
        if pre.status == STATUS_OPTIMAL:
            extra.append({n: v for n, v in zip(problem.family.names, nlp.design.vector(pre.gains)) if n in nlp.free})
    starts = start_points(nlp, extra)
    n = len(starts)
    results = _run_starts(nlp, problem, starts, deadline, settings, progress, nlp_factory)
    ran = [r for r in results if r is not None]
    if not ran:  # every worker found the budget spent: run the default start (stopped at once)
        ran = [nlp.solve(starts[-1], deadline)]
        ran[0].index = n - 1
    if conclude is not _conclude:
        return conclude(nlp, ran, time.perf_counter() - t0)
    res = _conclude(nlp, ran, time.perf_counter() - t0, weighting=weighting)
    res.starts_skipped = n - len(ran)
    if res.starts_skipped:
        res.message += (f" The time budget of {settings.max_seconds:g} s was spent: "
                        f"{res.starts_skipped} of {n} starts were not run.")
    return res
