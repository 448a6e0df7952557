"""The figures (workbench.plots) on a short real walk: each draws the walk's own numbers (torso angle in degrees, the
ground force, the torques, the sliding variables, the poses from the kinematics), save_figure writes a PNG that
reads back, and nothing depends on matplotlib's backend or a display (checked in fresh interpreters)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.image import imread

from workbench import plots
from workbench.model.control import SurfaceGains
from workbench.stability.frozen import hurwitz_along_reference, hurwitz_of_walk
from workbench.walk.options import PushParams

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: a push early in a short walk, small enough to recover from (the paper's 700 N m makes this biped fall)
PUSH = PushParams(torque=250.0, duration=0.02, step=2, start=0.10)


@pytest.fixture(scope="module")
def walk(walker):
    result = walker.walk(4)
    assert result.success, result.message
    return result


@pytest.fixture(scope="module")
def pushed(pinned_walker):
    result = pinned_walker.walk(6, SurfaceGains.paper(F0=1500.0), PUSH)
    assert result.success and np.any(result.couple != 0), "the push did not happen or the walk fell"
    return result


@pytest.fixture(scope="module")
def hurwitz(walk):
    return hurwitz_along_reference(samples=200), hurwitz_of_walk(walk)


@pytest.fixture(scope="module")
def figures(walk, walker, pushed, hurwitz):
    """One of every figure, as reproduce makes them (built once; the tests only read them)."""
    gains = SurfaceGains.paper()
    ref, hw = hurwitz
    return {
        "fig2_hurwitz": plots.plot_hurwitz_fig2(reference=ref, walk=hw),
        "fig3_stick_figure": plots.stick_figure(walk, walker.plant, [1, 2]),
        "fig4_phase_plots": plots.phase_plots(walk),
        "fig5_torso": plots.torso_plots(walk, 5.0),
        "fig6_torques": plots.torque_plots(walk),
        "fig7_grf": plots.grf_plots(walk),
        "fig8_reaching_sliding": plots.reaching_plots(walk, walker.gait.reference, (2, 3), gains.phi),
        "fig9_push_torso": plots.push_torso_plot(pushed, PUSH, 5.0),
        "fig10_push_stick_figure": plots.stick_figure(pushed, walker.plant, [1, 2, 3, 4]),
    }


def _data(line):
    return np.asarray(line.get_xdata(), dtype=float), np.asarray(line.get_ydata(), dtype=float)


def _without_breaks(a):
    """The values of a line drawn with NaN rows between steps (plots._broken), the NaNs removed."""
    return a[~np.isnan(a)]


def test_every_figure_is_a_figure_outside_pyplot(figures):
    for name, fig in figures.items():
        assert isinstance(fig, Figure), name
        assert fig.canvas.manager is None, f"{name} is registered with pyplot"
        assert fig.axes, f"{name} has no axes"


def test_torso_plot_draws_q0_in_degrees(figures, walk):
    a, b = figures["fig5_torso"].axes
    t, deg = _data(a.lines[0])
    np.testing.assert_array_equal(t, walk.t)
    np.testing.assert_allclose(deg, np.degrees(walk.q[:, 4]), rtol=0, atol=1e-12)
    assert 2.0 < np.mean(deg) < 8.0, "the torso should lean about 5 deg forward"
    assert _data(a.lines[1])[1][0] == 5.0, "the mean line is not at the given mean"
    q0, w0 = _data(b.lines[0])
    np.testing.assert_allclose(_without_breaks(q0), np.degrees(walk.q[:, 4]), atol=1e-12)
    np.testing.assert_allclose(_without_breaks(w0), np.degrees(walk.dq[:, 4]), atol=1e-12)
    assert np.isnan(q0).sum() == np.unique(walk.step).size - 1, "not one break at each impact"


def test_grf_plot_draws_the_ground_force(figures, walk):
    a, b = figures["fig7_grf"].axes
    np.testing.assert_array_equal(_data(a.lines[0])[1], walk.grf[:, 0])
    np.testing.assert_array_equal(_data(b.lines[0])[1], walk.grf[:, 1])
    np.testing.assert_array_equal(_data(b.lines[0])[0], walk.t)
    weight = (50.0 + 2 * (8.6 + 6.4)) * 9.81  # Table I: 80 kg
    assert 0.5 * weight < np.mean(walk.grf[:, 1]) < 1.5 * weight, "the stance foot does not carry the weight"
    mu = np.max(np.abs(walk.grf[:, 0]) / walk.grf[:, 1])
    assert f"friction needed {mu:.2f}" in a.get_title()


def test_torque_plot_draws_the_four_torques(figures, walk):
    axes = figures["fig6_torques"].axes
    assert len(axes) == 4
    for i, ax in enumerate(axes):
        t, tau = _data(ax.lines[0])
        np.testing.assert_array_equal(t, walk.t)
        np.testing.assert_array_equal(tau, walk.tau[:, i])


def test_phase_plots_draw_q_against_dq(figures, walk):
    axes = figures["fig4_phase_plots"].axes
    last = walk.step == walk.step.max()
    for i, ax in enumerate(axes):
        q, dq = _data(ax.lines[0])
        np.testing.assert_array_equal(_without_breaks(q), walk.q[:, i])
        np.testing.assert_array_equal(_without_breaks(dq), walk.dq[:, i])
        np.testing.assert_array_equal(_data(ax.lines[1])[0], walk.q[last, i])


def test_reaching_plots_draw_the_steps_the_reference_and_s(figures, walk, walker):
    fig = figures["fig8_reaching_sliding"]
    assert len(fig.axes) == 8
    top, bottom = fig.axes[:4], fig.axes[4:]
    for i in range(4):
        for line, k in zip(top[i].lines[:2], (2, 3)):
            np.testing.assert_array_equal(_data(line)[0], walk.q[walk.step == k, i])
        t_ref = walk.t_step[walk.step == 2]
        q_ref = np.array(walker.gait.reference.map(t_ref.size)(t_ref)[0]).T[:, i]
        np.testing.assert_allclose(_data(top[i].lines[2])[0], q_ref, atol=1e-12)
        sel = np.isin(walk.step, (2, 3))
        np.testing.assert_array_equal(_without_breaks(_data(bottom[i].lines[0])[1]), walk.s[sel, i])
        assert bottom[i].patches, "no boundary layer band"


def test_stick_figure_stands_on_the_stance_foot(figures, walk, walker):
    ax = figures["fig3_stick_figure"].axes[0]
    stance = [ln for ln in ax.lines if ln.get_linestyle() == ":"]
    assert len(stance) > 5, "too few poses"
    xs = {round(float(x), 9) for x in walk.stance_x[np.isin(walk.step, [1, 2])]}
    for ln in stance:
        x, y = _data(ln)
        assert y[0] == 0.0 and round(x[0], 9) in xs, "a stance leg does not start at a stance foot on the ground"
        assert 0.7 < y[2] < 0.85, f"hip height {y[2]:.3f} m is not a walking hip's"
    swing = [ln for ln in ax.lines if ln.get_linestyle() == "-" and len(ln.get_xdata()) == 3]
    assert len(swing) == len(stance)
    assert min(_data(ln)[1][2] for ln in swing) > -1e-3, "a swing foot is drawn below the ground"
    assert ax.get_aspect() == 1.0


def test_push_figures_show_the_push(figures, pushed):
    ax = figures["fig9_push_torso"].axes[0]
    np.testing.assert_allclose(_data(ax.lines[0])[1], np.degrees(pushed.q[:, 4]), atol=1e-12)
    on = pushed.t[pushed.couple != 0]
    (span,) = ax.patches
    x0, x1 = span.get_x(), span.get_x() + span.get_width()
    assert (x0, x1) == pytest.approx((on[0], on[-1])), "the shaded interval is not the push"
    red = [ln for ln in figures["fig10_push_stick_figure"].axes[0].lines if ln.get_color() == "crimson"]
    assert red, "the torso is not drawn red while pushed"


def test_hurwitz_figure_draws_h_against_q0(figures, hurwitz):
    ref, hw = hurwitz
    axes = figures["fig2_hurwitz"].axes
    assert len(axes) == 2
    walk_lines = [ln for ln in axes[0].lines if ln.get_color() == "tab:blue"]
    assert len(walk_lines) == len(np.unique(hw.step)), "one line per step"
    np.testing.assert_allclose(np.concatenate([_data(ln)[0] for ln in walk_lines]), np.degrees(hw.q0))
    np.testing.assert_allclose(np.concatenate([_data(ln)[1] for ln in walk_lines]), hw.h_scaled()[:, 0])
    ref_line = next(ln for ln in axes[1].lines if ln.get_linestyle() == "--")
    np.testing.assert_allclose(_data(ref_line)[1], ref.h_scaled()[:, 10])


def test_save_figure_writes_a_png_that_reads_back(figures, tmp_path):
    for name, fig in figures.items():
        path = plots.save_figure(fig, tmp_path / f"{name}.png")
        data = path.read_bytes()
        assert data[:8] == PNG_SIGNATURE, f"{name}: not a PNG"
        image = imread(path)
        assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 400, f"{name}: {image.shape}"
        assert image[..., :3].std() > 0.05, f"{name} is blank"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{n}.png" for n in figures), "temporary files left"
    fig, ax = plots.new_figure()
    ax.plot([0, 1])
    assert plots.save_figure(fig, tmp_path / "f.svg").read_bytes().lstrip().startswith(b"<?xml")


_HEADLESS = textwrap.dedent("""
    import json, sys
    import matplotlib
    before = matplotlib.rcParams._get_backend_or_none()
    from workbench import plots
    from workbench.walk.results import WalkResult
    walk = WalkResult.load(sys.argv[1])
    for i, fig in enumerate((plots.torso_plots(walk), plots.grf_plots(walk), plots.phase_plots(walk))):
        plots.save_figure(fig, f"{sys.argv[2]}/f{i}.png")
    print(json.dumps({"before": before, "after": matplotlib.rcParams._get_backend_or_none(),
                      "pyplot": "matplotlib.pyplot" in sys.modules}))
""")


@pytest.mark.parametrize("backend", [None, "TkAgg", "svg"])
def test_figures_need_no_display_and_keep_the_backend(walk, tmp_path, backend):
    """No MPLBACKEND (or an interactive one) and no DISPLAY: the figures are drawn and saved, pyplot is never
    imported and the backend the user chose is left as it was (no matplotlib.use at import)."""
    saved = walk.save(tmp_path / "walk")
    env = {k: v for k, v in os.environ.items() if k not in ("MPLBACKEND", "DISPLAY", "WAYLAND_DISPLAY")}
    if backend:
        env["MPLBACKEND"] = backend
    r = subprocess.run([sys.executable, "-c", _HEADLESS, str(saved), str(tmp_path)], env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert not out["pyplot"], "drawing imported pyplot"
    assert out["after"] == out["before"], f"the backend changed from {out['before']} to {out['after']}"
    if backend:
        assert out["after"].lower() == backend.lower()
    for i in range(3):
        assert (tmp_path / f"f{i}.png").read_bytes()[:8] == PNG_SIGNATURE
