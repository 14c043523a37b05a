"""The physical limit (:func:`dobtune.analysis.bound.physical_bound`) as a cached unit of a study run.

`dobtune run` computes, once per distinct (car, road, horizon, grid, limits) that a tuned point
of the study is tuned under, the least body-acceleration RMS any force history achieves within
the same limits knowing the whole road. Each bound is stored as ``bounds/<hash>.json`` in the
study's results folder, the hash being that of everything the bound depends on
(:func:`bound_config`), written atomically like the point files, so a rerun reuses it and a
change of any limit, the road, the car or the grid recomputes exactly the bounds it changes.

Which points get a bound (the study's ``analysis`` block): every tuned point tuned on one
scenario (robust points are tuned over several and are left out) whose road is deterministic;
on ``iso8608`` roads only with ``analysis.bound_random_roads: true`` (then the bound is that of
the seeded realisation over the scenario's horizon, not a stationary limit). The bound's knot
spacing is the scenario's output grid ``dt`` (the grid the tuner checks its peaks on).

The tuner's limits map onto the bound's: ``limits.travel`` and ``limits.force`` as they are;
``limits.tire_load`` (|dynamic tire load| <= static load) becomes tire contact (the lift-off side
only: a relaxation, so the bound stays a lower bound); ``limits.tire_load_rms`` and
``limits.tire_contact`` when the study has them.

Tuned points with a stationary objective (``limits.stationary``) on an ``iso8608`` road get the
causal limit (:func:`dobtune.analysis.causal.causal_limit`, :func:`causal_config`), the
least stationary RMS of the point's objective (``acc_wk_rms`` when its objective weighs it,
else ``acc_rms``) any causal controller reaches within the point's tire-load RMS limit and the
passive car's travel RMS, beside the full-preview floor on the road's band. It is stored the same
way, with ``"kind": "causal"`` in its configuration and the `bound --causal --json` object as
its result; the physical bound's table does not list it, the stationary table shows it.
"""
from __future__ import annotations

import json
import os
import time

from dobtune import interrupt
from dobtune._files import atomic_write, remove_partial_files
from dobtune.progress import Progress
from dobtune.study.records import clean, content_hash

BOUND_DIR = "bounds"
#: the bound files' format
BOUND_FORMAT = 1
#: road types whose profile is random (their bound needs analysis.bound_random_roads)
RANDOM_ROADS = ("iso8608",)


def analysis_settings(study_doc):
    """The study's ``analysis`` block with its defaults (also for documents written before it existed)."""
    a = dict((study_doc or {}).get("analysis") or {})
    a.setdefault("bound", True)
    a.setdefault("bound_random_roads", False)
    return a


def bound_limits(limits):
    """The :class:`~dobtune.analysis.bound.BoundLimits` of a point's ``limits`` mapping (as a dict)."""
    limits = limits or {}
    rms = limits.get("tire_load_rms")
    return {"travel": limits.get("travel"), "force": limits.get("force"),
            "tire_load_rms": rms if isinstance(rms, (int, float)) and not isinstance(rms, bool) else None,
            "tire_contact": bool(limits.get("tire_contact") or limits.get("tire_load"))}


def bound_config(point_config, random_roads=False):
    """What the bound of a point depends on (a JSON-safe dict), or None when it has no bound.

    Parameters
    ----------
    point_config : dict
        The point's resolved configuration (``Point.config``, or ``spec.config`` of a stored
        point): vehicle, scenario, limits and the digests of the files it reads.
    random_roads : bool
        Give points on iso8608 roads a bound too.
    """
    sc = (point_config or {}).get("scenario")
    if not sc:
        return None  # robust point: tuned over several scenarios
    road = sc.get("road") or {"type": "bump"}
    if road.get("type", "bump") in RANDOM_ROADS and not random_roads:
        return None
    cfg = {"vehicle": point_config["vehicle"], "scenario_vehicle": sc.get("vehicle") or {}, "road": road,
           "t_end": sc["t_end"], "dt": sc["dt"], "limits": bound_limits(point_config.get("limits"))}
    if point_config.get("files"):
        cfg["files"] = point_config["files"]
    return clean(cfg)


def causal_config(point_config):
    """What the causal limit of a stationary point on an iso8608 road depends on, or None."""
    sc = (point_config or {}).get("scenario")
    limits = (point_config or {}).get("limits") or {}
    if not sc or (sc.get("road") or {}).get("type") != "iso8608" or not limits.get("stationary"):
        return None
    rms = limits.get("tire_load_rms")
    objective = "acc_wk_rms" if (point_config.get("objective") or {}).get("acc_wk_rms") else "acc_rms"
    cfg = {"kind": "causal", "vehicle": point_config["vehicle"], "scenario_vehicle": sc.get("vehicle") or {},
           "road": sc["road"], "objective": objective,
           "limits": {"travel_rms": None,
                      "tire_load_rms": rms if isinstance(rms, (int, float)) and not isinstance(rms, bool) else None}}
    if point_config.get("files"):
        cfg["files"] = point_config["files"]
    return clean(cfg)


def bound_hash(config):
    """The stored bound's hash: that of its configuration and the dobtune version."""
    from dobtune import __version__

    return content_hash({"bound": config, "dobtune": __version__})


def bound_label(config):
    """A short label: road type, car and the limits, for progress lines and tables."""
    lim = config["limits"]
    if config.get("kind") == "causal":
        tire = lim["tire_load_rms"]
        return (f"causal limit ({config['objective']}) iso8608 road, {config['vehicle'].get('name', 'vehicle')}: "
                f"travel RMS passive's, tire-load RMS {'none' if tire is None else f'{tire:g} N'}")
    parts = [f"travel {lim['travel']:g} m" if lim["travel"] is not None else None,
             f"force {lim['force']:g} N" if lim["force"] is not None else None,
             f"tire-load RMS {lim['tire_load_rms']:g} N" if lim["tire_load_rms"] is not None else None,
             "tire contact" if lim["tire_contact"] else None]
    over = config.get("scenario_vehicle") or {}
    car = config["vehicle"].get("name", "vehicle") + (
        " (" + ", ".join(f"{k}={v:g}" for k, v in over.items()) + ")" if over else "")
    return f"bound {config['road'].get('type', 'bump')} road, {car}: " + ", ".join(p for p in parts if p)


def study_bounds(study):
    """The distinct bounds of a study's points: ordered {hash: (config, [point hashes])}."""
    settings = analysis_settings(study.doc)
    out = {}
    if not settings["bound"]:
        return out
    for p in study.points():
        if not p.tuned or p.robust:
            continue
        for cfg in (bound_config(p.config, settings["bound_random_roads"]), causal_config(p.config)):
            if cfg is not None:
                out.setdefault(bound_hash(cfg), (cfg, []))[1].append(p.hash)
    return out


def compute_bound(config, source):
    """Solve one stored bound's problem; returns the stored document (status optimal,
    infeasible or error)."""
    from dobtune.analysis.bound import BoundInfeasible, BoundLimits, physical_bound
    from dobtune.study.points import make_road, scenario_vehicle

    t0 = time.perf_counter()
    doc = {"hash": bound_hash(config), "format": BOUND_FORMAT, "label": bound_label(config), "config": config}
    if config.get("kind") == "causal":
        return _compute_causal(config, source, doc, t0)
    try:
        vehicle = scenario_vehicle(config["vehicle"], {"vehicle": config["scenario_vehicle"]}, source)
        road = make_road(config["road"], source)
        lim = config["limits"]
        limits = BoundLimits(lim["travel"], lim["force"], lim["tire_load_rms"], lim["tire_contact"])
        out, _ = physical_bound(vehicle, road, limits, t_end=config["t_end"], dt=config["dt"])
        doc.update(status="optimal", result=clean(out))
    except BoundInfeasible as err:
        doc.update(status="infeasible", result=None, error=str(err))
    except Exception as err:  # noqa: BLE001 - a bound that fails is recorded, the run goes on
        interrupt.check()  # unless a signal came: then the error is the interrupt
        doc.update(status="error", result=None, error=f"{type(err).__name__}: {err}"[:2000])
    doc["seconds"] = time.perf_counter() - t0
    return doc


def _compute_causal(config, source, doc, t0):
    """:func:`compute_bound` of a causal configuration."""
    from dobtune.analysis.causal import CausalInfeasible, CausalLimits, causal_limit
    from dobtune.study.points import make_road, scenario_vehicle

    try:
        vehicle = scenario_vehicle(config["vehicle"], {"vehicle": config["scenario_vehicle"]}, source)
        lim = config["limits"]
        res = causal_limit(vehicle, make_road(config["road"], source),
                           CausalLimits(lim["travel_rms"], lim["tire_load_rms"]), config["objective"])
        doc.update(status="optimal", result=clean(res.as_dict()))
    except CausalInfeasible as err:
        doc.update(status="infeasible", result=None, error=str(err))
    except Exception as err:  # noqa: BLE001 - a limit that fails is recorded, the run goes on
        interrupt.check()
        doc.update(status="error", result=None, error=f"{type(err).__name__}: {err}"[:2000])
    doc["seconds"] = time.perf_counter() - t0
    return doc


def read_bound(directory, h):
    """The stored bound ``h`` of a results folder (None: absent, unreadable or another bound's)."""
    try:
        with open(os.path.join(directory, BOUND_DIR, f"{h}.json"), encoding="utf-8") as fh:
            doc = json.load(fh)
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and doc.get("hash") == h else None


def run_bounds(study, out, manifest, save_manifest, force=False, progress=True):
    """Compute (or reuse) every bound of ``study`` into ``out/bounds``; lists them in the manifest.

    A stored bound with the same hash is reused (an ``error`` one is retried); each new one is
    written atomically as soon as it is solved. Returns the number of bounds computed.
    """
    units = study_bounds(study)
    if not units:
        return 0
    folder = os.path.join(out, BOUND_DIR)
    os.makedirs(folder, exist_ok=True)
    remove_partial_files(folder)
    manifest["bounds"] = [{"hash": h, "label": bound_label(cfg), "status": "pending",
                           "file": f"{BOUND_DIR}/{h}.json", "points": pts}
                          for h, (cfg, pts) in units.items()]
    bar = Progress(len(units), enabled=progress)
    computed = 0
    for entry, (h, (cfg, _)) in zip(manifest["bounds"], units.items()):
        stored = None if force else read_bound(out, h)
        if stored is not None and stored.get("status") != "error":
            entry["status"] = stored["status"]
            bar.update(entry["label"], stored["status"], skipped=True)
            continue
        doc = compute_bound(cfg, study.source)
        atomic_write(os.path.join(folder, f"{h}.json"), json.dumps(clean(doc)))
        computed += 1
        entry["status"] = doc["status"]
        save_manifest()
        bar.update(entry["label"], doc["status"])
    save_manifest()
    return computed
