"""Study files (study.py, the validate/run/schema commands): the bad-file corpus, the JSON Schema,
the shipped studies run with a reduced budget, sweep expansion, --set overrides, the documented
format.

References are independent of the code under test where it matters: numbers of points and
combinations are computed here with itertools, expected key paths and lines are written by
hand in the corpus headers, metrics of study points are compared with direct calls of
``dobtune.sim.evaluation.evaluate`` (same settings, so rel 1e-9: the same computation done twice)
and the passive car also with the exact LTI reference of conftest.py (rel 1e-6).
"""
from __future__ import annotations

import concurrent.futures
import contextlib
import io
import hashlib
import itertools
import json
import math
import os
import re
import subprocess
import sys

import pytest
import yaml

from dobtune import cli
from dobtune.model.design import Gains
from dobtune.sim.evaluation import evaluate
from dobtune.model.road import Bump
from dobtune.sim.simulate import SimOptions
from dobtune.study import STUDY, StudyError, expand_sweep, json_schema, load_study
from dobtune.model.vehicle import Vehicle
from testkit import BAD_STUDIES_DIR, REPO_ROOT, SHIPPED_STUDIES_DIR

REPO = REPO_ROOT
STUDIES = SHIPPED_STUDIES_DIR
BAD_DIR = BAD_STUDIES_DIR
DOCS = os.path.join(REPO, "docs", "study-format.md")
SHIPPED = sorted(f[:-5] for f in os.listdir(STUDIES) if f.endswith(".yaml"))
METRICS = ("acc_rms", "acc_peak", "body_travel_peak", "susp_travel_peak", "wheel_travel_peak",
           "force_peak", "force_rms", "tire_load_rms")

PASSIVE_ONLY = "controllers:\n  - {name: passive, type: passive}\n"


def _write(path, text):
    path.write_text(text, encoding="utf-8")
    return str(path)


# =============================================================================================
# 1. The corpus of bad study files
# =============================================================================================

def _header(path):
    """The '# key: value' lines at the top of a corpus file."""
    out = {"also": []}
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            m = re.match(r"#\s*(expect|line|says|also|errors):\s*(.*?)\s*$", line)
            if not m:
                if not line.startswith("#"):
                    break
                continue
            k, v = m.groups()
            if k == "also":
                out["also"].append(v)
            else:
                out[k] = int(v) if k in ("line", "errors") else v
    return out


CORPUS_FILES = sorted(f for f in os.listdir(BAD_DIR) if f.endswith(".yaml"))
HEADERS = {f: _header(os.path.join(BAD_DIR, f)) for f in CORPUS_FILES}
SINGLE = [f for f in CORPUS_FILES if "expect" in HEADERS[f]]

# Bad inputs that are not committed files: made in the test (bytes, a missing path, a folder).
# name -> (how to make it, expected key ('(file)': a whole-file problem), words in the message)
GENERATED = {
    "binary_nul": (lambda d: (d / "binary.yaml").write_bytes(b"name: x\x00\x01\x02\xff\xfe junk\n"),
                   "binary.yaml", "(file)", "binary data"),
    "not_utf8": (lambda d: (d / "latin1.yaml").write_bytes("name: caf\xe9\n".encode("latin-1")),
                 "latin1.yaml", "(file)", "not UTF-8"),
    "missing_file": (lambda d: None, "does_not_exist.yaml", "(file)", "the file is missing"),
    "directory": (lambda d: (d / "a_folder.yaml").mkdir(), "a_folder.yaml", "(file)", "is a directory"),
}


def test_corpus_is_large_enough():
    # at least 15 committed bad files, each with its expected key path recorded
    assert len(SINGLE) >= 15, SINGLE
    for f in SINGLE:
        assert HEADERS[f]["expect"], f
    assert any("errors" in h for h in HEADERS.values())


@pytest.fixture(scope="module")
def corpus_runs(tmp_path_factory):
    """Run `dobtune run --out` on every bad file as a real process and `dobtune validate` through
    cli.main (an exception escaping it would fail the test), each from an empty working
    directory: (command, name) -> (path, result with returncode/stdout/stderr, out dir, cwd)."""
    base = tmp_path_factory.mktemp("corpus")
    gen = base / "generated"
    gen.mkdir()
    jobs = {}
    for name in CORPUS_FILES:
        jobs[name] = os.path.join(BAD_DIR, name)
    for name, (make, fname, _, _) in GENERATED.items():
        make(gen)
        jobs[name] = str(gen / fname)
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONWARNINGS="ignore")

    def one(item):
        name, path = item
        cwd = base / f"cwd-run-{name}"
        cwd.mkdir()
        out = base / f"out-run-{name}"
        argv = [sys.executable, "-m", "dobtune", "run", path, "--out", str(out)]
        r = subprocess.run(argv, capture_output=True, text=True, cwd=cwd, env=env, timeout=120)
        return ("run", name), (path, r, out, cwd)

    with concurrent.futures.ThreadPoolExecutor(3) as ex:
        results = dict(ex.map(one, jobs.items()))
    here = os.getcwd()
    try:
        for name, path in jobs.items():
            cwd = base / f"cwd-validate-{name}"
            cwd.mkdir()
            os.chdir(cwd)
            out_buf, err_buf = io.StringIO(), io.StringIO()
            with contextlib.redirect_stdout(out_buf), contextlib.redirect_stderr(err_buf):
                code = cli.main(["validate", path])
            r = subprocess.CompletedProcess(["validate", path], code, out_buf.getvalue(), err_buf.getvalue())
            results[("validate", name)] = (path, r, base / f"out-validate-{name}", cwd)
    finally:
        os.chdir(here)
    return results


ALL_BAD = CORPUS_FILES + list(GENERATED)


@pytest.mark.parametrize("command", ["validate", "run"])
@pytest.mark.parametrize("name", ALL_BAD)
def test_bad_study_refused_cleanly(corpus_runs, command, name):
    """Exit 2, every stderr line names the file, no traceback, nothing on stdout, nothing written."""
    path, r, out, cwd = corpus_runs[(command, name)]
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr and "Error:" not in r.stderr.replace("dobtune: error:", "")
    assert r.stdout == ""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert lines and lines[0].startswith("dobtune: error: "), r.stderr
    for ln in lines:
        assert path in ln, (path, ln)
    # no results folder, nothing in the working directory either
    assert not out.exists(), sorted(os.listdir(out))
    assert os.listdir(cwd) == []


@pytest.mark.parametrize("name", SINGLE + list(GENERATED))
def test_bad_study_message_names_key_and_line(corpus_runs, name):
    """The message names the expected key path (and line, where recorded) and says what is wrong."""
    if name in GENERATED:
        _, _, key, says = GENERATED[name]
        h = {"expect": key, "says": says, "also": []}
    else:
        h = HEADERS[name]
    for command in ("validate", "run"):
        path, r, _, _ = corpus_runs[(command, name)]
        err = r.stderr
        key = h["expect"]
        if key == "(top level)":
            assert "top level" in err, err
        elif key != "(file)":
            assert re.search(rf"(^|[ :]){re.escape(key)}:", err, re.M), (key, err)
        if "line" in h:
            assert f"{path}:{h['line']}:" in err, (h["line"], err)
        if "says" in h:
            assert h["says"].lower() in err.lower(), (h["says"], err)
        for extra in h["also"]:
            assert extra in err, (extra, err)


def test_several_errors_reported_at_once(corpus_runs):
    """A file with six independent mistakes gets six lines, each with its own line number."""
    h = HEADERS["several_errors.yaml"]
    path, r, _, _ = corpus_runs[("validate", "several_errors.yaml")]
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == h["errors"] == 6, r.stderr
    expected = {"limts": 4, "vehicle.body_mass": 6, "controllers.0.type": 13,
                "controllers.1.gains.c": 16, "controllers.2.tune.bounds.c1": 20, "solver.max_iter": 21}
    for key, line in expected.items():
        assert any(f"{path}:{line}: {key}:" in ln for ln in lines), (key, line, r.stderr)
    # the library raises the same list
    with pytest.raises(StudyError) as ei:
        load_study(path)
    assert len(ei.value.problems) == 6


def test_sweep_errors_reported_with_the_others(tmp_path):
    """'Every error at once' includes the sweep's: a zip of unequal lengths beside an unknown key."""
    p = _write(tmp_path / "mixed.yaml", "name: mixed\n" + PASSIVE_ONLY +
               "limts: {travel: 0.08}\n"
               "sweep:\n  zip:\n    vehicle.body_mass: [250, 290, 330]\n    vehicle.damping: [900, 1100]\n")
    with pytest.raises(StudyError) as ei:
        load_study(p)
    text = "\n".join(ei.value.problems)
    assert "limts" in text
    assert "sweep.zip" in text, text


def test_alias_bomb_refused_quickly(tmp_path):
    """The billion-laughs file is refused before it is expanded (well under a second)."""
    import time
    t0 = time.perf_counter()
    with pytest.raises(StudyError) as ei:
        load_study(os.path.join(BAD_DIR, "alias_bomb.yaml"))
    # against an expansion only (a billion-laughs expansion takes minutes and gigabytes), with
    # room for a loaded machine
    assert time.perf_counter() - t0 < 10.0
    assert "anchors and aliases" in str(ei.value)


def test_python_tag_not_executed(tmp_path):
    """The os.system tag is refused, not run: a tag that would create a file leaves none."""
    marker = tmp_path / "pwned"
    p = _write(tmp_path / "tag.yaml",
               f'name: !!python/object/apply:os.system ["touch {marker}"]\n' + PASSIVE_ONLY)
    code = cli.main(["validate", p])
    assert code == 2
    assert not marker.exists()


def test_large_file_refused(tmp_path):
    p = tmp_path / "huge.yaml"
    p.write_text("name: huge\n" + PASSIVE_ONLY + "description: '" + "x" * 4_000_100 + "'\n")
    with pytest.raises(StudyError, match="larger than 4 MB"):
        load_study(str(p))


def test_scientific_notation_is_a_number(tmp_path):
    """`tol: 1e-8` (no dot, as commonly written) is a number, not the string '1e-8'."""
    p = _write(tmp_path / "sci.yaml", "name: sci\n" + PASSIVE_ONLY +
               "solver: {tol: 1e-8, reltol: 1e-9}\nlimits: {gain_cap: 1e12}\n")
    st = load_study(p)
    assert st.doc["solver"]["tol"] == 1e-8
    assert st.doc["solver"]["reltol"] == 1e-9
    assert st.doc["limits"]["gain_cap"] == 1e12


# =============================================================================================
# 2. JSON Schema
# =============================================================================================

def _jsonable(v):
    """A YAML document as the schema expects it: inf -> 'inf' (JSON has no infinity)."""
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_jsonable(x) for x in v]
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return v


@pytest.fixture(scope="module")
def schema():
    r = subprocess.run([sys.executable, "-m", "dobtune", "schema"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


@pytest.fixture(scope="module")
def validator(schema):
    jsonschema = pytest.importorskip("jsonschema")
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def test_schema_command_prints_json_schema(schema):
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert schema["type"] == "object" and schema["additionalProperties"] is False
    assert set(schema["required"]) == {"name", "controllers"}
    # exactly the keys the loader accepts, the ones the docs list at the top level among them
    assert set(schema["properties"]) == set(STUDY["fields"]) >= {
        "name", "description", "vehicle", "scenarios", "controllers", "objective", "limits", "solver",
        "sweep", "outputs"}
    ctrl = schema["properties"]["controllers"]["items"]
    from dobtune.model.design import CONTROLLERS
    assert ctrl["properties"]["type"]["enum"] == list(CONTROLLERS)
    def unwrap(node):  # optional keys are "<schema> or null"
        return next((a for a in node.get("anyOf", []) if a.get("type") != "null"), node)

    c = unwrap(unwrap(ctrl["properties"]["gains"])["properties"]["c"])
    assert c["minItems"] == 4 and c["maxItems"] == 4
    lim = schema["properties"]["limits"]["properties"]
    assert lim["travel"]["default"] == 0.08 and lim["force"]["default"] == 2500.0
    # the same object as the library function
    assert schema == json.loads(json.dumps(json_schema()))


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_studies_match_schema(validator, name):
    with open(os.path.join(STUDIES, name + ".yaml"), encoding="utf-8") as fh:
        doc = _jsonable(yaml.safe_load(fh))
    errors = [f"{list(e.path)}: {e.message}" for e in validator.iter_errors(doc)]
    assert errors == []


SCHEMA_REJECTS = ["unknown_top_key.yaml", "unknown_controller_key.yaml", "misspelt_controller_key.yaml",
                  "controllers_typo.yaml", "bad_enum.yaml", "gain_count.yaml", "number_for_list.yaml",
                  "string_for_number.yaml", "negative_mass.yaml", "bad_figure.yaml",
                  "non_integer_starts.yaml", "name_escapes_up.yaml", "name_absolute.yaml",
                  "missing_controllers.yaml", "top_level_list.yaml", "several_errors.yaml",
                  "road_key_of_other_type.yaml"]


@pytest.mark.parametrize("name", SCHEMA_REJECTS)
def test_schema_rejects_structural_mistakes(validator, name):
    with open(os.path.join(BAD_DIR, name), encoding="utf-8") as fh:
        doc = _jsonable(yaml.safe_load(fh))
    errors = list(validator.iter_errors(doc))
    assert errors, name
    if name.startswith(("unknown", "misspelt", "controllers_typo")):
        bad_key = HEADERS[name]["expect"].split(".")[-1]
        assert any(bad_key in e.message and e.validator == "additionalProperties" for e in errors), \
            [e.message for e in errors]


def test_schema_accepts_what_the_loader_accepts(validator, tmp_path):
    """The loader's own output (study.resolved.yaml: explicit nulls for 'not given') and explicit
    nulls in a file are valid studies; the schema should accept them too."""
    p = _write(tmp_path / "nulls.yaml", "name: nulls\ncontrollers:\n"
               "  - {name: d, type: dobc, coordinates: scaled, omega: null, gains: null}\n")
    st = load_study(p)
    resolved = _jsonable(st.resolved())
    errors = [f"{list(e.path)}: {e.message}" for e in validator.iter_errors(resolved)]
    assert errors == []


# =============================================================================================
# 3. The shipped studies validate and run (reduced budget); their numbers
# =============================================================================================

@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_study_validates(capsys, name):
    path = os.path.join(STUDIES, name + ".yaml")
    code = cli.main(["validate", path])
    out = capsys.readouterr().out
    assert code == 0
    # the point count from the raw file: product of the grid lengths x scenarios x controllers
    with open(path, encoding="utf-8") as fh:
        raw = yaml.safe_load(fh)
    # (a robust controller, tune.aggregate, is one point per combination)
    n_combos = math.prod(len(v) for v in ((raw.get("sweep") or {}).get("grid") or {}).values())
    n_scen = len(raw.get("scenarios") or [{"name": "bump"}])
    robust = [c for c in raw["controllers"] if (c.get("tune") or {}).get("aggregate")]
    plain = [c for c in raw["controllers"] if c not in robust]
    n = n_combos * (n_scen * len(plain) + len(robust))
    tuned = n_combos * (n_scen * sum("tune" in c for c in plain) + len(robust))
    assert f"valid study '{name}': {n} point(s) ({tuned} tuned, {n - tuned} simulated)" in out


def _points(study_dir):
    with open(os.path.join(study_dir, "manifest.json"), encoding="utf-8") as fh:
        man = json.load(fh)
    docs = []
    for entry in man["points"]:
        with open(os.path.join(study_dir, entry["file"]), encoding="utf-8") as fh:
            docs.append(json.load(fh))
    return man, docs


def _by_label(docs):
    return {d["label"]: d for d in docs}


def _gains_of(g):
    inf = lambda v: math.inf if v == "inf" else v  # noqa: E731
    kw = {"c": tuple(g["c"])}
    if g.get("lambda"):
        kw["lam"] = tuple(g["lambda"])
    if g.get("epsilon"):
        kw["eps"] = tuple(inf(v) for v in g["epsilon"])
    return Gains(**kw)


def _assert_metrics(got, ref, rel, what):
    assert set(got) == set(ref) >= set(METRICS), what
    for k in ref:
        assert got[k] == pytest.approx(ref[k], rel=rel, abs=1e-12), (what, k)


def _check_tuned(doc, vehicle, options, travel, force):
    """A tuned point: its stored metrics are those of its stored gains (re-simulated here), its
    'paper' block is the paper's gains in the same coordinates, and an optimal design honours
    the limits."""
    res = doc["result"]
    kind, coords = doc["controller_type"], res["coordinates"]
    assert doc["mode"] == "tuned" and doc["status"] in ("optimal", "unconverged", "infeasible", "failed")
    ev = evaluate(kind, _gains_of(res["gains"]), coords, observer="nominal", vehicle=vehicle, road=Bump(),
                  options=options)
    if res["metrics"] is None:
        # no metrics: only for a tuning that failed because its best design is not computable
        assert doc["status"] == "failed" and not ev.realizable, doc["label"]
        assert doc["trajectory"] is None
    else:
        _assert_metrics(res["metrics"], ev.metrics, 1e-9, doc["label"])
    paper = evaluate(kind, Gains(), coords, observer="nominal", vehicle=vehicle, road=Bump(), options=options)
    assert doc["paper"]["realizable"] == paper.realizable
    if paper.realizable:
        _assert_metrics(doc["paper"]["metrics"], paper.metrics, 1e-9, doc["label"] + " paper")
    if doc["status"] in ("optimal", "unconverged"):  # verified designs honour the limits
        assert res["metrics"]["susp_travel_peak"] <= travel * (1 + 1e-9)
        assert res["metrics"]["force_peak"] <= force * (1 + 1e-9)
    return ev


def test_paper_reproduction_runs(tmp_path, capsys, passive_reference):
    """The paper study, full horizon, budget cut to one start of 8 iterations."""
    out = tmp_path / "results"
    code = cli.main(["run", os.path.join(STUDIES, "paper_reproduction.yaml"), "--out", str(out),
                     "--set", "solver.starts=0", "--set", "solver.max_iter=8"])
    err = capsys.readouterr().err
    man, docs = _points(out / "paper_reproduction")
    statuses = {p["label"]: p["status"] for p in man["points"]}
    assert code == (5 if "failed" in statuses.values() else 0), err
    pts = _by_label(docs)
    assert set(pts) == {f"{c} bump" for c in ("passive", "backstepping-paper", "dobc-paper", "dobc-scaled",
                                             "backstepping-tuned", "dobc-tuned")}
    opts = SimOptions(t_end=3.0, dt=1e-3)
    # passive: independent evaluate() (same computation, rel 1e-9) and the exact LTI solution
    passive = pts["passive bump"]
    assert passive["status"] == "simulated"
    _assert_metrics(passive["result"]["metrics"], evaluate("passive", options=opts).metrics, 1e-9, "passive")
    for k in METRICS:
        if k.startswith("force"):
            assert passive["result"]["metrics"][k] == 0.0
        else:
            assert passive["result"]["metrics"][k] == pytest.approx(passive_reference[k], rel=1e-6), k
    # the conventional law with the paper's gains
    bp = pts["backstepping-paper bump"]
    assert bp["status"] == "simulated"
    _assert_metrics(bp["result"]["metrics"], evaluate("backstepping", Gains(), "physical").metrics, 1e-9, "bp")
    # the proposed law with the published gains is refused (gains ~3e166), as evaluate() says
    dp = pts["dobc-paper bump"]
    assert dp["status"] == "refused" and dp["result"]["realizable"] is False
    assert dp["result"]["metrics"] is None and dp["trajectory"] is None
    assert dp["result"]["diagnostics"]["max_abs_gain"] > 1e160
    assert isinstance(dp["result"]["reason"], str) and dp["result"]["reason"]
    assert evaluate("dobc", Gains(), "physical").realizable is False
    # the computable scaled design, eps = 1
    ds = pts["dobc-scaled bump"]
    assert ds["status"] == "simulated"
    ref = evaluate("dobc", Gains(eps=(1.0, 1.0)), "scaled", options=opts)
    _assert_metrics(ds["result"]["metrics"], ref.metrics, 1e-9, "dobc-scaled")
    assert ds["result"]["gains"] == {"c": [40.0] * 4, "lambda": [200.0, 200.0], "epsilon": [1.0, 1.0]}
    # the trajectory stored with it is the same simulation (7 significant digits)
    acc = ref.assessment.trajectory.signals["acc"]
    stored = ds["trajectory"]["signals"]["acc"]
    assert len(stored) == len(acc) == 3001
    assert max(abs(a - b) for a, b in zip(stored, acc)) <= 1e-6 * max(abs(a) for a in acc)
    # tuned points: stored gains re-simulated give the stored metrics; limits honoured
    for label in ("backstepping-tuned bump", "dobc-tuned bump"):
        ev = _check_tuned(pts[label], Vehicle(), opts, 0.08, 2500.0)
        if pts[label]["status"] == "optimal":
            # an active suspension tuned for comfort beats the passive car (0.91 m/s^2) clearly
            assert ev.metrics["acc_rms"] < 0.8 * passive["result"]["metrics"]["acc_rms"]
    assert pts["dobc-tuned bump"]["result"]["coordinates"] == "scaled"
    # the budget override reached the tuned points
    assert pts["dobc-tuned bump"]["config"]["solver"]["max_iter"] == 8
    assert pts["dobc-tuned bump"]["config"]["solver"]["starts"] == 0
    assert len(pts["dobc-tuned bump"]["result"]["starts"]) == 1


REDUCED = [("solver.starts", 0), ("solver.max_iter", 5), ("scenarios.bump.t_end", 1.0)]


def test_sweep_limits_runs(tmp_path):
    """9 limit pairs x 2 tuned laws, horizon cut to 1 s (the bump ends at 0.75 s). Run through
    run_study (the report, tested elsewhere, is left out to keep the time down)."""
    from dobtune.study.runner import run_study
    st = load_study(os.path.join(STUDIES, "sweep_limits.yaml"), overrides=REDUCED)
    man = run_study(st, str(tmp_path), progress=False)
    assert man["status"] == "complete"
    man, docs = _points(tmp_path / "sweep_limits")
    combos = {(d["controller"], d["config"]["limits"]["travel"], d["config"]["limits"]["force"]) for d in docs}
    assert combos == set(itertools.product(["backstepping-tuned", "dobc-tuned"], [0.06, 0.08, 0.10],
                                           [1500.0, 2500.0, 3500.0]))
    assert len(docs) == 18
    opts = SimOptions(t_end=1.0)
    for d in docs:
        assert d["overrides"] == {"limits.travel": d["config"]["limits"]["travel"],
                                  "limits.force": d["config"]["limits"]["force"]}
        assert d["config"]["scenario"]["t_end"] == 1.0
        _check_tuned(d, Vehicle(), opts, d["config"]["limits"]["travel"], d["config"]["limits"]["force"])


def test_sweep_vehicle_runs(tmp_path):
    """Five body masses x (passive, fixed dobc, tuned dobc), horizon cut to 1 s."""
    from dobtune.study.runner import run_study
    st = load_study(os.path.join(STUDIES, "sweep_vehicle.yaml"), overrides=REDUCED)
    man = run_study(st, str(tmp_path), progress=False)
    assert man["status"] == "complete"
    man, docs = _points(tmp_path / "sweep_vehicle")
    assert len(docs) == 15
    opts = SimOptions(t_end=1.0)
    masses = [232.0, 261.0, 290.0, 319.0, 348.0]
    seen = set()
    for d in docs:
        mb = d["overrides"]["vehicle.body_mass"]
        seen.add((mb, d["controller"]))
        car = Vehicle(Mb=mb, Mus=59.0, Ka=16812.0, Kt=190000.0, Ca=1000.0)
        assert d["config"]["vehicle"]["body_mass"] == mb
        if d["controller"] == "passive":
            _assert_metrics(d["result"]["metrics"], evaluate("passive", vehicle=car, options=opts).metrics,
                            1e-9, d["label"])
        elif d["controller"] == "dobc-scaled":
            ref = evaluate("dobc", Gains(eps=(1.0, 1.0)), "scaled", vehicle=car, options=opts)
            _assert_metrics(d["result"]["metrics"], ref.metrics, 1e-9, d["label"])
            # omega of the scaled coordinates follows the car: sqrt(Kt*Mb/(Mus*(Mb+Mus)))
            assert d["result"]["omega"] == pytest.approx(math.sqrt(190000.0 * mb / (59.0 * (mb + 59.0))),
                                                         rel=1e-12)
        else:
            _check_tuned(d, car, opts, 0.08, 2500.0)
    assert seen == set(itertools.product(masses, ["passive", "dobc-scaled", "dobc-tuned"]))


def test_robust_iso_roads_runs(tmp_path):
    """The robust study on ISO 8608 roads and three car variants, cut to 1 s and one IPOPT
    iteration: passive on each variant, and every robust design re-simulated on every scenario,
    agree with direct evaluate() calls (Wk comfort weighting on: the objective is acc_wk_rms)."""
    from dobtune.model.road import ISO8608
    from dobtune.study.runner import run_study
    path = os.path.join(STUDIES, "robust_iso_roads.yaml")
    with open(path, encoding="utf-8") as fh:
        raw = yaml.safe_load(fh)
    names = [sc["name"] for sc in raw["scenarios"]]
    st = load_study(path, overrides=[("solver.starts", 0), ("solver.max_iter", 1)] +
                    [(f"scenarios.{n}.t_end", 1.0) for n in names])
    man = run_study(st, str(tmp_path), progress=False)
    assert man["status"] == "complete"
    man, docs = _points(tmp_path / raw["name"])
    opts = SimOptions(t_end=1.0, dt=raw["scenarios"][0]["dt"], reltol=raw["solver"]["reltol"],
                      abstol=raw["solver"]["abstol"])

    def scenario(sc):
        r = dict(sc["road"])
        r.pop("type")
        car = Vehicle(**{"Mb": (sc.get("vehicle") or {}).get("body_mass", 290.0)})
        return ISO8608(**r), car

    scen = {sc["name"]: scenario(sc) for sc in raw["scenarios"]}
    robust = [c["name"] for c in raw["controllers"] if (c.get("tune") or {}).get("aggregate")]
    assert [d["label"] for d in docs] == [f"passive {n}" for n in names] + [
        f"{c} [{'+'.join((next(x for x in raw['controllers'] if x['name'] == c)['tune'].get('scenarios') or names))}]"
        for c in robust]
    for d in docs:
        if d["controller"] == "passive":
            road, car = scen[d["scenario"]]
            ref = evaluate("passive", None, "physical", observer="nominal", vehicle=Vehicle(), road=road, options=opts,
                           plant=car,
                           weighting="wk")
            assert "acc_wk_rms" in ref.metrics
            _assert_metrics(d["result"]["metrics"], ref.metrics, 1e-9, d["label"])
            continue
        assert d["mode"] == "robust"
        assert [e["name"] for e in d["scenario_evaluations"]] == names
        gains = _gains_of(d["result"]["gains"])
        for e in d["scenario_evaluations"]:
            road, car = scen[e["name"]]
            assert e["vehicle"]["body_mass"] == car.Mb
            ref = evaluate("dobc", gains, "scaled", observer="nominal", vehicle=Vehicle(), road=road, options=opts,
                           plant=car, weighting="wk")
            assert e["status"] == ("simulated" if ref.realizable else "refused")
            if ref.realizable:
                _assert_metrics(e["metrics"], ref.metrics, 1e-9, f"{d['label']} on {e['name']}")


# =============================================================================================
# 7. Sweep expansion and dotted keys
# =============================================================================================

def _study(tmp_path, body, name="s"):
    return load_study(_write(tmp_path / f"{name}.yaml", f"name: {name}\n" + body))


TWO_CTRL = """scenarios:
  - name: bump
    road: {height: 0.05}
  - name: small
    road: {height: 0.02}
controllers:
  - {name: passive, type: passive}
  - name: fixed
    type: dobc
    coordinates: scaled
    gains: {c: [40, 40, 40, 40], lambda: [200, 200], epsilon: [1, 1]}
"""


def test_grid_is_cartesian_product(tmp_path):
    travel, force, mass = [0.06, 0.08, 0.1], [1500.0, 3500.0], [250.0, 300.0]
    st = _study(tmp_path, TWO_CTRL + f"sweep:\n  grid:\n    limits.travel: {travel}\n"
                f"    limits.force: {force}\n    vehicle.body_mass: {mass}\n")
    pts = st.points()
    assert len(pts) == 3 * 2 * 2 * 2 * 2  # combinations x scenarios x controllers
    combos = {(p.doc["limits"]["travel"], p.doc["limits"]["force"], p.objects["vehicle"].Mb) for p in pts}
    assert combos == set(itertools.product(travel, force, mass))
    # order: keys in file order, the last varying fastest; then controller, then scenario
    expect = [dict(zip(["limits.travel", "limits.force", "vehicle.body_mass"], v))
              for v in itertools.product(travel, force, mass)]
    assert expand_sweep(st.doc) == expect
    assert [(p.case, p.controller["name"], p.scenario["name"]) for p in pts[:5]] == \
        [(0, "passive", "bump"), (0, "passive", "small"), (0, "fixed", "bump"), (0, "fixed", "small"),
         (1, "passive", "bump")]
    assert len({p.hash for p in pts}) == len(pts)


def test_zip_pairs_values(tmp_path):
    st = _study(tmp_path, TWO_CTRL + "sweep:\n  zip:\n    vehicle.body_mass: [250, 290, 330]\n"
                "    vehicle.damping: [900, 1000, 1100]\n")
    pts = st.points()
    assert len(pts) == 3 * 4
    pairs = {(p.objects["vehicle"].Mb, p.objects["vehicle"].Ca) for p in pts}
    assert pairs == {(250.0, 900.0), (290.0, 1000.0), (330.0, 1100.0)}


def test_grid_zip_and_cases_multiply(tmp_path):
    st = _study(tmp_path, TWO_CTRL + "sweep:\n"
                "  grid: {limits.travel: [0.06, 0.08, 0.1], limits.force: [1500, 2500]}\n"
                "  zip: {vehicle.body_mass: [250, 330], vehicle.damping: [900, 1100]}\n"
                "  cases:\n    - {solver.reltol: 1.0e-9}\n    - {solver.reltol: 1.0e-7, limits.force: 4000}\n")
    combos = expand_sweep(st.doc)
    assert len(combos) == 3 * 2 * 2 * 2
    ref = []
    for t, f in itertools.product([0.06, 0.08, 0.1], [1500, 2500]):
        for m, c in [(250, 900), (330, 1100)]:
            for case in ({"solver.reltol": 1e-9}, {"solver.reltol": 1e-7, "limits.force": 4000}):
                d = {"limits.travel": t, "limits.force": f, "vehicle.body_mass": m, "vehicle.damping": c}
                d.update(case)  # a case wins over the grid on a shared key
                ref.append(d)
    assert combos == ref
    pts = st.points()
    assert len(pts) == 24 * 4
    assert {p.doc["limits"]["force"] for p in pts if p.doc["solver"]["reltol"] == 1e-7} == {4000.0}
    assert {p.objects["options"].reltol for p in pts} == {1e-9, 1e-7}


def test_cases_override(tmp_path):
    st = _study(tmp_path, TWO_CTRL + "sweep:\n  cases:\n    - {limits.travel: 0.05}\n"
                "    - {limits.travel: 0.1, scenarios.small.t_end: 2.0}\n")
    pts = st.points()
    assert len(pts) == 2 * 4
    c0 = [p for p in pts if p.case == 0]
    c1 = [p for p in pts if p.case == 1]
    assert {p.doc["limits"]["travel"] for p in c0} == {0.05}
    assert {p.doc["limits"]["travel"] for p in c1} == {0.1}
    t_end = {(p.case, p.scenario["name"]): p.objects["options"].t_end for p in pts}
    assert t_end == {(0, "bump"): 3.0, (0, "small"): 3.0, (1, "bump"): 3.0, (1, "small"): 2.0}


def test_dotted_keys_into_list_items_by_name(tmp_path):
    st = _study(tmp_path, TWO_CTRL + "sweep:\n  grid:\n    scenarios.bump.road.height: [0.03, 0.07]\n"
                "    controllers.fixed.gains.c: [[30, 30, 30, 30], [50, 50, 50, 50]]\n")
    pts = st.points()
    assert len(pts) == 2 * 2 * 4
    for p in pts:
        h = p.overrides["scenarios.bump.road.height"]
        c = p.overrides["controllers.fixed.gains.c"]
        # only the scenario named bump, and only the controller named fixed, change
        assert p.objects["road"].height == (h if p.scenario["name"] == "bump" else 0.02)
        if p.controller["name"] == "fixed":
            assert p.objects["gains"].c == tuple(float(x) for x in c)
    # each (height, c) for the fixed controller on bump is its own point with its own hash
    fixed_bump = [p for p in pts if p.controller["name"] == "fixed" and p.scenario["name"] == "bump"]
    assert len({p.hash for p in fixed_bump}) == 4
    # the passive car on 'small' does not depend on either swept key: one configuration
    assert len({p.hash for p in pts if p.controller["name"] == "passive" and p.scenario["name"] == "small"}) == 1


def test_default_scenario_is_resolved(tmp_path):
    """Without scenarios: the default scenario 'bump' with every default filled in, in the
    resolved study (study.resolved.yaml) as in the points."""
    st = _study(tmp_path, PASSIVE_ONLY)
    (p,) = st.points()
    assert (p.objects["road"].height, p.objects["road"].start, p.objects["road"].duration) == (0.05, 0.5, 0.25)
    assert (p.objects["options"].t_end, p.objects["options"].dt) == (3.0, 1e-3)
    assert st.resolved()["scenarios"] == [{"name": "bump", "road": {"type": "bump", "height": 0.05,
                                                                    "start": 0.5, "duration": 0.25},
                                           "vehicle": {}, "t_end": 3.0, "dt": 0.001}]


def test_sweep_keys_into_roads_and_car_variants(tmp_path):
    """A road key of any type and a scenario's car variant are swept by name; the study's vehicle
    changes the design car and the driven car, a scenario variant the driven car only."""
    st = _study(tmp_path, "scenarios:\n  - name: rough\n    road: {type: iso8608, components: 10}\n"
                "    vehicle: {body_mass: 300}\n    t_end: 1.0\n" + PASSIVE_ONLY +
                "sweep:\n  grid:\n    scenarios.rough.road.speed: [10, 30]\n"
                "    scenarios.rough.vehicle.body_mass: [250, 350]\n    vehicle.damping: [900, 1100]\n")
    got = {(p.objects["road"].speed, p.objects["plant"].Mb, p.objects["vehicle"].Mb,
            p.objects["plant"].Ca, p.objects["vehicle"].Ca) for p in st.points()}
    assert got == {(v, mb, 290.0, ca, ca) for v, mb, ca in itertools.product([10.0, 30.0], [250.0, 350.0],
                                                                            [900.0, 1100.0])}


def test_sweep_over_default_scenario(tmp_path):
    """Keys exist 'with their default': the default scenario 'bump' can be swept."""
    st = _study(tmp_path, PASSIVE_ONLY + "sweep:\n  grid: {scenarios.bump.road.duration: [0.1, 0.2, 0.3]}\n")
    assert [p.objects["road"].duration for p in st.points()] == [0.1, 0.2, 0.3]


@pytest.mark.parametrize("key,words", [
    ("controllers.nobody.gains.c", "does not exist"),
    ("controllers.passive", "does not exist"),          # a block, not a value
    ("limits", "does not exist"),
    ("scenarios.bump.road.hieght", "did you mean 'scenarios.bump.road.height'"),
    ("outputs.tables", "dotted key under"),
])
def test_bad_sweep_keys(tmp_path, key, words):
    with pytest.raises(StudyError) as ei:
        _study(tmp_path, TWO_CTRL + f"sweep:\n  grid:\n    {key}: [1, 2]\n")
    assert f"sweep.grid.{key}:" in str(ei.value) and words in str(ei.value)


# =============================================================================================
# --set overrides, hashes, the resolved study
# =============================================================================================

def test_set_overrides(tmp_path):
    p = os.path.join(STUDIES, "paper_reproduction.yaml")
    st = load_study(p, overrides=[("solver.starts", 0), ("scenarios.bump.t_end", 1.5),
                                  ("controllers.dobc-scaled.gains.c", [30, 30, 30, 30]),
                                  ("limits.tire_load", True)])
    pts = {p.controller["name"]: p for p in st.points()}
    assert pts["dobc-tuned"].objects["settings"].starts == 0
    assert all(q.objects["options"].t_end == 1.5 for q in pts.values())
    assert pts["dobc-scaled"].objects["gains"].c == (30.0,) * 4
    assert pts["dobc-paper"].objects["gains"].c == (40.0,) * 4
    assert pts["dobc-tuned"].objects["problem"].limits.tire_load is True


def test_set_parsing_and_errors(tmp_path, capsys):
    p = os.path.join(STUDIES, "paper_reproduction.yaml")
    code = cli.main(["validate", p, "--set", "limits.travle=0.1"])
    err = capsys.readouterr().err
    assert code == 2 and "limits.travle" in err and "did you mean 'travel'" in err
    assert ": --set: limits.travle" in err  # blamed on the command line, not a line of the file
    code = cli.main(["validate", p, "--set", "limits.force=-5"])
    err = capsys.readouterr().err
    assert code == 2 and ": --set: limits.force" in err and "positive" in err
    code = cli.main(["validate", p, "--set", "controllers.nobody.gains.c=[1,1,1,1]"])
    err = capsys.readouterr().err
    assert code == 2 and "--set controllers.nobody.gains.c" in err and "does not exist" in err
    code = cli.main(["validate", p, "--set", "solver.starts"])
    err = capsys.readouterr().err
    assert code == 2 and "KEY=VALUE" in err
    code = cli.main(["validate", p, "--set", "name=../evil"])
    err = capsys.readouterr().err
    assert code == 2 and "name:" in err and "../evil" in err
    # a value is YAML: a list, a bool, a number
    code = cli.main(["validate", p, "--set", "controllers.dobc-scaled.gains.epsilon=[inf, 2]",
                     "--set", "limits.theorem=false", "--set", "solver.max_iter=3"])
    assert code == 0, capsys.readouterr().err


def test_study_hash_ignores_layout_and_tracks_values(tmp_path):
    base = "name: h\n" + TWO_CTRL + "limits: {travel: 0.08, force: 2500}\n"
    a = load_study(_write(tmp_path / "a.yaml", base))
    # comments, flow vs block style, key order and explicit defaults do not matter
    b_text = ("# a comment\nlimits:\n  force: 2500.0\n  travel: 0.08\n  theorem: true\n" +
              TWO_CTRL + "name: h\ndescription: ''\n")
    b = load_study(_write(tmp_path / "b.yaml", b_text))
    assert a.hash() == b.hash()
    assert [p.hash for p in a.points()] == [p.hash for p in b.points()]
    c = load_study(_write(tmp_path / "c.yaml", base.replace("travel: 0.08", "travel: 0.07")))
    assert c.hash() != a.hash()
    # the study hash is the sha256 of the canonical JSON of the resolved study
    text = json.dumps(a.resolved(), sort_keys=True, separators=(",", ":"))
    assert a.hash() == hashlib.sha256(text.encode()).hexdigest()[:16]


def test_point_hash_depends_on_what_matters(tmp_path):
    body = ("controllers:\n  - {name: passive, type: passive}\n"
            "  - {name: bt, type: backstepping, tune: {}}\n")
    base = load_study(_write(tmp_path / "a.yaml", "name: p\n" + body))
    h0 = {p.controller["name"]: p.hash for p in base.points()}

    def hashes(**over):
        st = load_study(_write(tmp_path / "a.yaml", "name: p\n" + body), overrides=list(over.items()))
        return {p.controller["name"]: p.hash for p in st.points()}

    # the tuning budget and the objective change the tuned point only
    for k, v in (("solver.max_iter", 7), ("solver.starts", 1), ("solver.seed", 4),
                 ("objective.force_rms", 0.5), ("limits.theorem", False)):
        h = hashes(**{k: v})
        assert h["passive"] == h0["passive"], k
        assert h["bt"] != h0["bt"], k
    # the integrator tolerance changes both
    h = hashes(**{"solver.reltol": 1e-9})
    assert h["passive"] != h0["passive"] and h["bt"] != h0["bt"]


def test_resolved_study_reloads_to_the_same_study(tmp_path):
    """study.resolved.yaml as written by run is itself a valid study with the same hashes."""
    from dobtune.study.records import clean as _clean
    st = load_study(os.path.join(STUDIES, "sweep_vehicle.yaml"))
    p = tmp_path / "resolved.yaml"
    p.write_text(yaml.safe_dump(_clean(st.resolved()), sort_keys=False))
    again = load_study(str(p))
    assert again.hash() == st.hash()
    assert [q.hash for q in again.points()] == [q.hash for q in st.points()]


def test_vehicle_file_is_found_from_any_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    st = load_study(os.path.join(STUDIES, "paper_reproduction.yaml"))
    assert st.doc["vehicle"] == {"name": "paper", "body_mass": 290.0, "wheel_mass": 59.0,
                                 "spring_stiffness": 16812.0, "tire_stiffness": 190000.0,
                                 "damping": 1000.0}


# =============================================================================================
# docs/study-format.md
# =============================================================================================

def _doc_text():
    with open(DOCS, encoding="utf-8") as fh:
        return fh.read()


def test_docs_example_validates(tmp_path, capsys):
    """The first ```yaml block of docs/study-format.md is a valid study (and matches the schema)."""
    m = re.search(r"```yaml\n(.*?)```", _doc_text(), re.S)
    assert m
    p = _write(tmp_path / "example.yaml", m.group(1))
    code = cli.main(["validate", p])
    out = capsys.readouterr().out
    assert code == 0
    st = load_study(p)
    n = len(st.points())
    assert f"{n} point(s)" in out
    # the docs state the count next to the example
    assert f"valid study '{st.name}': {n} point(s)" in _doc_text()
    # it uses every top-level key
    assert set(yaml.safe_load(m.group(1))) == set(STUDY["fields"])
    jsonschema = pytest.importorskip("jsonschema")
    errors = list(jsonschema.Draft202012Validator(json_schema()).iter_errors(_jsonable(yaml.safe_load(m.group(1)))))
    assert errors == []


def _spec_paths(spec=STUDY, path=""):
    """Every documented key of the schema: dotted path ([] for list items) -> field spec."""
    out = {}
    kind = spec["kind"]
    if kind in ("mapping",) or (kind == "vehicle"):
        fields = spec["fields"] if kind == "mapping" else None
        if kind == "vehicle":
            from dobtune.study import VEHICLE
            fields = VEHICLE["fields"]
        for name, f in fields.items():
            p = f"{path}.{name}" if path else name
            out[p] = f
            out.update(_spec_paths(f, p))
    elif kind == "list":
        out.update(_spec_paths(spec["item"], path + "[]"))
    elif kind == "road":
        from dobtune.study import ROAD_TYPES
        out[path + ".type"] = {"kind": "string", "default": "bump"}
        for t, fields in ROAD_TYPES.items():
            for name, f in fields.items():
                out[f"{path}[{t}].{name}"] = f
    elif kind == "dict_of" and spec["keys"] and spec["value"]["kind"] not in ("numlist",) \
            and not path.startswith("controllers"):
        for k in spec["keys"]:
            out[f"{path}.{k}"] = spec["value"]
    return out


def _doc_rows():
    rows = {}
    for line in _doc_text().splitlines():
        m = re.match(r"^\| `([^`]+)` \| (.*?) \| (.*?) \|", line)
        if m and re.match(r"^[a-z_0-9\[\].]+$", m.group(1)):
            rows[m.group(1)] = m.group(3).strip()
    return rows


def test_docs_reference_covers_every_key_with_the_schema_defaults():
    rows = _doc_rows()
    spec = _spec_paths()
    missing = sorted(set(spec) - set(rows))
    assert missing == []
    for key, f in spec.items():
        cell = rows[key]
        if f.get("required"):
            assert cell == "required", key
        elif f.get("default") is None:
            assert cell.startswith("—"), (key, cell)
        else:
            lit = re.fullmatch(r"`(.*)`", cell)
            assert lit, (key, cell)
            assert yaml.safe_load(lit.group(1)) == f["default"] or \
                (lit.group(1) == '""' and f["default"] == ""), (key, cell, f["default"])
