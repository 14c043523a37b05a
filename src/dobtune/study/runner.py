"""Executing a study's points: serially, in a local process pool, or on a Dask cluster.

Each finished point is written at once, atomically (temporary file, fsync, rename), as
``points/<hash>.json`` where the hash is that of the point's resolved configuration. A rerun
skips points whose file exists with the same hash, so an interrupted run loses no finished
point and leaves no partial file.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import subprocess
import time
from dataclasses import replace

import numpy as np

from dobtune import __version__, interrupt
from dobtune._files import PACKAGE_DIR, TMP_PREFIX, atomic_write, remove_partial_files, temporary_beside
from dobtune.errors import InputError
from dobtune.interrupt import process_pool
from dobtune.progress import Progress
from dobtune.study.bounds import run_bounds
from dobtune.study.designs import write_point_design
from dobtune.study.records import FORMAT, PointResult, PointSpec, stored_trajectory
from dobtune.study.records import clean

RESULT_VERSION = FORMAT  # the point files' format (dobtune.study.records)


def execute_point(objects, controller, meta, tune_jobs=1, progress=None):
    """Run one point (in any process). Returns its :class:`~dobtune.study.records.PointResult`.

    Parameters
    ----------
    objects : dict
        From :meth:`dobtune.study.Point.build` (picklable dataclasses).
    controller : dict
        The point's controller block.
    meta : dict
        ``PointSpec.to_dict()`` of the point (hash, labels and configuration).
    tune_jobs : int
        Processes for a tuned point's starts.
    progress : callable, optional
        ``progress(k, n, StartResult)`` after each start of a tuned point.
    """
    t0 = time.perf_counter()
    try:
        res = _execute(objects, controller, meta, tune_jobs, progress)
    except Exception as err:  # noqa: BLE001 - a point that crashes is recorded, the run goes on
        interrupt.check()  # unless a signal came: then the error is the interrupt, never a result
        res = PointResult.failed(PointSpec.from_dict(meta), f"{type(err).__name__}: {err}"[:2000])
    # a signal the computation swallowed (CasADi clears the error when its own check runs the
    # handler; an exception in a __del__ is only printed) leaves a result that is not a result
    interrupt.check()
    res.seconds = time.perf_counter() - t0
    return res


def _execute(objects, controller, meta, tune_jobs, progress=None):
    from dobtune.sim.evaluation import evaluate
    from dobtune.tune import tune

    spec = PointSpec.from_dict(meta)
    kind = controller["type"]
    impl = objects.get("implementation")
    if "problem" not in objects:
        ev = evaluate(kind, objects["gains"], objects["coordinates"], observer=controller["observer"],
                      vehicle=objects["vehicle"], road=objects["road"], options=objects["options"],
                      omega=controller.get("omega"), gain_cap=spec.config["limits"]["gain_cap"],
                      plant=objects.get("plant"),
                      weighting=objects.get("weighting"), levelling=controller.get("levelling"))
        return PointResult(spec, mode="fixed", status=ev.status,
                           result=clean(ev.as_dict()),
                           trajectory=_stored(ev.assessment.trajectory),
                           implementation=None if impl is None else _implemented(objects, controller,
                                                                                 objects["gains"]))
    pb = objects["problem"]
    settings = replace(objects["settings"], jobs=tune_jobs)
    if impl is not None:
        return _tune_implemented(spec, objects, controller, pb, settings, progress)
    res = tune(pb, settings, progress=progress, weighting=objects.get("weighting"),
               extra_starts=[objects.get("initial")] if objects.get("initial") else None)
    tr = res.evaluation.assessment.trajectory if res.evaluation and res.evaluation.realizable else None
    robust = bool(objects.get("evaluate_on"))
    everywhere = (_evaluate_everywhere(pb, res.gains, objects["evaluate_on"], objects.get("weighting"))
                  if robust else None)
    return PointResult(spec, mode="robust" if robust else "tuned", status=res.status,
                       result=clean(res.as_dict()), paper=clean(_paper(kind, pb, objects)),
                       trajectory=_stored(tr),
                       scenario_evaluations=None if everywhere is None else clean(everywhere))


def _implemented(objects, controller, gains, coordinates=None):
    """``gains`` run through the point's implementation on its car (the scenario's vehicle):
    :meth:`Rung.as_dict` with ``status`` stable | unstable, on the scenario's road (any road:
    the bump as the loop's exosystem, another as an input held linearly between knots)."""
    from dobtune.analysis.implementation import assess
    from dobtune.model.design import Design

    impl, road = objects["implementation"], objects["road"]
    # parametrised: a tuned passive car's gains are its spring and damper (u = 0 at the defaults)
    design = Design(objects["vehicle"], controller["type"], coordinates or objects["coordinates"],
                    controller.get("omega"), parametrised=True, levelling=controller.get("levelling"))
    rung = assess(design, gains, impl, objects["options"], road=road, plant=objects.get("plant"))
    return clean(dict(rung.as_dict(), status="stable" if rung.stable else "unstable"))


def _tune_implemented(spec, objects, controller, pb, settings, progress):
    """A tuned point of a study with an implementation: tuned through it (the sampled-loop NLP,
    robust over body mass +-20%, :func:`dobtune.tune.sampled.tune_implemented`); the paper's
    gains and the tuned design are each run through the implementation beside their ideal
    figures."""
    from dobtune.model.design import Gains
    from dobtune.tune.sampled import ImplementedTuning, tune_implemented

    res = tune_implemented(pb, settings, ImplementedTuning(objects["implementation"]), progress=progress,
                           extra_starts=[objects["initial"]] if objects.get("initial") else None)
    out = res.as_dict()
    paper_doc = _paper(controller["type"], pb, objects)
    paper_doc["implementation"] = _implemented(objects, controller, Gains(), pb.coordinates)
    tuned = _implemented(objects, controller, res.gains, pb.coordinates)
    robust = bool(objects.get("evaluate_on"))  # several scenarios (each crossed with the body masses)
    everywhere = (_evaluate_everywhere(pb, res.gains, objects["evaluate_on"], objects.get("weighting"))
                  if robust else None)
    return PointResult(spec, mode="robust" if robust else "tuned", status=out["status"], result=clean(out),
                       paper=clean(paper_doc), implementation=tuned,
                       scenario_evaluations=None if everywhere is None else clean(everywhere))


def _paper(kind, pb, objects):
    """The paper's gains evaluated on a tuned point's problem, with the trajectory (a dict)."""
    from dobtune.model.design import Gains
    from dobtune.sim.evaluation import evaluate

    paper = evaluate(kind, Gains(), pb.coordinates, observer=pb.observer, vehicle=pb.vehicle, road=pb.road,
                     options=pb.options, omega=pb.omega, gain_cap=pb.gain_cap, plant=objects.get("plant"),
                     weighting=objects.get("weighting"), levelling=pb.levelling)
    doc = paper.as_dict()
    if paper.realizable and pb.limits.requirements():
        # the paper's gains judged under the point's requirements (absent without any)
        doc["requirements"] = _fixed_values(objects, pb, paper)
    doc["trajectory"] = _trajectory(paper.assessment.trajectory)
    return doc


def _fixed_values(objects, pb, ev):
    """The achieved requirement values (dobtune.tune.verify.achieved) of the paper's gains ``ev``
    on a tuned point's car and road, rest at the end against the passive car there."""
    from dobtune.sim.evaluation import evaluate
    from dobtune.tune import Scenario
    from dobtune.tune.verify import design_values

    passive = evaluate("passive", vehicle=pb.vehicle, plant=objects.get("plant"), road=pb.road,
                       options=pb.options, weighting=objects.get("weighting"))
    scenario = Scenario(pb.scenario_list()[0].name, objects.get("plant") or pb.vehicle, pb.road)
    return design_values(pb, ev, scenario, passive.assessment.trajectory)


def _trajectory(traj):
    """The stored mapping of a trajectory (7 significant digits), None for None."""
    return None if traj is None else traj.to_dict()


def _stored(traj):
    """A trajectory as its point file keeps it (what a report reads back), None for None."""
    return None if traj is None else stored_trajectory(traj.to_dict())


def _evaluate_everywhere(problem, gains, scenarios, weighting):
    """A tuned design on every scenario of the study (robust points): name, status, metrics and
    its trajectory there (None where refused), so the report draws every design on every scenario."""
    from dataclasses import replace as _replace

    from dobtune.tune import evaluate_scenarios

    from dobtune.sim.evaluation import evaluate
    from dobtune.tune import scenario_objective

    pb = _replace(problem, scenarios=tuple(scenarios), warm_start=None)
    out = []
    for sc, ev in zip(scenarios, evaluate_scenarios(pb, gains, weighting=weighting)):
        passive = evaluate("passive", vehicle=pb.vehicle, plant=sc.vehicle, road=sc.road,
                           options=pb.options, weighting=weighting)
        obj = (scenario_objective(pb, ev.assessment.trajectory, passive.assessment.trajectory)
               if ev.realizable and passive.realizable else None)
        out.append({"name": sc.name, "vehicle": sc.vehicle.to_mapping(), "road": sc.road.describe(),
                    "status": "simulated" if ev.realizable else "refused", "reason": ev.assessment.reason,
                    "metrics": ev.metrics, "objective": obj,
                    "trajectory": _trajectory(ev.assessment.trajectory) if ev.realizable else None})
    return out


def _git_commit():
    try:
        r = subprocess.run(["git", "-C", PACKAGE_DIR, "rev-parse", "HEAD"], capture_output=True, text=True,
                           timeout=5)
        return r.stdout.strip() or None if r.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def _now():
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def results_dir(out_root, study_name):
    """results/<study>, refusing anything that would land outside the results root."""
    root = os.path.realpath(out_root)
    target = os.path.realpath(os.path.join(root, study_name))
    if os.path.dirname(target) != root:
        raise InputError(key="name", expected="a plain folder name", found=repr(study_name))
    return target


def _load_existing(path, h):
    """The stored result of point ``h`` (None if absent, unreadable or another point's)."""
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
        return PointResult.from_dict(doc) if doc.get("hash") == h else None
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


def run_study(study, out_root="results", jobs=1, scheduler=None, force=False, progress=True):
    """Run every point of ``study``; returns the manifest (dict).

    Parameters
    ----------
    study : Study
    out_root : str
        Results root; the study writes to ``out_root/<study name>/``.
    jobs : int
        Local worker processes (ignored with ``scheduler``).
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:port``), or a
        ``distributed.Client`` / ``LocalCluster`` object.
    force : bool
        Recompute points already finished.
    """
    import yaml

    points = study.points()
    out = results_dir(out_root, study.name)
    client, own_client = dask_client(scheduler) if scheduler is not None else (None, False)
    pdir = os.path.join(out, "points")
    os.makedirs(pdir, exist_ok=True)
    remove_partial_files(out, pdir, os.path.join(out, "report"))
    atomic_write(os.path.join(out, "study.resolved.yaml"),
                 yaml.safe_dump(clean(study.resolved()), sort_keys=False))
    manifest = _new_manifest(study, points)
    index = {}
    for i, p in enumerate(points):
        index.setdefault(p.hash, []).append(i)  # identical points share one file

    def save_manifest():
        write_manifest(out, manifest)

    bar = Progress(len(points), enabled=progress)
    records = {}  # hash -> PointResult, of this run or stored before
    todo = _reuse_stored(points, pdir, force, index, manifest, bar, records)

    def finish(p, res):
        records[p.hash] = res
        atomic_write(os.path.join(pdir, f"{p.hash}.json"), json.dumps(res.to_dict()))
        write_point_design(out, p, res)  # designs/<controller>.<scenario>.<hash>.yaml of a tuned point
        for i in index[p.hash]:
            manifest["points"][i]["status"] = res.status
        save_manifest()
        for i in index[p.hash]:
            bar.update(points[i].label, res.status)

    def payload(p):
        return p.objects, p.controller, PointSpec.from_point(p, study.name).to_dict()

    try:
        save_manifest()
        if client is not None:
            _run_dask(todo, payload, finish, client)
        elif jobs > 1 and len(todo) > 1:
            _run_pool(todo, payload, finish, jobs, pdir)
        else:
            # one point at a time: the point's starts use the --jobs processes
            for p in todo:
                finish(p, execute_point(*payload(p), tune_jobs=jobs,
                                        progress=lambda k, n, r, lab=p.label: bar.start_done(lab, k, n, r)))
        derive_points(study, points, records, pdir, force=force)
        run_bounds(study, out, manifest, save_manifest, force=force, progress=progress)
    except KeyboardInterrupt:  # Ctrl-C, SIGTERM (interrupt.Interrupted): the pool is gone already
        mark_interrupted(out, manifest)
        raise
    finally:
        if own_client:
            client.close()
    manifest["status"] = "complete"
    manifest["finished"] = _now()
    save_manifest()
    manifest["dir"] = out
    return manifest


def _new_manifest(study, points):
    """The manifest of a run that starts: versions, study hash, seeds, every point pending."""
    from dobtune._casadi import CASADI_VERSION

    return {
        "study": study.name, "source": os.path.abspath(study.source), "study_hash": study.hash(),
        "dobtune": __version__, "casadi": CASADI_VERSION, "numpy": np.__version__,
        "python": platform.python_version(), "git_commit": _git_commit(),
        "seeds": sorted({p.doc["solver"]["seed"] for p in points if p.tuned}),
        "started": _now(), "finished": None, "status": "running",
        "points": [{"hash": p.hash, "label": p.label, "status": "pending",
                    "file": f"points/{p.hash}.json", "case": p.case, "overrides": clean(p.overrides),
                    "scenario": p.scenario["name"], "controller": p.controller["name"]}
                   for p in points],
    }


def _reuse_stored(points, folder, force, index, manifest, bar, records):
    """The points to compute: those without a stored result of the same hash in ``folder`` (or
    all with ``force``; a stored ``error`` is retried). The stored ones go into ``records`` and
    the manifest, each told to ``bar`` as cached."""
    todo, seen = [], set()
    for p in points:
        if p.hash in seen:
            continue
        seen.add(p.hash)
        stored = None if force else _load_existing(os.path.join(folder, f"{p.hash}.json"), p.hash)
        if stored is not None and stored.status == "error":
            stored = None  # a point that crashed is retried on the next run
        if stored is None:
            todo.append(p)
            continue
        records[p.hash] = stored
        for i in index[p.hash]:
            manifest["points"][i]["status"] = stored.status
            bar.update(points[i].label, stored.status, skipped=True)
    return todo


def derive_points(study, points, records, folder, force=False):
    """Give every stored point of ``study`` its :class:`~dobtune.study.records.Derived` block (what
    a report prints beyond its result, :mod:`dobtune.study.derived`), rewriting its file in
    ``folder`` atomically; a block made in the same context is kept (unless ``force``).
    Returns the number of blocks computed."""
    from dobtune.study.derived import context_key, derive, random_roads

    shared = {}
    for p in points:
        shared.setdefault(p.hash, []).append(p)  # identical points (cases) share one file
    roads, computed = None, 0
    for h, same in shared.items():
        rec = records.get(h)
        if rec is None or rec.mode == "error":
            continue
        roads = random_roads(study) if roads is None else roads
        fixed_limits = [q.doc["limits"] for q in same]
        key = context_key(rec, roads, fixed_limits)
        if not force and rec.derived is not None and rec.derived.key == key:
            continue
        rec.derived = derive(same[0], rec, roads, fixed_limits, key)
        atomic_write(os.path.join(folder, f"{h}.json"), json.dumps(rec.to_dict()))
        computed += 1
    return computed


def write_manifest(out, manifest):
    """Write ``out/manifest.json`` atomically (without the in-memory ``dir`` key)."""
    doc = {k: v for k, v in manifest.items() if k != "dir"}
    atomic_write(os.path.join(out, "manifest.json"), json.dumps(doc, indent=2))


def mark_interrupted(out, manifest):
    """Record that a run (or the report after it) was stopped: status 'interrupted', finished now."""
    manifest["status"] = "interrupted"
    manifest["finished"] = _now()
    write_manifest(out, manifest)


def _execute_to_file(folder, objects, controller, meta):
    """In a pool worker: run one point and leave its document in a temporary file of ``folder``;
    returns the file's path. A result of several 100 kB sent through the pool's pipe could be
    cut by the SIGTERM that stops the pool, and the parent would then wait forever for its end;
    a path is one small write."""
    res = execute_point(objects, controller, meta)
    fd, tmp = temporary_beside(os.path.join(folder, f"{meta['hash']}.json"), TMP_PREFIX)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        json.dump(res.to_dict(), fh)
    return tmp


def _take(path):
    """The result a pool worker left in ``path`` (which is then removed)."""
    with open(path, encoding="utf-8") as fh:
        doc = json.load(fh)
    os.unlink(path)
    return PointResult.from_dict(doc)


def _run_pool(todo, payload, finish, jobs, folder):
    from concurrent.futures import FIRST_COMPLETED, wait

    try:
        with process_pool(min(jobs, len(todo))) as ex:
            futs = {ex.submit(_execute_to_file, folder, *payload(p)): p for p in todo}
            pending = set(futs)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    finish(futs[f], _take(f.result()))
    except BaseException:
        remove_partial_files(folder)  # results never taken; the workers are gone
        raise


def dask_client(scheduler):
    """(client, whether we own it) for a scheduler address or an existing Client/cluster,
    connected before anything is written; a missing extra or an unreachable scheduler is bad
    input (one line, exit 2)."""
    try:
        from distributed import Client
    except ImportError:
        raise InputError(key="scheduler", expected="the optional extra: pip install 'dobtune[dask]'",
                         found="dask.distributed is not installed") from None
    if not (isinstance(scheduler, str) or not hasattr(scheduler, "submit")):
        return scheduler, False
    try:
        return Client(scheduler, timeout=20), True
    except (OSError, ValueError) as err:  # unreachable, or not an address
        raise InputError(key="scheduler", expected="a reachable Dask scheduler",
                         found=f"{scheduler!r} ({str(err).splitlines()[0][:120]})") from None


_dask_client = dask_client  # the name cli/study.py (in flight elsewhere) still imports


def _run_dask(todo, payload, finish, client):
    from distributed import as_completed

    futs = {client.submit(execute_point, *payload(p), pure=False): p for p in todo}
    try:
        for f in as_completed(list(futs)):
            finish(futs[f], f.result())
    except BaseException:
        # a point still running on a worker finishes there, but nothing stores its result
        client.cancel(list(futs), force=True)
        raise
