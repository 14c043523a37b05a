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

STUDY = """\
name: impl_study
scenarios:
  - {name: bump, t_end: 1.0}
controllers:
  - {name: passive, type: passive}
  - name: moderate
    type: dobc
    coordinates: scaled
    gains: {c: [10, 10, 10, 10], lambda: [200, 200], epsilon: [10, 10]}
"""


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


def test_tuned_point_through_an_implementation_refuses_aggregate(tmp_path):
    text = STUDY.replace("controllers:\n", "controllers:\n  - name: t\n    type: dobc\n"
                         "    tune: {aggregate: mean}\n") + "implementation: typical\n"
    with pytest.raises(StudyError) as err:
        load_study(_write(tmp_path, text))
    assert "implementation: expected no tune.aggregate beside it" in str(err.value)


def test_run_implementation_option_errors(tmp_path, capsys):
    p = _write(tmp_path, STUDY)
    code = cli.main(["run", p, "--out", str(tmp_path / "res"), "--implementation", "nonesuch"])
    err = capsys.readouterr().err
    assert code == 2
    assert ("--implementation: the file is missing (and no preset has that name); expected a file or one of "
            "ideal, typical; found 'nonesuch'") in err
