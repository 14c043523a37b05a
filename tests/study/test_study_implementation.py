"""The study's ``implementation:`` block and ``dobtune run --implementation`` (issue 13, item 1).

References: the passive car through `typical` applies no force, so its implemented acc RMS (the
exact sampled simulation, matrix exponentials) equals the ideal CVODES one of the same point
(rel 1e-6: two integrators); a fixed design's stored verdict and spectral radius equal a direct
:func:`dobtune.analysis.implementation.assess` of the same design (the plumbing carries the
numbers unchanged: rel 1e-12) and the verdict is spectral radius > 1; the hash of a point
without an implementation is the hash of the same study without the key (the golden test holds
the stored points bit for bit).
"""
from __future__ import annotations

import json
import os

import pytest

from dobtune import cli
from dobtune.analysis.implementation import PRESETS, assess
from dobtune.model.design import Design, Gains
from dobtune.model.vehicle import Vehicle
from dobtune.sim.simulate import SimOptions
from dobtune.study import StudyError, load_study
from dobtune.study.runner import run_study
from testkit import study_text

#: a passive car and a moderate fixed dobc, 1 s (the tests add their implementation: block)
STUDY = study_text("impl_study")


def _write(tmp_path, text, name="study.yaml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return str(p)


def _docs(out_dir):
    pdir = os.path.join(out_dir, "points")
    docs = {}
    for f in os.listdir(pdir):
        with open(os.path.join(pdir, f), encoding="utf-8") as fh:
            d = json.load(fh)
        docs[d["controller"]] = d
    return docs


def test_fixed_points_are_assessed_on_the_study_implementation(tmp_path):
    study = load_study(_write(tmp_path, STUDY + "implementation: typical\n"))
    manifest = run_study(study, out_root=str(tmp_path / "res"), progress=False)
    docs = _docs(manifest["dir"])
    # passive: no force, so the sampled loop's acc RMS is the ideal CVODES one
    p = docs["passive"]
    assert p["implementation"]["status"] == "stable"
    assert abs(p["implementation"]["metrics"]["acc_rms"] / p["result"]["metrics"]["acc_rms"] - 1) < 1e-6
    # the moderate design: the stored numbers are those of a direct assessment
    m = docs["moderate"]
    direct = assess(Design(Vehicle(), "dobc", "scaled"), Gains((10.0,) * 4, (200.0,) * 2, (10.0,) * 2),
                    PRESETS["typical"], SimOptions(t_end=1.0))
    rho = m["implementation"]["spectral_radius"]
    assert abs(rho / direct.spectral_radius - 1) < 1e-12
    assert m["implementation"]["status"] == ("stable" if rho < 1 else "unstable") == \
        ("stable" if direct.stable else "unstable")
    assert m["config"]["implementation"] == PRESETS["typical"].as_dict()
    # the ideal metrics stay beside the implemented ones
    assert m["result"]["metrics"]["acc_rms"] > 0


def test_without_implementation_the_hash_is_unchanged_and_run_option_overrides(tmp_path):
    plain = load_study(_write(tmp_path, STUDY, "a.yaml"))
    null = load_study(_write(tmp_path, STUDY + "implementation: null\n", "b.yaml"))
    typ = load_study(_write(tmp_path, STUDY + "implementation: typical\n", "c.yaml"))
    over = load_study(_write(tmp_path, STUDY, "d.yaml"), implementation=PRESETS["typical"])
    h = lambda s: [p.hash for p in s.points()]  # noqa: E731
    assert h(plain) == h(null)
    assert "implementation" not in plain.points()[0].config
    assert h(typ) == h(over) and set(h(typ)).isdisjoint(h(plain))
    # an inline block resolves to the same values as the preset: the same hash
    inline = load_study(_write(tmp_path, STUDY + "implementation:\n  name: typical\n  rate_hz: 1000\n"
                               "  delay_samples: 1\n  actuator: {bandwidth_hz: 30, saturation: 2500}\n"
                               "  sensors:\n    set: practical\n    noise:\n      body_acc: {rms: 0.05}\n"
                               "      wheel_acc: {rms: 0.5}\n      deflection: {rms: 1.0e-4}\n", "e.yaml"))
    assert h(inline) == h(typ)


@pytest.mark.parametrize("block,needle", [
    ("implementation: typcal\n", "did you mean 'typical'?; expected a preset (ideal | typical) or a mapping; found 'typcal'"),
    ("implementation: {rate_hz: -1}\n", "implementation.rate_hz: expected a number > 0 or null; found -1"),
    ("implementation: {actuator: {bandwidth: 30}}\n", "unknown key 'bandwidth'"),
])


def test_bad_implementation_blocks_name_the_key(tmp_path, block, needle):
    with pytest.raises(StudyError) as err:
        load_study(_write(tmp_path, STUDY + block))
    assert needle in str(err.value)
    assert str(err.value).count("\n") == 0


def test_multi_scenario_tuned_point_through_an_implementation_crosses_the_cars(tmp_path):
    """A tuned point over two bump scenarios (aggregate max) through an implementation: each
    scenario crossed with body mass -20%, 0, +20% (6 cars, named by both), the aggregate kept;
    an ISO road among them is taken too."""
    from dobtune.tune.sampled import ImplementedTuning

    text = ("name: multi\nscenarios:\n  - {name: small, t_end: 1.0, road: {type: bump, height: 0.02}}\n"
            "  - {name: big, t_end: 1.0, road: {type: bump, height: 0.05}}\ncontrollers:\n"
            "  - {name: t, type: skyhook, tune: {aggregate: max, scenarios: [small, big]}}\n"
            "implementation: typical\n")
    point = next(p for p in load_study(_write(tmp_path, text)).points() if p.controller["name"] == "t")
    pb = ImplementedTuning(PRESETS["typical"]).robust_problem(point.build()["problem"])
    assert pb.aggregate == "max" and len(pb.scenarios) == 6
    assert [sc.name for sc in pb.scenarios[:3]] == ["small, body mass -20%", "small, body mass +0%",
                                                    "small, body mass +20%"]
    assert pb.scenarios[4].road.height == 0.05 and abs(pb.scenarios[5].vehicle.Mb / Vehicle().Mb - 1.2) < 1e-12
    # any road in the time domain (issue 20: the sampled loop takes it as a held input)
    iso = text.replace("{type: bump, height: 0.05}", "{type: iso8608}")
    point = next(p for p in load_study(_write(tmp_path, iso, "iso.yaml")).points() if p.controller["name"] == "t")
    pb = ImplementedTuning(PRESETS["typical"]).robust_problem(point.build()["problem"])
    assert len(pb.scenarios) == 6 and all(sc.road.describe()["type"] == "iso8608" for sc in pb.scenarios[3:])


def test_run_implementation_option_errors(tmp_path, capsys):
    p = _write(tmp_path, STUDY)
    code = cli.main(["run", p, "--out", str(tmp_path / "res"), "--implementation", "nonesuch"])
    err = capsys.readouterr().err
    assert code == 2
    assert ("--implementation: the file is missing (and no preset has that name); expected a file or one of "
            "ideal, typical; found 'nonesuch'") in err


@pytest.mark.parametrize("limits, implementation, imposed", [
    ("", "implementation: typical\n", False),            # the one default under an implementation: off
    ("limits: {theorem: true}\n", "implementation: typical\n", True),
    ("", "", True),                                      # the ideal tuning's default: on
    ("limits: {theorem: false}\n", "", False),
])


def test_theorem_default_of_a_tuned_point_is_the_commands(tmp_path, limits, implementation, imposed):
    """A tuned point's theorem conditions: off under an implementation unless the study sets
    limits.theorem (as `tune --implementation`), on otherwise (the TuningProblem the point builds)."""
    text = STUDY.replace("controllers:\n", "controllers:\n  - {name: t, type: dobc, tune: {}}\n") + limits + implementation
    study = load_study(_write(tmp_path, text))
    point = next(p for p in study.points() if p.controller["name"] == "t")
    assert point.build()["problem"].theorem is imposed


def test_a_tuned_baseline_point_through_an_implementation(tmp_path):
    """A study's tuned skyhook point through `typical` (one start of 3 iterations, a 1 s bump):
    its stored result is the command's object with skyhook's gain by name, and its stored
    implementation entry is a direct assess() of those gains (rel 1e-12: the plumbing carries the
    family's gains, not the dobc vectors)."""
    from dobtune.model.design import CONTROLLERS

    text = STUDY.replace("controllers:\n", "controllers:\n  - {name: t, type: skyhook, tune: {}}\n") + \
        "solver: {starts: 0, max_iter: 3}\nimplementation: typical\n"
    manifest = run_study(load_study(_write(tmp_path, text)), out_root=str(tmp_path / "res"), progress=False)
    doc = _docs(manifest["dir"])["t"]
    res = doc["result"]
    assert res["controller"] == "skyhook" and res["theorem"] is False
    gains = CONTROLLERS["skyhook"].gains_from_vector(res["gain_vector"])
    assert res["gains"]["c_sky"] == res["gain_vector"][0]
    direct = assess(Design(Vehicle(), "skyhook", "physical", parametrised=True), gains, PRESETS["typical"],
                    SimOptions(t_end=1.0))
    assert abs(doc["implementation"]["spectral_radius"] / direct.spectral_radius - 1) < 1e-12


def test_stationary_tuned_point_through_an_implementation_builds_a_stationary_problem(tmp_path):
    """limits.stationary on a point tuned through an implementation is taken (the sampled loop's
    stationary metrics, docs/implementation.md): its problem is stationary on its iso8608
    scenario, with the implementation beside it."""
    text = ("name: stat\nscenarios:\n  - {name: iso, t_end: 1.0, road: {type: iso8608}}\ncontrollers:\n"
            "  - {name: t, type: skyhook, tune: {}}\nimplementation: typical\nlimits: {stationary: true}\n")
    (point,) = [p for p in load_study(_write(tmp_path, text)).points() if p.tuned]
    objs = point.build()
    problem = objs["problem"]
    assert problem.stationary and all(problem.is_stationary(sc) for sc in problem.scenario_list())
    assert "implementation" in objs


def test_tuned_point_through_an_implementation_starts_from_tune_initial(tmp_path, monkeypatch):
    """A study's `tune.initial` is one more start of the tuning through an implementation, as of
    an ideal one (it was dropped: the road-law study never started from its shipped design)."""
    import dobtune.tune.sampled as sampled

    seen = {}

    def record(problem, settings, spec, *, progress=None, extra_starts=None):
        seen["extra_starts"] = extra_starts
        raise RuntimeError("recorded")

    monkeypatch.setattr(sampled, "tune_implemented", record)
    text = ("name: init\nscenarios:\n  - {name: bump, t_end: 1.0}\ncontrollers:\n"
            "  - {name: t, type: skyhook, tune: {initial: {c_sky: 1234}}}\nimplementation: typical\n")
    run_study(load_study(_write(tmp_path, text)), str(tmp_path / "out"), progress=False)
    assert seen["extra_starts"] == [{"c_sky": 1234}]
