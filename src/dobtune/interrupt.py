"""SIGINT and SIGTERM: stop a command cleanly, never turn the signal into a result.

While a command runs (:func:`handling`), both signals are recorded and raise
:class:`Interrupted` where Python code is running. CasADi catches exceptions raised inside
callbacks (an IPOPT evaluation then just "fails" and the solver backs off) and CVODES runs
without returning to Python, so the record is checked again (:func:`check`) where CasADi
returns: after every integrator and nlpsol call and on entry to every simulation callback.
``Interrupted`` subclasses ``KeyboardInterrupt`` (a ``BaseException``): no ``except
Exception`` can take it for an evaluation error or a failed point.

Worker processes of local pools ignore SIGINT (a terminal's Ctrl-C reaches the whole process
group; the parent decides) and die on SIGTERM, which the parent sends them on any interrupt
(:func:`process_pool`), then waits for them.
"""
from __future__ import annotations

import contextlib
import signal
import threading

#: the signals handled, and the exit code of a command they stop (128 + signal number)
SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: seconds a terminated pool worker gets before it is killed
WORKER_GRACE = 5.0

_received = None  # the first signal received while handling() is active, or None


class Interrupted(KeyboardInterrupt):
    """A command was stopped by a signal; ``signum`` says which (SIGINT for a plain Ctrl-C)."""

    def __init__(self, signum=signal.SIGINT):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)

    @property
    def exit_code(self):
        """128 + the signal number: 130 for SIGINT, 143 for SIGTERM (the shell's convention)."""
        return 128 + self.signum


def exit_code(err):
    """The exit code of a command ended by ``err`` (a KeyboardInterrupt)."""
    return err.exit_code if isinstance(err, Interrupted) else 128 + signal.SIGINT


def signal_name(err):
    """'SIGINT' or 'SIGTERM': what ended a command with ``err`` (a KeyboardInterrupt)."""
    return signal.Signals(err.signum if isinstance(err, Interrupted) else signal.SIGINT).name


def received():
    """The signal number recorded since :func:`handling` began, or None."""
    return _received


def check():
    """Raise :class:`Interrupted` if a signal was received (call it where CasADi returns)."""
    if _received is not None:
        raise Interrupted(_received)


def _handler(signum, frame):
    global _received
    first = _received is None
    if first:
        _received = signum
        raise Interrupted(signum)
    # a second signal only records: it must not break the cleanup the first one started


@contextlib.contextmanager
def handling():
    """Install the handlers for the block (main thread only), then restore the previous ones."""
    global _received
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.getsignal(s) for s in SIGNALS}
    _received = None
    for s in SIGNALS:
        signal.signal(s, _handler)
    try:
        yield
    except Exception:
        # After a signal, whatever the interrupted code raised (CasADi re-raising from a callback,
        # a SystemError from C code the handler interrupted) is the interrupt, not a result.
        if _received is not None:
            raise Interrupted(_received) from None
        raise
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        _received = None


def _worker_init():
    """In a pool worker: Ctrl-C is the parent's business; SIGTERM (from the parent) ends it."""
    global _received
    _received = None
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def stop_pool(executor):
    """Cancel what has not started, terminate every worker, and wait until each is gone."""
    # the executor has no public list of its processes; shutdown() drops _processes, so copy first
    procs = list((getattr(executor, "_processes", None) or {}).values())
    executor.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.terminate()
    for p in procs:
        p.join(WORKER_GRACE)
        if p.is_alive():
            p.kill()
            p.join()


@contextlib.contextmanager
def process_pool(max_workers):
    """A ``ProcessPoolExecutor`` (fork where available) whose workers all end with the block:
    normally after their work, on any exception (an interrupt included) at once."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    ex = ProcessPoolExecutor(max_workers=max_workers, mp_context=ctx, initializer=_worker_init)
    try:
        yield ex
    except BaseException:
        stop_pool(ex)
        raise
    ex.shutdown(wait=True)
