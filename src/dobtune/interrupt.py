"""SIGINT and SIGTERM: stop a command cleanly, never turn the signal into a result.

While a command runs (:func:`handling`), both signals are recorded and raise
:class:`Interrupted` where Python code is running. CasADi catches exceptions raised inside
callbacks (an IPOPT evaluation then just "fails" and the solver backs off) and CVODES runs
without returning to Python, so the record is checked again (:func:`check`) where CasADi
returns: after every integrator and nlpsol call and on entry to every simulation callback.
``Interrupted`` subclasses ``KeyboardInterrupt`` (a ``BaseException``): no ``except
Exception`` can take it for an evaluation error or a failed point.

Whatever the interrupted code does next is not a result: :func:`handling` turns any error
(and CasADi's own plain ``KeyboardInterrupt``) raised after the signal into the interrupt, and
code that records errors as results (a study's point, a bound) calls :func:`check` first. From
the signal on, file descriptor 2 goes to the null device until :func:`handling` ends: the C++
layers print their own failure as they unwind ("rhs failed: KeyboardInterrupt" when CVODES's
right-hand side took the signal), and the command's one line comes after.

Worker processes of local pools ignore SIGINT (a terminal's Ctrl-C reaches the whole process
group; the parent decides) and die on SIGTERM, which the parent sends them on any interrupt
(:func:`process_pool`), then waits for them.
"""
from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

#: the signals handled, and the exit code of a command they stop (128 + signal number)
SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: seconds a terminated pool worker gets before it is killed
WORKER_GRACE = 5.0

_received = None  # the first signal received while handling() is active, or None
_stderr = None  # while handling() is active: a duplicate of the file descriptor 2 it began with
_muted = None  # after a signal: (the sys.stderr replaced, the null device replacing it)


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
        _mute_stderr()
        raise Interrupted(signum)
    # a second signal only records: it must not break the cleanup the first one started


def _mute_stderr():
    """Send standard error to the null device, both ``sys.stderr`` (CasADi prints through it)
    and file descriptor 2 (C code, and whoever kept the old ``sys.stderr``); restored by
    :func:`handling`."""
    global _muted
    if _stderr is None or _muted is not None:
        return
    with contextlib.suppress(Exception):  # e.g. a reentrant flush: the handler ran inside a write
        sys.stderr.flush()
    with contextlib.suppress(OSError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)
        os.close(devnull)
    with contextlib.suppress(OSError):
        _muted = (sys.stderr, open(os.devnull, "w", encoding="utf-8"))
        sys.stderr = _muted[1]


def _unmute_stderr(saved):
    global _muted
    with contextlib.suppress(Exception):
        sys.stderr.flush()
    if _muted is not None:
        previous, null = _muted
        _muted = None
        if sys.stderr is null:
            sys.stderr = previous
        null.close()
    with contextlib.suppress(OSError):
        os.dup2(saved, 2)
    with contextlib.suppress(OSError):
        os.close(saved)


@contextlib.contextmanager
def handling():
    """Install the handlers for the block (main thread only), then restore the previous ones."""
    global _received, _stderr
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.getsignal(s) for s in SIGNALS}
    _received = None
    try:
        _stderr = os.dup(2)
    except OSError:  # no standard error to protect
        _stderr = None
    for s in SIGNALS:
        signal.signal(s, _handler)
    try:
        yield
    except Interrupted:
        raise
    except (Exception, KeyboardInterrupt):
        # After a signal, whatever the interrupted code raised (CasADi re-raising from a callback,
        # a SystemError from C code the handler interrupted, CasADi's own KeyboardInterrupt, which
        # would make a SIGTERM look like a Ctrl-C) is the interrupt, not a result.
        if _received is not None:
            raise Interrupted(_received) from None
        raise
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        _received = None
        saved, _stderr = _stderr, None
        if saved is not None:
            _unmute_stderr(saved)


def _worker_init():
    """In a pool worker: Ctrl-C is the parent's business; SIGTERM (from the parent) ends it."""
    global _received, _stderr, _muted
    _received, _stderr, _muted = None, None, None
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _after_fork_in_child():
    """A child forked while :func:`handling` is active is a worker from its first instruction:
    with the parent's handler, a signal before the pool's initializer ran would raise
    Interrupted inside multiprocessing's bootstrap (a traceback, a broken pool)."""
    if signal.getsignal(signal.SIGTERM) is _handler:
        with contextlib.suppress(ValueError, OSError):
            _worker_init()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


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
