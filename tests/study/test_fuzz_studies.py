"""Fuzz of every leaf of every shipped study: a wrong-typed value never gives a traceback.

Each scalar leaf of ``studies/*.yaml`` (the items of lists of numbers too) is replaced by a
list, a mapping, a string, a negative number, zero, null, a boolean and a huge number, in the
file and through ``--set``; ``dobtune validate`` must then exit 2 with its error on stderr
(first line ``dobtune: error: <file>...``, nothing on stdout), or exit 0 when the value is in
fact valid. It runs in-process through ``cli.main`` for speed; what a subprocess would show
beyond that (an exception escaping main, a warning, anything written to file descriptor 2 by
a library) fails the test: the exception propagates, warnings are recorded, stderr is
captured at the file-descriptor level (capfd).
"""
from __future__ import annotations

import copy
import os
import warnings

import pytest
import yaml

from dobtune import cli
from testkit import SHIPPED_STUDIES_DIR

STUDIES = SHIPPED_STUDIES_DIR
SHIPPED = sorted(f for f in os.listdir(STUDIES) if f.endswith(".yaml"))

# (label, Python value for the file, YAML text for --set)
WRONG = [("list", [1, 2], "[1, 2]"), ("mapping", {"a": 1}, "{a: 1}"), ("string", "abc", "abc"),
         ("negative", -1.5, "-1.5"), ("zero", 0, "0"), ("null", None, "null"), ("bool", True, "true"),
         ("huge", 1e300, "1.0e+300")]


def _leaves(node, path=()):
    """Paths of the scalar leaves of a parsed YAML document."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _leaves(v, path + (i,))
    else:
        yield path


def _load(name):
    with open(os.path.join(STUDIES, name), encoding="utf-8") as fh:
        return yaml.safe_load(fh)


def _replaced(doc, path, value):
    out = copy.deepcopy(doc)
    node = out
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = copy.deepcopy(value)
    return out


def _set_argument(doc, path, text):
    """The --set KEY=VALUE that replaces ``path`` (list items of scenarios/controllers by name,
    a list of scalars as a whole), or None when no dotted key can address it."""
    parts, node = [], doc
    for k, p in enumerate(path):
        if isinstance(node, list) and isinstance(node[p], dict) and "name" in node[p]:
            parts.append(str(node[p]["name"]))
        elif isinstance(node, list):
            # an item of a list of scalars: set the whole list with that item replaced
            items = [yaml.safe_dump(x, default_flow_style=True).strip().removesuffix("...").strip()
                     for x in node]
            items[p] = text
            return ".".join(parts) + "=[" + ", ".join(items) + "]" if k == len(path) - 1 else None
        elif isinstance(p, str) and "." not in p:
            parts.append(p)
        else:
            return None  # a sweep key: it has dots itself
        node = node[p]
    return ".".join(parts) + "=" + text


def _validate(capfd, argv):
    capfd.readouterr()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code = cli.main(argv)
    out, err = capfd.readouterr()
    return code, out, err, [str(w.message) for w in caught]


def _check(code, out, err, caught, path, what):
    assert not caught, (what, caught)
    assert "Traceback" not in err, (what, err)
    if code == 0:
        assert err == "" and out.startswith(path) and "valid study" in out, (what, out, err)
        return
    assert code == 2, (what, code, out, err)
    assert out == "", (what, out)
    lines = err.splitlines()
    assert lines and lines[0].startswith(f"dobtune: error: {path}"), (what, err)
    # one line per problem: a value used in several places (a scenario name that the tune
    # blocks refer to, a swept value in several sweep cases) is one problem in each
    assert all(ln.startswith((f"dobtune: error: {path}", path)) for ln in lines), (what, err)


CASES = [(name, path) for name in SHIPPED for path in _leaves(_load(name))]


def test_fuzz_covers_every_shipped_study():
    assert {name for name, _ in CASES} == set(SHIPPED) and len(SHIPPED) >= 4
    # every study has leaves in each of its top-level blocks
    for name in SHIPPED:
        assert {p[0] for n, p in CASES if n == name} == set(_load(name)), name


# The YAML parsing of a validate takes about 0.3 s on a busy machine, so the default suite
# tries every STRIDE-th (leaf, wrong value) pair of each study, in the file and through --set
# (about 40 runs, offset so that successive studies try other values); the slow suite all of
# them (about 1700 pairs, twice).
STRIDE = 41


def _pairs(name, stride):
    doc = _load(name)
    k = SHIPPED.index(name)
    pairs = [(path, w) for path in _leaves(doc) for w in WRONG]
    return doc, [p for i, p in enumerate(pairs) if (i + k) % stride == 0]


def _fuzz(tmp_path, capfd, name, stride):
    doc, pairs = _pairs(name, stride)
    source = os.path.join(STUDIES, name)
    tried = 0
    for n, (path, (label, value, text)) in enumerate(pairs):
        f = tmp_path / f"{n}.yaml"
        f.write_text(yaml.safe_dump(_replaced(doc, path, value), sort_keys=False), encoding="utf-8")
        code, out, err, caught = _validate(capfd, ["validate", str(f)])
        _check(code, out, err, caught, str(f), (name, path, label))
        arg = _set_argument(doc, path, text)
        if arg is not None:
            code, out, err, caught = _validate(capfd, ["validate", source, "--set", arg])
            _check(code, out, err, caught, source, (name, arg, label))
            tried += 1
    # every leaf but the sweep keys' values (the keys contain dots themselves) is reachable by --set
    assert tried == sum(1 for path, _ in pairs if path[0] != "sweep")
    return len(pairs)


@pytest.mark.parametrize("name", SHIPPED)
def test_leaves_wrong_in_the_file_and_through_set(tmp_path, capfd, name):
    assert _fuzz(tmp_path, capfd, name, STRIDE) >= 5


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_every_leaf_wrong_in_the_file_and_through_set(tmp_path, capfd, name):
    assert _fuzz(tmp_path, capfd, name, 1) == len([c for c in CASES if c[0] == name]) * len(WRONG)
