"""The paper's figures: Fig 2 (``plots.stability``, Hurwitz quantities) and Figs 3-10 (``plots.walk``, walks).

Every function takes results (``WalkResult``, ``HurwitzResult``) and returns a ``matplotlib.figure.Figure`` made
outside pyplot (``plots.figure.new_figure``): importing or using this package never selects or changes matplotlib's
backend and needs no display. ``save_figure(fig, path)`` writes one atomically.
"""

from workbench.plots.figure import new_figure, save_figure
from workbench.plots.stability import plot_hurwitz_fig2
from workbench.plots.walk import (
           grf_plots,
           phase_plots,
           push_torso_plot,
           reaching_plots,
           stick_figure,
           torque_plots,
           torso_plots,
)

__all__ = ["stick_figure", "phase_plots", "torso_plots", "torque_plots", "grf_plots", "reaching_plots",
           "push_torso_plot", "plot_hurwitz_fig2", "save_figure", "new_figure"]
