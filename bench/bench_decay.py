"""Benchmark: convergence of the decay-rate requirement (``tune --decay-rate SIGMA``) by formulation.

The optimum under a decay rate usually puts several poles at -sigma (backstepping on the
paper's bump: all four, unconstrained at 142.6 1/s for T = 1.5 s), where the shifted
characteristic polynomial's roots meet on the imaginary axis. The baselines' poles are spread
(skyhook at sigma = 3: 3 to 60 1/s), which makes the rows huge away from the boundary. For each
formulation of the NLP's rows (dobtune.tune.requirements.DECAY_FORMS), margin (the shift is
(1 + margin) sigma) and whether the rows are relative to the unshifted loop's (nlp.DECAY_RELATIVE), one
start from the paper's gains, max_iter 100, T = 1.5 s on the bump, it prints IPOPT's status and
iterations, the verified status, the achieved decay rate (numpy eigenvalues), the objective and
the wall time; then the iterations and time of each against the baseline, the previous
formulation (Routh column, margin 1e-3, absolute rows), in the same run.

Run from the repository root with the package installed::

    python bench/bench_decay.py                                  # backstepping and dobc, 150/200/250
    python bench/bench_decay.py --controllers backstepping --sigmas 150
    python bench/bench_decay.py --controllers skyhook,skyhook-groundhook,statefb,lqr --sigmas 3
"""
from __future__ import annotations

import argparse
import os
import time

from dobtune.sim.simulate import SimOptions
from dobtune.tune import Limits, SolverSettings, TuningProblem, nlp, tune

#: (form, margin, relative): the baseline first
VARIANTS = (("routh", 1e-3, False), ("lienard", 1e-3, False), ("lienard", nlp.DECAY_MARGIN, False),
            ("lienard", nlp.DECAY_MARGIN, True))


def run(controller, sigma, form, margin, relative):
    nlp.DECAY_FORM, nlp.DECAY_MARGIN, nlp.DECAY_RELATIVE = form, margin, relative
    coords = "scaled" if controller == "dobc" else "physical"
    pb = TuningProblem(controller=controller, coordinates=coords, options=SimOptions(t_end=1.5),
                       limits=Limits(decay_rate=sigma))
    t0 = time.perf_counter()
    res = tune(pb, SolverSettings(starts=0, jobs=1, max_iter=100))
    secs = time.perf_counter() - t0
    best = res.best
    return {"ipopt": best.status if best else "-", "iterations": best.iterations if best else 0,
            "status": res.status, "decay": (res.requirements or {}).get("decay_rate"),
            "objective": best.objective if best else float("nan"), "seconds": secs}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controllers", default="backstepping,dobc")
    ap.add_argument("--sigmas", default="150,200,250")
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.1f}")
    print(f"{'controller':12s} {'sigma':>5s} {'form':8s} {'margin':>6s} {'ipopt status':30s} {'iter':>4s} "
          f"{'relative':8s} {'verified':11s} {'decay':>7s} {'objective':>9s} {'s':>6s} {'iter/base':>9s} {'time/base':>9s}")
    for controller in args.controllers.split(","):
        for sigma in (float(s) for s in args.sigmas.split(",")):
            base = None
            for form, margin, relative in VARIANTS:
                r = run(controller, sigma, form, margin, relative)
                base = base or r
                decay = "-" if r["decay"] is None else f"{r['decay']:.2f}"
                print(f"{controller:12s} {sigma:5.0f} {form:8s} {margin:6.0e} {r['ipopt'][:30]:30s} "
                      f"{r['iterations']:4d} {str(relative):8s} {r['status']:11s} {decay:>7s} {r['objective']:9.4f} "
                      f"{r['seconds']:6.1f} {r['iterations'] / max(base['iterations'], 1):9.2f} "
                      f"{r['seconds'] / base['seconds']:9.2f}", flush=True)
    print(f"load average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
