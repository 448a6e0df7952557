# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # A walk under the sliding-mode law
# Walk the paper's biped, look at the summary, then see what a 10 % mass error in the controller's model does.
# Set `WORKBENCH_SHORT=1` for a quick run (the test suite does). The workbench's plots return figures (made outside
# pyplot, so they work under any backend): a cell shows one when it is the cell's value.

# %%
# %matplotlib inline
import os

import numpy as np

import workbench as wb
from workbench import plots
from workbench.control import SurfaceGains
from workbench.simulate import Walker

STEPS = 4 if os.environ.get("WORKBENCH_SHORT") else 40

# %%
walker = Walker()
walk = walker.walk(STEPS, SurfaceGains.paper())
print(walk.status, walk.message)
walk.summary()

# %%
plots.torso_plots(walk, walk.summary()["mean_torso_angle_deg"])

# %%
plots.stick_figure(walk, walker.plant, range(1, min(STEPS, 4) + 1))

# %% [markdown]
# ## A model error: the controller believes the torso is 10 % lighter than it is

# %%
plant = wb.BipedParams.paper()
import dataclasses  # noqa: E402

model = dataclasses.replace(plant, m_torso=0.9 * plant.m_torso)
wrong = Walker(plant=plant, model=model).walk(STEPS, SurfaceGains.paper(F0=200.0))
print(wrong.status, wrong.message)
exact_deg, wrong_deg = walk.summary()["mean_torso_angle_deg"], wrong.summary()["mean_torso_angle_deg"]
print(f"mean torso angle: exact model {exact_deg:.2f} deg, 10% lighter model {wrong_deg:.2f} deg")
np.abs(wrong.tau).max(axis=0)
