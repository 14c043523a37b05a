"""Run `dobtune ARGS...` stopped at one moment, for the signal tests (not a test module).

    python tests/stop_at.py WHERE WHAT ARGS...

The process (or the pool worker) that reaches the moment prints ``STOPPED HERE <pid>`` on
stderr and waits in ``signal.pause()``: the test reads that line, then sends its signal, so no
test waits a guessed time. The moments (WHERE WHAT):

* ``replace NAME``: before ``os.replace`` puts the file named NAME in place;
* ``recorded N``: after the N-th record of report outputs (``Record.add``);
* ``point LABEL,...``: at the start of each of these points (``execute_point``);
* ``ipopt -``: at the first evaluation of a tuning's NLP callback (inside IPOPT).

In a pool worker SIGINT is ignored and SIGTERM ends it; in the command's own process the
signal's handler raises where it waits.
"""
from __future__ import annotations

import os
import signal
import sys


def stop():
    print(f"STOPPED HERE {os.getpid()}", file=sys.stderr, flush=True)
    signal.pause()  # the handler raises here (or already did, if the signal came first)


def install(where, what):
    if where == "replace":
        real_replace = os.replace

        def replace(src, dst):
            if os.path.basename(dst) == what:
                stop()
            return real_replace(src, dst)

        os.replace = replace
    elif where == "recorded":
        from dobtune.report import outputs

        real_add, seen = outputs.Record.add, [0]

        def add(self, *args):
            real_add(self, *args)
            seen[0] += 1
            if seen[0] == int(what):
                stop()

        outputs.Record.add = add
    elif where == "point":
        from dobtune.study import runner

        real_point, labels = runner.execute_point, set(what.split(","))

        def execute_point(objects, controller, meta, *args, **kwargs):
            if meta.get("label") in labels:
                stop()
            return real_point(objects, controller, meta, *args, **kwargs)

        runner.execute_point = execute_point
    elif where == "ipopt":
        from dobtune import _casadi

        for name in ("eval", "eval_buffer"):
            real = getattr(_casadi.GainsCallback, name)

            def evaluated(self, *args, _real=real):
                stop()
                return _real(self, *args)

            setattr(_casadi.GainsCallback, name, evaluated)
    else:
        raise SystemExit(f"stop_at.py: unknown moment {where!r}")


if __name__ == "__main__":
    install(sys.argv[1], sys.argv[2])
    from dobtune.cli.main import run

    sys.exit(run(sys.argv[3:]))
