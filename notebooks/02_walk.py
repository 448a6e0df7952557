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
# # 02 A walk under the sliding-mode law
#
# The closed loop of section 4: the biped of notebook 01 walks the reference gait under the sliding-mode tracking
# law (eqs 27-34), with the rigid impact at every touchdown. This notebook walks the paper's 120 steps, shows the
# sliding variables reaching their boundary layer after each impact, the limit cycle the walk settles on and its
# Floquet multipliers, the paper's 700 N m torso push (section 6.1) with a pinned and with a point foot, a model
# error, and the ways a walk can end.
#
# Run it in Jupyter (`pip install -e '.[notebooks]'`, open this `.py` file as a notebook with jupytext), or headless:
# `workbench notebooks 02_walk --out /tmp/nb` (figures into `/tmp/nb`). `WORKBENCH_SHORT=1` (as the tests run it)
# walks a few steps instead of the paper's 120 (the numbers then describe the start of the walk, not its limit
# cycle). Walks run compiled (C, built once into the workbench's cache; the first run of a new model takes a few
# seconds to build). Each figure is shown and saved under `$WORKBENCH_FIGURES` (default: the working folder).

# %%
# %matplotlib inline
import dataclasses
import json

import numpy as np

import workbench as wb
from workbench import plots
from workbench.analysis.push import per_step_torso_mean, recovery
from workbench.core.verdict import DETAILS, STATUSES
from workbench.model.control import ControllerOptions, SurfaceGains
from workbench.report.notebooks import figure_path, short_mode
from workbench.stability.poincare import floquet
from workbench.walk.options import PushParams, SimOptions
from workbench.walk.walker import Walker

SHORT = short_mode()
STEPS = 6 if SHORT else 120  # the paper's walk: 120 steps
PUSH_STEPS = 7 if SHORT else 50  # the paper's push walk: 50 steps, the push in step 4
SETTLE = 10 if SHORT else 120  # steps walked to the limit cycle before linearising the step-to-step map
print(f"short mode: {SHORT}; {STEPS} steps, push walks of {PUSH_STEPS}, Floquet after {SETTLE}")


def show(fig, name):
    """Save ``fig`` as ``name`` where the notebook run collects figures, and return it to display."""
    plots.save_figure(fig, figure_path(name))
    return fig


# %% [markdown]
# ## The closed loop
#
# A `Walker` holds the plant (`BipedParams`, Table I), the reference (`GaitParams`), the controller's model of the
# plant (by default the plant itself, an exact model) and the sliding-mode law, built once; `walk(steps, gains)`
# integrates single support, locates the touchdown (the swing foot's height crossing zero going down ahead of the
# stance foot), applies the impact and relabelling, and repeats. The paper's gains (`SurfaceGains.paper()`):
# eta = 40, lam0 = 143, lam_a = diag(35, 7, 7, 7), alpha0 = 14, boundary layer phi = 0.01, F0 = 0 (no disturbance
# bound: k = eta). `SimOptions` holds the integration and the failure limits; a walk's options are per walk.

# %%
walker = Walker()
gains = SurfaceGains.paper()
print(gains.to_dict())
print(SimOptions())
walk = walker.walk(STEPS, gains)
print(f"{walk.status}: {walk.message} (wall time {walk.wall_time_s:.2f} s, engine {walk.meta['method']})")
summary = walk.summary()
print(json.dumps(summary, indent=1))

# %% [markdown]
# The first four steps (Fig 3 of the paper): the swing foot lands a little short of the reference's L = 0.45 m
# (the tracking error each impact leaves), and the walk settles on a slightly shorter, slower step.

# %%
show(plots.stick_figure(walk, walker.plant, range(1, min(STEPS, 4) + 1)), "02_stick_figure.png")

# %% [markdown]
# The torso (Fig 5): unactuated, it is steered through the surfaces' alpha0 and lam0 terms (eq 27) and stays within
# a few tenths of a degree of its 5° reference (eq 14); the mean over the last 20 steps is the paper's headline
# number (5.2° in the paper).

# %%
show(plots.torso_plots(walk, summary["mean_torso_angle_deg"]), "02_torso.png")

# %% [markdown]
# ## Reaching the boundary layer (eqs 27-30)
#
# Each impact's velocity jump (notebook 01) throws the sliding variables s = de_a + lam_a e_a + alpha0 de0 + lam0 e0
# (eq 27) off zero. The law (eq 30, sgn replaced by sat(s/phi)) makes ds/dt = -k sat(s/phi) exactly when the model
# is exact, so outside the layer |s| falls at the constant rate k = eta (eq 34 with F0 = 0): each s_i reaches the
# boundary layer |s_i| <= phi_i after (|s_i(0+)| - phi_i) / eta_i, and decays as exp(-k t / phi) inside it. Below,
# that prediction from each step's post-impact s next to the time measured on the walk's samples (1 ms apart, so
# they agree to a sample). The reaching phase is where the torques and the vertical ground force peak.

# %%
eta, phi = np.array(gains.eta), np.array(gains.phi)
for k in (2, 3):
    sl = walk.step_slice(k)
    s, t_step = walk.s[sl], walk.t_step[sl]
    predicted = np.maximum(np.abs(s[0]) - phi, 0.0) / eta
    measured = [t_step[np.argmax(np.abs(s[:, i]) <= phi[i])] for i in range(4)]
    print(f"step {k}: s(0+) = {np.round(s[0], 3)}; reaches |s| <= phi after predicted {np.round(predicted, 4)} s, "
          f"measured {np.round(measured, 4)} s")

# %%
show(plots.reaching_plots(walk, walker.gait.reference, steps=(2, 3), phi=gains.phi), "02_reaching.png")

# %% [markdown]
# ## The limit cycle
#
# After the first few steps every step looks the same: the walk has settled on a period-one cycle (Fig 4: the
# phase plots of the actuated joints, the last step drawn over all of them). The test of that cycle's stability is
# the step-to-step (Poincaré) map P from one post-impact state to the next: the cycle is a fixed point x* = P(x*),
# locally exponentially stable when every eigenvalue of dP/dx at x* (the Floquet multipliers) lies inside the unit
# circle. `workbench.stability.poincare.floquet` walks to the cycle and linearises P by central differences of whole
# steps. This accounts for the impacts and the time variation, which the frozen-time Hurwitz test of section 5 does not
# (notebook 03): the paper's gains fail that test, yet walk a stable cycle.

# %%
show(plots.phase_plots(walk), "02_phase_plots.png")

# %%
cycle = floquet(gains, walker, settle_steps=SETTLE)
print(cycle.report())

# %% [markdown]
# The distance between successive post-impact states shrinks step after step at the rate of the largest multiplier
# (the slowest mode), until it reaches the integration's accuracy.

# %%
x_plus = np.hstack([walk.steps.q_plus, walk.steps.dq_plus])  # (steps, 10): post-impact state after each touchdown
gap = np.linalg.norm(np.diff(x_plus, axis=0), axis=1)  # |x+_k - x+_(k-1)|
fig, ax = plots.new_figure(figsize=(8, 4.5))
k = np.arange(2, len(x_plus) + 1)
ax.semilogy(k, gap, "o-", ms=3, label="|x⁺ₖ - x⁺ₖ₋₁| along the walk")
rho = cycle.spectral_radius
anchor = min(len(k) // 2, 20)  # draw the multiplier's rate through one point of the walk's own sequence
rate = gap[anchor] * rho ** (k - k[anchor])
keep = rate > 0.3 * gap.min()
ax.semilogy(k[keep], rate[keep], "k--", lw=1, label=f"rate of the largest Floquet multiplier, {rho:.4f} per step")
ax.set_xlabel("step k")
ax.set_ylabel("|x⁺ₖ - x⁺ₖ₋₁| (2-norm of rad and rad/s)")
ax.set_title(f"Convergence to the limit cycle (spectral radius {rho:.4f}: {'stable' if cycle.stable else 'unstable'})")
ax.grid(alpha=0.3, which="both")
ax.legend(fontsize=8)
show(fig, "02_convergence.png")

# %% [markdown]
# ## A push (section 6.1)
#
# The paper pushes the torso with a pure couple of 700 N m for 0.02 s in step 4 (`PushParams.paper()`: from 0.10 s
# into the step, + pitching it forward) and tells the controller the bound F0 = 1500 N m, so k = eta + |alpha0| F0 /
# D00 (eq 34). The paper models the stance foot as a pivot and does not report the ground force, so the push is
# walked twice: with the foot pinned (`SimOptions(pinned=True)`: a foot that would lift off is held down) and with a
# point foot (a walk ends `lift_off` when the vertical ground force would have to pull). A walk that fails returns a
# result with the data up to the failure, its `status`, its `detail` (which limit) and a `message`.

# %%
push = PushParams.paper()
push_gains = SurfaceGains.paper(F0=1500.0)
limit_deg = float(per_step_torso_mean(walk)[-1])  # one step's mean torso angle on the undisturbed cycle
pushes = {}
for torque in (push.torque, 300.0):
    for foot, options in (("pinned", SimOptions(pinned=True)), ("point", SimOptions())):
        this = dataclasses.replace(push, torque=torque)
        r = walker.walk(PUSH_STEPS, push_gains, this, options=options)
        recovered, after = recovery(r, this, limit_deg)
        pushes[torque, foot] = r
        print(f"{torque:5.0f} N m, {foot:6} foot: {r.status:10} detail {r.detail or '-':6} recovered {recovered!s:5} "
              f"(steps to recover {after}); min F_y {np.round(r.grf[:, 1].min()) + 0.0:6.0f} N\n    {r.message}")

# %% [markdown]
# The paper's push is not recovered with eq 34's k: with tau from eq 26 and the model's torso acceleration of
# eq 25, a torso disturbance also leaks into the actuated rows and reaches ds/dt through (alpha0 - Daa⁻¹ Da0), some
# 24-35 times what eq 34 budgets for (docs/conventions.md), so the reaching condition (eq 29) is not met and the
# pinned walk falls; a point foot lifts off during or soon after the push, at 700 and at 300 N m (the pinned foot
# would have to pull on the ground with over 1000 N). Below: the torso angle of the pinned 700 N m walk and of the
# pinned 300 N m push, which the same gains do recover.

# %%
show(plots.push_torso_plot(pushes[push.torque, "pinned"], push, limit_deg), "02_push_700_pinned.png")

# %%
show(plots.push_torso_plot(pushes[300.0, "pinned"], dataclasses.replace(push, torque=300.0), limit_deg),
     "02_push_300_pinned.png")

# %% [markdown]
# `robust_gain="coupled"` sizes k for how the couple really reaches ds/dt, k = eta + |alpha0 - Daa⁻¹ Da0| F0 /
# (D00 - Da0ᵀ Daa⁻¹ Da0): the paper's push is then recovered, at the price of torques no actuator has.

# %%
coupled_walker = Walker(controller=ControllerOptions(robust_gain="coupled"))
coupled = coupled_walker.walk(PUSH_STEPS, push_gains, push)
ok, after = recovery(coupled, push, limit_deg)
print(f"coupled k, point foot: {coupled.status} ({coupled.message}); recovered {ok} (steps to recover {after}); "
      f"min F_y {coupled.grf[:, 1].min():.0f} N")
print("peak torques (N m):", np.round(np.abs(coupled.tau).max(axis=0)), "vs undisturbed",
      np.round(summary["peak_torque_Nm"]))

# %% [markdown]
# ## A model error
#
# The controller computes its torques from its own model of the robot (eqs 25-26). Here it believes the torso is
# 10 % lighter than it is; F0 = 200 N m bounds the torso-row error that this leaves, so k = eta + |alpha0| F0 / D00
# (about twice eta). The walk still completes and the torso stays within hundredths of a degree of the exact-model
# cycle, but the torques of the reaching phase are larger: the larger k, and torques computed for the wrong torso.

# %%
plant = wb.BipedParams.paper()
model = dataclasses.replace(plant, m_torso=0.9 * plant.m_torso)
wrong_walker = Walker(plant=plant, model=model)
wrong = wrong_walker.walk(STEPS, SurfaceGains.paper(F0=200.0))
print(f"{wrong.status}: {wrong.message}")
exact_deg, wrong_deg = summary["mean_torso_angle_deg"], wrong.summary()["mean_torso_angle_deg"]
print(f"mean torso angle over the last 20 steps: exact model {exact_deg:.3f} deg, 10% lighter torso model "
      f"{wrong_deg:.3f} deg")
print("peak torques (N m): exact", np.round(summary["peak_torque_Nm"], 1), "model error",
      np.round(wrong.summary()["peak_torque_Nm"], 1))

# %%
fig, (a, b, c) = plots.new_figure(1, 3, figsize=(15, 4.2))
first = min(STEPS, 6)
for r, label in ((walk, f"exact model (mean {exact_deg:.3f} deg)"),
                 (wrong, f"torso 10 % lighter in the model, F0 = 200 N m (mean {wrong_deg:.3f} deg)")):
    sel = r.step <= first
    a.plot(r.t[sel], np.degrees(r.q[sel, 4]), lw=0.9)
    last = r.step_slice(r.steps_completed)
    b.plot(r.t_step[last], np.degrees(r.q[last, 4]), lw=1.2, label=label)
    c.plot(r.t_step[last], r.tau[last, 1], lw=1.2)
for ax in (a, b):
    ax.axhline(np.degrees(walker.gait_params.torso_angle), color="k", ls="--", lw=0.8)
    ax.set_ylabel("q0 (deg)")
a.set_xlabel("t (s)")
a.set_title(f"(a) torso angle, steps 1-{first} (dashed: q0_d = 5 deg)")
b.legend(fontsize=8, loc="upper right")
b.set_xlabel("t since touchdown (s)")
b.set_title(f"(b) torso angle, last step ({walk.steps_completed})")
c.set_xlabel("t since touchdown (s)")
c.set_ylabel("tau2 stance hip (N m)")
c.set_title("(c) stance-hip torque, last step")
for ax in (a, b, c):
    ax.grid(alpha=0.3)
fig.suptitle("A torso-mass error in the controller's model")
fig.tight_layout()
show(fig, "02_model_error.png")

# %% [markdown]
# ## How a walk ends
#
# Every walk ends with one of `workbench.core.verdict.STATUSES`; `detail` names the limit (`verdict.DETAILS`). Both walk
# engines (compiled and CVODES) check the same rules in the same order and give the same status and message.

# %%
for status, meaning in STATUSES.items():
    print(f"{status:16} {meaning}")
print()
for detail, meaning in DETAILS.items():
    print(f"  {detail:18} {meaning}")
print()
walks = {"nominal": walk, **{f"push {t:.0f} N m, {f} foot": r for (t, f), r in pushes.items()},
         "push 700 N m, coupled k": coupled, "model error": wrong}
for name, r in walks.items():
    print(f"{name:28} {r.status:10} {r.detail or '-':8} {r.steps_completed:4d} steps")
