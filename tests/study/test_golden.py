"""The shipped studies' point files against their stored reference values, at stated tolerances.

Reference: ``tests/data/golden/<study>.json``, every value of each point file by its key path
(see ``tests/data/golden/README.md``). Wall-clock keys (``seconds``, ``started``, ``finished``)
are left out; strings, integers and flags must match exactly; numbers match to a relative
tolerance, not bit for bit: the same code and package versions give other last bits on another
CPU (an eigenvalue differed by 1e-11 on a fresh 2-core machine). The tolerances and why each
suffices are in ``regenerate.py``: RTOL = 1e-9 for simulated points, 1e-6 for the trajectories'
summaries (stored to 7 digits); a tuned point's optimum is known to the optimiser's accuracy: its
objective terms at 1e-5, its other metrics and trajectory at 1e-3 (they move with the gains along
the objective's flat directions), the gains and each start's path not compared.
"""
from __future__ import annotations

import importlib.util
import json
import os

import pytest

from dobtune.study import load_study
from dobtune.study.records import PointResult
from dobtune.study.runner import run_study
from testkit import GOLDEN_DIR, REPO_ROOT

ROOT = REPO_ROOT
GOLDEN = GOLDEN_DIR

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
        # dobtune.study.derived) is newer than the digests and checked by tests/report/test_report.py;
        # every key the pre-restructure files had must still match
        doc = {k: v for k, v in doc.items() if k != "derived"}
        ref = stored[h]
        if "values" not in ref:  # a file not regenerated with values yet: its digest, bit for bit
            if regen.digest(doc) != ref["sha256"]:
                problems.append(f"{study_name} point {h} ({ref['label']}): digest differs (no stored values)")
            continue
        problems += [f"{study_name} point {h} ({ref['label']}): {line}" for line in regen.compare(doc, ref["values"])]
    assert not problems, "\n".join(problems)


def test_paper_reproduction_identical(tmp_path):
    _compare("paper_reproduction", tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("study_name", ["sweep_limits", "sweep_vehicle", "robust_iso_roads"])
def test_shipped_study_identical(study_name, tmp_path):
    if not os.path.exists(os.path.join(GOLDEN, f"{study_name}.json")):
        pytest.skip(f"no golden digests for {study_name} yet (tests/data/golden/regenerate.py)")
    _compare(study_name, tmp_path)


def test_compare_names_each_change_beyond_its_tolerance():
    """The comparison itself: a simulated point's number moved by 1e-10 relative passes (below
    RTOL), by 1e-8 it is named by its key path; a string must match exactly; the trajectories'
    summaries pass a change of one unit in the 7th digit; a tuned point's gains are free, its
    metrics held to TUNED_RTOL; wall-clock keys are ignored."""
    traj = [0.1 * k for k in range(100)]
    doc = {"hash": "x", "mode": "fixed", "seconds": 1.0, "label": "a",
           "result": {"metrics": {"acc_rms": 0.5}, "gains": {"c": [1.0, 2.0]}},
           "trajectory": {"signals": {"acc": traj}}}
    ref = regen.values(doc)
    assert ref["trajectory.signals.acc#summary"][0] == 100 and regen.compare(doc, ref) == []

    def changed(edit, mode="fixed"):
        d = json.loads(json.dumps(doc))
        d["mode"] = mode
        edit(d)
        return [line.split(":")[0] for line in regen.compare(d, ref if mode == "fixed" else regen.values(
            dict(doc, mode=mode)))]
    assert changed(lambda d: d["result"]["metrics"].update(acc_rms=0.5 * (1 + 1e-10))) == []
    assert changed(lambda d: d["result"]["metrics"].update(acc_rms=0.5 * (1 + 1e-8))) == ["result.metrics.acc_rms"]
    assert changed(lambda d: d.update(label="b")) == ["label"]
    assert changed(lambda d: d.update(seconds=99.0)) == []
    assert changed(lambda d: d["trajectory"]["signals"]["acc"].__setitem__(50, 5.0 * (1 + 1e-7))) == []
    assert changed(lambda d: d["result"]["gains"]["c"].__setitem__(0, 1.1), mode="tuned") == []
    assert changed(lambda d: d["result"]["metrics"].update(acc_rms=0.5 * (1 + 1e-4)),
                   mode="tuned") == []  # not an objective term of this document: 1e-3
    doc["config"] = {"objective": {"acc_rms": 1.0}}
    ref = regen.values(doc)
    assert changed(lambda d: d["result"]["metrics"].update(acc_rms=0.5 * (1 + 1e-4)),
                   mode="tuned") == ["result.metrics.acc_rms"]
