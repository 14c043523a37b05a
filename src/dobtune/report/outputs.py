"""A report's outputs: each figure is a :class:`FigureJob` (a function of
:mod:`dobtune.report.plots` and its arguments), drawn in this process, or with ``--jobs N`` in
the project's one process pool (:func:`dobtune.interrupt.process_pool`, as a study's points);
every output (table, figure, data file, README) is recorded complete, with the options that
made it, only once it is written (:class:`Record`).
"""
from __future__ import annotations

import hashlib
import json
import os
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

    @property
    def files(self):
        """The names of the files it writes: its ``stem`` in each format of its ``look``, and its
        caption ``stem.txt``."""
        from dobtune.report.looks import Look

        look = self.kwargs.get("look") or Look()
        return [f"{self.kwargs['stem']}.{ext}" for ext in look.formats] + [f"{self.kwargs['stem']}.txt"]


def queue(todo, name, *args, **kwargs):
    """``plots.<name>(*args, **kwargs)`` now (its paths), or, with a ``todo`` list, queued there
    as a :class:`FigureJob` and no paths yet."""
    job = FigureJob(name, args, kwargs)
    if todo is None:
        return job()
    todo.append(job)
    return []


def _run(job):
    """In a pool worker: draw one figure; its paths."""
    return job()


def draw(jobs, workers=1, done=None):
    """Draw ``jobs`` (:class:`FigureJob`) and return their paths in job order: in this process
    with one worker, else in ``workers`` processes of the pool (never more than there are
    jobs). ``done(job, paths)`` is called here as each job's files are written (in job order).
    A worker killed outright raises :class:`FiguresFailed`; an interrupt (SIGINT, SIGTERM)
    stops the workers and is raised here."""
    from concurrent.futures.process import BrokenProcessPool

    from dobtune.interrupt import process_pool

    jobs = list(jobs)
    done = done or (lambda job, paths: None)
    n = min(int(workers or 1), len(jobs))
    out = []
    if n <= 1:
        for job in jobs:
            out.append(job())
            done(job, out[-1])
        return [p for paths in out for p in paths]
    from dobtune.report import plots  # noqa: F401  (imported once, before the workers are forked)

    try:
        with process_pool(n) as ex:
            for job, paths in zip(jobs, ex.map(_run, jobs)):
                out.append(paths)
                done(job, paths)
    except BrokenProcessPool as err:
        raise FiguresFailed(f"a process drawing the figures ended before it returned them ({err})") from None
    return [p for paths in out for p in paths]


def digest(*parts, files=()):
    """sha256 (hex) of ``parts`` as JSON (keys sorted, anything else as its str) and of the bytes
    of ``files`` (a missing one by its name)."""
    h = hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode())
    for path in files:
        try:
            with open(path, "rb") as fh:
                h.update(hashlib.sha256(fh.read()).digest())
        except OSError:
            h.update(b"missing " + os.fsencode(path))
    return h.hexdigest()


class Record:
    """The outputs of a report folder recorded complete: file name -> the ``key`` (a digest of
    the options and inputs that made it) and the ``options`` themselves, in ``path`` (JSON,
    written atomically after every change).

    A report first keeps only the records of the outputs it will keep (:meth:`keep_only`), so
    that no output it rewrites is recorded while it is rewritten, then records each output once
    it is written (:meth:`add`). An output without a record, or recorded with another key, is
    made again by the next report, whatever stopped this one."""

    FORMAT = 1

    def __init__(self, path):
        self.path = path
        try:
            with open(path, encoding="utf-8") as fh:
                doc = json.load(fh)
            entries = doc["outputs"] if doc.get("format") == self.FORMAT else {}
            self.outputs = {str(k): dict(v) for k, v in entries.items() if isinstance(v, dict)}
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            self.outputs = {}

    def complete(self, folder, names, key):
        """Whether every file of ``names`` is in ``folder`` and recorded with ``key``."""
        return bool(names) and all(self.outputs.get(n, {}).get("key") == key
                                   and os.path.isfile(os.path.join(folder, n)) for n in names)

    def keep_only(self, names):
        """Forget every record but those of ``names``."""
        names = set(names)
        self.outputs = {k: v for k, v in self.outputs.items() if k in names}
        self.save()

    def add(self, paths, key, options):
        """Record the files of ``paths`` complete, made with ``options`` (``key`` their digest)."""
        for p in paths:
            self.outputs[os.path.basename(p)] = {"key": key, "options": options}
        self.save()

    def save(self):
        from dobtune.study.runner import atomic_write

        atomic_write(self.path, json.dumps({"format": self.FORMAT, "outputs": self.outputs}, sort_keys=True,
                                           default=str) + "\n")
