"""Design files on disk: read (YAML or JSON) into a validated
:class:`~dobtune.model.designfile.DesignFile`, and written atomically (docs/export.md)."""
from __future__ import annotations

import json
import os

import yaml

from dobtune.errors import InputError
from dobtune.model.designfile import DesignFile
from dobtune.study.config import load_yaml

WHAT = "design file (YAML or JSON)"


def load_design_file(path, option=None):
    """The :class:`DesignFile` of ``path``; a missing file, bad YAML/JSON, an unknown key, a wrong
    type or an unknown family is one :class:`InputError` naming the file (and ``option``)."""
    p = os.fspath(path)
    if not os.path.exists(p):
        raise InputError("missing file", source=p if option is None else f"{option} {p}",
                         expected=f"an existing {WHAT}")
    return DesignFile.from_mapping(load_yaml(p, WHAT), source=p)


def design_text(design_file, path):
    """The text of a design file: JSON for a ``.json`` path, YAML otherwise."""
    doc = design_file.to_dict()
    if os.fspath(path).lower().endswith(".json"):
        return json.dumps(doc, indent=2) + "\n"
    return yaml.safe_dump(doc, sort_keys=False)


def save_design_file(path, design_file):
    """Write ``design_file`` to ``path`` atomically (the old file or the whole new one, never part)."""
    from dobtune._files import atomic_write

    atomic_write(os.fspath(path), design_text(design_file, path))
    return os.fspath(path)


def result_gains(family, result):
    """The gains object of a stored tuning result (``TuningResult.as_dict()`` or the sampled
    tuning's document, whose ``gain_vector`` is the family's full parameter vector)."""
    import math

    from dobtune import PAPER_GAINS
    from dobtune.model.design import FamilyGains, Gains

    if result.get("gain_vector") is not None:
        return family.gains_from_vector(result["gain_vector"])
    g = result.get("gains") or {}
    num = lambda v: math.inf if v == "inf" else float(v)  # noqa: E731
    if family.recursion:
        part = lambda k, lo, hi: tuple(map(num, g.get(k) or PAPER_GAINS[lo:hi]))  # noqa: E731
        return Gains(part("c", 0, 4), part("lambda", 4, 6), part("epsilon", 6, 8))
    return FamilyGains(family.name, tuple((n, num(g[n])) for n in family.names if g.get(n) is not None))


def tuned_design(problem, result, provenance=None):
    """The :class:`DesignFile` of a tuning ``result`` (a document as above) of ``problem``; None
    when the tuning produced no design."""
    from dobtune.model.design import Design, FamilyGains

    if not result or result.get("gains") is None:
        return None
    family = problem.family
    gains = result_gains(family, result)
    design = Design(problem.vehicle, problem.controller, problem.coordinates,
                    problem.omega if problem.coordinates == "scaled" else None,
                    parametrised=isinstance(gains, FamilyGains), levelling=problem.levelling)
    prov = {"status": result.get("status"), "metrics": result.get("metrics")}
    if result.get("implementation") is not None:  # tuned through it: metrics are the ideal loop's
        prov["implementation"] = result["implementation"]
        prov["acc_rms_on_implementation"] = result.get("acc_rms")
    prov.update(provenance or {})
    from dobtune import __version__
    prov.setdefault("dobtune", __version__)
    return DesignFile.from_design(design, gains, problem.observer, provenance=prov)


def check_design_path(path, option="--save-design"):
    """Refuse, before any work, a design file path that cannot be written."""
    p = os.fspath(path)
    if os.path.isdir(p):
        raise InputError(key=option, expected="a file path", found=f"{p!r} (a folder)")
    folder = os.path.dirname(os.path.abspath(p))
    if os.path.exists(folder) and not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(key=option, expected="a file in a writable folder", found=f"{p!r} (permission denied)")


#: the folder of a study's results where ``run`` writes one design file per tuned point
DESIGNS_DIR = "designs"


def point_design_path(out, point):
    """``out/designs/<controller>.<scenario>.<hash>.yaml``: the design file of a tuned point."""
    name = f"{point.controller['name']}.{point.scenario['name']}.{point.hash}.yaml"
    return os.path.join(out, DESIGNS_DIR, name)


def write_point_design(out, point, result):
    """Write the design file of a tuned ``point`` from its :class:`PointResult` (nothing for a
    fixed point, or a tuning without a design); returns the path or None."""
    if not point.tuned or result.mode not in ("tuned", "robust"):
        return None
    prov = {"made_by": "dobtune run", "study": point.study.name, "point": point.label, "hash": point.hash}
    df = tuned_design(point.objects["problem"], result.result, prov)
    if df is None:
        return None
    return save_design_file(point_design_path(out, point), df)


def design_file_path(ref, source):
    """The path of a study controller's ``design:`` file (relative paths: to the study file)."""
    return ref if os.path.isabs(ref) else os.path.join(os.path.dirname(os.path.abspath(source)), ref)


#: controller keys a ``design:`` file replaces (given beside it: an error)
REPLACED = ("gains", "tune", "coordinates", "omega", "levelling")


def fixed_design(point, controller):
    """A study's fixed controller with ``design: FILE``: the file's gains, coordinates and design
    car set in ``point.objects`` (the point still drives the scenario's car); returns the
    controller mapping with the file's coordinates, omega, levelling and observer, as the runner
    reads them."""
    given = [k for k in REPLACED if controller.get(k) is not None]
    if given:
        raise InputError(key=given[0], expected="no " + ", ".join(REPLACED) + " beside design: (the file "
                         "holds the design)", found=f"{given[0]} and design: {controller['design']}")
    df = load_design_file(design_file_path(controller["design"], point.study.source))
    if df.controller != controller["type"]:
        raise InputError(key="type", expected=f"the design file's family ({df.controller})",
                         found=f"type: {controller['type']}")
    point.objects.update(gains=df.gains_object(), coordinates=df.coordinates, vehicle=df.vehicle)
    return dict(controller, coordinates=df.coordinates, omega=df.omega, levelling=df.levelling,
                observer=df.observer)
