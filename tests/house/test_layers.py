"""Guards that keep the package's shape (docs/architecture.md): imports flow one way through the
layers, the heavy or process-wide libraries stay in the outer layers, the version-sensitive
CasADi calls stay in one module, and importing the package changes nothing in the process.

Every check reads the source with ``ast`` (imports inside functions count as much as those at
the top), so a violation anywhere under src/dobtune fails here with its file and line.
"""
from __future__ import annotations

import ast
import os
import subprocess
import sys

import pytest

from testkit import REPO_ROOT

SRC = os.path.join(REPO_ROOT, "src", "dobtune")

#: the layers in order: a module never imports from a layer after its own
LAYERS = ("base", "model", "sim", "analysis", "tune", "study", "report", "cli")
#: the outer libraries and the first layer allowed to import each
OUTER = {"yaml": "study", "matplotlib": "report", "argparse": "cli"}
#: CasADi constructors whose signatures or plugins change between versions: only in _casadi.py
CASADI_SENSITIVE = ("integrator", "nlpsol", "conic", "qpsol")
CASADI_MODULE = "_casadi.py"


def _modules():
    """(path relative to src/dobtune, its dotted module name, parsed tree) of every module."""
    out = []
    for folder, _, names in os.walk(SRC):
        for name in sorted(names):
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                rel = os.path.relpath(path, SRC)
                parts = rel[:-3].split(os.sep)
                if parts[-1] == "__init__":
                    parts = parts[:-1]
                with open(path, encoding="utf-8") as fh:
                    out.append((rel, ".".join(["dobtune", *parts]), ast.parse(fh.read(), rel)))
    return sorted(out)


MODULES = _modules()


def layer_of(module):
    """The layer of a dotted dobtune module name: its subpackage, else base (the top-level
    modules and the package itself); ``dobtune.__main__`` runs the CLI."""
    parts = module.split(".")
    if len(parts) == 1:
        return "base"
    if parts[1] == "__main__":
        return "cli"
    return parts[1] if parts[1] in LAYERS else "base"


def _imports(module, tree):
    """(line, imported dotted name) of every import in ``tree``, relative ones resolved."""
    package = module if tree_is_package(module) else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[:len(anchor) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            if base == "dobtune":  # `from dobtune import x`: x may be a subpackage
                for a in node.names:
                    yield node.lineno, f"dobtune.{a.name}" if a.name in LAYERS else "dobtune"
            else:
                yield node.lineno, base


def tree_is_package(module):
    return os.path.exists(os.path.join(SRC, *module.split(".")[1:], "__init__.py"))


def test_the_walk_sees_every_layer():
    # the guards below are only as good as the modules they read
    seen = {layer_of(m) for _, m, _ in MODULES}
    assert seen == set(LAYERS), seen
    assert len(MODULES) >= 30


def test_imports_flow_one_way_through_the_layers():
    bad = []
    for rel, module, tree in MODULES:
        own = LAYERS.index(layer_of(module))
        for line, name in _imports(module, tree):
            if name == "dobtune" or name.startswith("dobtune."):
                if LAYERS.index(layer_of(name)) > own:
                    bad.append(f"{rel}:{line}: {layer_of(module)} imports {name} ({layer_of(name)})")
    assert not bad, "imports against the layer order " + " -> ".join(LAYERS) + ":\n" + "\n".join(bad)


def test_yaml_matplotlib_argparse_only_in_the_outer_layers():
    bad = []
    for rel, module, tree in MODULES:
        own = LAYERS.index(layer_of(module))
        for line, name in _imports(module, tree):
            top = name.split(".")[0]
            if top in OUTER and own < LAYERS.index(OUTER[top]):
                bad.append(f"{rel}:{line}: {name} in the {layer_of(module)} layer "
                           f"(allowed from {OUTER[top]} on)")
    assert not bad, "\n".join(bad)


def _casadi_names(tree):
    """The names CasADi is bound to in a module (``import casadi as ca`` -> {'ca'})."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.asname or a.name for a in node.names if a.name == "casadi"}
    return names


def casadi_violations(rel, tree):
    """Version-sensitive CasADi uses in one module: the constructors, Callback subclasses,
    ``.buffer(`` calls and ``from casadi import`` of any of them."""
    ca = _casadi_names(tree)
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in ca \
                and node.attr in CASADI_SENSITIVE:
            bad.append(f"{rel}:{node.lineno}: {node.value.id}.{node.attr}")
        elif isinstance(node, ast.ClassDef):
            for b in node.bases:
                if (isinstance(b, ast.Attribute) and b.attr == "Callback") or \
                        (isinstance(b, ast.Name) and b.id == "Callback"):
                    bad.append(f"{rel}:{node.lineno}: class {node.name} subclasses casadi Callback")
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "buffer":
            bad.append(f"{rel}:{node.lineno}: .buffer(")
        elif isinstance(node, ast.ImportFrom) and node.module == "casadi":
            bad += [f"{rel}:{node.lineno}: from casadi import {a.name}" for a in node.names
                    if a.name in CASADI_SENSITIVE + ("Callback",)]
    return sorted(bad, key=lambda x: int(x.split(":")[1]))


def test_the_detector_finds_each_kind_of_casadi_call():
    # a module written to hold one of each: the detector must name all five, and nothing else
    source = ("import casadi as ca\nf = ca.integrator('f', 'cvodes', {})\ns = ca.nlpsol('s', 'ipopt', {})\n"
              "q = ca.conic('q', 'hpipm', {})\nclass C(ca.Callback):\n    pass\nf.buffer()\n"
              "g = ca.Function('g', [], [])\n")
    found = casadi_violations("probe.py", ast.parse(source))
    assert [x.split(": ", 1)[1] for x in found] == [
        "ca.integrator", "ca.nlpsol", "ca.conic", "class C subclasses casadi Callback", ".buffer("], found


def test_version_sensitive_casadi_calls_only_in_one_module():
    bad = []
    for rel, _, tree in MODULES:
        if rel != CASADI_MODULE:
            bad += casadi_violations(rel, tree)
    assert not bad, f"version-sensitive CasADi calls belong in dobtune/{CASADI_MODULE}:\n" + "\n".join(bad)


@pytest.mark.parametrize("rel", sorted(rel for rel, _, _ in MODULES if rel.endswith(os.sep + "__init__.py")))
def test_each_subpackage_says_what_lives_there_and_what_it_may_import(rel):
    tree = dict((r, t) for r, _, t in MODULES)[rel]
    doc = ast.get_docstring(tree)
    assert doc, f"{rel} has no docstring"
    lines = [ln for ln in doc.splitlines() if ln.strip()]
    assert len(lines) >= 2 and not lines[0].startswith("May import"), f"{rel}: first line says what lives there"
    assert lines[1].startswith("May import:"), f"{rel}: second line 'May import: ...', found {lines[1]!r}"


def _module_level_calls(tree):
    """Calls executed when a module is imported (outside every def and class body)."""
    stack = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda)):
            continue
        if isinstance(node, ast.Call):
            yield node
        stack.extend(ast.iter_child_nodes(node))


def test_no_process_wide_change_at_import():
    # the umask, the matplotlib backend, the environment and the working folder belong to the
    # program (the CLI's main), never to an import
    bad = []
    for rel, _, tree in MODULES:
        for call in _module_level_calls(tree):
            f = call.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            owner = f.value.id if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) else ""
            if name in ("umask", "chdir", "putenv", "setlocale") or (owner == "matplotlib" and name == "use") \
                    or (name in ("setdefault", "update") and isinstance(f, ast.Attribute)
                        and isinstance(f.value, ast.Attribute) and f.value.attr == "environ"):
                bad.append(f"{rel}:{call.lineno}: {owner + '.' if owner else ''}{name}(...) at import")
    assert not bad, "\n".join(bad)


def _fresh_python(code):
    env = dict(os.environ, PYTHONPATH=os.path.join(REPO_ROOT, "src"))
    env.pop("MPLBACKEND", None)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_importing_everything_leaves_the_process_as_it_was():
    # reference: the umask, environment and working folder read before the imports
    code = ("import os, sys, importlib\n"
            "def umask():\n"
            "    m = os.umask(0o027); os.umask(m); return m\n"
            "before = (umask(), dict(os.environ), os.getcwd())\n"
            f"for name in {sorted(m for _, m, _ in MODULES if not m.endswith('__main__'))!r}:\n"
            "    importlib.import_module(name)\n"
            "after = (umask(), dict(os.environ), os.getcwd())\n"
            "print(before == after)\n")
    assert _fresh_python(code) == "True"


def test_import_dobtune_is_cheap_and_its_api_resolves():
    # the public names import on first use: the package alone loads none of the numerics or the
    # outer libraries; each name is the object of the module the API table names
    code = ("import sys, dobtune\n"
            "print(sorted(m for m in ('casadi', 'numpy', 'scipy', 'yaml', 'matplotlib') if m in sys.modules))\n")
    assert _fresh_python(code) == "[]"
    import importlib

    import dobtune
    for name, module in dobtune._API.items():
        assert getattr(dobtune, name) is getattr(importlib.import_module(module), name), name
    assert set(dobtune.__all__) == {"__version__", "GAIN_NAMES", "PAPER_GAINS", *dobtune._API}
    assert isinstance(dobtune.tune, type(dobtune)), "dobtune.tune stays the tuning subpackage"
    with pytest.raises(AttributeError):
        dobtune.no_such_name  # noqa: B018


def test_temporary_files_get_the_mode_an_ordinary_new_file_gets(tmp_path):
    # reference: the mode open() gives a new file under the same umask, in the same folder
    from dobtune._files import temporary_beside

    old = os.umask(0o022)
    try:
        for mask in (0o022, 0o077, 0o002):
            os.umask(mask)
            with open(tmp_path / f"plain-{mask:o}", "w"):
                pass
            fd, tmp = temporary_beside(str(tmp_path / f"x-{mask:o}.json"))
            os.close(fd)
            expected = os.stat(tmp_path / f"plain-{mask:o}").st_mode & 0o777
            assert os.stat(tmp).st_mode & 0o777 == expected, oct(mask)
            assert os.umask(mask) == mask  # and the mask is as it was set
    finally:
        os.umask(old)


# ---------------------------------------------------------------------------------------------
# Import circles and private reach-ins (issue 19 item 4)
# ---------------------------------------------------------------------------------------------

#: circles still in flight with other developers, each named (the set of modules of one strongly
#: connected component of the import graph); nothing else may close a circle
ALLOWED_CIRCLES = {
    # comparison() looks tune() up on the package (where tests patch it) while tune/__init__
    # imports the comparison (impl developer's tune/ restructuring)
    frozenset({"dobtune.tune", "dobtune.tune.comparison"}): "tune/__init__ <-> comparison (impl developer)",
}

#: private names still imported across modules by files other developers are changing now: one
#: line per importing module, imported module and the names (under dobtune.); none may be added
_IN_FLIGHT = """
# tune/ and analysis/implementation.py (impl developer)
tune.verify                tune.problem               _scenario_objective
tune.solve                 tune.verify                _conclude
tune.sampled               analysis.implementation    _van_loan
analysis.implementation    model.vehicle              _KEYS
# report/plots.py, figures.py, write.py (report developer, removing the speed machinery)
report.plots               report.looks               _COLORS _line _signal _style _windowed
report.figures             report.looks               _signal
report.write               report.results             _STALE
report.write               report.figures             _robust_figure
# report/tables.py (tables developer): its writers and column constructor, the study checker
report.benchmark           report.tables              _WRITERS
report.tables              study.validate             _Checker
# cli/* (several developers): the shared option helpers and text cells, the study checker
cli.simulate               cli.options                _designs _json_default _writable_folder
cli.study                  cli.options                _folders_or_nothing _writable_folder
cli.study                  study.runner               _dask_client
cli.tune                   cli.options                _json_default
cli.tune_implemented       cli.options                _json_default
cli.options                study.validate             _Checker
cli.analysis               cli.options                _designs _gains _json_default _writable_folder
cli.analysis               cli.tables                 _fmt _rung_cells
cli.causal                 cli.options                _json_default
cli.export                 cli.options                _designs _json_default
"""
ALLOWED_PRIVATE = {(f"dobtune.{line.split()[0]}", f"dobtune.{line.split()[1]}", name)
                   for line in _IN_FLIGHT.splitlines() if line.strip() and not line.startswith("#")
                   for name in line.split()[2:]}

MODULE_NAMES = {m for _, m, _ in MODULES}


def _lazy_api(package):
    """{public name: defining module} of a package whose ``__init__`` names them lazily (an
    ``_API`` table, :mod:`dobtune._api`); {} for the others."""
    import importlib

    api = getattr(importlib.import_module(package), "_API", None) or {}
    return {k: v if "." in v else f"{package}.{v}" for k, v in api.items()}


def _edges(module, tree):
    """(line, imported module, name or None) of every dobtune import in ``tree``, at any depth:
    ``from X import name`` counts as an import of the submodule X.name when there is one, of the
    module a lazy package's table names for ``name``, else of X itself."""
    package = module if tree_is_package(module) else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "dobtune":
                    yield node.lineno, a.name, None
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            if base.split(".")[0] != "dobtune":
                continue
            api = _lazy_api(base) if base in MODULE_NAMES and tree_is_package(base) else {}
            for a in node.names:
                sub = f"{base}.{a.name}"
                if sub in MODULE_NAMES:
                    yield node.lineno, sub, None
                else:
                    yield node.lineno, api.get(a.name, base), a.name


def import_graph(modules=MODULES):
    """{module: {imported module}} over every import of ``modules`` (function-level ones too)."""
    return {m: {t for _, t, _ in _edges(m, tree) if t in MODULE_NAMES and t != m} for _, m, tree in modules}


def circles(graph):
    """The import circles of ``graph``: its strongly connected components of two or more modules
    (Tarjan's algorithm, iterative), each a frozenset."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.get(root, ()))))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = set()
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.add(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(frozenset(comp))
    return out


def test_the_circle_finder_sees_function_level_and_package_circles():
    # reference: circles written by hand, one closed by an import inside a function, one through
    # a package __init__, and a chain that is no circle
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "p": {"p.x"}, "p.x": {"p"}, "u": {"v"}, "v": set()}
    assert sorted(map(sorted, circles(graph))) == [["a", "b", "c"], ["p", "p.x"]]
    source = "import os\n\ndef f():\n    from dobtune.study.runner import run_study\n"
    edges = list(_edges("dobtune.study.bounds", ast.parse(source)))
    assert edges == [(4, "dobtune.study.runner", "run_study")]


def test_no_import_circle():
    found = circles(import_graph())
    bad = [sorted(c) for c in found if c not in ALLOWED_CIRCLES]
    assert not bad, "import circles (function-level imports count):\n" + "\n".join(" <-> ".join(c) for c in bad)


def test_no_private_name_imported_from_another_module():
    bad = []
    for rel, module, tree in MODULES:
        for line, target, name in _edges(module, tree):
            if name and name.startswith("_") and not name.startswith("__") and target != module \
                    and (module, target, name) not in ALLOWED_PRIVATE:
                bad.append(f"{rel}:{line}: {name} from {target}")
    assert not bad, "private names imported across modules (give them a public name):\n" + "\n".join(bad)


@pytest.mark.parametrize("package", ["dobtune.model", "dobtune.study"])
def test_each_lazy_package_api_names_the_object_of_its_module(package):
    # the one __init__ convention (dobtune._api): every public name is the object its table's
    # module defines, unknown names raise AttributeError, and importing the package alone loads
    # none of its modules (checked in a fresh interpreter)
    import importlib

    pkg = importlib.import_module(package)
    for name, module in pkg._API.items():
        assert getattr(pkg, name) is getattr(importlib.import_module(module), name), name
    assert set(pkg.__all__) <= set(pkg._API) and set(pkg.__all__) <= set(dir(pkg))
    with pytest.raises(AttributeError):
        pkg.no_such_name  # noqa: B018
    code = f"import sys, {package}\nprint(sorted(m for m in sys.modules if m.startswith('{package}.')))\n"
    assert _fresh_python(code) == "[]"
