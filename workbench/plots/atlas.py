"""Gain-space slices side by side: frozen-time margin, walk outcome, walking-cycle spectral radius (``atlas``).

Plots take results (``atlas.SliceMaps``, ``atlas.WalkOutcomes``, spectral radii), not models.
"""

from __future__ import annotations

import re

import numpy as np
from matplotlib.colors import ListedColormap, SymLogNorm
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from workbench.plots.figure import new_figure
from workbench.stability.atlas import OUTCOMES, GainSlice

__all__ = ["OUTCOME_COLORS", "axis_label", "plot_slice"]

#: A colour per walk outcome (``atlas.OUTCOMES``), for the walk-outcome panels.
OUTCOME_COLORS = {"completed": "#2ca02c", "fell": "#7f7f7f", "lift_off": "#d62728", "early_touchdown": "#9467bd",
                  "no_touchdown": "#ff7f0e", "tripped": "#8c564b", "diverged": "#000000", "singular_M": "#17becf"}

_SYMBOLS = {"lam_a": "\u03bb_a", "lam0": "\u03bb0", "alpha0": "\u03b10", "eta": "\u03b7", "phi": "\u03c6"}
_UNITS = {"lam_a": "1/s", "lam0": "1/s", "alpha0": "-", "eta": "1/s\u00b2", "phi": "1/s"}


_LEGEND = {"loc": "upper center", "bbox_to_anchor": (0.5, -0.13), "ncol": 2, "fontsize": 8, "frameon": False}


def axis_label(name: str) -> str:
    """An axis label with the gain's symbol, joint and unit.

    Parameters
    ----------
    name : str
        A slice axis (``atlas.axis_columns``), e.g. ``"lam0"`` or ``"lam_a2"``.

    Returns
    -------
    str
        E.g. ``"λ0 (1/s), all four joints"`` or ``"λ_a[2] (1/s), joint 2 only"``.
    """
    m = re.fullmatch(r"(lam_a|lam0|alpha0|eta|phi)_?([1-4])?", name)
    block, joint = (m.group(1), m.group(2)) if m else (name, None)
    symbol, unit = _SYMBOLS.get(block, block), _UNITS.get(block, "")
    if joint:
        return f"{symbol}[{joint}] ({unit}), joint {joint} only"
    return f"{symbol} ({unit}), all four joints"


def _contour(ax, x, y, z, level, **kw) -> bool:
    """A contour line at ``level`` where ``z`` crosses it (nothing, and False, where it does not)."""
    z = np.ma.masked_invalid(np.asarray(z, dtype=float))
    if z.shape[0] < 2 or z.shape[1] < 2 or z.count() == 0 or not (z.min() < level < z.max()):
        return False
    ax.contour(x, y, z, levels=[level], **kw)
    return True


def _marks(ax, gain_slice: GainSlice, marks) -> list:
    handles = []
    for label, gains, style in marks:
        xs, ys = gain_slice.coordinates(gains)
        on = gain_slice.contains(gains)
        st = {"marker": "*", "ms": 14, "mec": "k", "ls": "none", **style}
        if not on:
            st = {**st, "mfc": "none", "mew": 2.0, "mec": style.get("color", "k")}
        ax.plot(xs, ys, **st)
        if not on and xs.size > 1:
            for j, (a, b) in enumerate(zip(xs, ys)):
                ax.annotate(f"j{j + 1}", (a, b), xytext=(4, 4), textcoords="offset points", fontsize=8,
                            color=style.get("color", "k"))
        handles.append(Line2D([], [], **st, label=label if on else f"{label} (off this slice: its joints' values)"))
    return handles


def plot_slice(maps, outcomes=None, radii=None, radii_slice: GainSlice | None = None, marks=(), title: str = "",
               clip: float = 100.0, settle_steps: int = 120):
    """One slice of gain space in up to three panels: the frozen-time margin, the walk outcome, the spectral radius.

    The margin panel draws the margin (colour on a symmetric log scale, clipped at +-``clip``), its zero contour,
    det M = 0 (M of eq 31 singular somewhere along the gait), |det M| = 0.5 (the tuner's default ``det_M_min``) and
    the region where the same-sign guideline lam0_i alpha0_i >= 0 fails (hatched).

    Parameters
    ----------
    maps : atlas.SliceMaps
        The margin and det M maps of the slice.
    outcomes : atlas.WalkOutcomes, optional
        How a walk ended at each point of ``maps.slice`` (the walk-outcome panel).
    radii : array_like, optional
        The spectral radii on ``radii_slice`` (NaN: no walking cycle), the third panel.
    radii_slice : GainSlice, optional
        The (coarser) slice of ``radii`` (default ``maps.slice``).
    marks : sequence of (str, gains, dict)
        Gain sets to mark on every panel: label, ``SurfaceGains`` and ``Line2D`` style; a set off the slice's plane
        is drawn hollow at its per-joint values.
    title : str
        The figure's title.
    clip : float
        The margin's colour range (1/s); linear within +-1.
    settle_steps : int
        The settling walk of each spectral radius (for the panel's title).

    Returns
    -------
    matplotlib.figure.Figure
        One axes per panel drawn.
    """
    sl = maps.slice
    panels = 1 + (outcomes is not None) + (radii is not None)
    fig, axes = new_figure(1, panels, figsize=(6.6 * panels, 7.0), squeeze=False)
    fig.set_layout_engine("constrained")
    axes = list(axes[0])
    main = list(axes)
    x, y = sl.x, sl.y

    ax = axes.pop(0)
    norm = SymLogNorm(linthresh=1.0, vmin=-clip, vmax=clip)
    pc = ax.pcolormesh(x, y, maps.margin, cmap="RdBu", norm=norm, shading="auto")
    fig.colorbar(pc, ax=ax, extend="both", label=f"margin \u03c3 (1/s), symmetric log scale, clipped at \u00b1{clip:g}")
    handles = []
    if _contour(ax, x, y, maps.margin, 0.0, colors="k", linewidths=2.0):
        handles.append(Line2D([], [], color="k", lw=2.0, label="\u03c3 = 0 (Hurwitz at every frozen t inside)"))
    singular = _contour(ax, x, y, maps.det_M_min, 0.0, colors="m", linewidths=1.5)
    singular = _contour(ax, x, y, maps.det_M_max, 0.0, colors="m", linewidths=1.5) or singular
    if singular:
        handles.append(Line2D([], [], color="m", lw=1.5, label="det M = 0 along the gait (eq 31 singular)"))
    near = _contour(ax, x, y, maps.det_M_min, 0.5, colors="m", linestyles="--", linewidths=1.0)
    near = _contour(ax, x, y, maps.det_M_max, -0.5, colors="m", linestyles="--", linewidths=1.0) or near
    if near:
        handles.append(Line2D([], [], color="m", ls="--", lw=1.0, label="|det M| = 0.5 (tuner's det_M_min)"))
    bad = (~maps.same_sign).astype(float)
    if bad.any() and min(bad.shape) > 1:
        ax.contourf(x, y, bad, levels=[0.5, 1.5], colors="none", hatches=["//"])
        handles.append(Patch(facecolor="none", hatch="//", edgecolor="k",
                             label="\u03bb0_i \u03b10_i < 0 (same-sign guideline fails)"))
    elif not bad.any():
        handles.append(Patch(facecolor="none", edgecolor="none", label="same-sign guideline holds everywhere"))
    handles += _marks(ax, sl, marks)
    ax.set_title(f"frozen-time margin \u03c3 = min_t (\u2212max Re eig A(t))\n{maps.points:,} points in "
                 f"{maps.wall_time_s:.1f} s (batch); max \u03c3 = {np.nanmax(maps.margin):+.2f} 1/s", fontsize=10)
    ax.legend(handles=handles, **_LEGEND)

    if outcomes is not None:
        ax = axes.pop(0)
        cmap = ListedColormap([OUTCOME_COLORS[o] for o in OUTCOMES])
        codes = outcomes.codes().reshape(sl.shape)
        ax.pcolormesh(x, y, codes, cmap=cmap, vmin=-0.5, vmax=len(OUTCOMES) - 0.5, shading="auto")
        counts = outcomes.counts()
        handles = [Patch(color=OUTCOME_COLORS[o], label=f"{o} ({n:,})") for o, n in counts.items()]
        if _contour(ax, x, y, maps.margin, 0.0, colors="k", linestyles=":", linewidths=2.0):
            handles.append(Line2D([], [], color="k", ls=":", lw=2.0, label="\u03c3 = 0 (frozen-time margin)"))
        handles += _marks(ax, sl, marks)
        ax.legend(handles=handles, **_LEGEND)
        ax.set_title(f"outcome of a {outcomes.steps}-step walk\n{outcomes.statuses.size:,} walks in "
                     f"{outcomes.wall_time_s:.1f} s ({outcomes.walks_per_second:.0f} walks/s)", fontsize=10)

    if radii is not None:
        ax = axes.pop(0)
        rs = radii_slice or sl
        r = np.asarray(radii, dtype=float).reshape(rs.shape)
        ax.set_facecolor("0.85")
        pc = ax.pcolormesh(rs.x, rs.y, np.ma.masked_invalid(r), cmap="viridis", vmin=0.0, vmax=1.2, shading="auto")
        fig.colorbar(pc, ax=ax, extend="max", label="largest |Floquet multiplier|")
        handles = [Patch(color="0.85", label="no walking cycle (walk fails)")]
        if _contour(ax, rs.x, rs.y, r, 1.0, colors="r", linewidths=1.5):
            handles.append(Line2D([], [], color="r", lw=1.5, label="spectral radius = 1"))
        handles += _marks(ax, rs, marks)
        ax.legend(handles=handles, **_LEGEND)
        ax.set_title(f"spectral radius of the walking cycle (step-to-step map)\ncoarse grid {rs.shape[1]} x "
                     f"{rs.shape[0]}: a {settle_steps}-step walk + 21 one-step walks each", fontsize=10)
    for ax in main:
        ax.set_xlabel(axis_label(sl.x_name))
        ax.set_ylabel(axis_label(sl.y_name))
        ax.set_xlim(x[0], x[-1])
        ax.set_ylim(y[0], y[-1])
    if title:
        fig.suptitle(title)
    return fig
