"""Shared fixtures of the dobtune test suite: the published car, its designs and the independent
references of references.py (the hand-typed plant, the exact LTI response, the reference metrics).

Test modules import their helpers from references.py and testkit.py (on the import path through
``pythonpath`` in pyproject.toml), never from conftest.py or from another test module.
"""
from __future__ import annotations

import os

import numpy as np
import pytest

from dobtune.model.design import Design
from dobtune.model.vehicle import Vehicle
from references import A_z, HandLoop, exact_bump_response, plant_coefficients, reference_metrics
from testkit import PAPER_YAML, STUDIES_DIR


# --------------------------------------------------------------------------------------------
# Fixtures
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="session")
def paper_car():
    """The published car, typed from docs/design.md section 1 (not read from the package defaults)."""
    return Vehicle(Mb=290.0, Mus=59.0, Ka=16812.0, Kt=190000.0, Ca=1000.0, name="paper")


@pytest.fixture(scope="session")
def paper_yaml():
    return PAPER_YAML


@pytest.fixture(scope="session")
def designs(paper_car):
    """Designs built once per session: designs[(controller, coordinates)]."""
    out = {}
    for ctrl in ("passive", "backstepping", "dobc"):
        for coord in ("physical", "scaled"):
            out[(ctrl, coord)] = Design(paper_car, ctrl, coord)
    return out


@pytest.fixture(scope="session")
def coefficients(paper_car):
    """b1..b5, g4, g4r of the published car, typed from docs/design.md section 1."""
    v = paper_car
    return plant_coefficients(v.Mb, v.Mus, v.Ka, v.Kt, v.Ca)


def _serve(name, value):
    """A session fixture ``name`` giving ``value`` (a reference of references.py, unchanged)."""
    @pytest.fixture(scope="session", name=name)
    def fixture():
        return value
    return fixture


# the references as fixtures, for the tests that take them as arguments
hand_loop = _serve("hand_loop", HandLoop)
exact_response = _serve("exact_response", exact_bump_response)
ref_metrics = _serve("ref_metrics", reference_metrics)
az_matrix = _serve("az_matrix", A_z)


@pytest.fixture(scope="session")
def passive_reference(paper_car):
    """Exact passive metrics for the paper's bump, T = 3 s, grid dt = 1e-3 s."""
    grid = np.linspace(0.0, 3.0, 3001)
    loop = HandLoop(paper_car, np.zeros(6))
    X, sig, integ = exact_bump_response(loop, 0.05, 0.5, 0.25, grid, nodes=16)
    return reference_metrics(sig, integ, 3.0)


@pytest.fixture(scope="session")
def benchmark_shaped(tmp_path_factory):
    """A run of tests/studies/benchmark_shaped.yaml (every controller family, the benchmark's
    limits, requirements and tire-load RMS sweep on its two roads; seconds) and its report,
    tables only: the study folder."""
    from dobtune.report import write_report
    from dobtune.study import load_study
    from dobtune.study.runner import run_study

    root = tmp_path_factory.mktemp("bench_shaped")
    study = load_study(os.path.join(STUDIES_DIR, "benchmark_shaped.yaml"))
    manifest = run_study(study, str(root / "results"), progress=False)
    write_report(manifest["dir"])
    return manifest["dir"]
