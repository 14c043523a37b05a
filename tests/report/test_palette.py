"""The report's colours and line styles, for a manuscript: every design colour has a contrast
ratio of at least 3:1 against white (WCAG 2.x, non-text graphics), as measured here from the
WCAG definition typed by hand; no two of the first six designs share a colour or a line style;
the passive car is black and solid."""
from __future__ import annotations

import matplotlib.colors as mcolors
import pytest

from dobtune.report.looks import style_map


def _relative_luminance(rgb):
    """WCAG 2.x relative luminance of an sRGB colour (components in [0, 1])."""
    def linear(c):
        return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4

    r, g, b = (linear(c) for c in rgb)
    return 0.2126 * r + 0.7152 * g + 0.0722 * b


def contrast_on_white(color):
    """(L_white + 0.05) / (L + 0.05), with L_white = 1."""
    return 1.05 / (_relative_luminance(mcolors.to_rgb(color)) + 0.05)


def test_contrast_formula_against_known_pairs():
    # references: black on white is 21:1 and white on white 1:1 by definition; WebAIM's checker
    # gives 4.54:1 for #767676 (the lightest grey passing 4.5:1)
    assert contrast_on_white("#000000") == pytest.approx(21.0)
    assert contrast_on_white("#FFFFFF") == pytest.approx(1.0)
    assert contrast_on_white("#767676") == pytest.approx(4.54, abs=0.01)


def test_every_design_colour_has_3_to_1_contrast_on_white_and_distinct_styles():
    designs = [f"design {k}" for k in range(12)]
    styles = style_map(["passive"] + designs, reference={"passive"})
    assert styles["passive"]["color"] == "black" and styles["passive"]["linestyle"] == "-"
    colors = {styles[d]["color"] for d in designs}
    for c in colors:  # every colour the cycle holds (twelve designs go round it twice)
        assert contrast_on_white(c) >= 3.0, (c, contrast_on_white(c))
    first = [styles[d] for d in designs[:6]]
    assert len({s["color"] for s in first}) == 6
    assert len({str(s["linestyle"]) for s in first}) == 6
    assert len({(s["color"], str(s["linestyle"])) for s in styles.values()}) == len(styles)  # no two alike
