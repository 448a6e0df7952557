"""The push instruments' figures (``analysis.push_limits``): the frontier of the largest push recovered within
limits against the torque limit, and the push check's verdict per onset and direction.

- :func:`plot_frontier`: (a) the largest push recovered at the weakest onset against the actuators' torque limit,
  one line per gain set, the target push as a horizontal line; (b, c) for the first set, the largest push against
  the onset, one line per torque limit, forward and backward pushes in two panels.
- :func:`plot_push_check`: one row per check (point foot, pinned, ...), a marker per onset and direction: a filled
  disc where the walk is recovered within limits, a cross coloured by what binds where it is not.
"""

from __future__ import annotations

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.colors import BoundaryNorm
from matplotlib.lines import Line2D

from workbench.plots.atlas import OUTCOME_COLORS
from workbench.plots.figure import new_figure

__all__ = ["BINDING_COLORS", "plot_frontier", "plot_push_check"]

#: A colour per verdict of a push walk (``analysis.push_limits``): recovered, a limit, the walk's status, the rest.
BINDING_COLORS = {"": "#2ca02c", "torque": "#1f77b4", "friction": "#e377c2", "grf_min": "#bcbd22",
                  "not recovered": "#17becf", "never acted": "#d9d9d9",
                  **{k: v for k, v in OUTCOME_COLORS.items() if k != "completed"}}
_BINDING_LABELS = {"": "recovered within limits", "torque": "|tau| above the limit",
                   "friction": "friction above mu", "grf_min": "F_y below its bound",
                   "not recovered": "within limits, not back on the cycle", "never acted": "push never acted"}
_SIGN = {1: "forward (+)", -1: "backward (-)"}


def _foot(result) -> str:
    return "stance foot pinned" if result.pinned else "point foot"


def _label(label: str, result) -> str:
    """``label``, with the foot added unless it names it."""
    return label if ("foot" in label or "pinned" in label) else f"{label} ({_foot(result)})"


#: line styles of the entries of panel (a), so that equal lines stay distinguishable
_STYLES = [("-", "o", 7.0, 3.0), ("--", "s", 5.0, 2.0), (":", "^", 4.0, 1.5), ("-.", "D", 3.0, 1.2)]


def plot_frontier(frontiers: dict, target: float = 700.0):
    """The frontier of pushes recovered within limits: the weakest onset per torque limit, and one set per onset.

    A frontier of 0 means either that only the zero push (the unpushed cycle) is recovered or that not even the
    cycle stays within the torque limit (``PushFrontier.count`` 0); the figure draws the latter as crosses on the
    axis.

    Parameters
    ----------
    frontiers : dict
        Label -> ``PushFrontier`` (e.g. one per gain set, or point foot and pinned); the first is drawn per onset.
    target : float
        The push the robot should recover from (N m; the paper's 700), a horizontal line.

    Returns
    -------
    matplotlib.figure.Figure
        (a) the largest push recovered at the weakest onset against the torque limit, one line per entry;
        (b), (c) the first entry's largest push against the onset, a line per torque limit (colour), forward and
        backward pushes.
    """
    if not frontiers:
        from workbench.core.errors import ParameterError

        raise ParameterError("`frontiers` is empty: give one or more label -> PushFrontier")
    fig, axes = new_figure(1, 3, figsize=(17.0, 5.4), squeeze=False)
    fig.set_layout_engine("constrained")
    ax, ax_f, ax_b = axes[0]
    first = next(iter(frontiers.values()))
    # log scale, a frontier of 0 drawn at FLOOR (its tick says 0): 0, 25 N m and the target all readable
    floor = 10.0
    for k, (label, f) in enumerate(frontiers.items()):
        ls, marker, ms, lw = _STYLES[k % len(_STYLES)]
        w = np.maximum(f.weakest_by_limit, floor)
        none = f.count.reshape(f.torque_limits.size, -1).min(axis=1) == 0  # not even the cycle within the limit
        ax.plot(f.torque_limits, w, ls=ls, marker=marker, ms=ms, lw=lw, color=f"C{k}", mec="k", mew=0.4,
                label=_label(label, f))
        ax.plot(f.torque_limits[none], w[none], "x", ms=9, mew=2.0, color=f"C{k}")
    ax.plot([], [], "x", ms=9, mew=2.0, color="0.3", label="x: not even the unpushed cycle within the limit")
    ax.axhline(target, color="k", ls="--", lw=1.0, label=f"target push {target:g} N m")
    step = f", grid {first.magnitudes[1] - first.magnitudes[0]:g} N m" if first.magnitudes.size > 1 else ""
    ax.set_xlabel("actuator torque limit, every joint (N m)")
    ax.set_ylabel(f"largest push recovered at the weakest onset\n(N m, log{step}; 0 drawn at the bottom)")
    ax.set_title(f"(a) the weakest onset and direction ({1000 * first.duration:g} ms couple)", fontsize=11)
    high = max(target, max(float(np.max(f.weakest_by_limit)) for f in frontiers.values()))
    ax.set_yscale("log")
    ax.set_ylim(0.8 * floor, 2.0 * high)
    ticks = [t for t in (25, 50, 100, 200, 500, 1000, 2000, 5000, 10000) if t < 2.0 * high]
    ax.set_yticks([floor] + ticks, ["0"] + [f"{t:g}" for t in ticks])
    ax.minorticks_off()
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    name = _label(next(iter(frontiers)), first)
    limits = first.torque_limits
    cmap = colormaps["viridis"]
    edges = np.r_[limits, limits[-1] + (limits[-1] - limits[-2] if limits.size > 1 else 100.0)]
    norm = BoundaryNorm(edges, cmap.N)
    width = np.linspace(1.0, 4.5, limits.size) if limits.size > 1 else np.array([1.5])
    top = float(np.max(first.frontier))
    ymax = max(50.0, 1.2 * top) if top < 0.6 * target else 1.15 * max(top, target)
    for axis, sign, letter in ((ax_f, 1, "b"), (ax_b, -1, "c")):
        if sign not in first.signs:
            axis.set_visible(False)
            continue
        j = first.signs.index(sign)
        # the largest limit first and thickest: a smaller limit with the same frontier draws over it, thinner
        for k in range(limits.size - 1, -1, -1):
            y = first.frontier[k, :, j]
            axis.plot(first.onsets, y, color=cmap(norm(limits[k])), lw=width[k], marker="o", ms=2.5)
            none = first.count[k, :, j] == 0
            axis.plot(first.onsets[none], y[none], "x", ms=7, mew=1.5, color=cmap(norm(limits[k])))
        if target <= ymax:
            axis.axhline(target, color="k", ls="--", lw=1.0)
        else:
            axis.text(0.01, 0.98, f"target {target:g} N m: above this panel", transform=axis.transAxes, va="top",
                      fontsize=8)
        axis.set_xlabel("push onset after the start of the step (s)")
        axis.set_ylabel("largest push recovered within limits (N m)")
        axis.set_title(f"({letter}) {name}: {_SIGN[sign]} pushes", fontsize=11)
        axis.set_ylim(-0.03 * ymax, ymax)
        axis.set_xlim(-0.01, max(float(first.onsets[-1]), first.step_time_s) + 0.01)
        axis.axvline(first.step_time_s, color="0.5", ls=":", lw=1.0)
        axis.text(first.step_time_s, 0.5 * ymax, "touchdown ", rotation=90, va="center", ha="right", fontsize=8,
                  color="0.4")
        axis.grid(True, alpha=0.3)
    sm = ScalarMappable(norm=norm, cmap=cmap)
    bar = fig.colorbar(sm, ax=[ax_f, ax_b], pad=0.01, fraction=0.04)
    bar.set_ticks(limits + 0.5 * np.diff(edges))
    bar.set_ticklabels([f"{v:g}" for v in limits])
    bar.set_label("torque limit (N m)")
    lim = first.limits
    fig.suptitle(f"Largest push recovered within limits: every step walked, back on the cycle, |F_x| <= {lim.mu:g} "
                 f"F_y, F_y >= {lim.grf_min:g} N, |tau| <= the limit, and every smaller push of the grid recovered "
                 "too\n(b, c: one line per limit, thick to thin from the largest; equal lines overlap, the thinnest "
                 "on top is the smallest limit; x: not even the unpushed cycle within the limit)", fontsize=10)
    return fig


def plot_push_check(checks: dict):
    """The push check's verdict per onset and direction, one row per check.

    Parameters
    ----------
    checks : dict
        Label -> ``PushCheck`` (e.g. ``{"point foot": ..., "pinned": ...}``).

    Returns
    -------
    matplotlib.figure.Figure
        A row per check: for each onset (x) and direction (forward above, backward below) a filled disc where the
        walk is recovered within limits, else a cross coloured by what binds (a limit, the walk's status, ...); the
        peak |tau| of each walk written under its marker.
    """
    if not checks:
        from workbench.core.errors import ParameterError

        raise ParameterError("`checks` is empty: give one or more label -> PushCheck")
    fig, axes = new_figure(len(checks), 1, figsize=(13.0, 1.9 * len(checks) + 1.4), squeeze=False, sharex=True)
    fig.set_layout_engine("constrained")
    seen: dict = {}
    for ax, (label, c) in zip(axes[:, 0], checks.items()):
        for j, sign in enumerate(c.signs):
            y = 1.0 if sign > 0 else 0.0
            for i, onset in enumerate(c.onsets):
                why = str(c.binding[i, j])
                color = BINDING_COLORS.get(why, "#000000")
                ok = bool(c.recovered[i, j])
                ax.plot(onset, y, "o" if ok else "X", ms=11 if ok else 12, color=color, mec="k", mew=0.5)
                ax.text(onset, y - 0.28, f"{c.peak_tau[i, j]:.0f}", ha="center", va="center", fontsize=6.5,
                        color="0.3")
                seen.setdefault(why, ok)
        ax.set_yticks([1.0, 0.0], [_SIGN[1], _SIGN[-1]])
        ax.set_ylim(-0.55, 1.45)
        ax.set_xlim(float(c.onsets[0]) - 0.02, float(c.onsets[-1]) + 0.02)
        ax.grid(True, axis="x", alpha=0.3)
        lim = c.limits
        ax.set_title(f"{_label(label, c)}: {int(c.recovered.sum())}/{c.walks} of the {c.torque:g} N m, "
                     f"{1000 * c.duration:g} ms pushes recovered within |tau| <= {lim.torque_max:g} N m, "
                     f"mu {lim.mu:g}, F_y >= {lim.grf_min:g} N", fontsize=10)
    axes[-1, 0].set_xlabel("push onset after the start of the step (s); under each marker: the walk's peak |tau| "
                           "(N m) until it ended")
    handles = [Line2D([], [], ls="none", marker="o" if ok else "X", ms=9, color=BINDING_COLORS.get(k, "#000000"),
                      mec="k", mew=0.5, label=_BINDING_LABELS.get(k, f"walk ended: {k}")) for k, ok in seen.items()]
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4), fontsize=8, frameon=False)
    return fig
