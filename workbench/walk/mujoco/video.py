"""A MuJoCo walk as a GIF: offscreen frames from MuJoCo's renderer (EGL, else OSMesa), written by Pillow.

MuJoCo picks its OpenGL back end from ``MUJOCO_GL`` when it is first imported; :func:`set_offscreen_backend` sets it
to ``egl`` unless the user chose one, so call it before anything imports ``mujoco``. On a machine without a display
EGL needs the GPU driver's (or Mesa's) libEGL; OSMesa needs libOSMesa. Where neither loads, :class:`GifRecorder`
raises ``RenderingUnavailable`` with MuJoCo's reason in one line.
"""

from __future__ import annotations

import os
from pathlib import Path

from workbench.core.errors import WorkbenchError
from workbench.core.validate import check_int, check_real

__all__ = ["GifRecorder", "RenderingUnavailable", "open_renderer", "set_offscreen_backend", "VIDEO_SUFFIXES"]

#: The video formats written.
VIDEO_SUFFIXES = (".gif",)


class RenderingUnavailable(WorkbenchError, RuntimeError):
    """MuJoCo cannot render offscreen here (no EGL or OSMesa library), or the video's format is not supported."""


def set_offscreen_backend(default: str = "egl") -> str:
    """Set ``MUJOCO_GL`` to ``default`` unless it is set already (before ``mujoco`` is imported).

    Parameters
    ----------
    default : str
        The back end: ``"egl"`` (default) or ``"osmesa"``.

    Returns
    -------
    str
        The back end in effect.
    """
    return os.environ.setdefault("MUJOCO_GL", default)


class GifRecorder:
    """Frames of a MuJoCo walk at a fixed rate, from the model's ``side`` camera, written as one GIF.

    Pass the recorder as ``MujocoWalk.walk(frames=...)``: called at the recorded samples, it renders a frame each
    1/``fps`` seconds of the walk's time. Frames are kept in memory as 8-bit palette images (``width * height``
    bytes each) until :meth:`save`.

    Parameters
    ----------
    path : str or pathlib.Path
        The GIF to write (``.gif``).
    fps : float
        Frames per second of walk time, and of playback (in (0, 100]): 25.
    width, height : int
        The frame's size (pixels, 16 to 640 by 16 to 480): 480 x 320.

    Attributes
    ----------
    path : pathlib.Path
        As given.
    fps : float
        As given, checked.
    width, height : int
        As given, checked.
    frames : list of PIL.Image.Image
        The frames so far.

    Raises
    ------
    RenderingUnavailable
        ``path`` is not a ``.gif``.
    """

    def __init__(self, path, fps: float = 25.0, width: int = 480, height: int = 320):
        self.path = Path(path)
        if self.path.suffix.lower() not in VIDEO_SUFFIXES:
            raise RenderingUnavailable(f"`--video`={str(path)!r}: the video is written as a GIF (Pillow); name it "
                                       f"with one of {list(VIDEO_SUFFIXES)}")
        self.fps = check_real("fps", fps, 0.0, 100.0, lo_open=True, unit="1/s")
        self.width = check_int("width", width, 16, 640)
        self.height = check_int("height", height, 16, 480)
        self.frames: list = []
        self._renderer = None
        self._next = 0.0

    def __call__(self, model, data, t: float) -> None:
        """Render a frame if one is due at walk time ``t``.

        Parameters
        ----------
        model, data : mujoco.MjModel, mujoco.MjData
            The walk's model and state.
        t : float
            The walk's time (s).
        """
        if t + 1e-12 < self._next:
            return
        if self._renderer is None:
            self._renderer = open_renderer(model, self.width, self.height)
        from PIL import Image

        self._renderer.update_scene(data, camera="side")
        self.frames.append(Image.fromarray(self._renderer.render()).quantize(colors=64))
        self._next += 1.0 / self.fps

    def save(self) -> Path:
        """Write the GIF atomically (``core.fileio.atomic_write_bytes``).

        Returns
        -------
        pathlib.Path
            The file written.

        Raises
        ------
        RenderingUnavailable
            No frame was rendered.
        """
        import io

        from workbench.core.fileio import atomic_write_bytes

        if not self.frames:
            raise RenderingUnavailable(f"`--video`={str(self.path)!r}: the walk ended before its first frame")
        buf = io.BytesIO()
        self.frames[0].save(buf, format="GIF", save_all=True, append_images=self.frames[1:],
                            duration=round(1000 / self.fps), loop=0)
        return atomic_write_bytes(self.path, buf.getvalue())

    def close(self) -> None:
        """Release the renderer's OpenGL context."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def open_renderer(model, width: int, height: int):
    """A ``mujoco.Renderer`` for ``model``, or ``RenderingUnavailable`` with the reason in one line.

    Parameters
    ----------
    model : mujoco.MjModel
        The model.
    width, height : int
        The frame's size (pixels).

    Returns
    -------
    mujoco.Renderer
        The renderer.
    """
    import mujoco

    try:
        return mujoco.Renderer(model, height, width)
    except Exception as exc:  # EGL / OSMesa missing: MuJoCo raises from its OpenGL binding
        reason = (str(exc).strip().splitlines() or [type(exc).__name__])[-1]
        raise RenderingUnavailable(f"MuJoCo cannot render offscreen with MUJOCO_GL="
                                   f"{os.environ.get('MUJOCO_GL', '(unset)')!r}: {reason}; install libEGL (or "
                                   f"libOSMesa and set MUJOCO_GL=osmesa), or leave out --video") from None
