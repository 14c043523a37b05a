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
    from dobtune.study.runner import atomic_write

    atomic_write(os.fspath(path), design_text(design_file, path))
    return os.fspath(path)
