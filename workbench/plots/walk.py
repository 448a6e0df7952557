"""The paper's figures of walks (Figs 3-10) from walk results. Plots take results, not models (plus a ``Biped`` for
the stick figures' kinematics). Each function returns a matplotlib ``Figure`` made outside pyplot (``new_figure``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib import colormaps

from workbench.core.errors import ParameterError
from workbench.core.layout import Q0
from workbench.plots.figure import new_figure

if TYPE_CHECKING:
    from workbench.model.biped import Biped
    from workbench.walk.results import WalkResult

__all__ = ["stick_figure", "phase_plots", "torso_plots", "torque_plots", "grf_plots", "reaching_plots",
           "push_torso_plot", "pose_points", "draw_pose", "set_pose"]

_JOINTS = ("q1 stance knee", "q2 stance hip", "q3 swing hip", "q4 swing knee")


def _broken(step: np.ndarray, *arrays):
    """Copies of ``arrays`` with a NaN row between steps, so lines are not drawn across the impacts."""
    cut = np.flatnonzero(np.diff(step) != 0) + 1
    return [np.insert(np.asarray(a, dtype=float), cut, np.nan, axis=0) for a in arrays]


def pose_points(biped: Biped, q: np.ndarray, stance_x: np.ndarray, stance_y: np.ndarray | None = None):
    """The stick figure's joints in the world, by the model's forward kinematics (``Biped.kinematics``).

    Parameters
    ----------
    biped : Biped
        The robot (its link lengths).
    q : numpy.ndarray
        (n, 5) the configurations, each in its step's labelling (rad).
    stance_x : numpy.ndarray
        (n,) world x of each pose's stance foot (m).
    stance_y : numpy.ndarray, optional
        (n,) world height of each pose's stance foot (m; rough ground); default 0.

    Returns
    -------
    numpy.ndarray
        (n, 6, 2) world (x, y) of the stance foot, stance knee, hip, swing knee, swing foot and torso top (m).
    """
    q = np.asarray(q, dtype=float).reshape(-1, 5)
    n = len(q)
    kn_st, hip, kn_sw, ft_sw, top, _, _ = (np.array(v) for v in biped.kinematics.map(n)(q.T))
    pts = np.stack([np.zeros((2, n)), kn_st, hip, kn_sw, ft_sw, top], axis=1).transpose(2, 1, 0)
    pts[:, :, 0] += np.asarray(stance_x, dtype=float).reshape(n, 1)
    if stance_y is not None:
        pts[:, :, 1] += np.asarray(stance_y, dtype=float).reshape(n, 1)
    return pts


#: The torso's colour while a push acts on it.
PUSH_COLOR = "crimson"


def draw_pose(ax, points: np.ndarray, color, lw: float = 1.2, pushed: bool = False) -> tuple:
    """One pose of the stick figure: the stance leg dotted, the swing leg solid, the torso thicker.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where to draw.
    points : numpy.ndarray
        (6, 2) one pose of :func:`pose_points`.
    color : color
        The legs' colour (and the torso's, when not pushed).
    lw : float
        The legs' line width (the torso's is 0.8 wider).
    pushed : bool
        Draw the torso in ``PUSH_COLOR`` (a push acts on it).

    Returns
    -------
    tuple of matplotlib.lines.Line2D
        (stance leg, swing leg, torso), for :func:`set_pose`.
    """
    stance, = ax.plot([], [], ":", color=color, lw=lw)
    swing, = ax.plot([], [], "-", color=color, lw=lw)
    torso, = ax.plot([], [], "-", color=color, lw=lw + 0.8)
    lines = (stance, swing, torso)
    set_pose(lines, points, color, pushed)
    return lines


def set_pose(lines: tuple, points: np.ndarray, color=None, pushed: bool = False) -> None:
    """Move the lines of :func:`draw_pose` to another pose.

    Parameters
    ----------
    lines : tuple of matplotlib.lines.Line2D
        What :func:`draw_pose` returned.
    points : numpy.ndarray
        (6, 2) the pose.
    color : color, optional
        The legs' colour (None: as drawn).
    pushed : bool
        The torso in ``PUSH_COLOR``.
    """
    stance, swing, torso = lines
    stance.set_data(points[:3, 0], points[:3, 1])  # stance foot, knee, hip
    swing.set_data(points[2:5, 0], points[2:5, 1])  # hip, swing knee, swing foot
    torso.set_data(points[[2, 5], 0], points[[2, 5], 1])  # hip, torso top
    color = stance.get_color() if color is None else color
    torso.set_color(PUSH_COLOR if pushed else color)


def stick_figure(result: WalkResult, biped: Biped, steps, every: float = 0.05, title: str = "", mark_push=True):
    """Fig 3 / Fig 10: the biped every ``every`` seconds over the given steps; the stance leg dotted.

    Parameters
    ----------
    result : WalkResult
        The walk.
    biped : Biped
        The plant, for the kinematics of the poses.
    steps : iterable of int
        The steps (1-based) drawn.
    every : float
        Seconds between two poses.
    title : str
        The axes' title (default: the steps and ``every``).
    mark_push : bool
        Draw the poses during a push thicker, the torso red.

    Returns
    -------
    matplotlib.figure.Figure
        One axes, x and y in m, equal aspect.

    Raises
    ------
    ParameterError
        If none of ``steps`` is in the walk.
    """
    steps = list(steps)
    sel = np.isin(result.step, steps)
    idx = np.flatnonzero(sel)
    if idx.size == 0:
        raise ParameterError(f"`steps`={steps} not in this walk (1..{int(result.step.max(initial=0))})")
    times = result.t[idx]
    picks = [idx[0]]
    for i in idx[1:]:
        if result.t[i] - result.t[picks[-1]] >= every - 1e-9:
            picks.append(i)
    picks = np.array(picks)
    pts = pose_points(biped, result.q[picks], result.stance_x[picks])
    fig, ax = new_figure(figsize=(14, 4.2))
    cmap = colormaps["viridis"]
    for j, (i, p) in enumerate(zip(picks, pts)):
        pushed = bool(mark_push and result.couple[i] != 0)
        draw_pose(ax, p, cmap(j / max(len(picks) - 1, 1)), 2.2 if pushed else 1.2, pushed)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"steps {steps[0]}-{steps[-1]}, every {every * 1000:.0f} ms (stance leg dotted)")
    ax.text(0.01, 0.95, f"t = {times[0]:.2f}-{times[-1]:.2f} s", transform=ax.transAxes, va="top", fontsize=8)
    return fig


def phase_plots(result: WalkResult):
    """Fig 4: phase plots of q1..q4 over the whole walk (omega_i = dq_i); the last step highlighted.

    Parameters
    ----------
    result : WalkResult
        The walk.

    Returns
    -------
    matplotlib.figure.Figure
        Four axes (q1..q4), each with the whole walk (broken at the impacts) and the last step.
    """
    fig, axes = new_figure(2, 2, figsize=(9, 7))
    last = result.step == result.step.max()
    q, dq = _broken(result.step, result.q, result.dq)
    for i, ax in enumerate(axes.flat):
        ax.plot(q[:, i], dq[:, i], lw=0.4, color="tab:blue", label="all steps")
        ax.plot(result.q[last, i], result.dq[last, i], lw=1.2, color="tab:orange", label="last step")
        ax.set_xlabel(f"q{i + 1} (rad)")
        ax.set_ylabel(f"omega{i + 1} (rad/s)")
        ax.set_title(_JOINTS[i])
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Phase plots of the actuated coordinates, {result.steps_completed} steps")
    fig.tight_layout()
    return fig


def torso_plots(result: WalkResult, mean_deg: float | None = None):
    """Fig 5: torso angle history (a) and its phase plot (b).

    Parameters
    ----------
    result : WalkResult
        The walk.
    mean_deg : float, optional
        A mean torso angle (deg) drawn as a dashed line in (a), e.g. the summary's ``mean_torso_angle_deg``.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: q0 (deg) against t (s); omega0 (deg/s) against q0 (deg).
    """
    fig, (a, b) = new_figure(1, 2, figsize=(12, 4))
    a.plot(result.t, np.degrees(result.q[:, Q0]), lw=0.6)
    if mean_deg is not None:
        a.axhline(mean_deg, color="tab:red", ls="--", lw=1, label=f"mean over the last 20 steps {mean_deg:.2f} deg")
        a.legend(fontsize=8)
    a.set_xlabel("t (s)")
    a.set_ylabel("q0 (deg)")
    a.set_title("(a) torso angle")
    a.grid(alpha=0.3)
    q, dq = _broken(result.step, result.q, result.dq)
    b.plot(np.degrees(q[:, Q0]), np.degrees(dq[:, Q0]), lw=0.4)
    b.set_xlabel("q0 (deg)")
    b.set_ylabel("omega0 (deg/s)")
    b.set_title("(b) torso phase plot")
    b.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def torque_plots(result: WalkResult, steps: int = 10):
    """Fig 6: the four actuator torques over the first ``steps`` steps.

    Parameters
    ----------
    result : WalkResult
        The walk.
    steps : int
        The number of steps shown, from the first.

    Returns
    -------
    matplotlib.figure.Figure
        Four axes, tau1..tau4 (N m) against t (s).
    """
    sel = result.step <= steps
    fig, axes = new_figure(4, 1, figsize=(10, 8), sharex=True)
    names = ("tau1 stance knee", "tau2 stance hip", "tau3 swing hip", "tau4 swing knee")
    for i, ax in enumerate(axes):
        ax.plot(result.t[sel], result.tau[sel, i], lw=0.8)
        ax.set_ylabel(f"{names[i]}\n(N m)", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(f"Actuator torques, steps 1-{steps}")
    fig.tight_layout()
    return fig


def grf_plots(result: WalkResult, steps: int = 10):
    """Fig 7: horizontal (top) and vertical (bottom) ground reaction force, with the friction needed.

    Parameters
    ----------
    result : WalkResult
        The walk.
    steps : int
        Steps 1..``steps`` are drawn; the title's peaks and friction are over them.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes, F_x and F_y (N) against t (s); the title gives the peaks and max |F_x| / F_y.
    """
    sel = result.step <= steps
    fig, (a, b) = new_figure(2, 1, figsize=(10, 6), sharex=True)
    t, f = result.t[sel], result.grf[sel]
    a.plot(t, f[:, 0], lw=0.8)
    a.set_ylabel("F_x (N)")
    a.grid(alpha=0.3)
    b.plot(t, f[:, 1], lw=0.8)
    b.axhline(0, color="k", lw=0.6)
    b.set_ylabel("F_y (N)")
    b.set_xlabel("t (s)")
    b.grid(alpha=0.3)
    pos = f[:, 1] > 0
    mu = np.max(np.abs(f[pos, 0]) / f[pos, 1]) if pos.any() else np.nan
    a.set_title(f"Ground reaction force, steps 1-{steps}: peak |F_x| {np.abs(f[:, 0]).max():.0f} N, "
                f"F_y in [{f[:, 1].min():.0f}, {f[:, 1].max():.0f}] N, friction needed {mu:.2f}")
    fig.tight_layout()
    return fig


def reaching_plots(result: WalkResult, reference, steps=(2, 3), phi=None):
    """Fig 8: reaching and sliding phases in the given steps: phase plots against the reference (top) and the
    sliding variables with the boundary layer (bottom).

    Parameters
    ----------
    result : WalkResult
        The walk.
    reference : casadi.Function
        ``Gait.reference``, ``reference(t) -> (q_d, dq_d, ddq_d)``, drawn over the first step's duration.
    steps : tuple of int
        The steps (1-based) drawn.
    phi : sequence of float, optional
        The boundary layers (1/s), shaded in the bottom row.

    Returns
    -------
    matplotlib.figure.Figure
        2 x 4 axes: omega_i against q_i (top), s_i against t on a symlog scale (bottom).
    """
    sel = np.isin(result.step, steps)
    one = result.step == steps[0]
    ts = result.t_step[one]
    qd, dqd = (np.array(v).T for v in reference.map(int(one.sum()))(ts)[:2])
    fig, axes = new_figure(2, 4, figsize=(15, 6.5))
    for i in range(4):
        ax = axes[0, i]
        for k in steps:
            m = result.step[sel] == k
            ax.plot(result.q[sel][m, i], result.dq[sel][m, i], lw=1, label=f"step {k}")
        ax.plot(qd[:, i], dqd[:, i], "k--", lw=0.8, label=f"reference (step {steps[0]}'s duration)")
        ax.plot(result.q[sel][0, i], result.dq[sel][0, i], "ro", ms=4, label="after impact")
        ax.set_xlabel(f"q{i + 1} (rad)")
        ax.set_ylabel(f"omega{i + 1} (rad/s)")
        ax.grid(alpha=0.3)
        ax2 = axes[1, i]
        t_b, s_b = _broken(result.step[sel], result.t[sel], result.s[sel, i])
        ax2.plot(t_b, s_b, lw=0.8)
        if phi is not None:
            ax2.axhspan(-phi[i], phi[i], color="tab:green", alpha=0.3, label=f"boundary layer +-{phi[i]}")
            ax2.legend(fontsize=7)
        ax2.set_yscale("symlog", linthresh=0.01)
        ax2.set_xlabel("t (s)")
        ax2.set_ylabel(f"s{i + 1} (rad/s)")
        ax2.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"Reaching and sliding phases, steps {steps[0]}-{steps[-1]}")
    fig.tight_layout()
    return fig


def push_torso_plot(result: WalkResult, push, nominal_mean_deg: float | None = None):
    """Fig 9: torso angle over the push walk, the push interval shaded.

    Parameters
    ----------
    result : WalkResult
        The walk with the push.
    push : PushParams
        The push (its torque, duration and step label the shaded interval).
    nominal_mean_deg : float, optional
        The undisturbed walk's mean torso angle (deg), drawn dashed.

    Returns
    -------
    matplotlib.figure.Figure
        One axes, q0 (deg) against t (s).
    """
    fig, ax = new_figure(figsize=(11, 4))
    ax.plot(result.t, np.degrees(result.q[:, Q0]), lw=0.6)
    on = np.flatnonzero(result.couple != 0)
    if on.size:
        ax.axvspan(result.t[on[0]], result.t[on[-1]], color="crimson", alpha=0.3,
                   label=f"push {push.torque:.0f} N m, {push.duration * 1000:.0f} ms, step {push.step}")
    if nominal_mean_deg is not None:
        ax.axhline(nominal_mean_deg, color="k", ls="--", lw=0.8, label=f"undisturbed mean {nominal_mean_deg:.2f} deg")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("q0 (deg)")
    ax.set_title(f"Torso angle, {result.steps_completed}-step walk with a push ({result.status})")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig
