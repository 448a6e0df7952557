"""The walk's animation (workbench.plots.animate, `workbench animate`): a real multi-frame GIF of the expected frames
and size, a stick figure drawn where the model's forward kinematics puts the robot (read back from the artists), the
stance foot on rough ground's footholds, the push marked while it acts, and bad input as one line, exit 2."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from workbench.cli import main
from workbench.core.errors import ParameterError
from workbench.model.control import SurfaceGains
from workbench.plots import animate as anim_mod
from workbench.plots.animate import MissingToolError, WalkAnimation, animate_walk
from workbench.walk.options import Disturbance, Ground, PushParams


@pytest.fixture(scope="module")
def walk(walker):
    result = walker.walk(2)
    assert result.success, result.message
    return result


def test_gif_has_the_frames_and_size_asked_for(walk, tmp_path):
    path = animate_walk(walk, tmp_path / "walk.gif", fps=10, speed=2.0, dpi=40, figsize=(4.0, 2.0))
    span = walk.t[-1] - walk.t[0]
    expected = int(np.floor(span / 0.2 + 1e-9)) + 1  # a frame every speed / fps = 0.2 s of walk
    with Image.open(path) as im:
        assert im.format == "GIF" and im.size == (160, 80)
        assert im.n_frames == expected == 5
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("L"), dtype=float))
    assert all(np.abs(a - b).mean() > 0 for a, b in zip(frames, frames[1:]))  # the robot moves
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk.gif"]  # no temporary file left


def test_stick_figure_is_drawn_at_the_model_kinematics(walk, walker):
    a = WalkAnimation(walk, walker.plant, fps=20)
    for frame in (0, a.n_frames // 2, a.n_frames - 1):
        stance, swing, torso = a.draw(frame)[:3]
        i = a.samples[frame]
        foot = np.array(walker.plant.swing_foot(q=walk.q[i], dq=walk.dq[i])["p"]).ravel()
        np.testing.assert_allclose(stance.get_xydata()[0], [walk.stance_x[i], 0.0], atol=1e-12)
        np.testing.assert_allclose(swing.get_xydata()[-1], [walk.stance_x[i] + foot[0], foot[1]], atol=1e-12)
        np.testing.assert_allclose(swing.get_xydata()[0], stance.get_xydata()[-1])  # both legs meet at the hip
        np.testing.assert_allclose(torso.get_xydata()[0], stance.get_xydata()[-1])
        assert a.frame_times[frame] - a.every < walk.t[i] <= a.frame_times[frame] + 1e-12
        xlim, ylim = a.ax.get_xlim(), a.ax.get_ylim()
        assert xlim[0] < stance.get_xydata()[-1][0] < xlim[1]  # the view follows the hip
    # equal scale: the data's aspect over the box's is 1
    w, h = a.fig.get_size_inches()
    pos = a.ax.get_position()
    scale = ((xlim[1] - xlim[0]) / (pos.width * w)) / ((ylim[1] - ylim[0]) / (pos.height * h))
    assert scale == pytest.approx(1.0, rel=1e-9)


def test_rough_ground_and_the_push_are_drawn(pinned_walker):
    push = PushParams(torque=250.0, duration=0.02, step=2, start=0.10)
    rough = pinned_walker.walk(3, SurfaceGains.paper(F0=1500.0), push,
                               disturbance=Disturbance(ground=Ground.step(at=2, rise=0.005)))
    assert rough.steps_completed >= 2, rough.message
    a = WalkAnimation(rough, fps=50)
    marked = np.flatnonzero(a.couples != 0)
    assert marked.size >= 1 and np.all(a.couples[marked] == 250.0)
    artists = a.draw(int(marked[0]))
    assert a.push_arrow.get_visible() and "250 N m" in a.push_label.get_text()
    assert artists[2].get_color() == anim_mod.PUSH_COLOR  # the torso red while pushed
    a.draw(0)
    assert not a.push_arrow.get_visible()
    third = np.flatnonzero(rough.step[a.samples] == 3)
    if third.size:  # standing on the raised foothold
        stance = a.draw(int(third[0]))[0]
        assert stance.get_xydata()[0][1] == pytest.approx(0.005, abs=1e-12)


def test_bad_options_are_refused(walk, tmp_path, monkeypatch):
    with pytest.raises(ParameterError, match="speed.*every"):
        WalkAnimation(walk, speed=1.0, every=0.1)
    with pytest.raises(ParameterError, match=r"steps\[1\]"):
        WalkAnimation(walk, steps=(1, 9))
    with pytest.raises(ParameterError, match="suffix"):
        animate_walk(walk, tmp_path / "walk.avi")
    monkeypatch.setattr(anim_mod.shutil, "which", lambda name: None)
    with pytest.raises(MissingToolError, match="ffmpeg"):
        animate_walk(walk, tmp_path / "walk.mp4")
    assert not list(tmp_path.iterdir())


def test_cli_animates_a_saved_walk_and_refuses_bad_input_in_one_line(walk, tmp_path, capsys):
    saved = walk.save(tmp_path / "walk.npz")
    out = tmp_path / "anim" / "w.gif"
    assert main(["animate", str(saved), "--out", str(out), "--fps", "5", "--dpi", "30"]) == 0
    with Image.open(out) as im:
        assert im.n_frames == int(np.floor((walk.t[-1] - walk.t[0]) * 5 + 1e-9)) + 1
    capsys.readouterr()
    for args in (["animate", str(tmp_path / "missing.npz")],
                 ["animate", str(saved), "--out", str(tmp_path / "w.avi")],
                 ["animate", str(tmp_path / "anim" / "w.gif")]):  # not a walk
        assert main(args) == 2, args
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1 and err[0].startswith("workbench: error: "), err
    assert not (tmp_path / "w.avi").exists()
