"""The split method settings, the trajectory's stored form and the metric registry.

References: the flat SolverSettings as every caller and stored result knows it (its fields and
defaults before the split, listed here), the runner's stored trajectory form, and
compute_metrics' own keys.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dobtune.errors import InputError
from dobtune.fields import spec
from dobtune.sim.evaluation import evaluate
from dobtune.sim.metrics import METRIC_LATEX, METRIC_NAMES, METRIC_UNITS, METRICS, compute_metrics
from dobtune.sim.simulate import SimOptions, Trajectory
from dobtune.tune import IpoptSettings, MultiStartSettings, SolverSettings, TranscriptionSettings

#: SolverSettings before the split: field order and defaults (what stored results list)
FLAT = {"starts": 8, "seed": 0, "jobs": 1, "max_iter": 50, "tol": 1e-6, "hessian": "limited-memory",
        "sensitivity": "forward", "constraints": "aggregate", "ks_rho": 2000.0, "max_steps": 5000,
        "ipopt": (), "max_seconds": None}


def test_flat_settings_keep_their_fields_defaults_and_order():
    assert dataclasses.asdict(SolverSettings()) == FLAT
    assert list(dataclasses.asdict(SolverSettings())) == list(FLAT)
    parts = [TranscriptionSettings, IpoptSettings, MultiStartSettings]
    names = [f.name for cls in parts for f in dataclasses.fields(cls)]
    assert sorted(names) == sorted(FLAT)  # every flat field belongs to exactly one part
    for cls in parts:
        for f in dataclasses.fields(cls):
            assert spec(SolverSettings, f.name) == spec(cls, f.name)


def test_parts_compose_to_the_flat_settings():
    flat = SolverSettings(starts=3, seed=7, jobs=2, max_iter=20, tol=1e-5, hessian="exact",
                          constraints="pointwise", ks_rho=500.0, max_steps=800, max_seconds=9.0)
    assert flat.multistart == MultiStartSettings(starts=3, seed=7, jobs=2)
    assert flat.solver == IpoptSettings(max_iter=20, tol=1e-5, hessian="exact", max_seconds=9.0)
    assert flat.transcription == TranscriptionSettings(constraints="pointwise", ks_rho=500.0, max_steps=800)
    assert SolverSettings.compose(flat.transcription, flat.solver, flat.multistart) == flat


@pytest.mark.parametrize("cls, key, value", [
    (SolverSettings, "jobs", 0), (MultiStartSettings, "jobs", 0), (SolverSettings, "hessian", "bfgs"),
    (IpoptSettings, "hessian", "bfgs"), (TranscriptionSettings, "constraints", "peak"),
    (TranscriptionSettings, "max_steps", 99), (IpoptSettings, "max_seconds", 0.0)])
def test_each_part_validates_its_fields_by_field_name(cls, key, value):
    with pytest.raises(InputError) as err:
        cls(**{key: value})
    assert err.value.key == key


def _stored(traj):
    """The runner's stored trajectory form (study/runner.py before Trajectory.to_dict)."""
    sig = {k: [float(f"{x:.7g}") for x in v] for k, v in traj.signals.items()}
    return {"time": [float(f"{x:.7g}") for x in traj.time], "road": [float(f"{x:.7g}") for x in traj.road],
            "signals": sig}


def test_trajectory_stored_form_is_the_runners_and_round_trips():
    traj = evaluate("passive", options=SimOptions(t_end=0.5, dt=1e-2)).assessment.trajectory
    d = traj.to_dict()
    assert d == _stored(traj)
    back = Trajectory.from_dict(d)
    np.testing.assert_allclose(back.time, traj.time, rtol=5e-7, atol=0)
    for k, v in traj.signals.items():
        np.testing.assert_allclose(back.signals[k], v, rtol=5e-7, atol=1e-300)
    assert back.to_dict() == d
    with pytest.raises(ValueError):
        Trajectory.from_dict(d, format=Trajectory.FORMAT + 1)


def test_metric_registry_names_every_computed_metric():
    plain = evaluate("passive", options=SimOptions(t_end=0.5))
    wk = evaluate("passive", options=SimOptions(t_end=0.5), weighting="wk")
    assert tuple(plain.metrics) == METRIC_NAMES
    assert set(wk.metrics) == set(METRICS) == set(METRIC_UNITS)
    assert set(compute_metrics(wk.assessment.trajectory)) - set(METRIC_NAMES) == {"acc_wk_rms"}
    assert set(METRIC_LATEX) == set(METRICS)  # every metric has its LaTeX header
