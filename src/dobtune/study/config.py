"""Reading configuration files (YAML, safe loader only) into validated objects."""
from __future__ import annotations

import os

import yaml

from dobtune._files import CHECKOUT_DIR, DATA_DIR
from dobtune.errors import InputError
from dobtune.model.vehicle import Vehicle


def load_yaml(path, what="YAML file"):
    """Parse a YAML file with ``yaml.safe_load``; every failure is an :class:`InputError`."""
    p = os.fspath(path)
    if not os.path.exists(p):
        raise InputError("the file is missing", source=p, expected=f"an existing {what}")
    if os.path.isdir(p):
        raise InputError("is a directory", source=p, expected=f"a {what}")
    try:
        with open(p, "rb") as fh:
            raw = fh.read()
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError("not UTF-8 text", source=p, expected=f"a {what}") from None
    except OSError as err:
        raise InputError(f"cannot be read ({err.strerror})", source=p) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else None
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise InputError(f"not valid YAML ({problem})", source=p, key=where) from None
    if data is None:
        raise InputError("the file is empty", source=p, expected=f"a {what}")
    return data


#: the packaged vehicles, by the name ``--vehicle`` and a study's ``vehicle:`` may give
PACKAGED_VEHICLES = ("paper",)
DEFAULT_VEHICLE = "configs/vehicles/paper.yaml"  # what the help names; found from any directory


def default_vehicle_path():
    """configs/vehicles/paper.yaml of the checkout, or the packaged copy."""
    repo = os.path.join(CHECKOUT_DIR, "configs", "vehicles", "paper.yaml")
    return repo if os.path.exists(repo) else os.path.join(DATA_DIR, "paper.yaml")


def vehicle_path(ref):
    """The file of a ``--vehicle`` value: the path itself when it exists; else, for a packaged
    car named as the help names it (``configs/vehicles/paper.yaml``) or by its name (``paper``),
    the packaged copy, so the documented default works outside the repository. Anything else
    is returned as given (and then reported missing)."""
    p = os.fspath(ref)
    if os.path.exists(p) or os.path.isabs(p):
        return p
    norm = os.path.normpath(p).replace(os.sep, "/")
    for name in PACKAGED_VEHICLES:
        if norm in (name, f"{name}.yaml", f"configs/vehicles/{name}.yaml"):
            return os.path.join(DATA_DIR, f"{name}.yaml")
    return p


def load_vehicle(path=None):
    """A :class:`Vehicle` from a YAML file (the published car when ``path`` is None; see
    :func:`vehicle_path` for the names that find the packaged cars from any directory)."""
    p = vehicle_path(path) if path else default_vehicle_path()
    data = load_yaml(p, "vehicle YAML file (or paper, the packaged published car)")
    return Vehicle.from_mapping(data, source=os.fspath(p))
