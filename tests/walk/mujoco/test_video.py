"""The walk as a GIF: frames at the asked rate of walk time, from MuJoCo's offscreen renderer (skipped where EGL
cannot open), and only GIFs."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.walk.mujoco.video import GifRecorder, RenderingUnavailable, set_offscreen_backend

pytest.importorskip("mujoco", reason="the MuJoCo engine needs the `mujoco` extra: pip install -e '.[mujoco]'")


def test_one_step_as_a_gif(tmp_path):
    from PIL import Image

    from workbench.walk.mujoco.loop import MujocoWalk

    rec = GifRecorder(tmp_path / "walk.gif", fps=20, width=96, height=64)
    try:
        r = MujocoWalk().walk(steps=1, frames=rec)
    except RenderingUnavailable as exc:
        pytest.skip(f"no offscreen rendering here: {exc}")
    finally:
        rec.close()
    assert r.status == "completed"
    assert len(rec.frames) == int(np.floor(r.t[-1] * 20)) + 1  # one frame each 1/fps of walk time, from t = 0
    path = rec.save()
    with Image.open(path) as gif:
        assert gif.n_frames == len(rec.frames) and gif.size == (96, 64)
        first = np.asarray(gif.convert("RGB"))
        gif.seek(gif.n_frames - 1)
        assert np.abs(np.asarray(gif.convert("RGB")).astype(int) - first).sum() > 0  # the robot moved


def test_the_backend_is_kept_when_chosen(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    assert set_offscreen_backend() == "osmesa"
    monkeypatch.delenv("MUJOCO_GL")
    assert set_offscreen_backend() == "egl"


def test_only_gifs(tmp_path):
    with pytest.raises(RenderingUnavailable, match="GIF"):
        GifRecorder(tmp_path / "walk.mp4")
    with pytest.raises(RenderingUnavailable, match="first frame"):
        GifRecorder(tmp_path / "walk.gif").save()
