"""The gain-set comparison and the robustness-correlation study (workbench.analysis.compare) and their figures."""

import math

import numpy as np
import pytest

from workbench.analysis.compare import robustness_correlation, spearman
from workbench.analysis.stability_report import gain_set_report
from workbench.model.control import SurfaceGains
from workbench.plots.compare import plot_multipliers, plot_robustness_correlation


def test_spearman_against_definition():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=20), rng.normal(size=20)
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))  # no ties: ranks 0..n-1
    n = len(a)
    expected = 1 - 6 * np.sum((ra - rb) ** 2) / (n * (n * n - 1))
    assert spearman(a, b) == pytest.approx(expected, abs=1e-12)
    assert spearman(a, 2 * a + 1) == pytest.approx(1.0)
    assert spearman(a, -a**3) == pytest.approx(-1.0)
    assert spearman([1, 1, 2, 2], [1, 2, 3, 4]) == pytest.approx(0.894427190999916)  # average ranks for ties
    assert math.isnan(spearman([1, 1, 1], [1, 2, 3]))


@pytest.fixture(scope="module")
def small_study():
    return robustness_correlation(2, seed=1, extra={"paper": SurfaceGains.paper()})


def test_small_study(small_study):
    s = small_study
    assert s["n_total"] == 3 and [p["name"] for p in s["points"]][0] == "paper"
    paper = s["points"][0]
    assert paper["walks"] and paper["spectral_radius"] == pytest.approx(0.7285, abs=1e-4)
    assert paper["push_Nm"] > 0
    assert set(s["spearman"]) == {"frozen_margin", "spectral_radius", "gsn"}


def test_figures_render(small_study):
    rep = {"paper": gain_set_report(SurfaceGains.paper(), steps=5, pushes=False)}
    fig = plot_multipliers(rep)
    assert len(fig.axes) == 2
    fig = plot_robustness_correlation(small_study)
    assert len(fig.axes) == 3
