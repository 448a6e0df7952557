"""The paper's Fig. 2: Hurwitz quantities against the torso angle, along a walk (jumps at impacts) and the reference.

Plots take results (``stability.HurwitzResult``), not models. The h shown are those of the polynomial scaled by the
positive factor |D00 det M| (``HurwitzResult.h_scaled``), the denominator of A(t)'s last row: it changes no sign and
makes h1 vary with the configuration like the paper's b6 (a monic h1 would be the constant 1).
"""

from __future__ import annotations

import numpy as np

from workbench.core.errors import ParameterError
from workbench.plots.figure import new_figure, save_figure

__all__ = ["plot_hurwitz_fig2"]


def _segments(res):
    if res.step is None:
        return [np.arange(res.t.size)]
    cut = np.flatnonzero(res.step[1:] != res.step[:-1]) + 1
    return np.split(np.arange(res.t.size), cut)


def plot_hurwitz_fig2(reference=None, walk=None, path=None, which=(1, 11), scaled: bool = True):
    """Fig. 2: h_i (i in ``which``, 1-based) against q0 (deg), along the reference and along a walk.

    Each step of the walk is drawn as its own line, so the impacts show as jumps (dotted red).

    Parameters
    ----------
    reference, walk : HurwitzResult, optional
        ``stability.hurwitz_along_reference`` / ``hurwitz_of_walk``; either may be None, not both.
    path : str or os.PathLike, optional
        Also save the figure there (``save_figure``).
    which : tuple of int
        The Hurwitz quantities drawn (1-based), one axes each.
    scaled : bool
        Draw ``h_scaled()`` (times |D00 det M|) rather than the monic polynomial's h.

    Returns
    -------
    matplotlib.figure.Figure
        One axes per entry of ``which``.

    Raises
    ------
    ParameterError
        If ``reference`` and ``walk`` are both None.
    """
    if reference is None and walk is None:
        raise ParameterError("`reference` and `walk` are both None: give at least one HurwitzResult")
    fig, axes = new_figure(len(which), 1, figsize=(7.0, 3.0 * len(which)), squeeze=False)
    for ax, i in zip(axes[:, 0], which):
        for res, style, label in ((walk, dict(color="tab:blue", lw=0.7), "walk"),
                                  (reference, dict(color="k", lw=2.0, ls="--"), "reference")):
            if res is None:
                continue
            h = res.h_scaled() if scaled else res.h
            for j, idx in enumerate(_segments(res)):
                ax.plot(np.degrees(res.q0[idx]), h[idx, i - 1], label=label if j == 0 else None, **style)
            if res.step is not None and res.t.size > 1:
                cut = np.flatnonzero(res.step[1:] != res.step[:-1])
                for k in cut:
                    ax.plot(np.degrees(res.q0[[k, k + 1]]), h[[k, k + 1], i - 1], color="tab:red", lw=0.5, ls=":",
                            label="impact jump" if k == cut[0] else None)
        ax.axhline(0.0, color="0.5", lw=0.5)
        ax.set_xlabel("torso angle q0 (deg)")
        ax.set_ylabel(f"h{i}" + (" (x |D00 det M|)" if scaled else " (monic)"))
        ax.legend(loc="best", fontsize=8)
        ax.grid(alpha=0.3)
    src = walk if walk is not None else reference
    fig.suptitle(f"Hurwitz quantities (Fig. 2); min margin {src.margin:+.3g} 1/s ({src.source})", fontsize=10)
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig
