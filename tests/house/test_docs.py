"""The manual against the code: README.md and docs/*.md.

Three checks, none of which runs a command:

1. **Command lines parse.** Every command line of the docs is parsed by the real parser
   (:func:`dobtune.cli.main.build_parser`), never executed. A command line is a line of a code
   block (fenced with backticks, or indented by 4 or more spaces) that starts with
   ``dobtune `` or ``$ dobtune `` after its indentation, joined with the lines that follow it
   while it ends with a backslash. Text after `` #`` is a comment. An inline code span (single
   backticks in the prose) that starts with ``dobtune `` names a command and some of its
   options, often without their values (`` `dobtune tune --implementation` ``): its first word
   must be a subcommand (or an option of ``dobtune`` itself, ``--help``) and each ``--option``
   in it an option of that subcommand. A command
   line or span is a *usage
   synopsis*, and is skipped, when it contains ``[``, ``|`` or ``...``, or a placeholder
   argument in capitals (``FILE``, ``DIR``, ``N``, ``NAME=VALUE``; a word of capitals, digits
   and underscores, or two joined by ``=``): real command lines contain none of these.
   ``--help`` and ``--version`` exit 0 from the parser and count as parsed.
2. **Imports import.** Every ``import dobtune...`` and ``from dobtune... import ...``
   statement, in a code block or an inline code span, runs in one fresh interpreter (a
   statement with ``...`` is a pattern, not an import, and is skipped).
3. **Links and paths exist.** Every relative Markdown link target (``[text](target)``, its
   ``http(s)://`` and ``mailto:`` links left out), resolved against the file's folder, exists,
   and its ``#anchor``, if any, is a heading of the target (GitHub's anchor rule); and so does every repository path: a word
   of an inline code span, or of the prose, that starts with one of the repository's top-level
   folders (``src/``, ``docs/``, ``tests/``, ``bench/``, ``studies/``, ``configs/``), checked
   from the repository root, or a module named from inside the package (``sim/metrics.py``: a
   subpackage and a ``.py`` file), checked from ``src/dobtune/``, unless it holds a placeholder (``<...>``, a word in capitals,
   ``*``). ``results/`` is written by runs and never checked. The files a walkthrough tells the
   reader to write (:data:`WRITTEN_BY_THE_READER`) are the exception.
"""
from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from contextlib import redirect_stderr, redirect_stdout
from io import StringIO

from dobtune.cli.main import build_parser
from dobtune.errors import InputError
from testkit import REPO_ROOT

ROOT = Path(REPO_ROOT)
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
TOP_FOLDERS = ("src/", "docs/", "tests/", "bench/", "studies/", "configs/")
#: the package's subpackages, which the docs also name from inside src/dobtune/ (`sim/metrics.py`)
SUBPACKAGES = tuple(f"{p.name}/" for p in (ROOT / "src" / "dobtune").iterdir() if (p / "__init__.py").exists())
#: paths the docs tell the reader to create (studies.md's walkthrough), so they need not exist
WRITTEN_BY_THE_READER = {"studies/my_limits.yaml"}
PLACEHOLDER = re.compile(r"^[A-Z][A-Z0-9_]*(=[A-Z][A-Z0-9_]*)?$")


def _split(text):
    """(code lines, prose) of one Markdown file: code lines are (line number, text) of fenced
    and indented blocks; prose is everything else, with the line breaks kept."""
    code, prose, fenced, previous_blank = [], [], False, True
    for number, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            prose.append("")
            continue
        indented = line.startswith("    ") and (previous_blank or (code and code[-1][0] == number - 1))
        if fenced or (indented and line.strip()):
            code.append((number, line.strip()))
            prose.append("")
        else:
            prose.append(line)
        previous_blank = not line.strip()
    return code, "\n".join(prose)


def _spans(prose):
    """Inline code spans of the prose, line breaks inside a span read as spaces."""
    return [s.replace("\n", " ").strip() for s in re.findall(r"(?<!`)`([^`]+)`(?!`)", prose)]


def _joined(code):
    """The code lines, continuation lines (ending in a backslash) joined to the next."""
    out, pending = [], None
    for number, line in code:
        if pending is not None:
            pending = (pending[0], pending[1] + " " + line)
        else:
            pending = (number, line)
        if pending[1].endswith("\\"):
            pending = (pending[0], pending[1][:-1].rstrip())
            continue
        out.append(pending)
        pending = None
    if pending is not None:
        out.append(pending)
    return out


def _is_synopsis(line):
    if any(mark in line for mark in ("[", "|", "...")):
        return True
    return any(PLACEHOLDER.match(word) for word in line.split())


def _commands(inline=False):
    """(where, line) of the command lines of code blocks, or with ``inline`` of inline spans."""
    found = []
    for path in DOCS:
        code, prose = _split(path.read_text(encoding="utf-8"))
        if inline:
            found += [(f"{path.name} (inline)", s) for s in _spans(prose) if s.startswith("dobtune ")]
            continue
        for number, line in _joined(code):
            line = line[2:] if line.startswith("$ ") else line
            if line.startswith("dobtune "):
                found.append((f"{path.name}:{number}", line))
    return [(where, line) for where, line in found if not _is_synopsis(line.split(" #")[0])]


def _imports():
    found = []
    for path in DOCS:
        code, prose = _split(path.read_text(encoding="utf-8"))
        for where, line in [(f"{path.name}:{n}", l) for n, l in code] + \
                           [(f"{path.name} (inline)", s) for s in _spans(prose)]:
            if re.match(r"(from dobtune(\.\w+)* import |import dobtune(\.\w+)*\b)", line) and "..." not in line:
                found.append((where, line.split(" #")[0].strip()))
    return found


def _anchors(path):
    """GitHub's anchors of a Markdown file's headings: lower case, punctuation but - and _
    dropped, spaces as hyphens; a repeated heading gets -1, -2, ..."""
    seen, out = {}, set()
    code_free = re.sub(r"```.*?```", "", path.read_text(encoding="utf-8"), flags=re.S)
    for heading in re.findall(r"^#+ (.+)$", code_free, flags=re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
        out.add(slug if slug not in seen else f"{slug}-{seen[slug]}")
        seen[slug] = seen.get(slug, 0) + 1
    return out


def _links():
    found = []
    for path in DOCS:
        text = path.read_text(encoding="utf-8")
        code, prose = _split(text)
        for target in re.findall(r"\]\(([^)\s]+)\)", prose):
            if re.match(r"(https?:|mailto:)", target):
                continue
            file, _, anchor = target.partition("#")
            file = path.parent / file if file else path
            found.append((path.name, target, file))
            if anchor and file.suffix == ".md" and file.exists() and anchor not in _anchors(file):
                found.append((path.name, target, file / f"#{anchor} (no such heading)"))
        words = [w for span in _spans(prose) for w in span.split()]
        words += re.findall(r"(?<![\w/.`-])(?:%s)[\w./-]*" % "|".join(TOP_FOLDERS), re.sub(r"`[^`]*`", "", prose))
        for word in words:
            word = word.rstrip(".,;:)")
            inside = word.startswith(SUBPACKAGES) and word.endswith(".py")  # not a report's report/...
            if not (word.startswith(TOP_FOLDERS) or inside) or word in WRITTEN_BY_THE_READER \
                    or re.search(r"[<*]", word):
                continue
            if any(PLACEHOLDER.match(part) for part in re.split(r"[/.]", word) if part):
                continue
            base = ROOT if word.startswith(TOP_FOLDERS) else ROOT / "src" / "dobtune"
            found.append((path.name, word, base / word.rstrip("/")))
    return found


def test_the_docs_hold_command_lines_imports_and_links():
    """The rules are not vacuous: each finds what it is meant to check in today's docs."""
    assert len(_commands()) >= 10
    assert len(_commands(inline=True)) >= 20
    assert len(_imports()) >= 1
    assert len(_links()) >= 20


def test_every_command_line_parses():
    parser = build_parser()
    failures = []
    for where, line in _commands():
        argv = shlex.split(line, comments=True)[1:]
        try:
            with redirect_stdout(StringIO()), redirect_stderr(StringIO()):
                parser.parse_args(argv)
        except SystemExit as stop:  # --help, --version
            if stop.code not in (0, None):
                failures.append(f"{where}: {line}: exit {stop.code}")
        except InputError as err:
            failures.append(f"{where}: {line}: {err}")
    assert not failures, "\n".join(failures)


def test_every_command_named_inline_exists_with_its_options():
    parser = build_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices  # the subparsers
    failures = []
    for where, span in _commands(inline=True):
        words = shlex.split(span)[1:]
        sub = parser if words and words[0].startswith("-") else commands.get(words[0]) if words else None
        if sub is None:
            failures.append(f"{where}: {span}: no command {words[:1]}")
            continue
        unknown = [w for w in words if w.startswith("--") and w.split("=")[0] not in sub._option_string_actions]
        if unknown:
            failures.append(f"{where}: {span}: no option {unknown} of dobtune {words[0]}")
    assert not failures, "\n".join(failures)


def test_every_import_line_imports():
    statements = sorted({line for _, line in _imports()})
    script = "\n".join(f"try:\n    {s}\nexcept Exception as e:\n    print({s!r}, '->', repr(e))"
                       for s in statements)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout == "", out.stdout


def test_every_relative_link_and_repository_path_exists():
    missing = [f"{name}: {target}" for name, target, path in _links() if not path.exists()]
    assert not missing, "\n".join(missing)


@pytest.mark.parametrize("path", [ROOT / "README.md"], ids=["README.md"])
def test_the_readme_is_a_front_page(path):
    """Issue 19: at most 200 lines, opening with the two commands that work on a fresh machine."""
    lines = path.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 200
    code, _ = _split("\n".join(lines))
    assert [line.split("#")[0].strip() for _, line in code[:2]] == ["make demo", "make test"]
