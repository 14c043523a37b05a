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
        raise InputError("no such file", source=p, expected=f"an existing {what}")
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


def default_vehicle_path():
    """configs/vehicles/paper.yaml of the checkout, or the packaged copy."""
    repo = os.path.join(CHECKOUT_DIR, "configs", "vehicles", "paper.yaml")
    return repo if os.path.exists(repo) else os.path.join(DATA_DIR, "paper.yaml")


def load_vehicle(path=None):
    """A :class:`Vehicle` from a YAML file (the published car when ``path`` is None)."""
    p = path or default_vehicle_path()
    data = load_yaml(p, "vehicle YAML file")
    return Vehicle.from_mapping(data, source=os.fspath(p))
