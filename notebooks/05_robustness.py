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
# # 05 · Robustness: the push envelope and model error
#
# How much the paper's controller takes before the walk is lost, in two directions:
#
# 1. **pushes** (section 6.1): a couple on the torso for 0.02 s during step 4, the controller told the bound
#    F0 = 1500 N m (eq 34 sizes k from it). For each onset within the step, the largest couple the walk recovers
#    from, with the stance foot pinned (the paper's pivot) and as a point foot that cannot pull on the ground;
# 2. **model error**: seeded plants whose masses, COM distances and inertias are off by up to ±10 % while the
#    controller keeps Table I: which fraction walks, and how far the limit cycle's torso angle moves.
#
# The sweep API does not exist yet (another issue): `workbench.analysis.robustness` builds these two sweeps as plain
# loops over `Walker.walk`.
#
# Run it: open it in Jupyter (jupytext reads this `.py`), or headless with
# `workbench notebooks --out /tmp/nb 05_robustness` (full size: about 4 minutes); `WORKBENCH_SHORT=1` (what the
# tests do) takes two onsets, a coarse bisection and three plants.

# %%
import dataclasses

import numpy as np

from workbench.analysis.montecarlo import DisturbanceModel, robustness_walks
from workbench.analysis.robustness import PERTURBED, limit_cycle_torso_deg, model_error_monte_carlo, push_envelope
from workbench.model.control import SurfaceGains
from workbench.plots import new_figure, save_figure
from workbench.report.notebooks import figure_path, short_mode
from workbench.walk.options import PushParams, SimOptions
from workbench.walk.walker import Walker

SHORT = short_mode()
ONSETS = np.array([0.05, 0.25]) if SHORT else np.linspace(0.0, 0.42, 22)  # s after the start of step 4
RESOLUTION = 100.0 if SHORT else 5.0  # N m, bisection bracket
PLANTS = 3 if SHORT else 48
MC_STEPS = 4 if SHORT else 20
paper = SurfaceGains.paper()
push_gains = SurfaceGains.paper(F0=1500.0)
push = PushParams.paper()
print(f"{'short' if SHORT else 'full-size'} run; push {push}; gains F0 = {push_gains.F0} N m")

# %% [markdown]
# ## The push envelope
#
# A push is **recovered** when the walk completes and, from some step on, every step's mean torso angle is back
# within 0.05° of the undisturbed limit cycle's (`workbench.analysis.push.recovery`). `largest_recovered_push` doubles
# the couple from a first guess while the walk recovers, then bisects; each trial walks 4 + 14 steps. The point foot
# ends a walk as `lift_off` the moment the vertical ground force would turn negative, which a forward couple on the
# torso does almost at once: its envelope is far below the pinned one.

# %%
pinned = Walker(options=SimOptions(pinned=True))
point = Walker()
limit = limit_cycle_torso_deg(point, push_gains)
print(f"limit cycle mean torso angle {limit:.4f} deg")
envelopes = {}
for name, walker, guess in (("pinned foot", pinned, 300.0), ("point foot", point, 50.0)):
    envelopes[name] = push_envelope(walker, push_gains, ONSETS, dataclasses.replace(push, torque=guess), limit,
                                    resolution=RESOLUTION)
    e = envelopes[name]
    print(f"{name}: {e.walks.sum()} walks in {e.wall_time_s:.1f} s; largest recovered (N m) per onset (s):")
    print("  " + ", ".join(f"{t:.3f}: {v:.0f}" for t, v in zip(e.onsets, e.torque)))

# %%
fig, ax = new_figure(figsize=(8.5, 5))
for (name, e), style in zip(envelopes.items(), ({"color": "tab:blue", "marker": "o"},
                                                {"color": "tab:red", "marker": "s"})):
    ax.plot(1000 * e.onsets, e.torque, label=f"{name} ({e.walks.sum()} walks)", **style)
ax.axhline(push.torque, color="k", ls="--", lw=1, label=f"the paper's push, {push.torque:.0f} N m")
ax.axvline(1000 * push.start, color="0.5", ls=":", lw=1, label=f"the paper's onset, {1000 * push.start:.0f} ms")
ax.set_ylim(0, 1.1 * max(push.torque, max(e.torque.max() for e in envelopes.values())))
ax.grid(alpha=0.3)
ax.set_xlabel(f"push onset after the start of step {push.step} (ms); the step lasts about 450 ms")
ax.set_ylabel(f"largest recovered couple (N m), {1000 * push.duration:.0f} ms push")
ax.set_title(f"push envelope: paper's gains, F0 = {push_gains.F0:.0f} N m, forward couple on the torso "
             f"(bisection to {RESOLUTION:.0f} N m)", fontsize=10)
ax.legend(fontsize=8)
save_figure(fig, figure_path("05_push_envelope.png"))
fig

# %% [markdown]
# ## Model error: a seeded Monte Carlo
#
# Each plant draws nine factors uniformly in [0.9, 1.1] (mass, COM distance and central inertia of the torso, the
# femurs and the tibias; `workbench.analysis.robustness.perturbed_params`); the controller's model, the reference gait
# and the gains stay the paper's (F0 = 0: no robustness budget). The compiled engine's one library walks every plant
# (the plant's numbers are a run-time input). A walk counts when it completes all its steps; the torso-angle
# shift is the last step's mean torso angle minus the nominal limit cycle's. With a point foot the failures are
# lift-offs; pinned, the same plants trip.

# %%
runs = {}
for name, options in (("point foot", SimOptions()), ("pinned foot", SimOptions(pinned=True))):
    runs[name] = model_error_monte_carlo(PLANTS, MC_STEPS, spread=0.10, seed=1, gains=paper, options=options)
    mc = runs[name]
    print(f"{name}: {PLANTS} plants x {MC_STEPS} steps in {mc.wall_time_s:.1f} s: {mc.walked_fraction:.0%} walk; "
          f"{mc.counts()}; torso shift of those that walk: "
          f"{np.nanmin(mc.torso_shift_deg) if np.isfinite(mc.torso_shift_deg).any() else float('nan'):+.3f} to "
          f"{np.nanmax(mc.torso_shift_deg) if np.isfinite(mc.torso_shift_deg).any() else float('nan'):+.3f} deg")

# %%
fig, (ax1, ax2, ax3) = new_figure(1, 3, figsize=(17, 5.2), gridspec_kw={"width_ratios": [1, 1.3, 2.2]})
fig.set_layout_engine("constrained")
names = list(runs)
statuses = sorted({s for mc in runs.values() for s in mc.counts()}, key=lambda s: (s != "completed", s))
colors = {"completed": "tab:green", "lift_off": "tab:red", "tripped": "tab:brown", "fell": "0.5"}
bottom = np.zeros(len(names))
for s in statuses:
    n = np.array([runs[k].counts().get(s, 0) for k in names])
    ax1.bar(names, n, bottom=bottom, color=colors.get(s, "k"), label=s)
    bottom += n
ax1.set_ylabel(f"plants (of {PLANTS})")
ax1.set_title(f"how {MC_STEPS}-step walks end", fontsize=10)
ax1.legend(fontsize=8)
shifts = [mc.torso_shift_deg[np.isfinite(mc.torso_shift_deg)] for mc in runs.values()]
ax2.hist(shifts, bins=15, range=(-1.2, 0.3), color=["tab:blue", "tab:orange"],
         label=[f"{name}: {v.size} walking, median {np.median(v) if v.size else np.nan:+.3f} deg"
                for name, v in zip(runs, shifts)])
ax2.set_xlabel("limit-cycle torso angle shift (deg)")
ax2.set_ylabel("plants")
ax2.set_title(f"mean torso angle of step {MC_STEPS} minus the nominal {runs[names[0]].nominal_deg:.3f} deg",
              fontsize=10)
ax2.legend(fontsize=8)
mc = runs["point foot"]
ok = mc.statuses == "completed"
jitter = np.random.default_rng(0).uniform(-0.15, 0.15, mc.statuses.size)
for j, p in enumerate(PERTURBED):
    err = 100 * (mc.factor(p) - 1.0)
    ax3.plot(j + jitter[ok], err[ok], "o", color="tab:green", ms=4, label="walks" if j == 0 else None)
    ax3.plot(j + jitter[~ok], err[~ok], "x", color="tab:red", ms=6, mew=1.5,
             label=f"fails ({', '.join(s for s in mc.counts() if s != 'completed')})" if j == 0 else None)
ax3.set_xticks(range(len(PERTURBED)), [p.replace("_", "\n") for p in PERTURBED], fontsize=8)
ax3.axhline(0, color="0.5", lw=0.8)
ax3.set_ylabel("plant error (%)")
ax3.set_title("point foot: each plant's nine errors, by outcome", fontsize=10)
ax3.legend(fontsize=8, loc="upper right")
fig.suptitle(f"model error: {PLANTS} seeded plants off Table I by up to ±10 %, controller on Table I "
             f"(paper's gains, F0 = 0)")
save_figure(fig, figure_path("05_model_error.png"))
fig

# %% [markdown]
# ## The mean first-passage time on rough ground
#
# How long does the walk last on ground it cannot see? Each walk starts from the settled cycle and meets a seeded
# rough ground: each foothold's rise over the last drawn from N(0, sigma^2) (`Ground.random`). The MFPT is the
# expected number of steps completed before a fall, estimated from censored walks under a constant per-step hazard
# (`workbench.analysis.mfpt`), with its 95 % interval; `workbench robustness --study` draws the full curves into
# `results/robustness/`, with model error and random pushes too.

# %%
engine = Walker().engine("compiled")
SIGMAS = [0.005, 0.015] if SHORT else [0.0025, 0.005, 0.0075, 0.01, 0.015]
MFPT_WALKS, MFPT_STEPS = (30, 20) if SHORT else (400, 100)
rough = {s: robustness_walks(engine, paper, DisturbanceModel(ground_sigma=s), MFPT_WALKS, MFPT_STEPS, seed=5)
         for s in SIGMAS}
for run in rough.values():
    print(run.message, "|", ", ".join(f"{k} {v}" for k, v in run.counts().items() if k != "completed"))

# %%
fig, ax = new_figure(figsize=(7.5, 4.5))
est = np.array([r.mfpt.mfpt for r in rough.values()])
lo = np.array([r.mfpt.mfpt_low for r in rough.values()])
hi = np.array([r.mfpt.mfpt_high for r in rough.values()])
mm = 1000 * np.array(SIGMAS)
shown = np.where(np.isfinite(est), est, MFPT_STEPS)
ax.plot(mm, shown, "o-", color="tab:blue", label="MFPT (arrow: no fall seen)")
ax.fill_between(mm, lo, np.where(np.isfinite(hi), hi, 10 * MFPT_STEPS), color="tab:blue", alpha=0.15,
                label="95 % interval")
for x in mm[~np.isfinite(est)]:
    ax.annotate("", (x, 3 * MFPT_STEPS), (x, MFPT_STEPS), arrowprops={"arrowstyle": "->"})
ax.set_yscale("log")
ax.set_xlabel("ground roughness sigma (mm per step)")
ax.set_ylabel("steps before a fall")
ax.set_title(f"paper's gains, eq 25, F0 = 0: {MFPT_WALKS} walks of {MFPT_STEPS} steps per point", fontsize=10)
ax.legend(fontsize=8)
save_figure(fig, figure_path("05_mfpt_rough_ground.png"))
fig

# %% [markdown]
# ## Reading
#
# - The pinned envelope is the paper's setting. It falls through the step (full-size run: about 430 N m at the
#   step's start, 320 N m at the paper's 100 ms, 130 N m near its end): the later the push, the less time before
#   the touchdown to bring the torso back. The paper's 700 N m is above it everywhere under eq 34's k
#   (`results/README.md` explains why: eq 34 under-budgets k; `robust_gain="coupled"` sizes it for how the couple
#   really reaches ds/dt). A point foot recovers about 45-195 N m: a forward couple on the torso soon asks the ground to
#   pull, and the walk is limited by the contact, not by the controller.
# - ±10 % model error loses about a quarter of the walks with the nominal gains and F0 = 0 (full-size run: 71 % of
#   the point-foot and 75 % of the pinned walks complete 20 steps; the point foot lifts off, the pinned foot trips
#   on the same plants). The walks that survive keep their torso within about 0.1° of the nominal cycle, a few
#   settle up to 1° lower. No single parameter separates the failures (the right panel; the strongest, the femurs'
#   COM distance, correlates 0.33 with failing): it is their combination that the computed-torque part of the law
#   mis-cancels, which F0 > 0 (eq 34) is meant to budget for.
