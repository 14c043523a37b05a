"""SIGINT and SIGTERM sent to real `dobtune` processes (interrupt.py, runner.py, cli.py).

Each run is stopped at a known moment: the command runs under tests/stop_at.py, which makes
the process reaching that moment (at the start of a simulation point, inside IPOPT, in the
report) print one line on stderr and wait there; the signal is sent once that line and the
progress lines before it are read. No test waits a guessed time. The reference is an
uninterrupted run of the same study: every point the interrupted run stored, and every point
of the rerun, must equal it exactly (timing fields aside); the point that was being computed
when the signal came must not be stored (a swallowed signal would let the run finish it, with
a different result); exit code 128 + the signal number, one line on stderr; the manifest
'interrupted', then 'complete' after the rerun; every child process (pool worker) gone, by
process id. SIGINT goes to the whole process group, as a terminal's Ctrl-C does; SIGTERM only
to the command, as `kill` does, so the command must end its workers itself.
"""
from __future__ import annotations

import glob
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import psutil
import pytest

from dobtune import interrupt
from dobtune.study.runner import run_study
from dobtune.sim.simulate import SimOptions
from dobtune.study import load_study
from dobtune.study.records import without_timing
from dobtune.tune import SolverSettings, TuningNLP, TuningProblem, start_points
from testkit import STOP_AT, write_study

LABELS = ["passive bump", "dobc-a bump", "dobc-b bump", "bt bump"]
PROGRESS = re.compile(r"\] (\d+)/4 ")
#: generous: the machine may be shared
TIMEOUT = 120



def _load(path):
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def _point(doc):
    """A stored point without its timing fields and without the ``derived`` block, which the run
    adds once every point is done (an interrupted run has none yet; its rerun adds it)."""
    doc = without_timing(doc)
    doc.pop("derived", None)
    return doc


def _stored(study_dir):
    """{hash: stored point (:func:`_point`)} and {hash: its computation's own ``seconds``}: a rerun
    that only adds the ``derived`` block keeps that (the file's mtime it does not); a recomputed
    point measures its time anew.""" 
    files = glob.glob(os.path.join(study_dir, "points", "*.json"))
    docs = {os.path.basename(f)[:-5]: _load(f) for f in files}
    return ({h: _point(d) for h, d in docs.items()}, {h: d.get("seconds") for h, d in docs.items()})


def _leftovers(folder):
    return [f for _, _, fs in os.walk(folder) for f in fs if f.startswith(".tmp-")]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    d = tmp_path_factory.mktemp("signals")
    path = write_study(d, "sig")
    return str(path)


@pytest.fixture(scope="module")
def reference(study, tmp_path_factory):
    """The uninterrupted run: {hash: document}, and the hashes in point order."""
    out = str(tmp_path_factory.mktemp("reference"))
    man = run_study(load_study(study), out, progress=False)
    assert man["status"] == "complete"
    docs, _ = _stored(os.path.join(out, "sig"))
    hashes = [p["hash"] for p in man["points"]]
    assert [p["label"] for p in man["points"]] == LABELS and len(docs) == 4
    assert docs[hashes[3]]["status"] == "optimal"
    return docs, hashes


def _env():
    return dict(os.environ, MPLBACKEND="Agg")



def _start(args, stop=None):
    """`dobtune ARGS` in a session of its own; ``stop``: (where, what) of tests/stop_at.py."""
    cmd = [STOP_AT, *stop] if stop else ["-m", "dobtune"]
    return subprocess.Popen([sys.executable, *cmd, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=_env(), start_new_session=True)


def _stopped(line):
    return line.startswith("STOPPED HERE")


def _read_until(proc, predicate, count=1, progress=0):
    """stderr lines up to the ``count``-th for which ``predicate`` holds and the ``progress``-th
    progress line, whichever comes last (each read blocks until the child writes it)."""
    lines, seen, done = [], 0, 0
    watchdog = threading.Timer(TIMEOUT, _kill_all, (proc,))  # a safety net against a hang, not a synchronisation
    watchdog.start()
    try:
        for line in proc.stderr:
            lines.append(line)
            seen += bool(predicate(line))
            done += bool(PROGRESS.search(line))
            if seen >= count and done >= progress:
                return lines
    finally:
        watchdog.cancel()
    _kill_all(proc)
    pytest.fail(f"the moment never came; stderr so far: {''.join(lines)}")


def _kill_all(proc):
    """SIGKILL to the command and its workers (its session's process group): a worker stopped
    by tests/stop_at.py must not outlive a failed test."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def _children(proc):
    return [(c.pid, c.create_time()) for c in psutil.Process(proc.pid).children(recursive=True)]


def _alive(children):
    """The recorded children (pid, start time) that still exist (zombies count as gone)."""
    out = []
    for pid, created in children:
        try:
            p = psutil.Process(pid)
            if p.create_time() == created and p.status() != psutil.STATUS_ZOMBIE:
                out.append(pid)
        except psutil.NoSuchProcess:
            pass
    return out


def _send(proc, signum):
    if signum == signal.SIGINT:
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the terminal signals the whole group
    else:
        os.kill(proc.pid, signal.SIGTERM)  # kill: the command alone


def _stop(proc, signum):
    """Send the signal: (children before it, stdout, the rest of stderr, children alive after)."""
    kids = _children(proc)
    _send(proc, signum)
    out, err = proc.communicate(timeout=TIMEOUT)
    procs = []
    for pid, created in kids:
        try:
            p = psutil.Process(pid)
            if p.create_time() == created:
                procs.append(p)
        except psutil.NoSuchProcess:
            pass
    psutil.wait_procs(procs, timeout=30)  # returns as soon as every one has ended
    return kids, out, err, _alive(kids)


def _one_line(err, signum):
    assert "Traceback" not in err, err
    # one message line (blank lines and the stop markers other workers of tests/stop_at.py print
    # after the one the test read are not dobtune's messages)
    assert [ln for ln in err.splitlines() if ln.strip() and not _stopped(ln)] == [f"dobtune: interrupted by {signal.Signals(signum).name}"], err


# moment: how many progress lines to read, and where the run stops (tests/stop_at.py) before the
# signal: at the start of the second simulation point (and of the tuning point, which another
# worker may reach first), inside IPOPT, after the report's tables are recorded
MOMENTS = {
    "simulation": (1, ("point", "dobc-a bump,bt bump")),
    "tuning": (3, ("ipopt", "-")),
    "report": (4, ("recorded", "1")),
}
# every (jobs, signal) pair at two moments, every moment with both signals and both job counts;
# the default suite sends one signal at each moment (each case runs a study twice, 10-30 s), the
# other combinations run with `make test-slow`
_SLOW = pytest.mark.slow
CASES = [("simulation", 1, "SIGINT"), pytest.param("simulation", 2, "SIGTERM", marks=_SLOW),
         pytest.param("tuning", 1, "SIGINT", marks=_SLOW), pytest.param("tuning", 1, "SIGTERM", marks=_SLOW),
         ("tuning", 2, "SIGINT"), pytest.param("tuning", 2, "SIGTERM", marks=_SLOW),
         ("report", 1, "SIGTERM"), pytest.param("report", 2, "SIGINT", marks=_SLOW)]


@pytest.mark.parametrize("moment,jobs,signame", CASES)
def test_signal_during_run_then_rerun(study, reference, tmp_path, moment, jobs, signame):
    signum = signal.Signals[signame]
    ref, hashes = reference
    out = str(tmp_path / "out")
    d = os.path.join(out, "sig")
    lines_wanted, stop = MOMENTS[moment]
    proc = _start(["run", study, "--out", out, "--jobs", str(jobs)], stop)
    # the progress lines wanted and the line of the stop, in either order (workers run apart)
    _read_until(proc, _stopped, progress=lines_wanted)
    kids, stdout, err, alive = _stop(proc, signum)
    assert proc.returncode == 128 + signum == (130 if signum == signal.SIGINT else 143)
    _one_line(err, signum)
    assert "report:" not in stdout
    if jobs > 1 and moment != "report":
        assert len(kids) == jobs, kids  # the pool's workers were there...
    assert alive == [], f"processes left running: {alive}"  # ...and are gone
    man = _load(os.path.join(d, "manifest.json"))
    assert man["status"] == "interrupted" and man["finished"] is not None
    stored, mtimes = _stored(d)
    for h, doc in stored.items():
        assert doc == ref[h], f"{doc['label']}: stored after the signal, differs from the uninterrupted run"
    assert [e["status"] != "pending" for e in man["points"]] == [h in stored for h in hashes]
    if moment == "report":
        assert set(stored) == set(hashes)
    else:
        # the tuning point was running (or not yet started) when the signal came: never stored
        assert hashes[3] not in stored
    assert len(stored) >= lines_wanted  # a progress line follows the point's file
    assert _leftovers(d) == []

    again = run_study(load_study(study), out, jobs=jobs, progress=False)
    assert again["status"] == "complete" and _load(os.path.join(d, "manifest.json"))["status"] == "complete"
    final, final_mtimes = _stored(d)
    assert final == ref
    assert all(final_mtimes[h] == t for h, t in mtimes.items()), "a finished point was recomputed"
    assert _leftovers(d) == []


def test_sigint_during_tune_exits_130_and_prints_nothing(tmp_path):
    """`dobtune tune` with two worker processes: stopped while both are inside IPOPT."""
    proc = _start(["tune", "--controller", "backstepping", "--starts", "1", "--max-iter", "40",
                   "--jobs", "2"], ("ipopt", "-"))
    _read_until(proc, _stopped)  # a worker at its first evaluation (both are forked at the first start)
    kids, stdout, err, alive = _stop(proc, signal.SIGINT)
    assert proc.returncode == 130
    _one_line(err, signal.SIGINT)
    assert stdout == ""
    assert len(kids) == 2 and alive == []


def test_sigint_during_simulate_exits_130_and_writes_no_figure(tmp_path):
    """`dobtune simulate --plot DIR` creates DIR, then simulates (a 20 s horizon: seconds of
    CVODES); the signal comes as soon as DIR exists: no figure, no table."""
    plots = str(tmp_path / "figures")
    proc = _start(["simulate", "--controller", "dobc", "--coordinates", "scaled", "--epsilon", "1,1",
                   "--t-end", "20", "--plot", plots])
    deadline = time.monotonic() + TIMEOUT
    while not os.path.isdir(plots) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert proc.poll() is None, "the simulation ended before the signal"
    _, stdout, err, _ = _stop(proc, signal.SIGINT)
    assert proc.returncode == 130
    _one_line(err, signal.SIGINT)
    assert stdout == "" and os.listdir(plots) == []


def _signal_at_evaluation(monkeypatch, n, signum=signal.SIGINT):
    """A real ``signum`` to this process at the ``n``-th evaluation of an NLP callback (inside
    IPOPT, from CasADi's C++): the moment is an event, not a guessed time."""
    from dobtune import _casadi

    seen = [0]
    for name in ("eval", "eval_buffer"):
        real = getattr(_casadi.GainsCallback, name)

        def evaluated(self, *args, _real=real):
            seen[0] += 1
            if seen[0] == n:
                os.kill(os.getpid(), signum)  # the handler raises inside this callback
            return _real(self, *args)

        monkeypatch.setattr(_casadi.GainsCallback, name, evaluated)
    return seen


def test_ipopt_does_not_take_a_signal_for_an_evaluation_error(monkeypatch):
    """In this process: a real SIGINT while IPOPT runs raises Interrupted from solve(), instead
    of being caught by CasADi as a failed evaluation after which IPOPT goes on to another
    answer. The signal comes at the fifth evaluation of an uninterrupted solve's dozens."""
    pb = TuningProblem(controller="backstepping", coordinates="physical", options=SimOptions(t_end=3.0))
    nlp = TuningNLP(pb, SolverSettings(starts=0, max_iter=40, jobs=1))
    theta0 = start_points(nlp)[0]
    nlp.solve(theta0)  # builds the integrators
    whole = nlp.solve(theta0)
    assert whole.converged and whole.iterations > 5
    with monkeypatch.context() as m:
        seen = _signal_at_evaluation(m, 5)
        with interrupt.handling():
            with pytest.raises(interrupt.Interrupted) as err:
                nlp.solve(theta0)
    assert seen[0] >= 5  # the signal came from inside IPOPT
    assert err.value.signum == signal.SIGINT and err.value.exit_code == 130
    assert interrupt.received() is None  # handling() leaves nothing behind
    # the NLP is still usable: the same warm solve from the same start gives the same answer
    # (to 1e-9 relative, far inside IPOPT's own tolerance of 1e-8 on the objective)
    assert nlp.solve(theta0).objective == pytest.approx(whole.objective, rel=1e-9)


@pytest.mark.slow  # a Dask cluster starts in the test (about 20-50 s)
def test_sigint_during_a_dask_run_then_rerun(study, reference, tmp_path):
    """`dobtune run --scheduler`: the command stops, the cluster (not its child) stays up with
    nothing of the run left on it, and the rerun on the same cluster completes the study."""
    distributed = pytest.importorskip("distributed")
    ref, hashes = reference
    out = str(tmp_path / "out")
    d = os.path.join(out, "sig")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster:
        proc = _start(["run", study, "--out", out, "--scheduler", cluster.scheduler_address])
        _read_until(proc, lambda ln: bool(PROGRESS.search(ln)))
        _, stdout, err, _ = _stop(proc, signal.SIGINT)
        assert proc.returncode == 130
        _one_line(err, signal.SIGINT)
        man = _load(os.path.join(d, "manifest.json"))
        assert man["status"] == "interrupted"
        stored, _ = _stored(d)
        assert 1 <= len(stored) < 4 and all(doc == ref[h] for h, doc in stored.items())
        deadline = time.monotonic() + 30
        while cluster.scheduler.tasks and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not cluster.scheduler.tasks
        with distributed.Client(cluster) as client:
            again = run_study(load_study(study), out, scheduler=client, progress=False)
    assert again["status"] == "complete"
    assert _stored(d)[0] == ref and _leftovers(d) == []


def test_an_error_raised_after_a_signal_is_the_interrupt():
    """Code interrupted inside C (CasADi re-raising from a callback, a SystemError from a C
    function the handler interrupted) raises something else than Interrupted; after a real signal,
    handling() turns whatever escapes into the interrupt (exit 143 here), never an error result."""
    with pytest.raises(interrupt.Interrupted) as info:
        with interrupt.handling():
            try:
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(5)  # the handler raises here
            except interrupt.Interrupted:
                pass
            raise RuntimeError("rhs failed: KeyboardInterrupt")
    assert info.value.exit_code == 143
    with pytest.raises(RuntimeError):  # without a signal an error stays the error
        with interrupt.handling():
            raise RuntimeError("a real failure")


def _take_a_signal(signum=signal.SIGTERM):
    """A real signal to this process, taken by the real handler (inside handling()) and swallowed
    here, as CasADi's C++ layer does when its own check runs the handler (it then raises its own
    error, or carries on)."""
    try:
        os.kill(os.getpid(), signum)
        time.sleep(5)  # the handler raises here
    except interrupt.Interrupted:
        pass
    assert interrupt.received() == signum


def test_an_error_at_a_tuning_start_after_a_signal_stops_the_run(study, reference, tmp_path, monkeypatch):
    """The race behind the rare tuning-1-SIGTERM exit 5: a signal that lands in CasADi's C++
    while a tuning point builds its NLP (IPOPT's nlpsol here) comes back as a RuntimeError
    outside any solver call's check, and the point's catch-all stored it as a failed point
    ('error'); the run went on and exited 5. Injected at that exact place: the run stops as
    interrupted (143), the simulation points before it are stored as the uninterrupted run's,
    the tuning point is not."""
    from dobtune import _casadi

    ref, hashes = reference

    def ipopt_taking_a_signal(*args, **kwargs):
        _take_a_signal()
        raise RuntimeError("Error in Function::Function for 'tune' [IpoptInterface]: KeyboardInterruptException")

    monkeypatch.setattr(_casadi, "ipopt", ipopt_taking_a_signal)
    out = str(tmp_path / "out")
    with pytest.raises(interrupt.Interrupted) as info:
        with interrupt.handling():
            run_study(load_study(study), out, progress=False)
    assert info.value.exit_code == 143
    d = os.path.join(out, "sig")
    man = _load(os.path.join(d, "manifest.json"))
    assert man["status"] == "interrupted"
    assert [e["status"] for e in man["points"]] == ["simulated"] * 3 + ["pending"]
    stored, _ = _stored(d)
    assert set(stored) == set(hashes[:3]) and all(stored[h] == ref[h] for h in stored)
    def ipopt_failing(*args, **kwargs):
        raise RuntimeError("a real failure")

    # without a signal the same error stays the point's failure (recorded, the run goes on)
    monkeypatch.setattr(_casadi, "ipopt", ipopt_failing)
    from dobtune.study.records import PointSpec
    from dobtune.study.runner import execute_point

    p = next(p for p in load_study(study).points() if p.tuned)
    res = execute_point(p.objects, p.controller, PointSpec.from_point(p, "sig").to_dict())
    assert res.status == "error" and "a real failure" in res.error


def test_a_point_that_took_a_signal_without_raising_is_not_a_result(study, monkeypatch):
    """A signal whose exception never surfaces (CasADi clears it after its own check ran the
    handler; an exception in a __del__ is only printed) still stops the point when it returns:
    its result was computed after the signal and is never handed back to be stored."""
    from dobtune.sim import evaluation
    from dobtune.study.records import PointSpec
    from dobtune.study.runner import execute_point

    real = evaluation.evaluate

    def evaluate_taking_a_signal(*args, **kwargs):
        _take_a_signal()
        return real(*args, **kwargs)

    p = next(p for p in load_study(study).points() if not p.tuned)
    meta = PointSpec.from_point(p, "sig").to_dict()
    monkeypatch.setattr(evaluation, "evaluate", evaluate_taking_a_signal)
    with pytest.raises(interrupt.Interrupted) as info:
        with interrupt.handling():
            execute_point(p.objects, p.controller, meta)
    assert info.value.signum == signal.SIGTERM


def test_casadis_own_keyboard_interrupt_after_a_sigterm_is_the_sigterm():
    """CasADi may raise a plain KeyboardInterrupt when its check ran the handler: after a
    SIGTERM the command still ends as SIGTERM (143), not as a Ctrl-C (130)."""
    with pytest.raises(interrupt.Interrupted) as info:
        with interrupt.handling():
            _take_a_signal(signal.SIGTERM)
            raise KeyboardInterrupt
    assert info.value.exit_code == 143
    with pytest.raises(KeyboardInterrupt) as info:  # without a signal it stays what it was
        with interrupt.handling():
            raise KeyboardInterrupt
    assert not isinstance(info.value, interrupt.Interrupted)


def test_what_cvodes_prints_after_a_signal_does_not_reach_stderr(capfd):
    """A real SIGINT while CVODES integrates: the right-hand side (an oscillator with a Python
    callback term, zero in value) sends it at its 200th evaluation, so CasADi's right-hand side
    takes the signal and CVODES prints "rhs failed: ..." to file descriptor 2 as it unwinds.
    From the signal until handling() ends, descriptor 2 is the null device: the command's one
    line is all the terminal sees; after handling() it is restored."""
    import casadi as ca

    from dobtune import _casadi

    class Zero(ca.Callback):  # 0 * x0, evaluated in Python: where the signal is sent from
        def __init__(self):
            ca.Callback.__init__(self)
            self.calls = 0
            self.construct("zero", {"enable_fd": True})  # CVODES's Jacobian by finite differences

        def get_n_in(self):
            return 1

        def get_n_out(self):
            return 1

        def eval(self, arg):
            self.calls += 1
            if self.calls == 200:
                os.kill(os.getpid(), signal.SIGINT)
            return [0 * arg[0]]

    zero = Zero()
    x, p = ca.MX.sym("x", 2), ca.MX.sym("p")
    F = _casadi.integrator("osc", {"x": x, "p": p, "ode": ca.vertcat(x[1], -p * x[0] + zero(x[0]))}, 0.0,
                           np.linspace(0.01, 50.0, 5000), reltol=1e-12, abstol=1e-12, max_num_steps=10**8)
    with pytest.raises(interrupt.Interrupted) as info:
        with interrupt.handling():
            F(x0=[1.0, 0.0], p=1e4)
    assert zero.calls >= 200 and info.value.signum == signal.SIGINT  # stopped from inside CVODES
    os.write(2, b"after\n")
    err = capfd.readouterr().err
    assert err == "after\n", err


def test_a_child_forked_while_handling_is_a_worker_from_the_start():
    """A pool worker is forked with the parent's handlers; until its initializer runs, a
    SIGTERM (the parent's stop_pool) or a Ctrl-C would raise Interrupted in multiprocessing's
    bootstrap. Forked inside handling(), the child has the workers' handlers at once: SIGINT
    ignored, SIGTERM the default (it dies of it, by the kernel's account: -SIGTERM)."""
    before = signal.getsignal(signal.SIGTERM)
    with interrupt.handling():
        pid = os.fork()
        if pid == 0:  # the child: report the handlers, then take a real SIGTERM
            ok = (signal.getsignal(signal.SIGINT) is signal.SIG_IGN
                  and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL and interrupt.received() is None)
            if ok:
                os.kill(os.getpid(), signal.SIGINT)  # ignored
                os.kill(os.getpid(), signal.SIGTERM)  # ends the process
                time.sleep(5)
            os._exit(3)
        _, status = os.waitpid(pid, 0)
    assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGTERM, status
    assert signal.getsignal(signal.SIGTERM) == before  # the parent's own are back outside handling()
