"""Reading study files: YAML with line maps (anchors and aliases refused), vehicle file references,
``--set`` overrides and :func:`load_study`, which validates and resolves a file into a Study."""
from __future__ import annotations

import os
import re

import yaml

from dobtune._files import CHECKOUT_DIR, DATA_DIR
from dobtune.errors import InputError
from dobtune.study.points import Study
from dobtune.study.schema import STUDY, VEHICLE, StudyError
from dobtune.study.sweeps import (MAX_POINTS, MAX_SAMPLES, _check_point_count, _check_sweep_key,
                                  check_sizes)
from dobtune.study.validate import _Checker, _semantics, _show

# ---------------------------------------------------------------------------------------------
# Loading with line numbers
# ---------------------------------------------------------------------------------------------

class _Loader(yaml.SafeLoader):
    """The safe loader, reading 1e-8 and 1E+12 as numbers (YAML 1.2), not strings (YAML 1.1)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                |\.[0-9_]+(?:[eE][-+][0-9]+)?
                |[-+]?\.(?:inf|Inf|INF)
                |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def _line_map(text):
    """key path (tuple) -> 1-based line, from the composed node tree."""
    lines = {}
    root = yaml.compose(text, Loader=_Loader)

    def walk(node, path):
        lines.setdefault(path, node.start_mark.line + 1)
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                key = k.value if isinstance(k, yaml.ScalarNode) else str(k.value)
                lines[path + (key,)] = k.start_mark.line + 1
                walk(v, path + (key,))
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                walk(v, path + (i,))

    if root is not None:
        walk(root, ())
    return lines


def read_study_file(path):
    """Parse a study file: (data, line map). Raises StudyError with one message on failure."""
    p = os.fspath(path)
    if not os.path.exists(p):
        raise StudyError([f"{p}: the file is missing; expected a study YAML file"])
    if os.path.isdir(p):
        raise StudyError([f"{p}: is a directory; expected a study YAML file"])
    try:
        with open(p, "rb") as fh:
            raw = fh.read(4_000_001)
    except OSError as err:
        raise StudyError([f"{p}: cannot be read ({err.strerror})"]) from None
    if len(raw) > 4_000_000:
        raise StudyError([f"{p}: larger than 4 MB; expected a study YAML file"])
    if b"\x00" in raw:
        raise StudyError([f"{p}: binary data (NUL bytes); expected a study YAML file"])
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise StudyError([f"{p}: not UTF-8 text (byte {err.start}); expected a study YAML file"]) from None
    try:
        for tok in yaml.scan(text, Loader=yaml.SafeLoader):
            if isinstance(tok, (yaml.AliasToken, yaml.AnchorToken)):
                raise StudyError([f"{p}:{tok.start_mark.line + 1}: YAML anchors and aliases (& and *) "
                                  "are not allowed in study files; write the values out"])
        data = yaml.load(text, Loader=_Loader)  # a SafeLoader subclass: no Python tags
        lines = _line_map(text)
    except yaml.constructor.ConstructorError as err:
        mark = err.problem_mark
        raise StudyError([f"{p}:{mark.line + 1 if mark else '?'}: {err.problem} "
                          "(only plain YAML is allowed: no Python or custom tags)"]) from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        where = f":{mark.line + 1}" if mark is not None else ""
        raise StudyError([f"{p}{where}: not valid YAML ({problem})"]) from None
    if data is None:
        raise StudyError([f"{p}: the file is empty; expected a mapping with name, controllers, ..."])
    if not isinstance(data, dict):
        raise StudyError([f"{p}:1: top level: expected a mapping (name:, controllers:, ...); "
                          f"found a {type(data).__name__}"])
    return data, lines


# ---------------------------------------------------------------------------------------------
# Vehicle file references
# ---------------------------------------------------------------------------------------------

def _configs_root(study_path):
    """Where ``vehicle: configs/...`` paths are looked up: beside the study's folder first."""
    here = os.path.dirname(os.path.abspath(study_path))
    candidates = [os.path.dirname(here), here, os.getcwd(),
                  CHECKOUT_DIR]
    return candidates


def _load_vehicle_ref(ref, study_path, chk, found=None):
    """The vehicle mapping of a file reference; appends (reference, the file's path) to ``found``."""
    from dobtune.study.config import load_yaml, vehicle_path

    if os.path.isabs(ref):
        paths = [ref]
    else:
        paths = [os.path.join(root, ref) for root in _configs_root(study_path)]
        pkg = os.path.join(DATA_DIR, os.path.basename(ref))
        paths += [pkg, vehicle_path(ref)]  # vehicle_path: a packaged car by its name (paper)
    for p in paths:
        if os.path.isfile(p):
            try:
                data = load_yaml(p, "vehicle YAML file")
            except InputError as err:
                chk.add(["vehicle"], "a readable vehicle file", None, str(err))
                return None
            with open(p, encoding="utf-8") as fh:
                sub = _Checker(p, _line_map(fh.read()))
            out = sub.mapping(data, VEHICLE, [])
            chk.problems.extend(sub.problems)
            if found is not None:
                found.append((ref, p))
            return out
    chk.add(["vehicle"], "an existing vehicle file (e.g. configs/vehicles/paper.yaml) or a mapping",
            _show(ref), "the file is missing (looked for in " + ", ".join(dict.fromkeys(paths)) + ")")
    return None


def parse_override(text):
    """'solver.starts=2' -> ('solver.starts', 2); the value is read as YAML (numbers, lists)."""
    key, sep, value = str(text).partition("=")
    key = key.strip()
    if not sep or not key:
        raise StudyError([f"--set: expected KEY=VALUE (e.g. solver.starts=2); found {text!r}"])
    try:
        v = yaml.load(value, Loader=_Loader)
    except yaml.YAMLError:
        raise StudyError([f"--set {key}: the value is not valid YAML; found {value!r}"]) from None
    return key, v


def _apply_overrides(data, overrides, source):
    problems = []
    for key, value in overrides:
        node, parts = data, key.split(".")
        for part in parts[:-1]:
            if isinstance(node, list):
                match = [x for x in node if isinstance(x, dict) and x.get("name") == part]
                node = match[0] if match else None
            elif isinstance(node, dict):
                node = node.setdefault(part, {}) if part in _OVERRIDABLE or part in node else None
            else:
                node = None
            if node is None:
                break
        if not isinstance(node, dict):
            problems.append(f"{source}: --set {key}: the key does not exist in the study")
            continue
        node[parts[-1]] = value
    if problems:
        raise StudyError(problems)


_OVERRIDABLE = ("limits", "solver", "objective", "outputs", "report", "sweep")


def load_study(path, overrides=(), max_points=MAX_POINTS, max_samples=MAX_SAMPLES, implementation=None):
    """Read, validate and resolve a study file.

    ``overrides`` are (dotted key, value) pairs applied before validation (``dobtune run --set``).
    ``implementation`` (an :class:`~dobtune.analysis.implementation.Implementation`) replaces the
    study's ``implementation:`` block (``dobtune run --implementation``).
    A study with more than ``max_points`` points (counted from the sweep's lengths, before
    anything is expanded), a scenario with more than ``max_samples`` output samples, or points
    whose result file would exceed :data:`MAX_POINT_FILE_BYTES` is refused.

    Returns
    -------
    Study
    Raises
    ------
    StudyError
        Listing every problem found (one line each).
    """
    data, lines = read_study_file(path)
    if overrides:
        _apply_overrides(data, overrides, os.fspath(path))
    chk = _Checker(os.fspath(path), lines, [k for k, _ in overrides])
    doc = chk.mapping(data, STUDY, [])
    if doc is not None and implementation is not None:
        doc["implementation"] = implementation.as_dict()
    if doc is not None and doc.get("implementation") is not None and "theorem" not in (data.get("limits") or {}):
        # one default under an implementation, the command's: off (the conditions prove stability of
        # the ideal continuous loop only; the sampled loop's is certified and verified instead)
        doc["limits"]["theorem"] = False
    vehicle_file = []
    if doc is not None and isinstance(doc.get("vehicle"), str):
        doc["vehicle"] = _load_vehicle_ref(doc["vehicle"], path, chk, vehicle_file)
    if doc is not None:
        _semantics(doc, chk)
        sweep = doc.get("sweep") or {}
        for part in ("grid", "zip"):
            for key in (sweep.get(part) or {}):
                _check_sweep_key(doc, key, chk, ["sweep", part, key])
        for i, case in enumerate(sweep.get("cases") or []):
            for key in (case or {}):
                _check_sweep_key(doc, key, chk, ["sweep", "cases", i, key])
        zipped = sweep.get("zip") or {}
        lens = {k: len(v) for k, v in zipped.items() if isinstance(v, list)}
        if len(set(lens.values())) > 1:
            chk.add(["sweep", "zip"], "lists of equal length", _show(lens))
        check_sizes(doc, chk, max_samples)
    if not chk.problems:
        _check_point_count(doc, chk, max_points)
    if chk.problems:
        raise StudyError(chk.problems)
    study = Study(doc, os.fspath(path), vehicle_file[0] if vehicle_file else None, max_samples)
    study.points()  # validates every swept value by building each point's objects
    return study
