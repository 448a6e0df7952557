"""The robustness study's figures (``workbench.report.robustness_study``), drawn from its summary dict.

- :func:`monte_carlo_figure`: survival of the model-error plants per spread and controller variant, and the median
  peak torque of the walks that completed.
- :func:`mfpt_curves_figure`: the MFPT (steps before a fall, log scale, with its 95 % interval) against the ground's
  roughness, the random pushes' size and the model-error spread, per gain set and variant.
- :func:`failure_modes_figure`: how the model-error walks that failed ended (status / detail), per cell.
"""

from __future__ import annotations

import math

import numpy as np

from workbench.plots.figure import new_figure

__all__ = ["monte_carlo_figure", "mfpt_curves_figure", "failure_modes_figure", "VARIANT_COLORS"]

#: One colour per controller variant (torso acceleration x F0).
VARIANT_COLORS = {"model_F0_0": "tab:blue", "model_F0_1500": "tab:cyan", "measured_F0_0": "tab:red",
                  "measured_F0_1500": "tab:orange"}
_LABELS = {"model_F0_0": "eq 25, F0 = 0", "model_F0_1500": "eq 25, F0 = 1500", "measured_F0_0": "measured, F0 = 0",
           "measured_F0_1500": "measured, F0 = 1500"}
_STYLES = {"paper": "-", "orbital_radius": "--", "orbital_gsn": ":"}


def _cells(summary: dict):
    rows = list(summary["monte_carlo"].values())
    spreads = sorted({r["spread"] for r in rows})
    variants = [v for v in VARIANT_COLORS if any(r["variant"] == v for r in rows)]
    return rows, spreads, variants


def monte_carlo_figure(summary: dict):
    """Survival (bars) and median peak torque (markers) of the model-error Monte Carlo.

    Parameters
    ----------
    summary : dict
        The study's summary (``monte_carlo``).

    Returns
    -------
    matplotlib.figure.Figure
        Two panels: the fraction walking 50 steps (and within 600 N m, hatched), and the median peak torque.
    """
    rows, spreads, variants = _cells(summary)
    fig, (ax, ax2) = new_figure(1, 2, figsize=(12.0, 4.6))
    width = 0.8 / max(len(variants), 1)
    x = np.arange(len(spreads))
    for j, v in enumerate(variants):
        by = {r["spread"]: r for r in rows if r["variant"] == v}
        surv = [by[s]["survival"] if s in by else np.nan for s in spreads]
        within = [by[s].get("within_600Nm", np.nan) if s in by else np.nan for s in spreads]
        pos = x + (j - (len(variants) - 1) / 2) * width
        ax.bar(pos, surv, width, color=VARIANT_COLORS[v], label=_LABELS[v])
        ax.bar(pos, within, width, fill=False, hatch="//", edgecolor="k", linewidth=0.5)
        med = [by[s].get("peak_tau_Nm", {}).get("median") if s in by else None for s in spreads]
        ax2.plot(x, [np.nan if m is None else m for m in med], "o-", color=VARIANT_COLORS[v], label=_LABELS[v])
    n = rows[0]["walks"] if rows else 0
    ax.set_xticks(x, [f"+-{100 * s:g} %" for s in spreads])
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("fraction of plants walking 50 steps")
    ax.set_title(f"model error: {n} plants per bar (hatched: also |tau| <= 600 N m)")
    ax.legend(fontsize=8, loc="lower left")
    ax2.axhline(600.0, color="k", lw=0.8, ls="--")
    ax2.set_xticks(x, [f"+-{100 * s:g} %" for s in spreads])
    ax2.set_ylabel("median peak |tau| of the walks that completed (N m)")
    ax2.set_yscale("log")
    ax2.set_title("peak torque (dashed: 600 N m)")
    fig.tight_layout()
    return fig


def mfpt_curves_figure(summary: dict):
    """The MFPT against the three disturbance axes: a row per controller variant, a line per gain set.

    Parameters
    ----------
    summary : dict
        The study's summary (``curves``: ``"<gain set>/<variant>/<axis>"`` -> points).

    Returns
    -------
    matplotlib.figure.Figure
        A grid of variants x (ground sigma, push sigma, spread), log MFPT with its 95 % interval shaded; where no
        walk fell the MFPT is drawn at its lower bound (a triangle and an arrow up: the interval is open above).
    """
    axes_names = [("ground_sigma_mm", "ground roughness sigma (mm per step)"),
                  ("push_sigma_Nm", "torso couple sigma (N m, every step, 20 ms)"),
                  ("spread", "model-error spread (+- fraction)")]
    keys = [k.split("/") for k in summary["curves"]]
    variants = [v for v in VARIANT_COLORS if any(k[1] == v for k in keys)]
    sets = list(dict.fromkeys(k[0] for k in keys))
    colors = {name: f"C{i}" for i, name in enumerate(sets)}
    fig, axes = new_figure(len(variants), 3, figsize=(15.0, 3.2 * len(variants) + 1.0), sharey=True, squeeze=False)
    steps = summary.get("mfpt_steps", 100)
    for row, variant in enumerate(variants):
        for col, (axis, label) in enumerate(axes_names):
            ax = axes[row, col]
            for set_name in sets:
                points = [p for p in summary["curves"].get(f"{set_name}/{variant}/{axis}", []) if "mfpt" in p]
                if not points:
                    continue
                xs = np.array([p["value"] for p in points])
                est = np.array([p["mfpt"]["estimate"] for p in points], dtype=float)
                lo = np.array([p["mfpt"]["low"] for p in points], dtype=float)
                hi = np.array([p["mfpt"]["high"] for p in points], dtype=float)
                capped = ~np.isfinite(est)
                c = colors[set_name]
                # no fall seen: the MFPT is at least its exact one-sided lower bound, drawn there with an arrow up
                y = np.where(capped, lo, est)
                ax.plot(xs, y, _STYLES.get(set_name, "-."), color=c, lw=1.3, label=set_name)
                ax.plot(xs[~capped], y[~capped], "o", color=c, ms=3)
                ax.plot(xs[capped], y[capped], "^", color=c, ms=6)
                ax.fill_between(xs, np.maximum(lo, 0.1), np.where(np.isfinite(hi), hi, 4 * y), color=c, alpha=0.12)
                for xv, yv in zip(xs[capped], y[capped]):
                    ax.annotate("", (xv, yv * 4), (xv, yv), arrowprops={"arrowstyle": "->", "color": c})
            ax.set_yscale("log")
            ax.grid(True, which="both", alpha=0.3)
            if row == len(variants) - 1:
                ax.set_xlabel(label)
            if col == 0:
                ax.set_ylabel(f"{_LABELS[variant]}\nMFPT (steps)")
    for col, title in enumerate(("rough ground", "random pushes", "model error")):
        axes[0, col].set_title(title)
    axes[0, 0].legend(fontsize=8, title="gains", title_fontsize=8)
    fig.suptitle(f"mean first-passage time: steps before a fall ({summary.get('mfpt_walks_per_point', '?')} walks "
                 f"of {steps} steps per point; triangle and arrow: no fall seen, at least this)", fontsize=11)
    fig.tight_layout()
    return fig


def failure_modes_figure(summary: dict):
    """How the failed model-error walks ended, stacked per cell (status / detail).

    Parameters
    ----------
    summary : dict
        The study's summary (``monte_carlo``).

    Returns
    -------
    matplotlib.figure.Figure
        Stacked bars of the failures' share of the plants, by cause.
    """
    rows, spreads, variants = _cells(summary)
    causes = sorted({k for r in rows for k in r["counts"] if k != "completed"})
    fig, ax = new_figure(figsize=(12.0, 4.6))
    labels = []
    order = [(s, v) for s in spreads for v in variants]
    x = np.arange(len(order))
    by = {(r["spread"], r["variant"]): r for r in rows}
    bottoms = np.zeros(len(order))
    cmap = [f"C{i}" for i in range(10)]
    for i, cause in enumerate(causes):
        share = np.array([by[o]["counts"].get(cause, 0) / by[o]["walks"] for o in order])
        ax.bar(x, share, bottom=bottoms, color=cmap[i % 10], label=cause)
        bottoms += share
    short = {"model_F0_0": "eq 25\nF0 0", "model_F0_1500": "eq 25\nF0 1500", "measured_F0_0": "meas.\nF0 0",
             "measured_F0_1500": "meas.\nF0 1500"}
    for s, v in order:
        labels.append(f"+-{100 * s:g} %\n{short.get(v, v)}")
    ax.set_xticks(x, labels, fontsize=7)
    ax.set_ylabel("share of the plants")
    ax.set_title("how the model-error walks failed")
    ax.legend(fontsize=8)
    ax.set_ylim(0, max(1e-3, float(bottoms.max(initial=0.0)) * 1.1) if len(bottoms) else 1)
    if not math.isfinite(ax.get_ylim()[1]):
        ax.set_ylim(0, 1)
    fig.tight_layout()
    return fig
