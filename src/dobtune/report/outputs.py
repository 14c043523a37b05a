"""Drawing a report's figures: each figure is a :class:`FigureJob` (a function of
:mod:`dobtune.report.plots` and its arguments), drawn in this process, or with ``--jobs N`` in
the project's one process pool (:func:`dobtune.interrupt.process_pool`, as a study's points).
"""
from __future__ import annotations

from dataclasses import dataclass, field


class FiguresFailed(RuntimeError):
    """A process drawing a report's figures ended before it returned them (killed outright)."""


@dataclass(frozen=True)
class FigureJob:
    """One figure: ``dobtune.report.plots.<name>(*args, **kwargs)``, which writes its files and
    returns their paths."""

    name: str
    args: tuple = ()
    kwargs: dict = field(default_factory=dict)

    def __call__(self):
        from dobtune.report import plots

        return getattr(plots, self.name)(*self.args, **self.kwargs)


def _run(job):
    """In a pool worker: draw one figure; its paths."""
    return job()


def draw(jobs, workers=1):
    """Draw ``jobs`` (:class:`FigureJob`) and return their paths in job order: in this process
    with one worker, else in ``workers`` processes of the pool (never more than there are
    jobs). A worker killed outright raises :class:`FiguresFailed`; an interrupt (SIGINT,
    SIGTERM) stops the workers and is raised here."""
    from concurrent.futures.process import BrokenProcessPool

    from dobtune.interrupt import process_pool

    jobs = list(jobs)
    n = min(int(workers or 1), len(jobs))
    if n <= 1:
        return [p for job in jobs for p in job()]
    from dobtune.report import plots  # noqa: F401  (imported once, before the workers are forked)

    try:
        with process_pool(n) as ex:
            return [p for paths in ex.map(_run, jobs) for p in paths]
    except BrokenProcessPool as err:
        raise FiguresFailed(f"a process drawing the figures ended before it returned them ({err})") from None
