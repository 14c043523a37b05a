"""How a report's figures are drawn and written, checked against independent references.

* The figures of panels are laid out in one measuring pass (:func:`dobtune.report.layout.arrange`):
  reference, the same laid-out figure saved by matplotlib with ``bbox_inches="tight"`` (its size
  in pixels, within 3 px at 300 dpi): the figure is the box of what is drawn.
* ``report --jobs 2`` draws in the project's process pool: reference, the same jobs drawn one
  after the other in this process (PNG bytes: Agg is deterministic and the PNG carries no time
  stamp); a drawing process killed outright is exit 7 and one line, the tables written.
* The commands that need no numerics import no scipy (``dobtune --help``, ``validate``) and a
  report whose figures are kept imports no matplotlib: reference, ``sys.modules`` of a fresh
  interpreter.
"""
from __future__ import annotations

import os
import subprocess
import sys
from types import SimpleNamespace

import matplotlib
import numpy as np

from dobtune.report import layout, plots
from testkit import REPO_ROOT, run_study_file, subprocess_env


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
    # reference: the same figure, laid out the same way, saved by matplotlib with
    # bbox_inches="tight" (it draws it and finds the box of what is drawn itself): the figure
    # the layout sizes is that box, so nothing is cut off and no white is left over
    kw = dict(title="Responses: scenario bump", window=(0.4, 2.0), limits={"travel": [0.08]},
              remark="not drawn: design 2: refused (gains out of range)",
              look=plots.Look(formats=("png",)))
    fixed = plots.plot_responses(_runs(), str(tmp_path / "fixed"), **kw)
    monkeypatch.setattr(plots, "lay_out", lambda fig: (layout.arrange(fig), "tight")[1])
    tight = plots.plot_responses(_runs(), str(tmp_path / "tight"), **kw)
    (h0, w0), (h1, w1) = _png_size(fixed[0]), _png_size(tight[0])
    assert abs(h0 - h1) <= 3 and abs(w0 - w1) <= 3, ((h0, w0), (h1, w1))
    assert h0 > 600 and w0 == round(plots.WIDTHS["two"] * 300)  # two columns at 300 dpi, four panels


def _modules_after(args):
    code = ("import sys\n"
            "from dobtune.cli.main import main\n"
            "try:\n"
            f"    main({args!r})\n"
            "except SystemExit:\n"
            "    pass\n"
            "print(sorted(m for m in ('scipy', 'matplotlib') if m in sys.modules))\n")
    env = subprocess_env()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120,
                         cwd=REPO_ROOT)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip().splitlines()[-1]


def test_commands_without_numerics_import_no_scipy_or_matplotlib():
    for args in (["--help"], ["validate", "studies/paper_reproduction.yaml"]):
        assert _modules_after(args) == "[]", args


def _tiny(tmp_path):
    return run_study_file(tmp_path, "tiny_plain")["dir"]


def test_a_report_whose_figures_are_kept_imports_no_matplotlib(tmp_path):
    # reference: sys.modules of a fresh interpreter, after a report that draws (matplotlib is
    # imported) and after the next one, whose figures' inputs did not change (kept: not imported)
    directory = _tiny(tmp_path)
    assert _modules_after(["report", directory]) == "['matplotlib']"  # drawn here
    assert _modules_after(["report", directory]) == "[]"
    assert os.path.getsize(os.path.join(directory, "report", "force_case0_bump.png")) > 0


def test_matplotlib_rc_is_left_as_it_was(tmp_path):
    # the journal rc is set only inside the figure's own rc context
    before = dict(matplotlib.rcParams)
    plots.plot_force(_runs(), str(tmp_path), look=plots.Look(formats=("png", "pdf")))
    assert dict(matplotlib.rcParams) == before


def test_figures_drawn_in_two_processes_are_the_ones_drawn_in_one(tmp_path):
    # reference: the same jobs run one after the other in this process
    from dobtune.report.outputs import FigureJob, draw

    look = plots.Look(formats=("png",))
    out = {}
    for workers in (1, 2):
        folder = str(tmp_path / f"w{workers}")
        jobs = [FigureJob("plot_force", (_runs(), folder), {"look": look, "stem": "force"}),
                FigureJob("plot_estimates", (_runs(), folder), {"look": look, "stem": "disturbance"}),
                FigureJob("plot_responses", (_runs(), folder), {"look": look, "stem": "responses"})]
        paths = [p for p in draw(jobs, workers) if not p.endswith(".txt")]  # less the caption files
        assert [os.path.basename(p) for p in paths] == ["force.png", "disturbance.png", "responses.png"]
        out[workers] = [open(p, "rb").read() for p in paths]
    assert out[1] == out[2]


def test_a_report_whose_drawing_process_dies_says_so_in_one_line_and_exits_7(tmp_path, monkeypatch, capsys):
    # reference: the tables written beside (the same as a report that draws), the exit code of
    # an incomplete report (7) and one line on stderr; the next report draws the figure
    import signal

    from dobtune.cli import main
    from dobtune.report import outputs

    directory = _tiny(tmp_path)
    # the pool's workers are forked with the class as patched here
    monkeypatch.setattr(outputs.FigureJob, "__call__", lambda job: os.kill(os.getpid(), signal.SIGKILL))
    assert main(["report", directory, "--jobs", "2"]) == 7
    err = [ln for ln in capsys.readouterr().err.splitlines() if not ln.startswith("report:")]
    assert len(err) == 1 and err[0].startswith("dobtune: error: the report is incomplete: a process drawing "
                                               "the figures ended"), err
    assert os.path.isfile(os.path.join(directory, "report", "metrics.csv"))
    assert not os.path.exists(os.path.join(directory, "report", "force_case0_bump.png"))
    monkeypatch.undo()
    assert main(["report", directory, "--jobs", "2"]) == 0
    assert os.path.isfile(os.path.join(directory, "report", "force_case0_bump.png"))
