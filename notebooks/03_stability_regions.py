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
# # 03 · Stability regions in gain space: frozen-time margin, walk outcome, walking cycle
#
# Two-dimensional slices of the surface parameters of eq 27 (s = de_a + λa e_a + α0 de0 + λ0 e0), each drawn three
# ways side by side:
#
# 1. the **frozen-time margin** σ = min over the step of −max Re eig A(t) of section 5 (the reduced system on s = 0,
#    eqs 36-39, Routh-Hurwitz quantities h1..h13 of eqs 42-43), with the curves where **det M of eq 31** vanishes
#    somewhere along the gait and the region where the paper's **same-sign guideline** λ0_i α0_i ≥ 0 fails;
# 2. the **walk outcome** of a 10-step walk (`Walker`'s verdict, `workbench/core/verdict.py`);
# 3. the **spectral radius of the walking cycle** (Floquet multipliers of the step-to-step map,
#    `workbench.stability.poincare`), on a coarser grid.
#
# Run it: open it in Jupyter (jupytext reads this `.py`), or headless with
# `workbench notebooks --out /tmp/nb 03_stability_regions` (full size: 10,000 points per slice, about 4 minutes);
# `WORKBENCH_SHORT=1` (what the tests do) shrinks every grid to a few points.

# %%
import time

import numpy as np

from workbench.model.control import SurfaceGains
from workbench.plots import save_figure
from workbench.plots.atlas import plot_slice
from workbench.report.notebooks import figure_path, short_mode
from workbench.stability.atlas import (
    GainSlice,
    MarginBatch,
    compare_criteria,
    margin_slice,
    spectral_radii,
    walk_outcomes,
)
from workbench.stability.frozen import stability_analysis
from workbench.tune.frozen import TuneOptions, tune
from workbench.walk.walker import Walker

SHORT = short_mode()
N = 6 if SHORT else 100  # margin and walk-outcome grid: N x N points per slice
N_FLOQUET = 3 if SHORT else 25  # the spectral-radius grid of the first slice
N_FLOQUET_OTHER = 2 if SHORT else 13  # ... of the other slices
WALK_STEPS = 10
SETTLE = 40 if SHORT else 120  # steps walked to the limit cycle before the step-to-step map is linearised
print(f"{'short' if SHORT else 'full-size'} run: {N} x {N} = {N * N:,} points per slice")

# %% [markdown]
# ## The gains marked on every slice
#
# The paper's gains (section 6: λa = diag(35, 7, 7, 7), λ0 = 143, α0 = 14) walk a stable cycle although one frozen
# A(t) has a real eigenvalue near +3.4 1/s (the robot as an inverted pendulum on its point foot). The frozen-time
# tuner (`workbench.tune.frozen`, notebook 04) finds per-joint gains with a positive margin; they are marked too. Being
# per-joint, they lie off the equal-gain slices: there they are drawn hollow, one point per joint (j1..j4).

# %%
paper = SurfaceGains.paper()
t0 = time.perf_counter()
tuned = tune(options=TuneOptions(samples=40, starts=2, dense_samples=200) if SHORT else TuneOptions())
print(f"tune: {time.perf_counter() - t0:.1f} s; {tuned.message}")
marks = [("paper's gains", paper, {"color": "gold"})]
if tuned.success:
    marks.append(("frozen-tuned gains", tuned.gains, {"color": "deepskyblue"}))

# %% [markdown]
# ## The batch margin
#
# `MarginBatch` evaluates the margin of K gain sets in one call: `Stability.margin_functions` holds A(t) and the
# Routh first column of A(t) + σ I as compiled C mapped over the gait samples; they are mapped once more over the
# gain sets (`casadi.Function.map`), so no Python loop runs per point. The certified route of
# `workbench.stability.hurwitz.margin_function` is vectorised: eigenvalues at 18 seed samples (every 12th of n = 200)
# give a candidate σ_c per gain set, the Routh column of A + (σ_c + δ) I proves nearly every other sample larger, and A
# is evaluated (a compiled map over (sample, gain set) pairs) and its eigenvalues taken only where it cannot, about 4
# samples per gain set. The values are those of the one-at-a-time `Stability.margin_fn` (`tests/test_atlas.py`: to
# 1e-12); converting CasADi's outputs to numpy, not evaluating them, is most of the cost.

# %%
batch = MarginBatch(samples=200)
one_at_a_time = stability_analysis().margin_fn(200)
check = [paper] + ([tuned.gains] if tuned.success else [])
for g, m in zip(check, batch(np.array([g.as_vector() for g in check]))):
    print(f"margin {m:+.4f} 1/s (batch)  {one_at_a_time(g):+.4f} 1/s (margin_fn)")
walker = Walker()


# %%
def study(gain_slice, n_floquet, title, name):
    """Margin, walk outcome and spectral radius of one slice; print the times, draw and save the figure."""
    maps = margin_slice(gain_slice, batch)
    print(f"{title}: margin + det M of {maps.points:,} gain sets in {maps.wall_time_s:.2f} s "
          f"({maps.points / maps.wall_time_s:,.0f} per s)")
    outcomes = walk_outcomes(gain_slice.matrix(), WALK_STEPS, walker)
    print(f"  walk outcome: {outcomes.statuses.size:,} {WALK_STEPS}-step walks in {outcomes.wall_time_s:.1f} s "
          f"({outcomes.walks_per_second:.0f} walks/s, {outcomes.engine} engine): {outcomes.counts()}")
    coarse = GainSlice(gain_slice.x_name, np.linspace(gain_slice.x[0], gain_slice.x[-1], n_floquet),
                       gain_slice.y_name, np.linspace(gain_slice.y[0], gain_slice.y[-1], n_floquet),
                       gain_slice.base)
    t0 = time.perf_counter()
    radii = spectral_radii(coarse.matrix(), walker, settle_steps=SETTLE)
    print(f"  spectral radius: {radii.size} gain sets in {time.perf_counter() - t0:.1f} s")
    print("  criteria:", compare_criteria(maps, outcomes, radii))
    fig = plot_slice(maps, outcomes, radii, coarse, marks, title=title, settle_steps=SETTLE)
    save_figure(fig, figure_path(name))
    return fig


# %% [markdown]
# ## λ0 against α0, the same on all four joints
#
# λa as in the paper. With equal gains det M = 1 − α0 Σ_i D_i0 / D00 depends on α0 only: it vanishes along the gait
# in a thin band near α0 ≈ 0.9, where the margin dives (M of eq 31 must be inverted, eq 30). No point of this slice
# is frozen-time Hurwitz, yet a large part of it walks: the walking region follows the same-sign guideline (the
# first and third quadrants), not the frozen margin.

# %%
fig = study(GainSlice("lam0", np.linspace(-300, 300, N), "alpha0", np.linspace(-40, 40, N), paper), N_FLOQUET,
            "λ0 vs α0, equal on all joints (λa: the paper's)", "03_lam0_alpha0.png")
fig

# %% [markdown]
# ## λa1 against λa2 (stance knee and stance hip)
#
# λ0 and α0 are the paper's on every joint, so det M (which depends on α0 only) is the same everywhere and the
# guideline holds everywhere. Ten steps are walked for a stance-hip weight λa2 from about 3 to 15 1/s (with λa1
# above about 12 1/s), but only a band around the paper's 7 1/s keeps walking into a cycle: a 10-step walk is a
# generous test.

# %%
fig = study(GainSlice("lam_a1", np.linspace(1, 80, N), "lam_a2", np.linspace(1, 30, N), paper), N_FLOQUET_OTHER,
            "λa1 vs λa2 (λ0, α0 and λa3, λa4: the paper's)", "03_lam_a1_lam_a2.png")
fig

# %% [markdown]
# ## One joint: λ0_1 against α0_1 (stance knee), the other joints at the paper's
#
# Per joint the guideline is no longer what separates walking from falling: the walking region reaches well into
# both quadrants where it fails (λ0_1 < 0 < α0_1, and α0_1 < 0 < λ0_1). det M vanishes along the gait near
# α0_1 ≈ −25, where the walks diverge.

# %%
fig = study(GainSlice("lam0_1", np.linspace(-300, 300, N), "alpha0_1", np.linspace(-40, 40, N), paper),
            N_FLOQUET_OTHER, "λ0_1 vs α0_1, stance knee only (other joints: the paper's)", "03_lam0_1_alpha0_1.png")
fig

# %% [markdown]
# ## Through the frozen-tuned gains: λ0_4 against α0_4 (swing knee), the rest at the tuned values
#
# Here the frozen-time margin is positive on a region around the tuned point, and none of it walks: the tuned gains
# lift the stance foot at the first touchdown (notebook 04).

# %%
fig = None
if tuned.success:
    fig = study(GainSlice("lam0_4", np.linspace(-300, 300, N), "alpha0_4", np.linspace(-40, 40, N), tuned.gains),
                N_FLOQUET_OTHER, "λ0_4 vs α0_4, swing knee, through the frozen-tuned gains", "03_tuned_lam0_4.png")
else:
    print(f"no slice through the tuned gains: {tuned.message}")
fig

# %% [markdown]
# ## Which criterion holds the gains that walk
#
# The `criteria` lines above count, per slice, the points that walk 10 steps (`walks`), those with a positive
# frozen-time margin (`frozen_hurwitz`) and their overlap, and on the coarse grid the points with a walking cycle
# (`cycles`: 120 steps walked) and those whose cycle is stable (`stable_cycles`, spectral radius < 1). On these
# slices (full-size run) the frozen-Hurwitz region holds **none** of the gains that walk: no point of the three
# slices through the paper's gains has σ > 0 (the paper's gains among them, σ = −3.45 1/s), and the 1,204
# frozen-Hurwitz points of the slice through the tuned gains all fail. Where a walking cycle exists the spectral
# radius is below 1 at nearly every point (205 of 210, 15 of 15, 68 of 70; the exceptions sit at the edge of the
# walking region): the gains that walk are those with a stable cycle, and the frozen-time margin predicts neither
# (docs/conventions.md, Stability). The 10-step outcome is wider than the cycle region: some walks that complete 10
# steps fail before 120.
#
# The spectral radius is the slow panel: `poincare.floquet` linearises the step-to-step map by central differences
# of 20 whole simulated steps after a settling walk (about 0.1-0.5 s per gain set), hence its coarse grid. An exact
# linearisation of the step-to-step map (the sensitivities of the hybrid flow and the impact, from one forward walk)
# would make it as dense as the others.
