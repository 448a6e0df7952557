"""Figures that work under any matplotlib backend, headless or not, and are written atomically.

``new_figure`` makes a ``matplotlib.figure.Figure`` with its own Agg canvas, outside pyplot: no backend is selected
or changed (the user's stays as it is; an interactive one without a display is never loaded), nothing is kept in
pyplot's list of open figures, and the figure is freed with its last reference. In Jupyter such a figure shows when
it is a cell's value (with ``%matplotlib inline``); ``fig.savefig`` or :func:`save_figure` writes it anywhere.
"""

from __future__ import annotations

import sys
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["new_figure", "save_figure"]


def new_figure(nrows: int = 1, ncols: int = 1, *, figsize=(8.0, 6.0), **subplots_kw):
    """``(figure, axes)`` like ``pyplot.subplots``, for a Figure outside pyplot drawn by Agg.

    Parameters
    ----------
    nrows, ncols : int
        The grid of axes.
    figsize : tuple of float
        Width and height (inches).
    **subplots_kw
        Passed to ``Figure.subplots`` (``sharex``, ``squeeze``, ...).

    Returns
    -------
    fig : matplotlib.figure.Figure
        The figure, with a ``FigureCanvasAgg``.
    axes : matplotlib.axes.Axes or numpy.ndarray
        As ``Figure.subplots`` returns them.
    """
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, **subplots_kw)


def save_figure(fig, path: str | Path, dpi: int = 120) -> Path:
    """Write ``fig`` to ``path`` atomically, so a kill mid-write never leaves a truncated image.

    Needs no display. A figure that pyplot manages is closed either way (written or not).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or os.PathLike
        The file; its suffix gives the format (PNG without one). Its folder is created.
    dpi : int
        Resolution.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    from workbench.core.fileio import atomic_path

    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format=path.suffix.lstrip(".").lower() or "png")
    finally:
        pyplot = sys.modules.get("matplotlib.pyplot")
        if pyplot is not None and getattr(fig.canvas, "manager", None) is not None:
            pyplot.close(fig)
    return path
