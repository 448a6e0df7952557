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
# # 01 The robot, its coordinates, the reference gait and the impact
#
# The five-link planar biped of "Robust control of underactuated bipeds using sliding modes" as the workbench models
# it: how Table I is read (`BipedParams`), the coordinates q = [q1, q2, q3, q4, q0], the reference gait of section 3
# (`Gait`, eqs 8-22), the rigid impact at touchdown (`Biped.impact`, eqs 2-7) and the two printed equations the
# workbench corrects (eqs 11 and 21). Every number comes from a `casadi.Function` of the library; this notebook
# only evaluates and draws them. The choices are stated in `docs/conventions.md`.
#
# Run it in Jupyter (`pip install -e '.[notebooks]'`, then open this `.py` file as a notebook with jupytext), or
# headless: `workbench notebooks 01_model_and_gait --out /tmp/nb` (figures into `/tmp/nb`).
# `WORKBENCH_SHORT=1` (as the tests run it) uses coarser time grids. Each figure is shown and saved under
# `$WORKBENCH_FIGURES` (default: the working folder).

# %%
# %matplotlib inline
import matplotlib
import numpy as np

import workbench as wb
from workbench.model.biped import COORDINATES, LINKS
from workbench.model.gait import leg_inverse_kinematics
from workbench.model.params import to_dict
from workbench.plots import new_figure, save_figure
from workbench.report.notebooks import figure_path, short_mode

SHORT = short_mode()
N = 91 if SHORT else 451  # samples over one step
biped = wb.Biped()  # Table I, inertias about the proximal joint
gait = wb.Gait()  # section 3's gait with the pinned hip heights
p, g = biped.params, gait.params
T = gait.step_time
print(f"short mode: {SHORT}; {N} samples per step")


def col(x):
    """A casadi DM as a flat numpy array."""
    return np.array(x, dtype=float).ravel()


# %% [markdown]
# ## Table I and how it is read
#
# Table I gives each link's mass, a centre-of-mass distance and a moment of inertia, without saying from where the
# distance is measured or about which point the inertia is taken. The default reading
# (`BipedParams(inertia_about="proximal")`) measures both from / about the link's **proximal** joint (the hip for
# the torso and the femurs, the knee for the tibias), so the central inertia that enters the kinetic energy is
# I_c = I - m d². The reason: read as a central inertia, the torso's 7.0 kg m² would need a radius of gyration
# sqrt(I/m) = 0.37 m, more than half its 0.55 m length; about the hip it leaves 1.555 kg m², close to a uniform rod's
# m l²/12 = 1.26 kg m². `inertia_about="com"` reads the table's values as central inertias instead.

# %%
com_reading = wb.BipedParams(inertia_about="com")
print(f"{'link':6} {'m (kg)':>7} {'d (m)':>6} {'I table':>8} {'I_c proximal':>13} {'I_c com':>8} "
      f"{'sqrt(I/m) (m)':>14} {'length/2 (m)':>13}")
for link in ("torso", "femur", "tibia"):
    m, d, i, length = (getattr(p, f"{k}_{link}") for k in ("m", "com", "inertia", "len"))
    print(f"{link:6} {m:7.1f} {d:6.2f} {i:8.2f} {p.central_inertia(link):13.5f} "
          f"{com_reading.central_inertia(link):8.2f} {np.sqrt(i / m):14.3f} {length / 2:13.3f}")
print(f"total mass {p.total_mass} kg, leg length L1 + L2 = {p.leg_length} m, g = {p.gravity} m/s^2")
to_dict(p)

# %% [markdown]
# ## Coordinates
#
# q = [q1, q2, q3, q4, q0] (`workbench.model.biped.COORDINATES`), the stance foot at the origin, x forward, y up:
# q1 stance knee, q2 stance hip, q3 swing hip, q4 swing knee (relative angles), q0 the torso's absolute angle from
# the upward vertical, positive leaning forward. The links' absolute angles are those of eqs 15-18: the stance tibia
# at q0 + q1 + q2 and the stance femur at q0 + q2, measured "up" from the foot; the swing femur at q3 - q0 and the
# swing tibia at q3 - q0 - q4, measured "down" from the hip. Below: the reference configuration 0.1 s into the step
# (the swing foot still behind), every joint and link centre of mass from `Biped.kinematics`.

# %%
t_pose = 0.1  # s into the step
q_mid = col(gait.reference(t=t_pose)["q_d"])
kin = {k: col(v) if k != "coms" else np.array(v) for k, v in biped.kinematics(q=q_mid).items()}
print("q =", ", ".join(f"{n} = {v:+.4f}" for n, v in zip(COORDINATES, q_mid)), "rad")

fig, ax = new_figure(figsize=(6.5, 7.5))
foot0 = np.zeros(2)
chain = {"stance leg": [foot0, kin["stance_knee"], kin["hip"]], "swing leg": [kin["hip"], kin["swing_knee"],
                                                                             kin["swing_foot"]],
         "torso": [kin["hip"], kin["torso_top"]]}
for (name, pts), colour in zip(chain.items(), ("tab:blue", "tab:orange", "0.35")):
    pts = np.array(pts)
    ax.plot(pts[:, 0], pts[:, 1], "-o", color=colour, lw=4 if name == "torso" else 3, ms=7, label=name)
ax.plot(kin["coms"][0], kin["coms"][1], "kD", ms=6, mfc="w", label="link centres of mass")
ax.plot(*kin["com"], "k*", ms=13, label="whole-body centre of mass")
ax.plot([kin["hip"][0]] * 2, [kin["hip"][1], kin["hip"][1] + 0.45], "k:", lw=1)
labels = {"stance foot (origin)": (foot0, (0.08, -0.07)),
          "stance knee: q1": (kin["stance_knee"], (0.12, 0.0)),
          "hip: q2 (stance), q3 (swing)": (kin["hip"], (0.12, -0.06)),
          "swing knee: q4": (kin["swing_knee"], (-0.30, 0.03)),
          "swing foot": (kin["swing_foot"], (-0.22, 0.06)),
          "torso: q0 from the upward vertical": (kin["torso_top"], (-0.62, 0.04))}
for text, (xy, off) in labels.items():
    ax.annotate(text, xy, xy + np.array(off), fontsize=9, arrowprops={"arrowstyle": "->", "lw": 0.7})
ax.axhline(0, color="k", lw=0.8)
ax.set_aspect("equal")
ax.set_xlim(-0.7, 0.6)
ax.set_ylim(-0.12, 1.45)
ax.set_xlabel("x (m), forward")
ax.set_ylabel("y (m), up")
ax.set_title(f"Reference configuration at t = {t_pose} s into the step\n"
             + ", ".join(f"{n} = {v:+.2f}" for n, v in zip(COORDINATES, q_mid)) + " rad", fontsize=10)
ax.legend(loc="upper right", fontsize=8)
ax.grid(alpha=0.3)
save_figure(fig, figure_path("01_coordinates.png"))
fig

# %% [markdown]
# ## The reference gait (eqs 8-22)
#
# In task space the swing foot runs from x_e = -L to +L (a quintic in t, eqs 8-9; with v0 = vf = 2L/T and zero end
# accelerations it is a straight line), on the parabola y_e of eq 11 (apex H); the hip follows at x_h = x_e / 2
# (eq 12) on the parabola of eq 13 through 0.78 m at mid-stance and 0.74 m at the step ends (pinned), the torso at
# the constant q0_d = 5° (eq 14). The inverse kinematics of eqs 19-22 turns this into q_d(t); dq_d and ddq_d are by
# automatic differentiation. `Gait.reference.map(n)` evaluates the whole grid in one call with named outputs.

# %%
print(to_dict(g))
ts = np.linspace(0.0, T, N)
ref = {k: np.array(v) for k, v in gait.reference.map(N)(t=ts).items()}  # q_d, dq_d, ddq_d: (5, N) each
task = {k: col(v) for k, v in gait.task_space.map(N)(t=ts).items()}  # x_e, y_e, x_h, y_h: (N,) each
poses = {k: np.array(v) for k, v in biped.kinematics.map(N)(q=ref["q_d"]).items()}
print(f"hip speed {np.ptp(task['x_h']) / T:.3f} m/s; swing-foot apex {task['y_e'].max():.3f} m at "
      f"x_e = {task['x_e'][np.argmax(task['y_e'])]:+.3f} m; "
      f"hip height {task['y_h'].min():.3f}-{task['y_h'].max():.3f} m")

# %%
fig, ax = new_figure(figsize=(8.5, 7))
every = max(1, int(round(0.05 / (ts[1] - ts[0]))))  # one pose every 50 ms
cmap = matplotlib.colormaps["viridis"]
for j in range(0, N, every):
    c = cmap(ts[j] / T)
    pts = np.stack([np.zeros(2), poses["stance_knee"][:, j], poses["hip"][:, j], poses["swing_knee"][:, j],
                    poses["swing_foot"][:, j]])
    ax.plot(pts[:3, 0], pts[:3, 1], ":", color=c, lw=1.3)
    ax.plot(pts[2:, 0], pts[2:, 1], "-", color=c, lw=1.3)
    ax.plot([poses["hip"][0, j], poses["torso_top"][0, j]], [poses["hip"][1, j], poses["torso_top"][1, j]], "-",
            color=c, lw=2.2)
ax.plot(task["x_e"], task["y_e"], "r-", lw=1.5, label="swing foot (x_e, y_e), eqs 8-11")
ax.plot(task["x_h"], task["y_h"], "m-", lw=1.5, label="hip (x_h, y_h), eqs 12-13")
ax.axhline(0, color="k", lw=0.8)
ax.set_aspect("equal")
ax.set_xlabel("x (m), stance foot at 0")
ax.set_ylabel("y (m)")
sm = matplotlib.cm.ScalarMappable(cmap=cmap, norm=matplotlib.colors.Normalize(0, T))
fig.colorbar(sm, ax=ax, label="t (s)", shrink=0.8)
ax.set_xlim(-0.6, 0.55)
ax.set_title(f"Reference gait over one step (T = {T} s, L = {g.step_length} m, H = {g.step_height} m)\n"
             f"a pose every {every * (ts[1] - ts[0]) * 1000:.0f} ms, stance leg dotted")
ax.legend(loc="upper left", fontsize=8)
save_figure(fig, figure_path("01_gait_stick.png"))
fig

# %% [markdown]
# Joint angles, velocities and accelerations against time. The clock restarts at each touchdown; if the foot has
# not landed by T the reference continues in joint space with its position and velocity at T (C1, never NaN), so
# the acceleration jumps to zero at T, which is why T is an integration breakpoint. Drawn to 1.3 T to show it.

# %%
t_long = np.linspace(0.0, 1.3 * T, int(1.3 * N))
long = {k: np.array(v) for k, v in gait.reference.map(len(t_long))(t=t_long).items()}
names = ("q1 stance knee", "q2 stance hip", "q3 swing hip", "q4 swing knee", "q0 torso")
fig, axes = new_figure(3, 1, figsize=(10, 9), sharex=True)
for ax, key, unit in zip(axes, ("q_d", "dq_d", "ddq_d"), ("rad", "rad/s", "rad/s²")):
    for i in range(5):
        ax.plot(t_long, long[key][i], lw=1.4, label=names[i])
    ax.axvline(T, color="k", ls="--", lw=0.8)
    ax.axvspan(T, t_long[-1], color="0.9", zorder=0)
    ax.set_ylabel(f"{key} ({unit})")
    ax.grid(alpha=0.3)
axes[0].text(T, axes[0].get_ylim()[1], " t > T: continued in joint space", va="top", fontsize=8)
axes[0].legend(ncol=5, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.04))
axes[-1].set_xlabel("t since touchdown (s)")
axes[0].set_title("Reference joint trajectories q_d(t), dq_d(t), ddq_d(t) (eqs 19-22 and AD)")
save_figure(fig, figure_path("01_gait_joints.png"))
fig

# %% [markdown]
# ## Two printed equations the workbench corrects
#
# **Eq 11.** The paper prints the swing foot's height as y_e = c2e x_e² + H with c2e = -4H/L². At the step ends
# x_e = ±L that gives y_e = -4H + H = -3H: the foot 15 cm **below** the ground where it should touch it. The
# parabola through (±L, 0) with apex H has c2e = -H/L², which the workbench uses (`Gait.task_space`). Below, the
# printed coefficient evaluated on the library's own x_e(t), next to the library's y_e(t).

# %%
L, H = g.step_length, g.step_height
y_printed = -4 * H / L**2 * task["x_e"] ** 2 + H  # eq 11 as printed, on the library's x_e(t)
print(f"x_e(0) = {task['x_e'][0]:+.3f} m, x_e(T) = {task['x_e'][-1]:+.3f} m (-L and +L)")
print(f"eq 11 as printed (c2e = -4H/L^2): y_e(0) = {y_printed[0]:+.4f} m, y_e(T) = {y_printed[-1]:+.4f} m "
      f"(-3H = {-3 * H:+.4f} m)")
print(f"workbench (c2e = -H/L^2)        : y_e(0) = {task['y_e'][0]:+.4f} m, y_e(T) = {task['y_e'][-1]:+.4f} m, "
      f"apex {task['y_e'].max():.4f} m = H")

fig, ax = new_figure(figsize=(9, 4.5))
ax.plot(task["x_e"], task["y_e"], lw=2, label="workbench, c2e = -H/L² (Gait.task_space)")
ax.plot(task["x_e"], y_printed, "--", lw=2, label="eq 11 as printed, c2e = -4H/L²")
ax.plot([-L, L], [-3 * H] * 2, "rx", ms=10, mew=2, label=f"printed: y_e(±L) = -3H = {-3 * H:.2f} m")
ax.axhline(0, color="k", lw=0.8)
ax.set_xlabel("x_e (m), swing foot relative to the stance foot")
ax.set_ylabel("y_e (m)")
ax.set_title("Eq 11 erratum: the printed swing-foot parabola ends below the ground")
ax.legend(fontsize=8)
ax.grid(alpha=0.3)
save_figure(fig, figure_path("01_eq11_erratum.png"))
fig

# %% [markdown]
# **Eq 21.** The swing femur's angle has a sign slip in the printed denominator; the workbench uses atan2 with
# -x_eh L1 sin q4 - y_eh (L2 + L1 cos q4) (`workbench.model.gait.leg_inverse_kinematics(..., swing=True)`). As printed,
# q3 is off by up to 1.11 rad along this gait (measured in `tests/test_gait.py`). The check that matters is the round
# trip: the library's inverse kinematics, put through forward kinematics (`Biped.kinematics`, eqs 15-18), must land the
# hip and the swing foot where the task space asks, at every sample of the step.

# %%
L1, L2 = p.len_tibia, p.len_femur
q4_ik, femur_ik, _ = leg_inverse_kinematics(task["x_e"] - task["x_h"], task["y_e"] - task["y_h"], L1, L2, swing=True)
q3_ik = col(femur_ik) + g.torso_angle  # the swing femur is "down" at q3 - q0
err_hip = np.abs(poses["hip"] - np.stack([task["x_h"], task["y_h"]])).max()
err_foot = np.abs(poses["swing_foot"] - np.stack([task["x_e"], task["y_e"]])).max()
dq3, dq4 = np.abs(q3_ik - ref["q_d"][2]).max(), np.abs(col(q4_ik) - ref["q_d"][3]).max()
print(f"leg_inverse_kinematics (swing) vs Gait.reference: max |q3 diff| = {dq3:.1e} rad, max |q4 diff| = {dq4:.1e} rad")
print(f"forward kinematics of q_d(t) over {N} samples: max |hip - (x_h, y_h)| = {err_hip:.1e} m, "
      f"max |swing foot - (x_e, y_e)| = {err_foot:.1e} m")
print("swing foot at t = 0 and T:", np.round(poses["swing_foot"][:, [0, -1]].T, 12).tolist(), "m")

# %% [markdown]
# ## The impact at touchdown (eqs 2-7)
#
# At touchdown the swing foot becomes a pivot. On the 7-DOF floating model (q plus the stance foot's position) the
# impulse is λ = -(J Dc⁻¹ Jᵀ)⁻¹ J dq⁻ and the velocity jumps to dq⁺ = dq⁻ + Dc⁻¹ Jᵀ λ, so the new stance foot stops
# (eq 6); then the legs exchange roles, q1' = q4, q2' = -q3, q3' = -q2, q4' = q1, q0' = q0 (`Biped.impact`). Applied
# to the reference's touchdown state q_d(T), dq_d(T): the post-impact velocities are far from the reference's
# dq_d(0) of the next step, and this mismatch is what throws s off the sliding surfaces after every impact (the
# reaching phase of notebook 02).

# %%
q_T, dq_T = (col(gait.reference(t=T)[k]) for k in ("q_d", "dq_d"))
out = biped.impact(q=q_T, dq=dq_T)
q_plus, dq_plus, impulse = (col(out[k]) for k in ("q_plus", "dq_plus", "impulse"))
dq_minus_new = col(biped.relabel(q=q_T, dq=dq_T)["dq_new"])  # the pre-impact velocity in the new labelling
dq_next = col(gait.reference(t=0.0)["dq_d"])
print(f"impulse on the new stance foot: ({impulse[0]:+.3f}, {impulse[1]:+.3f}) N s (vertical > 0: pushes up)")
print(f"{'':5} {'dq- (relabelled)':>17} {'dq+':>9} {'dq_d(0)':>9}   rad/s")
for n, a, b_, c in zip(COORDINATES, dq_minus_new, dq_plus, dq_next):
    print(f"{n:5} {a:17.3f} {b_:9.3f} {c:9.3f}")
q_next = col(gait.reference(t=0.0)["q_d"])
print(f"the impact keeps the configuration (relabelled): max |q+ - q_d(0)| = {np.abs(q_plus - q_next).max():.1e} rad")

# %% [markdown]
# Momentum: the only impulsive force acts at the new stance foot, so the angular momentum about that point is
# conserved through the impact (`Biped.angular_momentum`, and `floating_angular_momentum` on the 7-DOF model). The
# impact is inelastic: kinetic energy is lost, the potential energy (same configuration) is not. The old stance foot
# leaves the ground upward (the floating model's post-impact foot velocity), as a walk needs.

# %%
foot_T = col(biped.swing_foot(q=q_T, dq=dq_T)["p"])  # where the impulse acts (≈ (L, 0))
qc = np.r_[q_T, 0.0, 0.0]
dqc_plus = col(biped.impact_map(q=q_T, dq=dq_T)["dqc_plus"])
h_before = float(biped.angular_momentum(q=q_T, dq=dq_T, point=foot_T)["h"])
h_after_floating = float(biped.floating_angular_momentum(qc=qc, dqc=dqc_plus, point=foot_T)["h"])
h_after = float(biped.angular_momentum(q=q_plus, dq=dq_plus, point=[0.0, 0.0])["h"])  # new frame: foot at origin
h_old_foot = (float(biped.angular_momentum(q=q_T, dq=dq_T, point=[0.0, 0.0])["h"]),
              float(biped.floating_angular_momentum(qc=qc, dqc=dqc_plus, point=[0.0, 0.0])["h"]))
print(f"angular momentum about the new stance foot {np.round(foot_T, 9)} m (kg m^2/s):")
print(f"  before {h_before:.12f}, after (floating model) {h_after_floating:.12f}, after (relabelled) {h_after:.12f}")
print(f"  |change| = {max(abs(h_after - h_before), abs(h_after_floating - h_before)):.1e}")
print(f"about the old stance foot it is not conserved: {h_old_foot[0]:.3f} -> {h_old_foot[1]:.3f} kg m^2/s")
k_minus, v_minus = (float(v) for v in biped.energy(q=q_T, dq=dq_T).values())
k_plus, v_plus = (float(v) for v in biped.energy(q=q_plus, dq=dq_plus).values())
print(f"kinetic energy {k_minus:.3f} -> {k_plus:.3f} J (lost {k_minus - k_plus:.3f} J, {1 - k_plus / k_minus:.1%}); "
      f"potential {v_minus:.3f} -> {v_plus:.3f} J")
print(f"old stance foot's velocity just after the impact: ({dqc_plus[5]:+.4f}, {dqc_plus[6]:+.4f}) m/s (up: it lifts)")

# %%
fig, (a, b) = new_figure(1, 2, figsize=(13, 5), gridspec_kw={"width_ratios": [1.4, 1]})
x = np.arange(5)
for k, (vals, label) in enumerate(((dq_minus_new, "dq⁻ just before (relabelled)"), (dq_plus, "dq⁺ just after"),
                                   (dq_next, "reference dq_d(0) of the next step"))):
    a.bar(x + (k - 1) * 0.27, vals, 0.27, label=label)
a.set_xticks(x, [f"{n}\n{w}" for n, w in zip(COORDINATES, ("st. knee", "st. hip", "sw. hip", "sw. knee", "torso"))])
a.axhline(0, color="k", lw=0.6)
a.set_ylabel("joint velocity (rad/s)")
a.set_title("(a) velocity jump at the reference touchdown, in the new step's labelling")
a.legend(fontsize=8)
a.grid(alpha=0.3, axis="y")
pose = {k: col(v) for k, v in biped.kinematics(q=q_T).items() if k != "coms"}
pts = np.stack([np.zeros(2), pose["stance_knee"], pose["hip"], pose["swing_knee"], pose["swing_foot"]])
b.plot(pts[:3, 0], pts[:3, 1], "-o", color="tab:blue", lw=2.5, label="old stance leg (lifts off)")
b.plot(pts[2:, 0], pts[2:, 1], "-o", color="tab:orange", lw=2.5, label="old swing leg (new stance)")
b.plot([pose["hip"][0], pose["torso_top"][0]], [pose["hip"][1], pose["torso_top"][1]], "-", color="0.35", lw=4)
scale = 0.03  # m per N s
b.annotate("", foot_T + scale * impulse, foot_T, arrowprops={"arrowstyle": "-|>", "color": "crimson", "lw": 2})
b.text(*(foot_T + [0.04, 0.2]), f"impulse on the\nnew stance foot\n({impulse[0]:.2f}, {impulse[1]:.2f}) N s",
       color="crimson", ha="left", fontsize=9)
b.axhline(0, color="k", lw=0.8)
b.set_aspect("equal")
b.set_xlim(-0.25, 0.95)
b.set_xlabel("x (m)")
b.set_ylabel("y (m)")
b.set_title(f"(b) touchdown pose at t = T, impulse drawn at {scale} m per N s")
b.legend(fontsize=8, loc="upper left")
b.grid(alpha=0.3)
fig.suptitle(f"Impact (eq 7): angular momentum about the new foot {h_before:.4f} -> {h_after:.4f} kg m²/s, kinetic "
             f"energy {k_minus:.1f} -> {k_plus:.1f} J")
fig.tight_layout()
save_figure(fig, figure_path("01_impact.png"))
fig

# %% [markdown]
# ## What the Table I reading changes
#
# The same impact with the table's inertias read as central ones (`inertia_about="com"`): the torso is then 4.5
# times, the femurs and tibias 6 to 11 times harder to turn about their centres of mass. The impulse and the
# post-impact velocities change by far more than any tolerance (printed below): the reading is not a detail.
# (The reference gait does not depend on the inertias.)

# %%
biped_com = wb.Biped(com_reading)
out_com = biped_com.impact(q=q_T, dq=dq_T)
print(f"{'reading':10} {'impulse (N s)':>18} " + " ".join(f"{'dq+ ' + n:>8}" for n in COORDINATES))
for label, o in (("proximal", out), ("com", out_com)):
    print(f"{label:10} {np.array2string(col(o['impulse']), precision=3):>18} "
          + " ".join(f"{v:8.3f}" for v in col(o["dq_plus"])))
D_prox, D_com = (np.array(b_.mass_matrix(q=q_T)["D"]) for b_ in (biped, biped_com))
print(f"D00 (torso row) at q_d(T): proximal {D_prox[4, 4]:.3f}, com {D_com[4, 4]:.3f} kg m^2")
print("links in order", LINKS, "| central inertias (kg m^2), proximal:",
      [round(p.central_inertia(k), 5) for k in ("torso", "femur", "tibia")], "com:",
      [com_reading.central_inertia(k) for k in ("torso", "femur", "tibia")])
