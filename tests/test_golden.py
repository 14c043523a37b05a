"""The shipped studies' point files are identical, bit for bit, to the stored reference.

Reference: ``tests/data/golden/<study>.json``, the digests of the point files written by the
pre-restructure code (commit 8f36cb2; see ``tests/data/golden/README.md``). Only the wall-clock keys
(``seconds``, ``started``, ``finished``) are left out of the comparison; every number, string and
key of a point file must match exactly (sha256 of the canonical JSON).
"""
from __future__ import annotations

import importlib.util
import json
import os

import pytest

from dobtune.study import load_study
from dobtune.study.records import PointResult
from dobtune.study.runner import run_study

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GOLDEN = os.path.join(ROOT, "tests", "data", "golden")

_spec = importlib.util.spec_from_file_location("golden_regenerate", os.path.join(GOLDEN, "regenerate.py"))
regen = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(regen)


def _compare(study_name, tmp_path, jobs=2):
    with open(os.path.join(GOLDEN, f"{study_name}.json"), encoding="utf-8") as fh:
        stored = json.load(fh)
    study = load_study(os.path.join(ROOT, "studies", f"{study_name}.yaml"))
    manifest = run_study(study, out_root=str(tmp_path), jobs=jobs, progress=False)
    docs = regen.point_docs(manifest["dir"])
    assert sorted(docs) == sorted(stored), f"{study_name}: point hashes differ from the golden set"
    problems = []
    for h, doc in sorted(docs.items()):
        # the typed record is the file: reading and writing it back changes nothing, key order included
        assert list(PointResult.from_dict(doc).to_dict().items()) == list(doc.items()), h
        # the derived block (what a report prints beyond the point's result, computed by the run:
        # dobtune.study.derived) is newer than the digests and checked by tests/test_report.py;
        # every key the pre-restructure files had must still match
        doc = {k: v for k, v in doc.items() if k != "derived"}
        ref = stored[h]
        if regen.digest(doc) != ref["sha256"]:
            where = regen.first_difference(doc, ref["parts"])
            now = regen.summary(doc)
            problems.append(f"{study_name} point {h} ({ref['label']}): first differing key {where}; "
                            f"status {now['status']} (golden {ref['status']}), "
                            f"acc_rms {now['acc_rms']!r} (golden {ref['acc_rms']!r})")
    assert not problems, "\n".join(problems)


def test_paper_reproduction_identical(tmp_path):
    _compare("paper_reproduction", tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("study_name", ["sweep_limits", "sweep_vehicle", "robust_iso_roads"])
def test_shipped_study_identical(study_name, tmp_path):
    if not os.path.exists(os.path.join(GOLDEN, f"{study_name}.json")):
        pytest.skip(f"no golden digests for {study_name} yet (tests/data/golden/regenerate.py)")
    _compare(study_name, tmp_path)


def test_first_difference_names_the_changed_key():
    """The locator itself: a changed metric is reported at its key path, a removed key too."""
    doc = {"hash": "x", "seconds": 1.0, "result": {"metrics": {"acc_rms": 0.5, "acc_peak": 2.0}}}
    ref = regen.parts(doc)
    changed = json.loads(json.dumps(doc))
    changed["result"]["metrics"]["acc_rms"] = 0.5000000000000001
    changed["seconds"] = 99.0  # wall clock: ignored
    assert regen.first_difference(changed, ref) == "result.metrics.acc_rms"
    assert regen.digest(changed) != regen.digest(doc)
    del changed["result"]["metrics"]["acc_rms"]
    assert regen.first_difference(changed, ref) == "result.metrics.acc_rms"
    timed = dict(doc, seconds=5.0)
    assert regen.digest(timed) == regen.digest(doc) and regen.first_difference(timed, ref) is None
