"""The paper study's figures as a manuscript takes them (issue 22, must-show): no title and no
note inside the figure by default, the title and the notes in the caption file beside it. The
shipped studies/paper_reproduction.yaml (its fixed designs: tuning is not what is looked at
here; 1 s of its bump), its figures written as SVG (text kept as text) and read back: the
reference is the caption file and the figure's title as `--annotate` draws it."""
from __future__ import annotations

import os
import re

import pytest

from testkit import REPO_ROOT
from dobtune.report.figures import FigureSettings, write_figures
from dobtune.report.results import load_results


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    import yaml

    from dobtune.study import load_study
    from dobtune.study.runner import run_study

    path = os.path.join(REPO_ROOT, "studies", "paper_reproduction.yaml")
    with open(path, encoding="utf-8") as fh:
        fixed = [c for c in yaml.safe_load(fh)["controllers"] if "tune" not in c]
    study = load_study(path, overrides=[("scenarios.bump.t_end", 1.0), ("scenarios.bump.dt", 0.002),
                                        ("controllers", fixed)])
    return run_study(study, str(tmp_path_factory.mktemp("paper") / "results"), progress=False)["dir"]


def _svg_texts(path):
    """The text of every <text> element of an SVG written with svg.fonttype none (text as text)."""
    with open(path, encoding="utf-8") as fh:
        svg = fh.read()
    return [re.sub(r"<[^>]+>", "", t) for t in re.findall(r"<text[^>]*>(.*?)</text>", svg, re.S)]


def test_paper_study_figures_have_no_title_or_note_by_default(paper, tmp_path):
    results = load_results(paper)
    kinds = results.study["outputs"]["figures"]
    assert set(kinds) == {"responses", "force", "disturbance"}
    plain = write_figures(results, str(tmp_path / "plain"), kinds, FigureSettings.of(results.study, formats=["svg"]))
    annotated = write_figures(results, str(tmp_path / "annotated"), kinds,
                              FigureSettings.of(results.study, formats=["svg"], annotate=True))
    stems = sorted(os.path.basename(p)[:-4] for p in plain if p.endswith(".svg"))
    assert stems == ["disturbance_case0_bump", "force_case0_bump", "responses_case0_bump"]
    for stem in stems:
        with open(os.path.join(tmp_path / "plain", stem + ".txt"), encoding="utf-8") as fh:
            caption = fh.read()
        title = caption.split(".\n", 1)[0].split(". ", 1)[0]
        assert title.startswith(("Responses", "Actuator force", "Observer estimation errors")), caption
        shown = " ".join(_svg_texts(os.path.join(tmp_path / "annotated", stem + ".svg")))
        assert title.split(":")[0] in shown  # annotated: the title is drawn
        texts = " ".join(_svg_texts(os.path.join(tmp_path / "plain", stem + ".svg")))
        assert title.split(":")[0] not in texts and "not drawn" not in texts, (stem, texts[:300])
        assert "dobc-paper: refused" in caption or stem.startswith("disturbance")  # its note, in the caption
    assert len(annotated) == len(plain)
