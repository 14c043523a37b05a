"""What makes the report fast, checked against what it replaces.

* The figures of panels are laid out in one measuring pass (:func:`dobtune.report.plots._arrange`):
  reference, the same laid-out figure saved by matplotlib with ``bbox_inches="tight"`` (its size
  in pixels, within 3 px at 300 dpi): the figure is the box of what is drawn.
* The PNG is the canvas's pixels written by :func:`dobtune.report.plots._write_png`: reference,
  matplotlib's own PNG of the same figure, both decoded by Pillow (pixels, resolution, text).
* The PDF fonts are subset without their layout tables, and a subset of the same glyphs is
  made once a process (:func:`dobtune.report.plots._lean_fonts`): reference, the same PDF
  written with matplotlib's own embedding (poppler's ``pdffonts`` and ``pdftotext`` read the
  same fonts and the same text; skipped where poppler is not installed); the hooks are gone
  afterwards.
* The commands that need no numerics import no scipy (``dobtune --help``, ``validate``):
  reference, ``sys.modules`` of a fresh interpreter.
* ``report`` draws in as many processes as there are idle cores (at most 4) unless told:
  reference, ``os.sched_getaffinity`` less ``os.getloadavg``.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from types import SimpleNamespace

import matplotlib
import numpy as np
import pytest

from dobtune.report import plots

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _runs():
    t = np.linspace(0.0, 3.0, 3001)
    road = np.where((t > 0.5) & (t < 0.75), 0.025 * (1 - np.cos(8 * np.pi * (t - 0.5))), 0.0)
    out = []
    for k, gain in enumerate((1.0, 0.6)):
        sig = {"acc": gain * np.gradient(np.gradient(road, t), t), "body": gain * road,
               "travel": (gain - 1) * road, "wheel": 0.9 * road, "force": 1e3 * gain * road,
               "dhat1": 0.9 * road, "dhat2": 0.8 * road}
        out.append((f"design {k}", SimpleNamespace(time=t, road=road, signals=sig), k))
    return out


def _png_size(path):
    import matplotlib.image as mpimg

    return mpimg.imread(path).shape[:2]


def test_one_layout_gives_the_tight_box_matplotlib_finds(tmp_path, monkeypatch):
    # reference: the same figure, laid out the same way, saved by the same saver with
    # bbox_inches="tight" (matplotlib draws it and finds the box of what is drawn itself): the
    # figure the layout sizes is that box, so nothing is cut off and no white is left over
    kw = dict(title="Responses: scenario bump", window=(0.4, 2.0), limits={"travel": [0.08]},
              remark="not drawn: design 2: refused (gains out of range)",
              look=plots.Look(formats=("png",)))
    fixed = plots.plot_responses(_runs(), str(tmp_path / "fixed"), **kw)
    monkeypatch.setattr(plots, "_fixed_layout", lambda fig: (plots._arrange(fig), "tight")[1])
    with matplotlib.rc_context({"savefig.pad_inches": plots.PAD}):
        tight = plots.plot_responses(_runs(), str(tmp_path / "tight"), **kw)
    (h0, w0), (h1, w1) = _png_size(fixed[0]), _png_size(tight[0])
    assert abs(h0 - h1) <= 3 and abs(w0 - w1) <= 3, ((h0, w0), (h1, w1))
    assert h0 > 600 and w0 == round(plots.WIDTHS["two"] * 300)  # two columns at 300 dpi, four panels


def _pdffonts(path):
    out = subprocess.run(["pdffonts", path], capture_output=True, text=True, check=True).stdout
    rows = [ln.split() for ln in out.splitlines()[2:] if ln.strip()]
    # name without the subset tag (random per file), type, encoding, emb, sub, uni
    return sorted((re.sub(r"^[A-Z]{6}\+", "", r[0]), *r[1:-2]) for r in rows)


@pytest.mark.skipif(not (shutil.which("pdffonts") and shutil.which("pdftotext")), reason="poppler not installed")
def test_pdf_fonts_without_layout_tables_read_as_matplotlibs_own(tmp_path, monkeypatch):
    from fontTools import subset

    load = subset.load_font
    lean = plots.plot_estimates(_runs(), str(tmp_path / "lean"), look=plots.Look(formats=("pdf",)))
    assert subset.load_font is load  # the hook is removed after the save
    monkeypatch.setattr(plots, "_lean_fonts", __import__("contextlib").nullcontext)
    full = plots.plot_estimates(_runs(), str(tmp_path / "full"), look=plots.Look(formats=("pdf",)))
    fonts = _pdffonts(lean[0])
    assert fonts == _pdffonts(full[0])
    assert fonts and all(f[1:4] == ("CID", "TrueType", "Identity-H") and f[4] == "yes" for f in fonts), fonts
    text = [subprocess.run(["pdftotext", "-raw", p, "-"], capture_output=True, text=True, check=True).stdout
            for p in (lean[0], full[0])]
    assert text[0] == text[1] and "Observer estimation errors" in text[0]
    assert os.path.getsize(lean[0]) < os.path.getsize(full[0])  # the layout tables are not in it


@pytest.mark.skipif(not (shutil.which("pdffonts") and shutil.which("pdftotext")), reason="poppler not installed")
def test_a_subset_of_the_same_glyphs_is_made_once(tmp_path, monkeypatch):
    # reference: the calls reaching matplotlib's subsetter, and the second PDF read by poppler
    # against the same figure embedded by matplotlib alone
    from matplotlib.backends import _backend_pdf_ps as pdf_ps

    if not hasattr(pdf_ps, "SubsetResults"):
        pytest.skip("another matplotlib: no shared subsets")
    calls = []
    real = pdf_ps.get_glyphs_subset

    def counted(fontfile, glyphs):
        calls.append((str(fontfile), frozenset(glyphs)))
        return real(fontfile, glyphs)

    monkeypatch.setattr(pdf_ps, "get_glyphs_subset", counted)
    monkeypatch.setattr(plots, "_SUBSETS", {})
    look = plots.Look(formats=("pdf",))
    first = plots.plot_force(_runs(), str(tmp_path / "a"), look=look)
    n = len(calls)
    second = plots.plot_force(_runs(), str(tmp_path / "b"), look=look)
    assert n >= 1 and len(calls) == n  # the same glyphs: no second subset
    assert pdf_ps.get_glyphs_subset is counted  # the hook is removed after the save
    monkeypatch.setattr(plots, "_lean_fonts", __import__("contextlib").nullcontext)
    own = plots.plot_force(_runs(), str(tmp_path / "own"), look=look)
    assert _pdffonts(second[0]) == _pdffonts(own[0]) == _pdffonts(first[0])
    text = [subprocess.run(["pdftotext", "-raw", p, "-"], capture_output=True, text=True, check=True).stdout
            for p in (second[0], own[0])]
    assert text[0] == text[1] and "Actuator force" in text[0]


def test_png_is_matplotlibs_png_of_the_same_figure(tmp_path):
    # reference: matplotlib's own PNG (Pillow's encoder) of the same laid-out figure; both
    # decoded by Pillow
    from PIL import Image

    look = plots.Look(formats=("png",))
    with plots.journal_rc():
        fig, axes = plots._grid(2, look, 2, (1.15, 1.55), sharex=True)
        for ax, (k, sig) in zip(axes.flat, (("acc", "$\\ddot x_s$ [m/s$^2$]"), ("body", "body [m]"))):
            for label, tr, _ in _runs():
                ax.plot(tr.time, tr.signals[k], label=label)
            ax.set_ylabel(sig)
        plots._legend_row(fig, *axes[0, 0].get_legend_handles_labels(), look.width)
        note = "provenance: a test, \u2212 non-Latin-1 text"
        (ours,) = plots._save(fig, str(tmp_path), "ours", note=note, look=look, remark="a remark")
        ref = str(tmp_path / "ref.png")
        fig.savefig(ref, format="png", metadata=plots._metadata(note, "png"))
    a, b = Image.open(ours), Image.open(ref)
    assert a.size == b.size == (round(plots.WIDTHS["two"] * 300), b.size[1])
    assert np.array_equal(np.asarray(a.convert("RGBA")), np.asarray(b.convert("RGBA")))
    assert a.info["dpi"] == pytest.approx(b.info["dpi"], abs=0.01)
    assert {k: a.text[k] for k in ("Title", "Description", "Software")} == \
        {k: b.text[k] for k in ("Title", "Description", "Software")}
    assert a.text["Description"] == note


def test_report_draws_on_every_idle_core_by_default(monkeypatch):
    # reference: the cores of os.sched_getaffinity less the cores busy now (pool._busy_cores)
    from dobtune.report import pool, write

    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2, 3, 4, 5}, raising=False)
    for load, expected in ((0, 4), (0.3, 4), (2.6, 3), (4, 2), (5.7, 1), (12, 1)):
        monkeypatch.setattr(pool, "_busy_cores", lambda load=load: load)
        assert write.figure_jobs() == min(expected, write.MAX_FIGURE_JOBS), load
    monkeypatch.setattr(pool, "_busy_cores", lambda: 0)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    assert write.figure_jobs() == 2
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0}, raising=False)
    assert write.figure_jobs() == 1
    assert write.figure_jobs(1) == 1 and write.figure_jobs(3) == 3  # told: as told


def test_busy_cores_are_the_processes_running_now_less_this_one(tmp_path, monkeypatch):
    # reference: the fourth field of /proc/loadavg (running/total scheduling entities) as the
    # kernel documents it, written by hand; without the file, os.getloadavg's 1-minute load
    from dobtune.report.pool import _busy_cores

    fake = tmp_path / "loadavg"
    fake.write_text("1.91 1.20 0.80 3/113 32276\n")
    assert _busy_cores(str(fake)) == 2  # three running, this process one of them
    fake.write_text("0.91 1.20 0.80 1/113 32276\n")
    assert _busy_cores(str(fake)) == 0
    monkeypatch.setattr(os, "getloadavg", lambda: (1.5, 1.0, 0.5))
    assert _busy_cores(str(tmp_path / "missing")) == 1.5


def test_font_subsets_are_read_back_from_the_store(tmp_path, monkeypatch):
    # reference: the calls reaching matplotlib's subsetter (none once the store holds the
    # subset), and the PDF read by poppler against the same figure embedded by matplotlib alone
    from matplotlib.backends import _backend_pdf_ps as pdf_ps

    if not hasattr(pdf_ps, "SubsetResults"):
        pytest.skip("another matplotlib: no shared subsets")
    monkeypatch.setenv("DOBTUNE_CACHE_DIR", str(tmp_path / "cache"))
    calls = []
    real = pdf_ps.get_glyphs_subset

    def counted(fontfile, glyphs):
        calls.append(str(fontfile))
        return real(fontfile, glyphs)

    monkeypatch.setattr(pdf_ps, "get_glyphs_subset", counted)
    look = plots.Look(formats=("pdf",))
    made = []
    for name in ("first", "stored", "damaged", "truncated"):
        monkeypatch.setattr(plots, "_SUBSETS", {})  # a new process: nothing kept in memory
        for f in (tmp_path / "cache" / "pdf-font-subsets").glob("*.subset"):
            if name == "damaged":
                f.write_bytes(b"{}\nnot a font")
            elif name == "truncated":  # its header intact, the font cut short
                f.write_bytes(f.read_bytes()[:f.read_bytes().index(b"\n") + 200])
        n = len(calls)
        made.append((plots.plot_force(_runs(), str(tmp_path / name), look=look)[0], len(calls) - n))
    stored = list((tmp_path / "cache" / "pdf-font-subsets").iterdir())
    assert made[0][1] >= 1 and len(stored) == made[0][1]  # one subset a font, each kept
    assert made[1][1] == 0  # read back: no subset made
    assert made[2][1] == made[0][1] == made[3][1]  # a damaged or truncated store is made again
    if shutil.which("pdffonts") and shutil.which("pdftotext"):
        monkeypatch.setattr(plots, "_lean_fonts", __import__("contextlib").nullcontext)
        own = plots.plot_force(_runs(), str(tmp_path / "own"), look=look)[0]
        assert _pdffonts(made[1][0]) == _pdffonts(own) == _pdffonts(made[2][0]) == _pdffonts(made[3][0])
        text = [subprocess.run(["pdftotext", "-raw", p, "-"], capture_output=True, text=True, check=True).stdout
                for p in (made[1][0], own)]
        assert text[0] == text[1] and "Actuator force" in text[0]
    # an unwritable store: the figure is drawn all the same
    monkeypatch.setenv("DOBTUNE_CACHE_DIR", str(tmp_path / "stored" / "force.pdf"))  # a file, not a folder
    monkeypatch.setattr(plots, "_SUBSETS", {})
    assert os.path.getsize(plots.plot_force(_runs(), str(tmp_path / "nocache"), look=look)[0]) > 0


def test_an_error_in_a_drawing_process_is_raised_here_with_its_traceback(tmp_path):
    # reference: the same job run in this process raises the same error
    from dobtune.report.pool import RemoteTraceback, drawn, figure_pool, submit

    job = (drawn, ("plot_force", [("a", None, 0)], str(tmp_path)), {}, 1)
    with pytest.raises(AttributeError) as here:
        submit([job])()
    with figure_pool(2) as pool:
        assert pool is not None
        wait = submit([job], pool)
        with pytest.raises(AttributeError) as there:
            wait()
    assert str(there.value) == str(here.value)
    assert isinstance(there.value.__cause__, RemoteTraceback) and "plot_force" in str(there.value.__cause__)


def test_a_drawing_process_sent_nothing_is_stopped_at_once(monkeypatch):
    # reference: the time its own start-up takes (importing matplotlib, about a second):
    # closing it without jobs does not wait for that
    import time

    from dobtune.report import pool as pool_module

    monkeypatch.setattr(pool_module, "figure_jobs", lambda jobs=None: 2 if jobs is None else int(jobs))

    t0 = time.perf_counter()
    with pool_module.figure_pool(2) as pool:
        process = pool._process
    assert time.perf_counter() - t0 < 0.5 and not process.is_alive()
    close = pool_module.start_early()
    started = list(pool_module._early)
    assert len(started) == 1  # two idle cores (as told): started
    with pool_module.figure_pool(None) as taken:  # the default takes the early pool
        assert taken is started[0]
    assert pool_module._early == []
    close()
    pool_module.start_early()
    with pool_module.figure_pool(1) as none:  # told one process: the early one is stopped
        assert none is None
    assert pool_module._early == []


def test_lean_fonts_drop_only_the_layout_tables():
    # reference: the font file read by fontTools directly
    from fontTools import subset
    from matplotlib import font_manager

    path = font_manager.findfont("DejaVu Sans")
    plain = subset.load_font(path, subset.Options())
    with plots._lean_fonts():
        lean = subset.load_font(path, subset.Options())
    assert set(plain.keys()) - set(lean.keys()) == set(plots.LAYOUT_TABLES) & set(plain.keys())
    assert lean.getGlyphOrder() == plain.getGlyphOrder()
    assert lean.getBestCmap() == plain.getBestCmap()


def _modules_after(args):
    code = ("import sys\n"
            "from dobtune.cli.main import main\n"
            "try:\n"
            f"    main({args!r})\n"
            "except SystemExit:\n"
            "    pass\n"
            "print(sorted(m for m in ('scipy', 'matplotlib') if m in sys.modules))\n")
    env = dict(os.environ, PYTHONPATH=os.path.join(REPO_ROOT, "src"), MPLBACKEND="Agg")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120,
                         cwd=REPO_ROOT)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip().splitlines()[-1]


@pytest.mark.parametrize("args", [["--help"], ["validate", "studies/paper_reproduction.yaml"]])
def test_commands_without_numerics_import_no_scipy_or_matplotlib(args):
    assert _modules_after(args) == "[]"


TINY = """
name: tiny
vehicle: configs/vehicles/paper.yaml
scenarios:
  - name: bump
    road: {type: bump, height: 0.05, start: 0.5, duration: 0.25}
    t_end: 1.0
    dt: 0.01
controllers:
  - {name: passive, type: passive}
  - {name: bs, type: backstepping, coordinates: physical, gains: {c: [40, 40, 40, 40]}}
outputs:
  tables: [csv]
  figures: [force]
"""


def test_a_report_whose_figures_are_kept_imports_no_matplotlib(tmp_path):
    # reference: sys.modules of a fresh interpreter, after a report that draws (matplotlib is
    # imported) and after the next one, whose figures' inputs did not change (kept: not imported)
    from dobtune.study import load_study
    from dobtune.study.runner import run_study

    path = tmp_path / "tiny.yaml"
    path.write_text(TINY.replace("configs/", os.path.join(REPO_ROOT, "configs", "")))
    directory = run_study(load_study(str(path)), str(tmp_path / "results"), progress=False)["dir"]
    assert not os.path.exists(os.path.join(directory, ".report-figures.json"))  # no report yet
    assert _modules_after(["report", directory, "--jobs", "1"]) == "['matplotlib']"  # drawn here
    assert _modules_after(["report", directory]) == "[]"
    # drawn in the drawing process: this one imports no matplotlib either
    os.remove(os.path.join(directory, ".report-figures.json"))
    os.remove(os.path.join(directory, "report", "force_case0_bump.png"))
    assert _modules_after(["report", directory, "--jobs", "2"]) == "[]"
    assert os.path.getsize(os.path.join(directory, "report", "force_case0_bump.png")) > 0


def test_matplotlib_rc_is_left_as_it_was(tmp_path):
    # the saver sets the figure's dpi and swaps fontTools' loader only inside its own context
    before = dict(matplotlib.rcParams)
    plots.plot_force(_runs(), str(tmp_path), look=plots.Look(formats=("png", "pdf")))
    assert dict(matplotlib.rcParams) == before


def test_figures_drawn_in_two_processes_are_the_ones_drawn_in_one(tmp_path):
    # reference: the same jobs run one after the other in this process (PNG bytes: Agg is
    # deterministic and the PNG carries no time stamp)
    from dobtune.report.figures import draw

    look = plots.Look(formats=("png",))
    out = {}
    for workers in (1, 2):
        folder = str(tmp_path / f"w{workers}")
        jobs = [(plots.plot_force, (_runs(), folder), {"look": look, "stem": "force"}, 1),
                (plots.plot_estimates, (_runs(), folder), {"look": look, "stem": "disturbance"}, 2),
                (plots.plot_responses, (_runs(), folder), {"look": look, "stem": "responses"}, 4)]
        paths = draw(jobs, workers)
        assert [os.path.basename(p) for p in paths] == ["force.png", "disturbance.png", "responses.png"]
        out[workers] = [open(p, "rb").read() for p in paths]
    assert out[1] == out[2]


def test_figure_shares_are_within_grahams_bound_of_the_best_split():
    # reference: the best split of the jobs' costs over n processes by brute force, and Graham's
    # bound for the costliest-first rule (makespan <= (4/3 - 1/(3n)) x the best)
    import itertools
    import random

    from dobtune.report.pool import _shares

    rng = random.Random(3)
    for _ in range(200):
        costs = [rng.choice([1, 1, 2, 3, 4, 6]) for _ in range(rng.randint(1, 7))]
        n = rng.randint(1, 3)
        shares = _shares(costs, n)
        assert sorted(i for s in shares for i in s) == list(range(len(costs)))  # every job once
        got = max(sum(costs[i] for i in s) for s in shares)
        best = min(max(sum(c for c, k in zip(costs, split) if k == j) for j in range(n))
                   for split in itertools.product(range(n), repeat=len(costs)))
        assert got <= (4 / 3 - 1 / (3 * n)) * best + 1e-12, (costs, n, shares)
    assert sorted(map(sorted, _shares([4, 2, 1], 2))) == [[0], [1, 2]]  # the paper study's three figures


def test_a_drawing_process_killed_outright_is_an_error_here_and_leaves_no_process(tmp_path):
    # reference: the kernel's view of the processes (/proc) and of the folder: the report's
    # wait raises at once, the process forked from the killed one ends with it, and the next
    # report removes what the killed ones left half-written
    import signal
    import time

    from dobtune.report import pool as pool_module
    from dobtune.report.write import _remove_stale

    alive = _alive
    pool, wait = _drawing(tmp_path, 6)
    deadline = time.monotonic() + 60
    kids = []
    while not kids and time.monotonic() < deadline:  # the zygote forks its helper once it has the jobs
        time.sleep(0.05)
        kids = [int(p) for p in os.listdir("/proc") if p.isdigit() and alive(p)
                and open(f"/proc/{p}/stat").read().rsplit(")", 1)[1].split()[1] == str(pool._process.pid)]
    assert kids, "no process was forked to draw"
    os.kill(pool._process.pid, signal.SIGKILL)
    t0 = time.monotonic()
    with pytest.raises(pool_module.FiguresFailed, match="killed by SIGKILL"):
        wait()
    assert time.monotonic() - t0 < 5
    pool.close()
    while any(alive(k) for k in kids) and time.monotonic() < t0 + 10:
        time.sleep(0.05)
    assert not any(alive(k) for k in kids)
    _remove_stale(str(tmp_path), [])
    assert [n for n in os.listdir(tmp_path) if n.startswith(".tmp-")] == []


def _drawing(folder, figures):
    """A FigurePool of two processes drawing ``figures`` responses figures into ``folder``:
    (pool, the function that waits for them); skipped without /proc."""
    from dobtune.report import pool as pool_module

    if not os.path.isdir("/proc/self"):
        pytest.skip("no /proc")
    pool = pool_module.FigurePool(2)
    jobs = [(pool_module.drawn, ("plot_responses", _runs(), str(folder)), {"stem": f"r{i}"}, 4)
            for i in range(figures)]
    return pool, pool.submit(jobs)


def _alive(pid):
    """Whether process ``pid`` runs (exists and is not a zombie), from /proc."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _drawing_processes(root):
    """pids of ``root`` and every process under it (from /proc)."""
    parents = {}
    for p in os.listdir("/proc"):
        if p.isdigit():
            try:
                with open(f"/proc/{p}/stat") as fh:
                    parents[int(p)] = int(fh.read().rsplit(")", 1)[1].split()[1])
            except OSError:
                pass
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo += [c for c, pp in parents.items() if pp == pid]
    return out


def test_sigterm_to_every_drawing_process_abandons_the_figures_cleanly(tmp_path, capfd):
    # reference: the folder and /proc after SIGTERM reached every drawing process (a terminal's
    # kill of the process group): no temporary file left, no traceback, every process gone
    import signal
    import time

    from dobtune.report import pool as pool_module

    pool, wait = _drawing(tmp_path, 8)
    deadline = time.monotonic() + 60
    while not any(n.startswith(".tmp-") for n in os.listdir(tmp_path)) and time.monotonic() < deadline:
        time.sleep(0.01)  # a figure is being written
    procs = _drawing_processes(pool._process.pid)
    for pid in procs:
        os.kill(pid, signal.SIGTERM)
    with pytest.raises(pool_module.FiguresFailed, match="exit code 143"):
        wait()
    pool.close()
    time.sleep(0.2)
    assert [n for n in os.listdir(tmp_path) if n.startswith(".tmp-")] == []
    assert not any(_alive(p) for p in procs)
    assert "Traceback" not in capfd.readouterr().err


def test_a_report_whose_drawing_process_dies_says_so_in_one_line_and_exits_7(tmp_path, monkeypatch, capsys):
    # reference: the tables written beside (the same as a report that draws), the exit code of
    # an incomplete report (7) and one line on stderr
    import signal

    from dobtune.cli import main
    from dobtune.report import pool as pool_module
    from dobtune.study import load_study
    from dobtune.study.runner import run_study

    path = tmp_path / "tiny.yaml"
    path.write_text(TINY.replace("configs/", os.path.join(REPO_ROOT, "configs", "")))
    directory = run_study(load_study(str(path)), str(tmp_path / "results"), progress=False)["dir"]
    monkeypatch.setattr(pool_module, "_draw_shared", lambda jobs, workers: os.kill(os.getpid(), signal.SIGKILL))
    assert main(["report", directory, "--jobs", "2"]) == 7
    err = [ln for ln in capsys.readouterr().err.splitlines() if not ln.startswith("report:")]
    assert len(err) == 1 and err[0].startswith("dobtune: error: the report is incomplete: the process drawing "
                                               "the figures ended (killed by SIGKILL)"), err
    assert os.path.isfile(os.path.join(directory, "report", "metrics.csv"))
    monkeypatch.undo()
    assert main(["report", directory, "--jobs", "2"]) == 0
    assert os.path.isfile(os.path.join(directory, "report", "force_case0_bump.png"))
