"""A walk you can watch: the stick figure over time as a GIF (Pillow) or an MP4 (ffmpeg), from any ``WalkResult``.

Built on the result's fields only (``t``, ``step``, ``q``, ``stance_x``, ``stance_y``, ``grf``, ``couple`` and the
step records), so a walk of either workbench engine, or of another engine that saves a ``WalkResult`` with the same
fields, animates the same way; the poses come from the model's forward kinematics (``plots.walk.pose_points``, the
stills' own drawing code). Each frame shows the stick figure (stance leg dotted), the stance foot, the ground (on rough
ground the footholds' treads at their heights), the ground force as an arrow at the stance foot, the push as a
curved arrow over the torso with its couple while it acts (the torso red), and the time and the step. The view
follows the hip at equal scale on both axes. ``WalkAnimation`` holds the figure and its artists (``draw(frame)``
moves them; ``animation()`` is the ``matplotlib.animation.FuncAnimation``); ``animate_walk`` writes the file,
atomically.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.patches import FancyArrowPatch

from workbench.core.errors import ParameterError, WorkbenchError
from workbench.core.progress import notify
from workbench.core.validate import check_int, check_real
from workbench.plots.figure import new_figure
from workbench.plots.walk import PUSH_COLOR, draw_pose, pose_points, set_pose

if TYPE_CHECKING:
    from workbench.model.biped import Biped
    from workbench.walk.results import WalkResult

__all__ = ["WalkAnimation", "animate_walk", "walk_biped", "MissingToolError", "FORMATS", "GRF_SCALE"]

#: The output formats by suffix, and the matplotlib writer of each.
FORMATS = {".gif": "pillow", ".mp4": "ffmpeg"}
#: Length of the ground-force arrow per newton (m/N): the robot's weight, 785 N, is 0.39 m.
GRF_SCALE = 5e-4
#: Most frames one animation draws (at 25 fps, 40 minutes of video).
MAX_FRAMES = 60_000
_LEG_COLOR = "#1f3b73"


class MissingToolError(WorkbenchError, RuntimeError):
    """A tool the output format needs is not installed (ffmpeg for an MP4)."""


def walk_biped(result: WalkResult) -> Biped:
    """The robot a walk was walked with: ``meta["plant"]``'s parameters (Table I's when the walk does not say).

    Parameters
    ----------
    result : WalkResult
        The walk.

    Returns
    -------
    Biped
        Its model, for the poses' kinematics.
    """
    from workbench.model.biped import Biped
    from workbench.model.params import BipedParams, from_dict

    plant = result.meta.get("plant") if isinstance(result.meta, dict) else None
    return Biped(from_dict(BipedParams, plant, "the walk's meta['plant']") if plant else BipedParams.paper())


def _footholds(result: WalkResult) -> tuple[np.ndarray, np.ndarray]:
    """World x and height of every foothold the walk stood on or landed on (the first stance foot, each touchdown)."""
    x = np.concatenate([[float(result.stance_x[0]) if result.t.size else 0.0],
                        float(result.stance_x[0]) + np.cumsum(result.steps.step_length)])
    rise = np.asarray(result.meta.get("ground") or [], dtype=float) if isinstance(result.meta, dict) else np.zeros(0)
    heights = np.concatenate([[0.0], np.cumsum(rise)])
    y = heights[np.minimum(np.arange(len(x)), len(heights) - 1)]
    return x, y


class WalkAnimation:
    """The stick figure of a walk over time: one figure, its artists, and the frames' samples.

    Frames are ``every`` seconds of walk time apart (default ``speed / fps``: ``speed`` walk seconds per second of
    video), each drawing the last sample at or before its time.

    Parameters
    ----------
    result : WalkResult
        The walk (with samples: a walk run with ``DriverOptions(samples=False)`` has none).
    biped : Biped, optional
        The robot for the kinematics (default: ``walk_biped(result)``).
    fps : float
        Frames per second of the video (> 0, <= 100).
    speed : float
        Walk seconds per video second (> 0): 1 is real time, 0.5 slow motion.
    every : float, optional
        Walk seconds between frames (> 0); default ``speed / fps``. Give ``speed`` or ``every``, not both.
    steps : tuple of int, optional
        (first, last) steps drawn, 1-based and inclusive (default: the whole walk).
    dpi : float
        Pixels per inch of the frames.
    figsize : tuple of float
        The frame's size (inches).
    title : str
        The axes' title (default: the walk's status and steps).

    Attributes
    ----------
    result, biped, fps, dpi
        As given (``biped`` filled in).
    every : float
        Walk seconds between frames.
    steps : tuple of int
        (first, last) steps drawn, defaults filled in.
    frame_times : numpy.ndarray
        Each frame's walk time (s).
    samples : numpy.ndarray
        Each frame's sample index into the result's series.
    couples : numpy.ndarray
        The push each frame marks (N m): the largest couple of the samples since the frame before, so a push
        shorter than the frames' spacing is marked too.
    points : numpy.ndarray
        (frames, 6, 2) the poses drawn (``plots.walk.pose_points``).
    fig, ax : matplotlib.figure.Figure, matplotlib.axes.Axes
        The figure (outside pyplot) and its axes.
    lines : tuple of matplotlib.lines.Line2D
        The stick figure's (stance leg, swing leg, torso) (``plots.walk.draw_pose``).
    stance_marker, grf_arrow, push_arrow, push_label, clock : matplotlib artists
        The stance foot, the ground-force arrow, the push's arrow and its couple, the time and step.

    Raises
    ------
    ParameterError
        A walk without samples, a ``steps`` range not in it, a rate, speed or size out of range, both ``speed``
        and ``every``, or more than ``MAX_FRAMES`` frames.

    Examples
    --------
    >>> from workbench.walk.walker import simulate
    >>> anim = WalkAnimation(simulate(2), fps=10, speed=1.0)
    >>> anim.n_frames                     # 0.9 s of walk at 10 frames per second
    9
    >>> feet = anim.draw(3)[1].get_xydata()[-1]  # the swing leg's last point, the swing foot, in frame 3
    >>> bool(abs(feet[0] - anim.points[3, 4, 0]) < 1e-12)
    True
    """

    def __init__(self, result: WalkResult, biped: Biped | None = None, *, fps: float = 25.0, speed: float | None = None,
                 every: float | None = None, steps: tuple[int, int] | None = None, dpi: float = 100.0,
                 figsize: tuple[float, float] = (7.2, 3.6), title: str = ""):
        self.fps = check_real("fps", fps, 0, 100, lo_open=True, unit="frames/s")
        if speed is not None and every is not None:
            raise ParameterError(f"give `speed` or `every`, not both (got speed={speed!r}, every={every!r})")
        if every is None:
            speed = 1.0 if speed is None else check_real("speed", speed, 0, lo_open=True, unit="walk s per video s")
            every = speed / self.fps
        self.every = check_real("every", every, 0, lo_open=True, unit="s")
        self.dpi = check_real("dpi", dpi, 10, 600, unit="dots/inch")
        if not result.t.size:
            raise ParameterError("the walk has no samples to draw (walked with DriverOptions(samples=False)?)")
        self.result = result
        self.biped = biped or walk_biped(result)
        last_step = int(result.step.max())
        first, last = (1, last_step) if steps is None else steps
        first = check_int("steps[0]", first, 1, last_step, limit="the walk's steps")
        last = check_int("steps[1]", last, first, last_step, limit="steps[0], the walk's last step")
        idx = np.flatnonzero((result.step >= first) & (result.step <= last))
        t = result.t[idx]
        n = int(np.floor((t[-1] - t[0]) / self.every + 1e-9)) + 1
        if n > MAX_FRAMES:
            raise ParameterError(f"{n} frames (walk {t[-1] - t[0]:.3g} s every {self.every:.3g} s) exceed "
                                 f"MAX_FRAMES = {MAX_FRAMES}; raise `speed` or `every`, or draw fewer `steps`")
        self.steps = (first, last)
        self.frame_times = t[0] + self.every * np.arange(n)
        self.samples = idx[np.clip(np.searchsorted(t, self.frame_times + 1e-12, side="right") - 1, 0, len(idx) - 1)]
        # the push each frame shows: the largest couple since the frame before, so a push shorter than a frame's
        # spacing is still marked in one frame
        span = np.split(np.abs(result.couple[idx[0]:self.samples[-1] + 1]), self.samples[1:] - idx[0])
        where = [int(np.argmax(c)) for c in span]
        starts = np.concatenate([[idx[0]], self.samples[1:]])
        self.couples = result.couple[starts + np.array(where, dtype=int)]
        self.points = pose_points(self.biped, result.q[self.samples], result.stance_x[self.samples],
                                  result.stance_y[self.samples])
        self.fig, self.ax = new_figure(figsize=figsize)
        self._setup(title)

    @property
    def n_frames(self) -> int:
        """How many frames the animation has."""
        return len(self.frame_times)

    def _setup(self, title: str) -> None:
        ax, r = self.ax, self.result
        x_f, y_f = _footholds(r)
        x0, x1 = float(self.points[:, :, 0].min()) - 2.0, float(self.points[:, :, 0].max()) + 2.0
        if not np.any(y_f):
            ax.fill_between([x0, x1], [0, 0], [-0.06, -0.06], color="0.85", lw=0, zorder=0)
            ax.plot([x0, x1], [0, 0], color="k", lw=1.0, zorder=1)
        else:  # treads centred on the footholds, risers halfway between them
            mid = np.concatenate([[x0], 0.5 * (x_f[1:] + x_f[:-1]), [x1]])
            gx, gy = np.repeat(mid, 2)[1:-1], np.repeat(y_f, 2)
            ax.fill_between(gx, gy, float(y_f.min()) - 0.06, color="0.85", lw=0, zorder=0)
            ax.plot(gx, gy, color="k", lw=1.0, zorder=1)
        self.lines = draw_pose(ax, self.points[0], _LEG_COLOR, lw=2.0)
        self.stance_marker, = ax.plot([], [], "^", color="k", ms=7, zorder=4, label="stance foot")
        self.grf_arrow = FancyArrowPatch((0, 0), (0, 0), arrowstyle="-|>", mutation_scale=10, color="tab:green",
                                         lw=1.5, zorder=3)
        ax.add_patch(self.grf_arrow)
        self.push_arrow = FancyArrowPatch((0, 0), (0, 0), arrowstyle="-|>", mutation_scale=12, color=PUSH_COLOR,
                                          lw=2.0, zorder=5, visible=False)
        ax.add_patch(self.push_arrow)
        self.push_label = ax.text(0, 0, "", color=PUSH_COLOR, fontsize=9, ha="center", va="bottom", zorder=5)
        self.clock = ax.text(0.01, 0.97, "", transform=ax.transAxes, va="top", fontsize=9, family="monospace")
        ax.text(0.99, 0.97, f"stance leg dotted; arrow: ground force ({1000 * GRF_SCALE:.1f} m per kN)",
                transform=ax.transAxes, va="top", ha="right", fontsize=7, color="0.3")
        top = float(self.points[:, :, 1].max())
        ax.set_ylim(float(min(y_f.min(), self.points[:, :, 1].min())) - 0.1, top + 0.4)  # room for the push
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        total = r.steps_completed + (0 if r.success else 1)
        ax.set_title(title or f"{total} step{'s' if total != 1 else ''} ({r.status}), steps {self.steps[0]}-"
                              f"{self.steps[1]} drawn", fontsize=10)
        # the axes' box placed by hand, and the x window sized to it: the same scale on both axes in every frame
        w, h = self.fig.get_size_inches()
        lines = 1 + ax.get_title().count("\n")  # room for a title of several lines
        left, right, bottom, top_margin = 0.65 / w, 0.15 / w, 0.5 / h, (0.2 + 0.17 * lines) / h
        ax.set_position([left, bottom, 1 - left - right, 1 - bottom - top_margin])
        box = ((1 - left - right) * w) / ((1 - bottom - top_margin) * h)
        self._half_width = 0.5 * (ax.get_ylim()[1] - ax.get_ylim()[0]) * box

    def draw(self, frame: int) -> list:
        """Move the artists to one frame.

        Parameters
        ----------
        frame : int
            The frame (0 to ``n_frames - 1``).

        Returns
        -------
        list
            The artists changed: the stick figure's three lines first (stance leg, swing leg, torso), then the
            stance foot, the ground-force arrow, the push's arrow and label, the clock.
        """
        r, p, i = self.result, self.points[frame], int(self.samples[frame])
        couple = float(self.couples[frame])
        pushed = couple != 0.0
        set_pose(self.lines, p, _LEG_COLOR, pushed)
        foot = p[0]
        self.stance_marker.set_data([foot[0]], [foot[1]])
        fx, fy = (float(v) for v in r.grf[i])
        self.grf_arrow.set_positions((foot[0], foot[1]), (foot[0] + GRF_SCALE * fx, foot[1] + GRF_SCALE * fy))
        self.push_arrow.set_visible(pushed)
        self.push_label.set_visible(pushed)
        if pushed:  # an arc over the torso's top, in the sense the couple turns it (+: pitching forward)
            top, sense = p[5], np.sign(couple)
            a, b = (top[0] - 0.12, top[1] + 0.04), (top[0] + 0.12, top[1] + 0.04)
            self.push_arrow.set_positions(*((a, b) if sense > 0 else (b, a)))
            self.push_arrow.set_connectionstyle(f"arc3,rad={-0.5 * sense}")
            self.push_label.set_position((top[0], top[1] + 0.12))
            self.push_label.set_text(f"push {couple:.0f} N m")
        self.clock.set_text(f"t = {r.t[i]:6.3f} s   step {int(r.step[i])}")
        hip_x = p[2, 0]
        self.ax.set_xlim(hip_x - self._half_width, hip_x + self._half_width)
        return [*self.lines, self.stance_marker, self.grf_arrow, self.push_arrow, self.push_label, self.clock]

    def animation(self):
        """The ``matplotlib.animation.FuncAnimation`` of the frames (``to_jshtml()`` shows it in a notebook).

        Returns
        -------
        matplotlib.animation.FuncAnimation
            ``draw`` over every frame, at ``1000 / fps`` ms each.
        """
        from matplotlib.animation import FuncAnimation

        return FuncAnimation(self.fig, self.draw, frames=self.n_frames, interval=1000.0 / self.fps, blit=False,
                             repeat=False)

    def save(self, path: str | Path, progress=None) -> Path:
        """Write the animation to ``path`` atomically: a ``.gif`` (Pillow) or an ``.mp4`` (ffmpeg).

        Parameters
        ----------
        path : str or pathlib.Path
            The file; its suffix picks the format (``FORMATS``).
        progress : callable, optional
            A ``workbench.core.progress`` callback, told about every tenth of the frames.

        Returns
        -------
        pathlib.Path
            ``path``.

        Raises
        ------
        ParameterError
            A suffix not in ``FORMATS``.
        MissingToolError
            An MP4 without ffmpeg on the PATH.
        """
        from matplotlib.animation import FFMpegWriter, PillowWriter

        from workbench.core.fileio import atomic_path

        path = Path(path)
        writer_name = output_format(path)
        if writer_name == "ffmpeg":
            writer = FFMpegWriter(fps=self.fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
        else:
            writer = PillowWriter(fps=self.fps)
        n, tenth = self.n_frames, max(1, self.n_frames // 10)

        def report(i, total):
            if (i + 1) % tenth == 0 or i + 1 == total:
                notify(progress, f"frame {i + 1}/{total}", i + 1, total)

        with atomic_path(path) as tmp:
            self.animation().save(str(tmp), writer=writer, dpi=self.dpi, progress_callback=report)
        notify(progress, f"wrote {path} ({n} frames, {path.stat().st_size / 1e6:.2f} MB)", n, n)
        return path


def output_format(path: str | Path) -> str:
    """The matplotlib writer an output file needs, checked: ``"pillow"`` for a GIF, ``"ffmpeg"`` for an MP4.

    Parameters
    ----------
    path : str or pathlib.Path
        The output file.

    Returns
    -------
    str
        The writer's name (``FORMATS``).

    Raises
    ------
    ParameterError
        A suffix not in ``FORMATS``.
    MissingToolError
        An MP4 without ffmpeg on the PATH.
    """
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ParameterError(f"`out`={str(path)!r}: the suffix {suffix or '(none)'!r} is not one of "
                             f"{sorted(FORMATS)} (a GIF or an MP4)")
    if FORMATS[suffix] == "ffmpeg" and shutil.which("ffmpeg") is None:
        raise MissingToolError(f"`out`={str(path)!r}: an MP4 needs ffmpeg, which is not on the PATH (install it, "
                               "or write a .gif)")
    return FORMATS[suffix]


def animate_walk(result: WalkResult, path: str | Path, biped: Biped | None = None, *, progress=None,
                 **options) -> Path:
    """Animate a walk into ``path`` (a ``.gif`` or an ``.mp4``), written atomically.

    Parameters
    ----------
    result : WalkResult
        The walk (of any engine).
    path : str or pathlib.Path
        The output file; its suffix picks the format.
    biped : Biped, optional
        The robot (default: ``walk_biped(result)``).
    progress : callable, optional
        A ``workbench.core.progress`` callback.
    **options
        ``WalkAnimation``'s: ``fps``, ``speed``, ``every``, ``steps``, ``dpi``, ``figsize``, ``title``.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    output_format(path)  # a bad suffix or a missing tool before any drawing
    return WalkAnimation(result, biped, **options).save(path, progress)
