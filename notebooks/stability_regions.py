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
# # Stability regions of the sliding surfaces
# The frozen-time margin sigma = min over the step of -max Re eig A(t) (section 5) over a grid of (lam0, alpha0),
# the same value on all four joints, lam_a as in the paper. Positive sigma: every frozen A(t) is Hurwitz.
# `WORKBENCH_SHORT=1` shrinks the grid.

# %%
import dataclasses
import os

import matplotlib.pyplot as plt
import numpy as np

from workbench.control import SurfaceGains
from workbench.stability import stability_analysis

N = 6 if os.environ.get("WORKBENCH_SHORT") else 41
margin = stability_analysis().margin_fn(200)  # per-sample gait data computed once; then one call per gain set
paper = SurfaceGains.paper()
print(f"paper's gains: sigma = {margin(paper):+.3f} 1/s")

# %%
lam0s = np.linspace(-300, 300, N)
alpha0s = np.linspace(-40, 40, N)
sigma = np.full((N, N), np.nan)
for i, a0 in enumerate(alpha0s):
    for j, l0 in enumerate(lam0s):
        g = dataclasses.replace(paper, lam0=(l0,) * 4, alpha0=(a0,) * 4, check_sign=False)
        sigma[i, j] = margin(g)
print(f"grid {N}x{N}: sigma in [{np.nanmin(sigma):.2f}, {np.nanmax(sigma):.2f}] 1/s; "
      f"Hurwitz along the whole step at {np.mean(sigma > 0):.0%} of the grid")

# %%
fig, ax = plt.subplots(figsize=(7, 5))
# colours clipped at +-10 1/s: near det M = 0 (alpha0 ~ 1-2) the margin dives to -300 and would hide the rest
cs = ax.pcolormesh(lam0s, alpha0s, sigma, cmap="RdBu", vmin=-10, vmax=10, shading="auto")
if np.nanmax(sigma) > 0:
    ax.contour(lam0s, alpha0s, sigma, levels=[0.0], colors="k")
ax.set_title(f"frozen-time margin, equal gains on all joints (max {np.nanmax(sigma):+.2f} 1/s)")
ax.plot(paper.lam0[0], paper.alpha0[0], "k*", ms=12, label="paper")
ax.set_xlabel("lam0 (1/s)")
ax.set_ylabel("alpha0")
ax.legend()
fig.colorbar(cs, label="min margin sigma (1/s), clipped", extend="both")
fig.savefig("stability_region.png", dpi=100)
