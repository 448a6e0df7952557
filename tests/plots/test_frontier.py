"""The push instruments' figures (``plots.frontier``) on small real results: what each panel draws is the result's
own numbers (the weakest onset per limit, a line per torque limit, a marker per walk coloured by what binds)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from workbench.analysis.push_limits import push_check, push_frontier
from workbench.core.errors import ParameterError
from workbench.plots.frontier import BINDING_COLORS, plot_frontier, plot_push_check


@pytest.fixture(scope="module")
def frontier(walker):
    return push_frontier(walker, None, onsets=[0.0, 0.2, 0.4], magnitudes=[0, 25, 50], torque_limits=[300, 600],
                         settle_steps=3)


@pytest.fixture(scope="module")
def checks(walker, pinned_walker):
    return {"point foot": push_check(walker, None, onsets=[0.1, 0.3], torque=50.0, settle_steps=3),
            "pinned": push_check(pinned_walker, None, onsets=[0.1, 0.3], torque=50.0, settle_steps=3)}


def test_plot_frontier_draws_the_weakest_onset_and_a_line_per_limit(frontier):
    fig = plot_frontier({"paper": frontier, "again": frontier}, target=700.0)
    assert isinstance(fig, Figure)
    a, b, c = fig.axes[:3]
    # (a): the weakest frontier per limit (0 drawn at the log axis' floor), the target as a horizontal line
    lines = [ln for ln in a.get_lines() if ln.get_label() in ("paper (point foot)", "again (point foot)")]
    assert len(lines) == 2
    np.testing.assert_array_equal(lines[0].get_xdata(), frontier.torque_limits)
    np.testing.assert_array_equal(lines[0].get_ydata(), np.maximum(frontier.weakest_by_limit, 10.0))
    assert any(np.all(np.asarray(ln.get_ydata()) == 700.0) for ln in a.get_lines())
    # (b), (c): a line per torque limit over the onsets, forward and backward
    for axis, j in ((b, 0), (c, 1)):
        curves = [ln for ln in axis.get_lines() if ln.get_linestyle() == "-" and len(ln.get_xdata()) == 3]
        assert len(curves) == frontier.torque_limits.size
        got = sorted(tuple(ln.get_ydata()) for ln in curves)
        assert got == sorted(tuple(frontier.frontier[k, :, j]) for k in range(frontier.torque_limits.size))


def test_plot_push_check_marks_every_walk(checks):
    fig = plot_push_check(checks)
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    for ax, c in zip(fig.axes, checks.values()):
        markers = [ln for ln in ax.get_lines() if ln.get_marker() in ("o", "X")]
        assert len(markers) == c.walks
        assert sum(ln.get_marker() == "o" for ln in markers) == int(c.recovered.sum())
        colors = {ln.get_color() for ln in markers}
        assert colors <= {BINDING_COLORS.get(str(b), "#000000") for b in c.binding.ravel()}


def test_empty_input_is_refused():
    with pytest.raises(ParameterError, match="frontiers"):
        plot_frontier({})
    with pytest.raises(ParameterError, match="checks"):
        plot_push_check({})
