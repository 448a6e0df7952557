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
# # 04 · Tuning the surfaces on the frozen-time criterion, and why it is not enough
#
# `workbench.tune.frozen` searches the surface parameters (λa, λ0, α0 of eq 27, per joint) that maximise the minimum
# over the step of the frozen-time margin σ(t) = −max Re eig A(t) of section 5. This notebook builds and solves that
# problem (multi-start), inspects which constraints are active at the optimum, and walks the result: the tuned gains
# have a positive margin and fail in the first step, while the paper's gains, not frozen-time Hurwitz, walk.
#
# Run it: open it in Jupyter (jupytext reads this `.py`), or headless with
# `workbench notebooks --out /tmp/nb 04_tuning` (full size: the default `TuneOptions`, about 15 s of Ipopt);
# `WORKBENCH_SHORT=1` (what the tests do) uses a small problem (40 samples, 2 starts).

# %%
import json

import numpy as np

from workbench.model.control import SurfaceGains
from workbench.plots import new_figure, save_figure
from workbench.report.notebooks import figure_path, short_mode
from workbench.stability.atlas import MarginBatch
from workbench.stability.frozen import stability_analysis
from workbench.tune.active import active_constraints
from workbench.tune.frozen import TuneOptions, tune
from workbench.walk.walker import Walker

SHORT = short_mode()
options = TuneOptions(samples=40, starts=2, dense_samples=200) if SHORT else TuneOptions()
STEPS = 120
print(options)

# %% [markdown]
# ## The problem
#
# On the sliding surfaces the closed loop reduces to six states (eqs 36-37) with the frozen-time matrix A(t) of eq 39
# (by automatic differentiation, `workbench.model.reduced`). The tuner solves, over z = (λa, λ0, α0) (12 numbers) and σ,
#
#     maximise σ   subject to, at every gait sample t_k:  A(t_k) + σ I Hurwitz,
#                  lo ≤ z ≤ hi (TuneBounds),  |det M(t_k)| ≥ det_M_min (eq 31),  λ0_i α0_i ≥ 0 (same sign),
#
# the Hurwitz condition written without divisions (coefficients b5..b0 and Hurwitz determinants Δ2..Δ5 ≥ 0, the
# Routh conditions of eqs 42-43 multiplied out, `workbench.tune.nlp`), so Ipopt never meets a pole. N samples are
# handled by sample exchange in a fixed number of slots. Starts: the paper's gains, the paper's with λ0 and α0
# negated, then seeded random points. The best converged start is re-checked by eigenvalues on a dense grid, and η
# (which does not enter A(t)) is set afterwards from the reaching time of eq 29 (`tune_options.eta_rule`).

# %%
result = tune(options=options, progress=print)

# %%
print(result.report())

# %%
summary = result.summary()
print(json.dumps({k: summary[k] for k in ("status", "margin", "sigma", "paper_margin", "samples", "dense_samples",
                                          "starts", "build_time_s", "solve_time_s", "det_M_range", "wall_time_s")},
                 indent=1))

# %% [markdown]
# ## Multi-start
#
# Each start ends at a local optimum (the problem is not convex): the bars are the margins the starts reach,
# re-checked by eigenvalues on the dense grid; the dashed line is the paper's gains' margin.

# %%
fig, ax = new_figure(figsize=(8, 4.2))
dense = np.array([s.margin_dense for s in result.starts])
colors = ["tab:green" if s.success else "tab:red" for s in result.starts]
ax.bar(np.arange(dense.size), np.nan_to_num(dense), color=colors)
for i, s in enumerate(result.starts):
    ax.annotate(f"{s.status}\n{s.iterations} it, {s.wall_time_s:.1f} s", (i, np.nan_to_num(dense[i])), ha="center",
                va="bottom" if dense[i] >= 0 else "top", fontsize=7, xytext=(0, 3 if dense[i] >= 0 else -3),
                textcoords="offset points")
ax.axhline(result.paper_margin, color="k", ls="--", label=f"paper's gains: {result.paper_margin:+.2f} 1/s")
ax.axhline(0.0, color="0.5", lw=0.8)
labels = (["paper's gains", "paper's, λ0 α0 negated"] + [f"random {i}" for i in range(1, dense.size)])[:dense.size]
ax.set_xticks(np.arange(dense.size), labels)
ax.set_xlabel("start")
ax.set_ylabel("frozen-time margin reached (1/s)")
ax.set_title(f"multi-start: {len(result.starts)} starts on {result.samples} samples "
             "(green: converged, red: not)")
ax.legend(loc="upper right")
ax.margins(y=0.3)
save_figure(fig, figure_path("04_multistart.png"))
fig

# %% [markdown]
# ## Active constraints at the optimum
#
# `workbench.tune.active.active_constraints` inspects the result on a dense grid:
#
# - **bounds**: gains at a bound of `TuneBounds` (full-size run: λ0 of joints 1 and 3 at −300 1/s: the optimum
#   would like them larger still);
# - **det M** (eq 31): the smallest |det M| over the gait against `det_M_min` (full-size run: det M stays in
#   [−0.54, −0.50], the bound 0.5 is reached near the end of the step: active; without it the optimum runs into
#   det M = 0, where M, inverted by the law of eq 30, is singular);
# - **same sign**: the joints where λ0_i α0_i sits at 0 (full-size run: joint 1, α0_1 ≈ 0: the guideline binds);
# - **the epigraph samples**: the local minima of σ(t) within a small tolerance of the margin. Several near-equal
#   minima are the signature of a max-min optimum (raising one lowers another): there the margin is balanced
#   between instants of the step (full-size run: five minima within 0.004 1/s, at t ≈ 0, 0.015, 0.031, 0.18 and
#   0.45 s).

# %%
active = None
if result.success:
    active = active_constraints(result, options, samples=2000)
    for b in active["bounds"]:
        print(f"bound: {b['gain']}_{b['joint']} = {b['value']:+.4g} at its {b['side']} bound {b['bound']:+g}")
    d = active["det_M"]
    print(f"det M: min |det M| = {d['min_abs']:.4f} at t = {d['t_min']:.3f} s (bound {d['bound']}): "
          f"{'active' if d['active'] else 'inactive'}")
    ss = active["same_sign"]
    print(f"same sign (enforced: {ss['enforced']}): lam0_i alpha0_i = {np.round(ss['products'], 4).tolist()}; "
          f"active on joints {ss['active_joints']}")
    sm = active["samples"]
    print(f"epigraph: margin {sm['margin']:+.4f} 1/s; {sm['count']} active minima of sigma(t) at t = "
          f"{np.round(sm['active_times'], 3).tolist()} s")
    print("lowest local minima of sigma(t) (t s, sigma 1/s):", [(round(t, 3), round(v, 4))
                                                                 for t, v in active["minima"][:6]])

# %%
fig, (ax1, ax2) = new_figure(2, 1, figsize=(9, 7), sharex=True)
paper = SurfaceGains.paper()
ref = stability_analysis().along_reference(paper, samples=2000)
ax1.plot(ref.t, ref.sigma, color="tab:orange", label=f"paper's gains (margin {ref.margin:+.2f} 1/s)")
batch = MarginBatch(samples=2000)
det = batch.det_M(paper.as_vector())[0]
ax2.plot(batch.ts, det, color="tab:orange", label="paper's gains")
if active is not None:
    ax1.plot(active["t"], active["sigma"], color="tab:blue", label=f"frozen-tuned (margin {result.margin:+.2f} 1/s)")
    at = np.array(active["samples"]["active_times"])
    ax1.plot(at, np.interp(at, active["t"], active["sigma"]), "o", mfc="none", mec="k", ms=9,
             label="active minima (epigraph)")
    ax2.plot(active["t"], active["det_M_t"], color="tab:blue", label="frozen-tuned")
if options.det_M_min is not None:
    for sgn in (1, -1):
        ax2.axhline(sgn * options.det_M_min, color="m", ls="--", lw=1,
                    label="±det_M_min (tuner's bound)" if sgn == 1 else None)
ax1.axhline(0, color="0.5", lw=0.8)
ax1.set_ylabel("σ(t) = −max Re eig A(t) (1/s)")
ax1.set_ylim(-8, 8)
ax1.set_title("frozen-time margin along the reference step")
ax1.legend(fontsize=8)
ax2.axhline(0, color="0.5", lw=0.8)
ax2.set_yscale("symlog", linthresh=1.0)
ax2.set_ylabel("det M (eq 31), symlog")
ax2.set_xlabel("time in the step t (s)")
ax2.set_title("det M along the step (M singular where it crosses 0)")
ax2.legend(fontsize=8)
save_figure(fig, figure_path("04_margin_along_step.png"))
fig

# %% [markdown]
# ## Walking the tuned gains
#
# A positive frozen-time margin says every frozen A(t) is Hurwitz; it says nothing about the impacts or the time
# variation. Walked for 120 steps, the frozen-tuned gains fail in the first step or at the first touchdown (the
# status, its detail and the message below say how: a point foot cannot pull on the ground, a swing foot must not
# pass the stance foot below it), while the paper's gains walk all 120 steps.

# %%
walker = Walker()
walks = {"paper's gains": walker.walk(STEPS, paper)}
if result.success:
    walks["frozen-tuned gains"] = walker.walk(STEPS, result.gains)
for name, w in walks.items():
    print(f"{name}: status {w.status!r}, detail {w.detail!r}, {w.steps_completed} steps\n  {w.message}")

# %%
fig, (ax1, ax2) = new_figure(2, 1, figsize=(9, 6.5), sharex=True)
for (name, w), color in zip(walks.items(), ("tab:orange", "tab:blue")):
    keep = w.t <= 1.5
    ax1.plot(w.t[keep], np.degrees(w.q[keep, 4]), color=color, label=f"{name}: {w.status}")
    ax2.plot(w.t[keep], w.grf[keep, 1], color=color, label=name)
    if not w.success:
        for ax, v in ((ax1, np.degrees(w.q[-1, 4])), (ax2, max(w.grf[-1, 1], -900.0))):
            ax.plot(w.t[-1], v, "x", color="k", ms=10, mew=2)
        ax1.annotate(f"{w.status} ({w.detail})\nat t = {w.t[-1]:.3f} s", (w.t[-1], np.degrees(w.q[-1, 4])),
                     xytext=(12, -32), textcoords="offset points", fontsize=8)
ax1.set_ylabel("torso angle q0 (deg)")
ax1.set_title("the first 1.5 s of each 120-step walk (x: where a walk ended)")
ax1.legend(fontsize=8)
ax2.axhline(0, color="0.5", lw=0.8)
ax2.set_ylim(-1000, 2500)
ax2.set_ylabel("vertical ground force (N), clipped")
ax2.set_xlabel("t (s)")
save_figure(fig, figure_path("04_walks.png"))
fig

# %% [markdown]
# ## What would be needed
#
# Notebook 03 shows it on whole slices: the gains that walk lie outside the frozen-Hurwitz region, the frozen-Hurwitz
# gains do not walk, and the spectral radius of the walking cycle (Floquet, `workbench.stability.poincare`) is what
# separates them. A tuner on that criterion — maximise the walking cycle's robustness, with the walk outcome as a
# constraint — does not exist yet: the **orbital tuner** is another issue. Until then, tune on the frozen criterion only
# as a first guess and check every result by walking it (`workbench tune --verify`).
