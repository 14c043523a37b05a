"""The suite's own layout (docs/development.md, Tests): every test module sits in the folder of a
layer of the package (or house/), its basename is unique across tests/ (the folders have no
__init__.py, so pytest imports each module by its basename), and no test module imports another
test module or conftest.py: shared helpers live in the helper modules on the import path.

Reference: the files and import statements found here by walking tests/ and parsing each module
with the standard library's ``ast``.
"""
from __future__ import annotations

import ast
import os

from testkit import REPO_ROOT, TESTS_DIR

#: the layers of src/dobtune (docs/architecture.md), then the repository's own checks
FOLDERS = ("model", "sim", "analysis", "tune", "study", "report", "cli", "house")
#: importable helpers at the top of tests/ (pyproject.toml: pythonpath = ["tests"])
HELPERS = ("testkit", "references", "report_checks", "stop_at")


def _test_modules():
    out = []
    for folder, _, files in os.walk(TESTS_DIR):
        out += [os.path.join(folder, f) for f in files if f.startswith("test_") and f.endswith(".py")]
    return sorted(out)


def _imported(path):
    with open(path, encoding="utf-8") as fh:
        tree = ast.parse(fh.read(), path)
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_every_test_module_is_in_a_layer_folder_with_a_unique_basename():
    modules = _test_modules()
    assert len(modules) >= 50  # not vacuous: the suite is found
    folders = {os.path.relpath(os.path.dirname(p), TESTS_DIR) for p in modules}
    assert folders <= set(FOLDERS), folders - set(FOLDERS)
    assert set(os.listdir(os.path.join(REPO_ROOT, "src", "dobtune"))) >= set(FOLDERS) - {"house"}
    names = [os.path.basename(p) for p in modules]
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)
    assert not [f for f, _, files in os.walk(TESTS_DIR) if "__init__.py" in files]


def test_no_test_module_imports_another_or_conftest():
    tests = {os.path.basename(p)[:-3] for p in _test_modules()}
    found = {os.path.relpath(p, TESTS_DIR): sorted(_imported(p) & (tests | {"conftest"})) for p in _test_modules()}
    assert {k: v for k, v in found.items() if v} == {}
    # the helpers exist where pythonpath puts them, and import no test module either
    for name in HELPERS:
        path = os.path.join(TESTS_DIR, f"{name}.py")
        assert os.path.isfile(path), path
        assert not _imported(path) & (tests | {"conftest"}), name
