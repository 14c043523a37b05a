"""Paths and small helpers shared by the test modules (not a test module).

On the import path of every test through ``pythonpath = ["tests"]`` in pyproject.toml, like
references.py: test modules import from these two, never from conftest.py or from each other.
"""
from __future__ import annotations

import glob
import json
import os
import string

TESTS_DIR = os.path.dirname(os.path.abspath(__file__))
REPO_ROOT = os.path.dirname(TESTS_DIR)
#: the study files shared by the tests (tests/studies/NAME.yaml)
STUDIES_DIR = os.path.join(TESTS_DIR, "studies")
#: one broken study file per kind of input error
BAD_STUDIES_DIR = os.path.join(TESTS_DIR, "bad_studies")
#: the golden point values of the shipped studies
GOLDEN_DIR = os.path.join(TESTS_DIR, "data", "golden")
#: the shipped studies (studies/*.yaml of the repository)
SHIPPED_STUDIES_DIR = os.path.join(REPO_ROOT, "studies")
PAPER_YAML = os.path.join(REPO_ROOT, "configs", "vehicles", "paper.yaml")
#: runs `dobtune` stopped at one moment (its docstring lists them)
STOP_AT = os.path.join(TESTS_DIR, "stop_at.py")


def study_text(study, **fields):
    """The text of tests/studies/``study``.yaml with its ``$field`` placeholders filled in.

    ``$vehicle`` is the paper car's file unless told (``$``: YAML's flow mappings use braces).
    """
    with open(os.path.join(STUDIES_DIR, f"{study}.yaml"), encoding="utf-8") as fh:
        text = fh.read()
    return string.Template(text).substitute({"vehicle": PAPER_YAML, **fields})


def write_study(directory, study, text=None, file=None, **fields):
    """Write tests/studies/``study``.yaml (filled in by :func:`study_text`), or ``text``, into
    ``directory`` as ``file`` (``study``.yaml unless told); its path (str)."""
    path = os.path.join(str(directory), file or f"{study}.yaml")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(study_text(study, **fields) if text is None else text)
    return path


def subprocess_env(**extra):
    """The environment of a child `dobtune` or bench process: this checkout's sources, Agg."""
    return dict(os.environ, PYTHONPATH=os.path.join(REPO_ROOT, "src"), MPLBACKEND="Agg", **extra)


def read_json(path):
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def read_points(directory):
    """The point files of a results folder, by their hash."""
    docs = (read_json(f) for f in glob.glob(os.path.join(directory, "points", "*.json")))
    return {doc["hash"]: doc for doc in docs}


def read_manifest(directory):
    return read_json(os.path.join(directory, "manifest.json"))


def at_bounds(gains, box, rel=1e-3):
    """The gains within ``rel`` (relative) of their search box: {name: "lower" | "upper"}.

    ``gains`` is {name: value}, ``box`` {name: (lo, hi)}; a name of the box only.
    """
    out = {}
    for name, (lo, hi) in box.items():
        if abs(gains[name] - lo) <= rel * lo:
            out[name] = "lower"
        elif abs(gains[name] - hi) <= rel * hi:
            out[name] = "upper"
    return out



def run_study_file(directory, study, text=None, out="results", **fields):
    """Write the study into ``directory`` (as :func:`write_study`) and run it into
    ``directory/out`` without a progress line; the run's manifest."""
    from dobtune.study import load_study
    from dobtune.study.runner import run_study

    path = write_study(directory, study, text, **fields)
    return run_study(load_study(path), os.path.join(str(directory), out), progress=False)
