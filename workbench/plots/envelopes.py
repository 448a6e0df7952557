"""The robustness envelopes' figures (``workbench sweep --envelopes``): the push envelope, the model-error Monte
Carlo and the gain atlas slice, each from its sweep's table (a list of row dicts, ``sweep.read_results``)."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from workbench.plots.atlas import OUTCOME_COLORS
from workbench.plots.figure import new_figure

__all__ = ["PUSH_CLASSES", "push_class", "plot_push_envelope", "plot_push_curves", "plot_model_error",
           "plot_gain_atlas"]

#: How a push walk ended, in the colour order of the envelope maps.
PUSH_CLASSES = ("recovered", "completed, not settled", "lift_off", "fell", "tripped", "no_touchdown",
                "early_touchdown", "diverged", "other", "push never acted")
_PUSH_COLORS = {"recovered": "#2ca02c", "completed, not settled": "#bcbd22", **{
    k: OUTCOME_COLORS.get(k, "#000000") for k in PUSH_CLASSES[2:8]}, "other": "#000000",
    "push never acted": "#d9d9d9"}
_VARIANTS = [("model", True), ("model", False), ("measured", True), ("measured", False)]
_ACCEL = {"model": "model torso acceleration (eq 25)", "measured": "measured torso acceleration"}
_FOOT = {True: "stance foot pinned", False: "point foot"}
_LEGEND = {"loc": "upper center", "bbox_to_anchor": (0.5, -0.12), "ncol": 3, "fontsize": 8, "frameon": False}


def push_class(row: dict) -> str:
    """The class of a push walk for the envelope map (a key of ``PUSH_CLASSES``).

    Parameters
    ----------
    row : dict
        A row of the push sweep.

    Returns
    -------
    str
        ``recovered``, ``completed, not settled``, the failure status, or ``push never acted`` for a completed walk
        whose push never acted (``push_applied`` False: the zero magnitude, an onset after the touchdown).
    """
    if row["recovered"]:
        return "recovered"
    if row["status"] == "completed":
        return "push never acted" if row.get("push_applied") is False else "completed, not settled"
    return row["status"] if row["status"] in PUSH_CLASSES else "other"


def _signed(rows):
    """Onsets, signed magnitudes and the class code grid of one variant's rows."""
    onsets = sorted({r["push.start"] for r in rows})
    mags = sorted({r["push.sign"] * r["push.torque"] for r in rows if r["push.torque"] > 0})
    mags = sorted(set(mags) | {0.0})
    grid = np.full((len(mags), len(onsets)), np.nan)
    oi, mi = {o: i for i, o in enumerate(onsets)}, {m: i for i, m in enumerate(mags)}
    for r in rows:
        m = r["push.sign"] * r["push.torque"]
        grid[mi[m], oi[r["push.start"]]] = PUSH_CLASSES.index(push_class(r))
    return np.array(onsets), np.array(mags), grid


def _edges(v: np.ndarray) -> np.ndarray:
    mid = 0.5 * (v[1:] + v[:-1])
    return np.r_[v[0] - (mid[0] - v[0]) if v.size > 1 else v[0] - 0.5, mid,
                 v[-1] + (v[-1] - mid[-1]) if v.size > 1 else v[-1] + 0.5]


def plot_push_envelope(rows: list[dict], curves: list[dict], step_time: float = 0.45, paper=(0.10, 700.0),
                       gains: str = "paper's gains"):
    """Outcome maps of the push envelope: onset within the step x signed magnitude, one panel per controller
    variant and foot, with the largest recovered push per onset drawn on both signs.

    Parameters
    ----------
    rows : list of dict
        The push sweep's rows.
    curves : list of dict
        ``sweep_envelopes.push_curves`` of the rows.
    step_time : float, optional
        The gait's step time T (s), drawn as the end of the step.
    paper : tuple of float, optional
        The paper's push (onset s, magnitude N m), marked.
    gains : str, optional
        Which gains, for the title.

    Returns
    -------
    matplotlib.figure.Figure
        Four panels (2 x 2).
    """
    fig, axes = new_figure(2, 2, figsize=(14, 11), squeeze=False)
    fig.set_layout_engine("constrained")
    cmap = ListedColormap([_PUSH_COLORS[c] for c in PUSH_CLASSES])
    present = set()
    for ax, (accel, pinned) in zip(axes.ravel(), _VARIANTS):
        sel = [r for r in rows if r["controller.torso_acceleration"] == accel and r["options.pinned"] == pinned]
        if not sel:
            ax.set_visible(False)
            continue
        onsets, mags, grid = _signed(sel)
        present |= {PUSH_CLASSES[int(c)] for c in np.unique(grid[np.isfinite(grid)])}
        ax.pcolormesh(_edges(onsets), _edges(mags), grid, cmap=cmap, vmin=-0.5, vmax=len(PUSH_CLASSES) - 0.5)
        for sign in (1, -1):
            c = sorted((k["onset"], k["largest_recovered"]) for k in curves
                       if k["torso_acceleration"] == accel and k["pinned"] == pinned and k["sign"] == sign)
            if c:
                ax.plot([o for o, _ in c], [sign * m for _, m in c], "k.-", lw=1.5, ms=4)
        ax.plot(*paper, marker="*", color="w", mec="k", ms=16, ls="none")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_yscale("symlog", linthresh=1000.0, linscale=2.0)
        top = float(np.abs(mags).max()) if mags.size else 1000.0
        ticks = [t for t in (250, 500, 1000, 2000, 4000, 10000) if t <= top * 1.01]
        ax.set_yticks([-t for t in ticks[::-1]] + [0] + ticks)
        ax.set_yticklabels([f"{-t:g}" for t in ticks[::-1]] + ["0"] + [f"+{t:g}" for t in ticks])
        ax.set_ylim(_edges(mags)[0], _edges(mags)[-1])
        ax.set_xlim(_edges(onsets)[0], min(_edges(onsets)[-1], step_time))
        ax.set_xlabel("push onset after the start of step 4 (s)")
        ax.set_ylabel("push couple on the torso (N m; + pitches forward)\nlinear to \u00b11000, log beyond")
        ax.set_title(f"{_ACCEL[accel]}, {_FOOT[pinned]}", fontsize=11)
    handles = [Patch(color=_PUSH_COLORS[c], label=c) for c in PUSH_CLASSES if c in present]
    handles += [Line2D([], [], color="k", marker=".", lw=1.5, label="largest recovered push (every smaller one too)"),
                Line2D([], [], marker="*", color="w", mec="k", ms=14, ls="none",
                       label=f"the paper's push: {paper[1]:g} N m at {paper[0]:g} s")]
    fig.legend(handles=handles, loc="outside lower center", ncol=5, fontsize=9, frameon=False)
    fig.suptitle(f"Push envelope: 0.02 s torso couple in step 4, {gains} with F0 = 1500 N m, 18-step walks; "
                 "recovered = back within 0.05\u00b0 of the unpushed torso angle", fontsize=12)
    return fig


def plot_push_curves(curves: list[dict], paper=(0.10, 700.0), gains: str = "paper's gains"):
    """The largest recovered push per onset, forward and backward, for every controller variant and foot.

    Parameters
    ----------
    curves : list of dict
        ``sweep_envelopes.push_curves``.
    paper : tuple of float, optional
        The paper's push (onset s, magnitude N m), marked.
    gains : str, optional
        Which gains, for the title.

    Returns
    -------
    matplotlib.figure.Figure
        Two panels: forward (+) and backward (-) pushes.
    """
    fig, axes = new_figure(1, 2, figsize=(13, 5.5), sharey=True, squeeze=False)
    fig.set_layout_engine("constrained")
    styles = {("model", True): ("C0", "-"), ("model", False): ("C0", "--"), ("measured", True): ("C3", "-"),
              ("measured", False): ("C3", "--")}
    for ax, sign in zip(axes[0], (1, -1)):
        for (accel, pinned), (color, ls) in styles.items():
            c = sorted((k["onset"], k["largest_recovered"]) for k in curves
                       if k["torso_acceleration"] == accel and k["pinned"] == pinned and k["sign"] == sign)
            if c:
                ax.plot([o for o, _ in c], [max(m, 1.0) for _, m in c], color=color, ls=ls, marker="o", ms=3,
                        label=f"{_ACCEL[accel]}, {_FOOT[pinned]}")
        if sign == 1:
            ax.plot(*paper, marker="*", color="gold", mec="k", ms=15, ls="none",
                    label=f"the paper's push ({paper[1]:g} N m at {paper[0]:g} s)")
        grid_top = max((k["grid_max"] for k in curves), default=0.0)
        if grid_top:
            ax.axhline(grid_top, color="0.4", ls=":", lw=1.2,
                       label=f"top of the grid ({grid_top:g} N m): a curve there is a lower bound")
        ax.set_yscale("log")
        ax.set_xlabel("push onset after the start of step 4 (s)")
        ax.set_title(("forward" if sign == 1 else "backward") + " pushes", fontsize=11)
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].set_ylabel("largest recovered couple (N m, log; 1 = none)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=3, fontsize=9, frameon=False)
    top = max((k["largest_recovered"] for k in curves), default=0.0)
    fig.suptitle(f"Largest recovered push per onset, {gains} (grid resolution; the largest magnitude on the grid: "
                 f"{max((k['grid_max'] for k in curves), default=0):g} N m; largest recovered: {top:g} N m)",
                 fontsize=11)
    return fig


def plot_model_error(tables: dict, nominal_deg: float, steps: int):
    """The model-error Monte Carlo: how the walks ended per spread, and the shift of the limit cycle's torso angle.

    Parameters
    ----------
    tables : dict
        Spread label (``"\u00b110 %"``) -> the sweep's rows.
    nominal_deg : float
        The nominal plant's last-step mean torso angle (deg).
    steps : int
        Steps per walk.

    Returns
    -------
    matplotlib.figure.Figure
        Three panels: outcome fractions, the torso-angle shift histogram, the shift against the torso mass factor.
    """
    fig, axes = new_figure(1, 3, figsize=(17, 5.5), squeeze=False)
    fig.set_layout_engine("constrained")
    ax = axes[0, 0]
    labels = list(tables)
    statuses = sorted({r["status"] for rows in tables.values() for r in rows},
                      key=lambda s: (s != "completed", s))
    bottom = np.zeros(len(labels))
    for s in statuses:
        frac = np.array([np.mean([r["status"] == s for r in tables[k]]) for k in labels])
        ax.bar(labels, frac, bottom=bottom, color=OUTCOME_COLORS.get(s, "k"), label=s)
        for i, f in enumerate(frac):
            if f > 0.04:
                ax.text(i, bottom[i] + f / 2, f"{f:.0%}", ha="center", va="center", fontsize=9)
        bottom += frac
    ax.set_ylim(0, 1)
    ax.set_ylabel(f"fraction of plants (walked {steps} steps: 'completed')")
    ax.set_xlabel("spread of each mass, COM distance and central inertia")
    ax.set_title(f"how the walks ended ({', '.join(f'{len(v)}' for v in tables.values())} plants)", fontsize=11)
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    shifts = {k: np.array([r["last_step_torso_deg"] - nominal_deg for r in rows if r["status"] == "completed"
                           and r["last_step_torso_deg"] is not None]) for k, rows in tables.items()}
    every = np.concatenate([v for v in shifts.values() if v.size] or [np.zeros(1)])
    bins = np.linspace(every.min() - 1e-3, every.max() + 1e-3, 31)
    for (k, v), color in zip(shifts.items(), ("C0", "C1", "C2")):
        if v.size:
            ax.hist(v, bins=bins, alpha=0.55, color=color,
                    label=f"{k}: mean {v.mean():+.2f}\u00b0, std {v.std():.2f}\u00b0 (n = {v.size})")
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel(f"shift of the limit cycle's mean torso angle (deg; nominal {nominal_deg:.3f}\u00b0)")
    ax.set_ylabel("plants")
    ax.set_title("torso angle of the last step, plants that walked", fontsize=11)
    ax.legend(fontsize=8)
    ax = axes[0, 2]
    walked = np.concatenate([v for v in shifts.values() if v.size] or [np.zeros(1)])
    span = max(float(np.ptp(walked)), 0.1)
    y_fail = float(walked.min()) - 0.15 * span  # failed plants: a row below the walked ones
    for (k, rows), color in zip(tables.items(), ("C0", "C1", "C2")):
        ok = [r for r in rows if r["status"] == "completed" and r["last_step_torso_deg"] is not None]
        bad = [r for r in rows if r["status"] != "completed"]
        ax.scatter([r["plant.m_torso"] / 50.0 for r in ok], [r["last_step_torso_deg"] - nominal_deg for r in ok],
                   s=12, color=color, label=f"{k}: walked")
        if bad:
            ax.scatter([r["plant.m_torso"] / 50.0 for r in bad], [y_fail] * len(bad), s=22, marker="x",
                       color=color, label=f"{k}: failed (bottom row)")
    ax.axhline(y_fail + 0.07 * span, color="0.6", lw=0.6)
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel("torso mass factor (plant / model)")
    ax.set_ylabel("torso angle shift (deg); bottom row: failed")
    ax.set_title("the shift against the torso mass error", fontsize=11)
    ax.legend(fontsize=8)
    fig.suptitle("Model-error Monte Carlo: the controller keeps Table I, the plant's 9 masses, COM distances and "
                 "central inertias are off (uniform, seeded); paper's gains, F0 = 0", fontsize=12)
    return fig


def plot_gain_atlas(maps, outcomes, radii, marks, steps: int, settle_steps: int, radius_seconds: float):
    """The gain atlas slice: frozen-time margin, walk outcome and spectral radius side by side (``plot_slice``).

    Parameters
    ----------
    maps : atlas.SliceMaps
        The frozen-time maps of the slice.
    outcomes : atlas.WalkOutcomes
        The walk outcomes at the same points (from the sweep's rows).
    radii : numpy.ndarray
        The spectral radii at the same points (NaN: no cycle).
    marks : sequence
        As ``plot_slice``'s (the paper's gains).
    steps : int
        Steps of each walk.
    settle_steps : int
        Steps walked before each linearisation.
    radius_seconds : float
        Wall time of the spectral radii (summed over the workers).

    Returns
    -------
    matplotlib.figure.Figure
        Three panels.
    """
    from workbench.plots.atlas import plot_slice

    fig = plot_slice(maps, outcomes, radii, marks=marks, settle_steps=settle_steps,
                     title=f"Gain atlas: \u03bb0 x \u03b10 (equal on the four joints), \u03bba, \u03b7, \u03c6 at the "
                           f"paper's, F0 = 0; {maps.points:,} points of one sweep")
    for ax in fig.axes:
        if ax.get_title().startswith("spectral radius"):
            finite = np.isfinite(radii)
            ax.set_title(f"spectral radius of the walking cycle (exact step-to-step Jacobian)\n{int(finite.sum()):,} "
                         f"cycles of {radii.size:,} points: a {settle_steps}-step walk + Newton each "
                         f"(the sweep: {radius_seconds:.0f} s of worker time)", fontsize=10)
        if ax.get_title().startswith("outcome of a"):
            ax.set_title(f"outcome of a {steps}-step walk\n{outcomes.statuses.size:,} walks", fontsize=10)
    return fig

