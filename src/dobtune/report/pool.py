"""The processes a report's figures are drawn in: one forked at once that imports matplotlib
while the report's own process reads the results and writes the tables, and draws the figures
it is sent there and in processes forked from it (:class:`FigurePool`).

Imports nothing heavy (no numpy, no matplotlib), so that the command can start the drawing
process before it imports the report layer; the drawing process imports
:mod:`dobtune.report.plots` itself.
"""
from __future__ import annotations

import contextlib
import os

#: most processes a report draws its figures in by default (:func:`figure_jobs`)
MAX_FIGURE_JOBS = 4


def figure_jobs(jobs=None):
    """Processes to draw a report's figures in: ``jobs``, or by default (None) the idle cores
    of those this process may run on (the cores less those busy now, :func:`_busy_cores`), at
    least one and at most :data:`MAX_FIGURE_JOBS`.

    The drawing process imports matplotlib once more (about 0.7 s of CPU), which only pays off
    on a core nobody else is using: on a busy machine the figures are drawn in the report's own
    process."""
    if jobs is not None:
        return max(1, int(jobs))
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    busy = _busy_cores()
    idle = cores if busy is None else int(cores - busy + 0.5)
    return max(1, min(cores, idle, MAX_FIGURE_JOBS))


def _busy_cores(path="/proc/loadavg"):
    """The cores other processes use now: on Linux the scheduling entities running or ready to
    run at this moment, less this process (``/proc/loadavg``'s fourth field), elsewhere the
    1-minute load average (which lags: right after a run of the study it still counts the
    run), or None."""
    try:
        with open(path, encoding="ascii") as fh:
            return max(int(fh.read().split()[3].split("/")[0]) - 1, 0)
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return None


def _warm_worker():
    """What every figure needs, done once as the process the figures are drawn from starts:
    matplotlib and its PDF backend (with fontTools) imported, mathtext's grammar built. That
    process is forked before the report's imports matplotlib, so the imports run while the
    report writes its tables; the processes it forks to draw inherit them."""
    from dobtune.report import plots  # noqa: F401  (matplotlib, without its set() docstrings)
    import matplotlib.backends.backend_pdf  # noqa: F401
    from matplotlib.mathtext import MathTextParser

    MathTextParser("path").parse("$x$", 72)


class RemoteTraceback(Exception):
    """The traceback of an error raised in a figure process (the cause of the error re-raised
    here)."""

    def __str__(self):
        return "\n" + self.args[0]


class Stopped(SystemExit):
    """A drawing process was sent SIGTERM (by the report, or by its parent's end): the figure
    being written is abandoned (its temporary file removed) and the process ends quietly."""


class FiguresFailed(RuntimeError):
    """The process drawing a report's figures ended before it sent them (killed outright)."""


def _stop(signum, frame):
    raise Stopped(128 + signum)


def _die_with_parent():
    """In a drawing process: Ctrl-C is the report's to handle (it then waits for this process);
    SIGTERM ends it (:class:`Stopped`: the figure being written is abandoned cleanly), and so
    does its parent's end (Linux: ``PR_SET_PDEATHSIG`` sends it SIGTERM), so that no drawing
    process outlives a report killed outright."""
    import signal

    from dobtune import interrupt

    interrupt._worker_init()
    signal.signal(signal.SIGTERM, _stop)
    parent = os.getppid()
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError, TypeError):
        return
    if os.getppid() != parent:  # the parent ended before the request took effect
        os._exit(1)


def _figure_process(conn, other, workers):
    """The process a :class:`FigurePool` draws in: imports matplotlib (:func:`_warm_worker`),
    then draws every list of jobs it is sent (:func:`_draw_shared`) and sends back its paths or
    its error, until it is sent None or the report's end of the pipe is closed (``other``, the
    copy of that end this process was forked with, is closed first)."""
    other.close()
    _die_with_parent()
    _warm_worker()  # Stopped (SIGTERM) anywhere here ends the process quietly, exit code 143
    while True:
        try:
            jobs = conn.recv()
        except (EOFError, OSError):  # the report's process is gone
            return
        if jobs is None or not _run_and_reply(conn, lambda: _draw_shared(jobs, workers)):
            return


def _run_and_reply(conn, work):
    """``work()``, its result sent on ``conn`` as ("paths", result, None), or its error as
    ("error", error, traceback text); :class:`Stopped` passes through. False when the other
    end of the pipe is gone."""
    import traceback

    try:
        reply = ("paths", work(), None)
    except Stopped:
        raise
    except BaseException as err:  # noqa: BLE001  (sent back and raised there)
        reply = ("error", err, traceback.format_exc())
    try:
        try:
            conn.send(reply)
        except OSError:
            raise
        except Exception:  # noqa: BLE001  (an error that does not pickle: its text)
            conn.send(("error", RuntimeError(repr(reply[1])), reply[2]))
    except OSError:
        return False
    return True


class FigurePool:
    """Where a report's figures are drawn (:func:`figure_pool`): one process forked at once,
    which imports matplotlib while this process reads the results and builds the jobs (from
    :mod:`dobtune.report.looks`, without matplotlib), and draws each list of jobs
    :meth:`submit` sends it in ``workers`` processes (itself and ``workers - 1`` forked from it,
    :func:`_draw_shared`), so that matplotlib is imported once.

    :meth:`close` waits for the jobs sent (an interrupt included: every figure is finished and
    renamed into place, never left half-written) and ends the process; one that was sent no
    jobs is killed at once (the figures were kept, or the command's arguments were wrong)."""

    def __init__(self, workers):
        import multiprocessing

        ctx = multiprocessing.get_context("fork")
        self.workers = int(workers)
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(target=_figure_process, args=(child, self._conn, self.workers))
        self._process.start()
        child.close()
        self._sent, self._replies, self._sender, self._closed = 0, [], None, False

    def _send(self, message):
        """Send ``message`` from a thread: the pipe holds a few kB, and the process reads its
        jobs only once it has imported matplotlib, which the caller does not wait for."""
        import threading

        if self._sender is not None:
            self._sender.join()  # in order
        self._sender = threading.Thread(target=self._send_now, args=(message,), daemon=True)
        self._sender.start()

    def _send_now(self, message):
        try:
            self._conn.send(message)
        except (OSError, ValueError):  # the process is gone: wait() and close() say so
            pass

    def submit(self, jobs):
        """Send ``jobs`` (as :func:`submit` takes them); returns the function that waits for
        their paths (in job order) and raises their error."""
        self._send(jobs)
        index, self._sent = self._sent, self._sent + 1

        def wait():
            while len(self._replies) <= index:
                self._replies.append(_receive(self._conn, self._process))
            kind, value, trace = self._replies[index]
            if kind == "error":
                raise value from (RemoteTraceback(trace) if trace else None)
            return value

        return wait

    def close(self):
        """Wait for the jobs sent, then end the process (at once when none was sent). Replies
        nobody waited for (after an interrupt) are read and dropped, so that the process is
        never left blocked on a full pipe. Closing again does nothing."""
        if self._closed:
            return
        self._closed = True
        if self._sent:
            self._send(None)
            while self._process.is_alive():
                try:
                    if self._conn.poll(0.05):
                        self._conn.recv()
                except (EOFError, OSError):
                    break
        else:  # it has written nothing: killed, not asked (a SIGTERM raised inside its imports,
            # e.g. in a finalizer, can be swallowed there)
            self._process.kill()
        self._process.join()
        if self._sender is not None:
            self._sender.join(1.0)  # done unless the process died unread
        self._conn.close()


def _signal_name(signum):
    import signal

    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


_early = []  # a FigurePool started by start_early(), not yet taken by figure_pool()


def _forks():
    """Whether drawing processes are forked here: where fork exists and is safe (not macOS,
    whose system libraries may not survive a fork; Python's own default there is spawn)."""
    import multiprocessing
    import sys

    return "fork" in multiprocessing.get_all_start_methods() and sys.platform != "darwin"


def start_early():
    """Start the drawing process of a report with the default number of processes
    (:func:`figure_jobs`) now, before the command's parser and the report layer are imported
    (about 0.3 s and 0.5 s): the next :func:`figure_pool` of that size takes it. Returns the
    function that closes it if nobody took it (e.g. the arguments were wrong)."""
    workers = figure_jobs()
    if workers >= 2 and _forks() and not _early:
        _early.append(FigurePool(workers))

    def close():
        while _early:
            _early.pop().close()

    return close


@contextlib.contextmanager
def figure_pool(workers):
    """A :class:`FigurePool` of ``workers`` processes to draw figures in (:func:`submit`), or
    None with fewer than two workers or where processes are not forked (:func:`_forks`: Windows,
    macOS): the figures are then drawn in this process. ``workers`` None: the default (:func:`figure_jobs`),
    or the pool :func:`start_early` started, which is taken instead of starting one."""
    early = _early.pop() if _early else None
    if early is not None and workers is not None and early.workers != int(workers):
        early.close()
        early = None
    if early is None:
        workers = figure_jobs(workers)
        if workers < 2 or not _forks():
            yield None
            return
    pool = early or FigurePool(workers)
    try:
        yield pool
    finally:
        pool.close()


def drawn(name, *args, **kwargs):
    """``dobtune.report.plots.<name>(*args, **kwargs)``: a figure job (:func:`submit`) named by
    its function, so that the process building the job need not import matplotlib."""
    from dobtune.report import plots

    return getattr(plots, name)(*args, **kwargs)


def _shares(costs, n):
    """Job indices in ``n`` shares of about equal cost (the costliest first, each to the share
    with the least so far)."""
    shares, load = [[] for _ in range(n)], [0.0] * n
    for i in sorted(range(len(costs)), key=lambda i: -costs[i]):
        k = load.index(min(load))
        shares[k].append(i)
        load[k] += costs[i]
    return shares


#: seconds a drawing process stopped by SIGTERM gets to end before it is killed
GRACE = 5.0


def _receive(conn, process):
    """The reply a process sends on ``conn``; :class:`FiguresFailed` when it ended without one
    (polled: processes forked from it may hold the pipe open after it died)."""
    while True:
        if conn.poll(0.1):
            try:
                return conn.recv()
            except EOFError:
                pass
        elif process.is_alive():
            continue
        code = process.exitcode
        how = f"killed by {_signal_name(-code)}" if code is not None and code < 0 else f"exit code {code}"
        raise FiguresFailed(f"the process drawing the figures ended ({how}) before it sent them")


def _draw_share(conn, other, jobs, share):
    """In a process forked from the drawing one: the jobs of ``share`` (inherited with the
    fork, not sent), their paths sent back on ``conn``."""
    other.close()
    _die_with_parent()
    _run_and_reply(conn, lambda: {i: jobs[i][0](*jobs[i][1], **jobs[i][2]) for i in share})


def _draw_shared(jobs, workers):
    """In the process that imported matplotlib (:func:`figure_pool`): the jobs in ``workers``
    processes, this one and ``workers - 1`` forked from it (each a share, :func:`_shares`);
    their paths in job order. An error in any of them (or SIGTERM here) ends the others."""
    import multiprocessing

    n = max(1, min(int(workers), len(jobs)))
    shares = _shares([job[3] for job in jobs], n)
    ctx = multiprocessing.get_context("fork")
    helpers = []
    try:
        for share in shares[1:]:
            mine, theirs = ctx.Pipe(duplex=False)
            process = ctx.Process(target=_draw_share, args=(theirs, mine, jobs, share))
            process.start()
            theirs.close()
            helpers.append((process, mine))
        out = {i: jobs[i][0](*jobs[i][1], **jobs[i][2]) for i in shares[0]}
        for process, conn in helpers:
            kind, value, trace = _receive(conn, process)
            if kind == "error":
                raise value from (RemoteTraceback(trace) if trace else None)
            out.update(value)
    finally:
        for process, conn in helpers:
            if process.exitcode is None:
                process.terminate()  # Stopped: the figure it writes abandoned cleanly
                process.join(GRACE)
                if process.exitcode is None:
                    process.kill()  # its temporary file is removed by the next report
            process.join()
            conn.close()
    return [p for i in range(len(jobs)) for p in out[i]]


def submit(jobs, pool=None):
    """Start drawing jobs ``(function, args, kwargs, cost)`` (each function returns a list of
    written paths; :func:`drawn` names a function of :mod:`dobtune.report.plots`): in ``pool``
    (:func:`figure_pool`, shared by cost: e.g. the number of panels), else here and now. Each
    figure is independent of the others (same inputs, its own files).

    Returns
    -------
    callable
        Waits for the jobs and returns their paths in job order (the caller may work meanwhile).
    """
    if pool is None or not jobs:
        out = [p for func, args, kwargs, _ in jobs for p in func(*args, **kwargs)]
        return lambda: out
    return pool.submit(jobs)


def draw(jobs, workers=1):
    """Draw jobs (as :func:`submit` takes them) in ``workers`` processes (:func:`figure_pool`;
    never more than there are jobs) and return their paths in job order."""
    with figure_pool(min(int(workers or 1), len(jobs))) as pool:
        return submit(jobs, pool)()
